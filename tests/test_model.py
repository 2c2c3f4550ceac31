"""The model layer against docs/model.md: balance, sum rule, symmetry, bounds, limits."""

import math

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import interior_points
from scipy.optimize import linprog

from mpiforce import SceneError, hexagonal_packing, rectangular_packing
from mpiforce.analysis import lattice_line_response
from mpiforce.harness import exact_centroid

HEX_CASES = [dict(layers=4, overload=10.0), dict(layers=3, width=7, lateral=0.3, overload=-0.5),
             dict(layers=5, width=5, lateral=3.0, overload=100.0, gravity=0.5)]
RECT_CASES = [dict(layers=4, overload=3.0), dict(layers=3, width=7, mu=0.9, angle=45.0, overload=-0.5),
              dict(layers=5, width=5, mu=0.2, angle=60.0, overload=100.0, gravity=0.5)]


def _loads(P):
    p, F, M = P.load.pressure, P.load.overload, P.width
    load = np.full(M, p)
    load[(M - 1) // 2] += F
    return load


def hexagonal_net_force(P, t):
    """Net force on every grain from its contact forces, by geometry alone."""
    f = P.forces(t)
    h, a, b = f[..., 0], f[..., 1], f[..., 2]
    L, M = P.layers, P.width
    up = np.array([math.cos(math.pi / 3), math.sin(math.pi / 3)])     # from lower-left
    up_l = np.array([-math.cos(math.pi / 3), math.sin(math.pi / 3)])  # from lower-right
    net = np.zeros((L, M, 2))
    net[..., 0] += -h + np.roll(h, 1, axis=1)           # right contact pushes left
    net += a[..., None] * up + b[..., None] * up_l
    for i in range(L - 1):                               # reaction on the grains below
        net[i + 1] -= np.roll(a[i], -1)[:, None] * up    # (i, j) a-contact is with (i+1, j-1)
        net[i + 1] -= b[i][:, None] * up_l
    net[0, :, 1] -= _loads(P)
    net[..., 1] -= P.load.gravity
    return net


def rectangular_net_force_and_torque(P, t):
    """Net force and torque (grain radius 1) on every grain, by geometry alone."""
    f = P.forces(t)
    Na, Ta, Nb, Tb = (f[..., q] for q in range(4))
    L = P.layers
    th = math.radians(P.packing.angle)
    c, s = math.cos(th), math.sin(th)

    def cross(r, F):
        return r[0] * F[..., 1] - r[1] * F[..., 0]

    Fa = Na[..., None] * np.array([c, s]) + Ta[..., None] * np.array([-s, c])    # on the upper grain
    Fb = Nb[..., None] * np.array([-c, s]) + Tb[..., None] * np.array([-s, -c])
    net = Fa + Fb
    torque = cross(np.array([-c, -s]), Fa) + cross(np.array([c, -s]), Fb)
    for i in range(L - 1):
        Fa_low = np.roll(-Fa[i], -1, axis=0)     # lower-left neighbour of (i, j) is (i+1, j-1)
        Fb_low = -Fb[i]                          # lower-right neighbour of (i, j) is (i+1, j)
        net[i + 1] += Fa_low + Fb_low
        torque[i + 1] += cross(np.array([c, s]), Fa_low) + cross(np.array([-c, s]), Fb_low)
    net[0, :, 1] -= _loads(P)
    net[..., 1] -= P.load.gravity
    return net, torque


@pytest.mark.parametrize("kw", HEX_CASES)
def test_hexagonal_balance_on_sampled_networks(kw):
    P = hexagonal_packing(**kw)
    scale = P.width * P.load.pressure + abs(P.load.overload) + P.layers * P.load.gravity
    for t in interior_points(P, 5):
        assert P.max_violation(t) <= 0
        assert np.abs(hexagonal_net_force(P, t)).max() <= 1e-12 * scale


@pytest.mark.parametrize("kw", RECT_CASES)
def test_rectangular_balance_and_torque_on_sampled_networks(kw):
    P = rectangular_packing(**kw)
    scale = P.width * P.load.pressure + abs(P.load.overload) + P.layers * P.load.gravity
    for t in interior_points(P, 5):
        assert P.max_violation(t) <= 0
        net, torque = rectangular_net_force_and_torque(P, t)
        assert np.abs(net).max() <= 1e-12 * scale
        assert np.abs(torque).max() <= 1e-12 * scale


def test_negative_control_balance_check_catches_a_wrong_sign():
    """The balance check fails for a network whose h sign is flipped."""
    P = hexagonal_packing(3, overload=10.0)
    t = interior_points(P, 1)[0]
    D = P.D.tolil()
    D[0::3] = -D[0::3]  # flip every h
    wrong = type(P)(**{**P.__dict__, "D": sp.csr_array(D.tocsr()),
                       "d0": P.d0 * np.tile([-1, 1, 1], P.layers * P.width)})
    assert np.abs(hexagonal_net_force(wrong, t)).max() > 1e-3


@pytest.mark.parametrize("build,kw", [(hexagonal_packing, k) for k in HEX_CASES] +
                         [(rectangular_packing, k) for k in RECT_CASES])
def test_sum_rule_every_layer(build, kw):
    P = build(**kw)
    p, F, w, M = P.load.pressure, P.load.overload, P.load.gravity, P.width
    for t in interior_points(P, 5, seed=1):
        sums = P.W(t).sum(axis=1)
        expect = M * p + F + np.arange(P.layers) * M * w
        np.testing.assert_allclose(sums, expect, rtol=1e-12, atol=1e-12 * (M * p + abs(F)))


@pytest.mark.parametrize("build,kw,d", [(hexagonal_packing, dict(layers=3, width=3, overload=10.0), 6),
                                        (rectangular_packing, dict(layers=2, width=3, mu=0.5, overload=3.0), 6),
                                        (hexagonal_packing, dict(layers=2, width=3, overload=-0.7, lateral=2.0), 4)])
def test_exact_centroid_is_mirror_symmetric(build, kw, d):
    """The ensemble maps to itself under x -> -x, so the exact mean W does."""
    P = build(**kw)
    assert P.dim == d
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    W = P.W(c)
    x = P.x
    for i in range(P.layers):
        for j in range(P.width):
            mirror = (np.isclose(x[i], -x[i, j])
                      | np.isclose(np.abs(x[i]), P.width / 2) & np.isclose(abs(x[i, j]), P.width / 2))
            k = int(np.flatnonzero(mirror)[0])
            assert W[i, j] == pytest.approx(W[i, k], rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("P", [hexagonal_packing(3, lateral=0.5, overload=10.0),
                               rectangular_packing(3, mu=0.9, overload=3.0),
                               rectangular_packing(2, mu=0.999, angle=45.0, overload=3.0),
                               hexagonal_packing(3, 5, overload=2.0, sides="walls"),
                               hexagonal_packing(4, 3, overload=0.5, sides="walls"),
                               hexagonal_packing(3, 5, lateral_sum="global", overload=10.0)],
                         ids=["hex", "rect", "rect-mu-near-tan", "hex-walls-L3", "hex-walls-L4-M3", "hex-global"])
def test_bounded_in_every_coordinate_direction(P):
    A = P.A.toarray()
    for k in range(P.dim):
        for sign in (1.0, -1.0):
            cost = np.zeros(P.dim)
            cost[k] = sign
            res = linprog(cost, A_ub=-A, b_ub=P.b, bounds=[(None, None)] * P.dim, method="highs")
            assert res.status == 0, f"unbounded or infeasible along {sign:+} e_{k}: {res.message}"


def test_interior_points_are_strictly_interior():
    for P in (hexagonal_packing(6, gravity=0.3, overload=10.0), rectangular_packing(6, overload=3.0),
              hexagonal_packing(4, pressure=0.0, gravity=1.0, overload=10.0)):
        assert np.min(P.slack(P.t0)) > 0


def test_hexagonal_interior_point_sends_overload_down_two_lattice_lines():
    P = hexagonal_packing(6, lateral=2.0, overload=10.0)
    W0 = hexagonal_packing(6, lateral=2.0, overload=0.0).W(P.t0)
    G = (P.W(P.t0) - 1.0) / 10.0
    np.testing.assert_allclose(G, lattice_line_response(P.x), atol=1e-12)
    np.testing.assert_allclose(W0, 1.0, atol=1e-12)


def test_rectangular_mu_zero_is_a_single_point_on_the_lattice_lines():
    P = rectangular_packing(5, mu=0.0, overload=3.0)
    assert P.is_single_point
    G = (P.W(P.t0) - 1.0) / 3.0
    np.testing.assert_allclose(G, lattice_line_response(P.x), atol=1e-12)
    # Every direction is blocked: T = 0 is forced.
    res = linprog(np.ones(P.dim), A_ub=-P.A.toarray(), b_ub=P.b, bounds=[(None, None)] * P.dim)
    np.testing.assert_allclose(res.x, 0.0, atol=1e-9)


def test_overload_near_minus_p_leaves_the_loaded_grain_almost_unloaded():
    P = hexagonal_packing(4, overload=-0.999)
    j0 = (P.width - 1) // 2
    for t in interior_points(P, 5):
        f = P.forces(t)[0, j0]
        assert f[1] >= 0 and f[2] >= 0
        assert f[1] + f[2] == pytest.approx(2 * 0.001 / math.sqrt(3), rel=1e-9)
    R = rectangular_packing(4, overload=-0.999, mu=0.5)
    for t in interior_points(R, 5):
        Na, Ta, Nb, Tb = R.forces(t)[0, j0]
        assert 0 <= Na <= 0.002 and 0 <= Nb <= 0.002 and abs(Ta) <= 0.5 * Na + 1e-15


def test_dimensions_and_constraint_counts_follow_model():
    P = hexagonal_packing(5, 9, overload=10.0)
    assert P.A.shape == (3 * 5 * 9, 5 * 8) and P.C.shape == (45, 40) and P.D.shape == (135, 40)
    R = rectangular_packing(5, 9, overload=3.0)
    assert R.A.shape == (4 * 5 * 9, 5 * 9) and R.D.shape == (180, 45)


def test_matrices_stay_sparse_at_L20_with_the_known_column_counts():
    P = hexagonal_packing(20, overload=10.0, basis="pairs")
    R = rectangular_packing(20, overload=3.0)
    for Q in (P, R):
        assert sp.issparse(Q.A) and Q.A.format == "csc" and sp.issparse(Q.C) and sp.issparse(Q.D)
    assert np.diff(P.A.indptr).mean() == pytest.approx(65.0)  # the cut sums: two neighbours' cones overlap
    assert np.diff(hexagonal_packing(20, overload=10.0, basis="closing").A.indptr).mean() == pytest.approx(84.95)
    assert np.diff(R.A.indptr).mean() == pytest.approx(308.0)  # the half-difference's cone: wider than Ta's
    assert np.diff(rectangular_packing(20, overload=3.0, free_variable="Ta").A.indptr).mean() == pytest.approx(194.0)
    for Q in (R, rectangular_packing(20, overload=3.0, free_variable="Ta")):  # size() estimates the count within 5%
        assert abs(Q.packing.size().nnz_A / Q.A.nnz - 1) < 0.05
    assert P.A.nnz < 0.05 * P.A.shape[0] * P.A.shape[1]


def test_both_free_variables_give_the_same_forces_at_the_same_point():
    """``u = (Ta - Tb)/2`` and ``Ta`` are two coordinates of one polytope: the map between them is triangular.

    Map a random interior point of the ``Ta`` system to the half-difference system (``u = (Ta - Tb)/2`` read
    from its forces) and check every force and slack agrees; a wrong map (``u = Ta``) must not.
    """
    A = rectangular_packing(4, mu=0.5, overload=3.0, free_variable="Ta")
    B = rectangular_packing(4, mu=0.5, overload=3.0)
    rng = np.random.default_rng(3)
    t = 0.05 * rng.standard_normal(A.dim)
    f = A.D @ t + A.d0
    u = 0.5 * (f[1::4] - f[3::4])
    np.testing.assert_allclose(B.D @ u + B.d0, f, atol=1e-12)
    np.testing.assert_allclose(B.slack(u), A.slack(t), atol=1e-12)
    assert np.abs(B.D @ t + B.d0 - f).max() > 1e-3  # the wrong map


def test_a_parameter_moves_only_forces_at_or_below_its_layer():
    P = hexagonal_packing(6, overload=10.0)
    rows_per_layer = 3 * P.width
    for k in range(P.dim):
        layer = k // (P.width - 1)
        rows = P.A.indices[P.A.indptr[k]:P.A.indptr[k + 1]]
        assert rows.min() >= layer * rows_per_layer


@pytest.mark.parametrize("call,match", [
    (lambda: rectangular_packing(3, mu=1.0, overload=3.0), "tan"),
    (lambda: rectangular_packing(3, mu=0.6, angle=30.0, overload=3.0), "tan"),
    (lambda: rectangular_packing(3, angle=90.0, overload=3.0), "angle"),
    (lambda: hexagonal_packing(3, overload=-1.0), "overload"),
    (lambda: hexagonal_packing(3, overload=-2.0), "overload"),
    (lambda: hexagonal_packing(3, width=6, overload=10.0), "odd"),
    (lambda: hexagonal_packing(3, width=1, overload=10.0), "odd"),
    (lambda: hexagonal_packing(0, overload=10.0), "layers"),
    (lambda: hexagonal_packing(3, lateral=0.0, overload=10.0), "lateral"),
    (lambda: rectangular_packing(3, pressure=0.0, gravity=0.0, overload=3.0), "both zero"),
    (lambda: rectangular_packing(3, mu=-0.1, overload=3.0), "mu"),
])
def test_impossible_scenes_are_refused_with_the_reason(call, match):
    with pytest.raises(SceneError, match=match):
        call()
