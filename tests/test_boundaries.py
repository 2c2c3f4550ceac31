"""The hexagonal boundaries of docs/model.md, "Boundaries": walls and the global lateral sum.

The walled box is checked by geometry alone: the contacts are found from the
grains' positions (centres one diameter apart, a wall half a diameter away,
floor supports at the sites of the layer below the last), every contact the
model owns must be one of them and every one of them must be owned exactly
once, and each grain's net force must vanish (docs/boundaries.md).
"""

import math

import numpy as np
import pytest
from conftest import interior_points
from test_model import hexagonal_net_force

from mpiforce import SceneError, hexagonal_packing
from mpiforce.harness import exact_centroid

SQRT3 = math.sqrt(3.0)
WALL_CASES = [dict(layers=4, width=9), dict(layers=5, width=7, lateral=1.5, overload=-0.5),
              dict(layers=6, width=13, lateral=2.0, overload=30.0, gravity=0.5),
              dict(layers=3, width=5, pressure=0.0, gravity=1.0, overload=0.5)]


def walls(**kw):
    return hexagonal_packing(sides="walls", **{"overload": 10.0, **kw})


def grain_sites(P):
    """``{(layer, x): (i, j)}`` of every grain, and the floor's sites ``{x}`` (the layer below the last)."""
    sites = {(i, round(2 * P.x[i, j])): (i, j) for i in range(P.layers) for j in range(P.width)
             if np.isfinite(P.x[i, j])}
    below = P.layers % 2  # parity of the layer under the last
    floor = {round(2 * x) for x in np.arange(P.width - below) - (P.width - 1) / 2 + below / 2}
    return sites, floor


def contacts_by_geometry(P):
    """Every touching pair, by position: ``{frozenset of two ends}``.

    An end is a grain, ``("wall", +-1)`` or a floor site.
    """
    sites, floor = grain_sites(P)
    out = set()
    for (i, x2), g in sites.items():
        for dx2, layer in ((2, i), (-1, i + 1), (1, i + 1)):
            key = (layer, x2 + dx2)
            if key in sites:
                out.add(frozenset([g, sites[key]]))
            elif layer == P.layers and key[1] in floor:
                out.add(frozenset([g, ("floor", key[1])]))
        if abs(x2) + 1 == P.width:  # a wall at x = +-M/2 touches a grain at +-(M-1)/2
            out.add(frozenset([g, ("wall", int(np.sign(x2)))]))
    return out


def owned_contacts(P):
    """``{contact: (i, j, q)}``: where the model stores each contact's force (``q`` indexes ``force_names``)."""
    sites, floor = grain_sites(P)
    exists = np.isfinite(P.d0).reshape(P.layers, P.width, -1)
    out = {}
    for (i, x2), g in sites.items():
        for q, name in enumerate(P.force_names):
            if not exists[g][q]:
                continue
            if name == "wall":
                other = ("wall", int(np.sign(x2)))
            else:
                layer, dx2 = {"h": (i, 2), "a": (i + 1, -1), "b": (i + 1, 1)}[name]
                other = sites.get((layer, x2 + dx2), ("floor", x2 + dx2) if layer == P.layers else None)
            key = frozenset([g, other])
            assert other is not None and key not in out, f"grain {g} {name}: no such neighbour, or owned twice"
            out[key] = (*g, q)
    return out


def position(P, end):
    if end[0] == "floor":
        return np.array([end[1] / 2, -P.layers * SQRT3 / 2])
    i, j = end
    return np.array([P.x[i, j], -i * SQRT3 / 2])


def walled_net_force(P, t):
    """Net force on every grain from its contacts, loads and weight; NaN where no grain is; shape (L, M, 2)."""
    f = P.forces(t)
    net = np.where(np.isfinite(P.x)[..., None], np.zeros((P.layers, P.width, 2)), np.nan)
    for key, (i, j, q) in owned_contacts(P).items():
        (other,) = key - {(i, j)}
        if other[0] == "wall":
            net[i, j, 0] -= other[1] * f[i, j, q]          # the wall pushes inwards
            continue
        u = position(P, (i, j)) - position(P, other)
        assert np.isclose(np.hypot(*u), 1.0), "a contact between grains that do not touch"
        net[i, j] += f[i, j, q] * u                        # repulsive: along the line of centres
        if other[0] != "floor":
            net[other] -= f[i, j, q] * u
    net[0, :, 1] -= P.load.top(P.width)
    net[..., 1] -= P.load.gravity
    return net


@pytest.mark.parametrize("kw", WALL_CASES)
def test_walled_contacts_are_the_touching_pairs(kw):
    P = walls(**kw)
    assert set(owned_contacts(P)) == contacts_by_geometry(P)
    assert P.n_constraints == len(contacts_by_geometry(P))


@pytest.mark.parametrize("kw", WALL_CASES)
def test_walled_balance_on_sampled_networks(kw):
    P = walls(**kw)
    scale = P.width * P.load.pressure + abs(P.load.overload) + P.layers * P.width * P.load.gravity
    for t in interior_points(P, 5):
        assert P.max_violation(t) <= 0
        net = walled_net_force(P, t)
        assert np.nanmax(np.abs(net)) <= 1e-12 * scale
        assert np.isnan(net[1::2, -1]).all() and np.isfinite(net[0::2]).all()


def test_negative_control_walled_balance_catches_a_missing_wall_force():
    P = walls(layers=4, width=7)
    t = interior_points(P, 1)[0]
    d0 = P.d0.reshape(P.layers, P.width, -1).copy()
    d0[2, 0, 3] += 0.1  # one wall contact pushes harder than the balance allows
    wrong = type(P)(**{**P.__dict__, "d0": d0.ravel()})
    assert np.nanmax(np.abs(walled_net_force(wrong, t))) > 0.05


@pytest.mark.parametrize("kw", WALL_CASES)
def test_walled_sum_rule_and_wall_totals(kw):
    P = walls(**kw)
    p, F, w, L, M, k = (P.load.pressure, P.load.overload, P.load.gravity, P.layers, P.width, P.packing.lateral)
    grains = P.packing.grains().sum(axis=1)
    above = np.concatenate([[0], np.cumsum(grains)[:-1]])
    wall_total = sum(k * (p + (i + 0.5) * w) / SQRT3 for i in range(L))
    for t in interior_points(P, 5, seed=1):
        np.testing.assert_allclose(np.nansum(P.W(t), axis=1), M * p + F + above * w, rtol=1e-12)
        f = P.forces(t)[..., P.force_names.index("wall")]
        np.testing.assert_allclose([np.nansum(f[:, 0]), np.nansum(f[:, -1])], wall_total, rtol=1e-12)
        assert np.isnan(P.W(t)[1::2, -1]).all()


@pytest.mark.parametrize("L,M", [(1, 5), (2, 5), (3, 7), (4, 9), (7, 5)])
def test_walled_dimension(L, M):
    """Even layers: M - 1 neighbour contacts, odd layers M - 2; two fixed by the walls' totals.

    (One layer needs k > 1: its edge grains alone need a wall force of p / sqrt(3) each.)
    """
    P = walls(layers=L, width=M, overload=0.5, lateral=1.5 if L == 1 else 1.0)
    assert P.dim == (L + 1) // 2 * (M - 1) + L // 2 * (M - 2) - 2
    assert P.A.shape == (P.n_constraints, P.dim) and np.min(P.slack(P.t0)) > 0   # full-dimensional


def test_boundary_interior_points_are_strictly_interior():
    for P in (walls(layers=20, overload=10.0), walls(layers=5, width=9, gravity=0.3, overload=0.0),
              hexagonal_packing(6, lateral_sum="global", gravity=0.3, overload=10.0)):
        assert np.min(P.slack(P.t0)) > 0.1


def test_walls_too_weak_to_hold_the_edges_are_refused():
    with pytest.raises(SceneError, match="lateral = 0.5 is too small for the walls"):
        walls(layers=6, width=13, lateral=0.5)
    with pytest.raises(SceneError, match="lateral_sum applies to periodic sides only"):
        hexagonal_packing(3, sides="walls", lateral_sum="layer", overload=10.0)
    with pytest.raises(SceneError, match="sides must be one of"):
        hexagonal_packing(3, sides="open", overload=10.0)
    with pytest.raises(SceneError, match="no free force"):
        walls(layers=1, width=3)


@pytest.mark.parametrize("kw", [dict(layers=2, width=5, overload=3.0), dict(layers=4, width=3, overload=0.5)])
def test_walled_exact_centroid_is_mirror_symmetric(kw):
    P = walls(**kw)
    assert P.dim <= 6
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    W = P.W(c)
    f = P.forces(c)
    for i in range(P.layers):
        n = int(P.packing.grains()[i].sum())
        np.testing.assert_allclose(W[i, :n], W[i, :n][::-1], rtol=1e-9, atol=1e-9)
        # a and b swap under the mirror; so do the two walls.
        np.testing.assert_allclose(f[i, :n, 1], f[i, :n, 2][::-1], rtol=1e-9, atol=1e-9, equal_nan=True)
        np.testing.assert_allclose(f[i, :n, 3], f[i, :n, 3][::-1], rtol=1e-9, atol=1e-9, equal_nan=True)


@pytest.mark.parametrize("kw", [dict(layers=4, overload=10.0), dict(layers=3, width=7, lateral=0.3, overload=-0.5),
                                dict(layers=5, width=5, lateral=3.0, overload=100.0, gravity=0.5)])
def test_global_lateral_sum_balance_and_one_sum(kw):
    P = hexagonal_packing(lateral_sum="global", **kw)
    p, w, L, M, k = P.load.pressure, P.load.gravity, P.layers, P.width, P.packing.lateral
    assert P.dim == L * M - 1
    total = sum(M * k * (p + (i + 0.5) * w) / SQRT3 for i in range(L))
    scale = M * p + abs(P.load.overload) + L * w
    layer_sums = []
    for t in interior_points(P, 5):
        assert P.max_violation(t) <= 0
        assert np.abs(hexagonal_net_force(P, t)).max() <= 1e-12 * scale
        h = P.forces(t)[..., 0]
        assert h.sum() == pytest.approx(total, rel=1e-12)
        layer_sums.append(h.sum(axis=1))
    # Negative control: the layer sums are free (they are pinned in the default).
    assert np.ptp(np.array(layer_sums), axis=0).max() > 1e-3


def test_global_lateral_sum_keeps_the_exact_baseline():
    """Translation invariance: the exact mean W of the reference ensemble is p on every grain."""
    P = hexagonal_packing(2, 3, overload=0.0, lateral_sum="global")
    assert P.dim == 5
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    np.testing.assert_allclose(P.W(c), P.exact_baseline(), rtol=1e-9)
    assert walls(layers=2, width=5, overload=0.0).exact_baseline() is None


def test_walled_fluctuation_variable_is_right_minus_left_side_force():
    """h[i, j] - h[i, j-1] with a wall's force in place of the missing neighbour; one side only in odd layers."""
    from mpiforce.model import horizontal_fluctuation
    P = walls(layers=4, width=7, overload=2.0)
    D, d0 = horizontal_fluctuation(P)
    for t in interior_points(P, 3, seed=2):
        f = P.forces(t)
        h, wall = np.nan_to_num(f[..., 0]), np.nan_to_num(f[..., 3])
        want = h - np.concatenate([np.zeros((4, 1)), h[:, :-1]], axis=1)
        want[0::2, 0] = h[0::2, 0] - wall[0::2, 0]
        want[0::2, -1] = wall[0::2, -1] - h[0::2, -2]
        want[1::2, -1] = np.nan
        np.testing.assert_allclose(D @ t + d0, want.ravel(), atol=1e-12)
        assert abs(want[1, 0] - h[1, 0]) < 1e-15 and abs(want[1, -2] + h[1, -3]) < 1e-15
