"""The flat frictionless floor (``packing.floor = "flat"``, docs/boundaries.md, "Flat floor").

Everything here is checked against an ensemble built from geometry alone: the
grains' positions give the touching pairs (a flat floor touches every bottom
grain from straight below), each grain's two balance equations and the
boundary's fixed sums give a linear system, and its null space is the
ensemble.  Its dimension, its every grain's balance and its exact centroid
(by brute-force vertex enumeration, :func:`mpiforce.harness.vertex_centroid`)
must agree with the model's sparse construction.
"""

import math

import numpy as np
import pytest
import scipy.linalg
from conftest import interior_points

from mpiforce import SceneError, hexagonal_packing, rectangular_packing
from mpiforce.harness import exact_centroid, vertex_centroid

SQRT3 = math.sqrt(3.0)
BOUNDARIES = {"layer": dict(), "global": dict(lateral_sum="global"), "walls": dict(sides="walls")}
CASES = [(b, kw) for b in BOUNDARIES for kw in (
    dict(layers=2, width=5, overload=1.0), dict(layers=3, width=7, overload=3.0),
    dict(layers=4, width=9, overload=2.0, lateral=1.5, gravity=0.5), dict(layers=5, width=11, overload=-0.5),
    dict(layers=4, width=9, overload=5.0, lateral=2.0))]


def flat(boundary, **kw):
    return hexagonal_packing(floor="flat", **{**BOUNDARIES[boundary], **kw})


class Geometry:
    """The force network ensemble of a packing, from the positions of its grains alone.

    ``pairs`` lists every contact as ``(grain, other, u)``: ``other`` a grain, ``("wall", +-1)``,
    ``("floor",)`` or ``("peg", x2)``, and ``u`` the unit vector from ``other`` to ``grain`` (the
    direction in which a repulsive contact pushes ``grain``).
    """

    def __init__(self, P):
        self.P = P
        pk = P.packing
        L, M = P.layers, P.width
        self.periodic = not pk.walls
        grains = [(i, j) for i in range(L) for j in range(M) if np.isfinite(P.x[i, j])]
        self.grains = {g: n for n, g in enumerate(grains)}
        site = {(i, round(2 * P.x[i, j]) % (2 * M) if self.periodic else round(2 * P.x[i, j])): (i, j)
                for i, j in grains}
        pairs = []
        for (i, j) in grains:
            x2 = round(2 * P.x[i, j])
            for dx2, layer in ((2, i), (-1, i + 1), (1, i + 1)):
                key = (layer, (x2 + dx2) % (2 * M) if self.periodic else x2 + dx2)
                u = np.array([-dx2 / 2, 0.0]) if layer == i else np.array([-dx2 / 2, SQRT3 / 2])
                if key in site:
                    pairs.append(((i, j), site[key], u))
                elif layer == L and not pk.flat and (self.periodic or abs(x2 + dx2) < M):
                    pairs.append(((i, j), ("peg", x2 + dx2), u))
            if i == L - 1 and pk.flat:
                pairs.append(((i, j), ("floor",), np.array([0.0, 1.0])))
            if not self.periodic and abs(x2) + 1 == M:
                pairs.append(((i, j), ("wall", int(np.sign(x2))), np.array([-np.sign(x2), 0.0])))
        self.pairs = pairs
        self._system()

    def _system(self):
        P, pk = self.P, self.P.packing
        L, M, k = P.layers, P.width, pk.lateral
        p, w = P.load.pressure, P.load.gravity
        E = np.zeros((2 * len(self.grains), len(self.pairs)))
        rhs = np.zeros(2 * len(self.grains))
        for c, (g, other, u) in enumerate(self.pairs):
            E[2 * self.grains[g]:2 * self.grains[g] + 2, c] += u
            if other in self.grains:
                E[2 * self.grains[other]:2 * self.grains[other] + 2, c] -= u
        for g, n in self.grains.items():
            rhs[2 * n + 1] = w + (P.load.top(M)[g[1]] if g[0] == 0 else 0.0)
        sums, targets = [], []
        side = [c for c, (g, other, u) in enumerate(self.pairs) if other in self.grains and g[0] == other[0]]
        if self.periodic and pk.lateral_sum == "layer":
            for i in range(L):
                sums.append([c for c in side if self.pairs[c][0][0] == i])
                targets.append(M * k * (p + (i + 0.5) * w) / SQRT3)
        elif self.periodic:
            sums.append(side)
            targets.append(sum(M * k * (p + (i + 0.5) * w) / SQRT3 for i in range(L)))
        else:
            for s in (-1, 1):
                sums.append([c for c, (g, other, u) in enumerate(self.pairs) if other == ("wall", s)])
                targets.append(sum(k * (p + (i + 0.5) * w) / SQRT3 for i in range(L)))
        S = np.zeros((len(sums), len(self.pairs)))
        for r, cols in enumerate(sums):
            S[r, cols] = 1.0
        self.E, self.rhs = np.vstack([E, S]), np.concatenate([rhs, targets])
        self.f_part = np.linalg.lstsq(self.E, self.rhs, rcond=None)[0]
        self.null = scipy.linalg.null_space(self.E)

    @property
    def dim(self):
        return self.null.shape[1]

    def owned(self):
        """The model's row of ``D`` for every pair, shape (len(pairs),)."""
        P = self.P
        per = len(P.force_names)
        name = {}
        for c, (g, other, u) in enumerate(self.pairs):
            if other[0] == "wall":
                q = "wall"
            elif other[0] == "floor":
                q = "floor"
            elif u[1] == 0:
                q = "h"
            else:
                q = "a" if u[0] > 0 else "b"
            owner = g
            if other in self.grains and other[0] == g[0] and u[0] > 0:  # the grain to the left owns h
                owner = other
            name[c] = (owner[0] * P.width + owner[1]) * per + P.force_names.index(q)
        rows = np.array([name[c] for c in range(len(self.pairs))])
        assert len(set(rows)) == len(rows), "one force owned twice"
        return rows


@pytest.mark.parametrize("boundary,kw", CASES)
def test_flat_floor_contacts_and_dimension_match_the_geometry(boundary, kw):
    P = flat(boundary, **kw)
    geo = Geometry(P)
    rows = geo.owned()
    exists = np.isfinite(P.d0)
    assert set(rows) == set(np.flatnonzero(exists)) and P.n_constraints == len(geo.pairs)
    assert P.dim == geo.dim == P.packing.size().dim
    assert np.linalg.matrix_rank(P.D[rows].toarray()) == P.dim  # t -> forces is one to one
    assert np.min(P.slack(P.t0)) > 0  # full-dimensional


@pytest.mark.parametrize("boundary,kw", CASES)
def test_flat_floor_balance_and_no_horizontal_force_on_the_floor(boundary, kw):
    P = flat(boundary, **kw)
    geo = Geometry(P)
    rows = geo.owned()
    scale = P.width * P.load.pressure + abs(P.load.overload) + P.layers * P.width * P.load.gravity
    for t in interior_points(P, 5):
        assert P.max_violation(t) <= 0
        f = P.D @ t + P.d0
        residual = geo.E @ f[rows] - geo.rhs  # every grain's two balance equations and the fixed sums
        assert np.abs(residual).max() <= 1e-12 * scale
        # Sum rule in every layer, down to the floor, which carries the whole load straight down.
        M, p, F, w = P.width, P.load.pressure, P.load.overload, P.load.gravity
        above = np.concatenate([[0], np.cumsum(P.packing.grains().sum(axis=1))[:-1]])
        np.testing.assert_allclose(np.nansum(P.W(t), axis=1), M * p + F + above * w, rtol=1e-12)
        floor = P.forces(t)[..., P.force_names.index("floor")]
        assert np.nansum(floor) == pytest.approx(M * p + F + P.packing.grains().sum() * w, rel=1e-12)
        if P.W_from_slack is not None:  # the chains record W from the slacks: the same W
            E, e0 = P.W_from_slack
            np.testing.assert_allclose(E @ P.slack(t) + e0, P.C @ t + P.w0, rtol=1e-12, atol=1e-12 * scale)


def test_negative_control_pegs_are_not_a_flat_floor():
    """The same geometric check tells the floors apart: pegs take horizontal thrust, a flat floor none."""
    P = hexagonal_packing(3, 7, overload=3.0)
    geo = Geometry(P)
    assert geo.dim == P.dim == 3 * 6  # the pegs' own count, from geometry
    flat_geo = Geometry(flat("layer", layers=3, width=7, overload=3.0))
    assert flat_geo.dim == 2 * 6 != geo.dim


SMALL = [("layer", dict(layers=2, width=3, overload=2.0)), ("layer", dict(layers=3, width=3, overload=1.0)),
         ("global", dict(layers=2, width=3, overload=2.0)), ("walls", dict(layers=2, width=5, overload=1.0)),
         ("walls", dict(layers=3, width=3, overload=0.5, lateral=2.0))]


@pytest.mark.parametrize("boundary,kw", SMALL)
def test_flat_floor_exact_centroid_against_the_geometry(boundary, kw):
    """The model's centroid (qhull's halfspace route) gives the forces of the geometric ensemble's (vertices)."""
    P = flat(boundary, **kw)
    assert P.dim <= 4
    geo = Geometry(P)
    y, vol = vertex_centroid(geo.null, geo.f_part)
    want = geo.f_part + geo.null @ y
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    got = (P.D @ c + P.d0)[geo.owned()]
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-9)
    # Mirror symmetry of the mean: W(x) = W(-x) wherever both sides hold a grain.
    W = P.W(c)
    for i in range(P.layers):
        x = P.x[i]
        for j in np.flatnonzero(np.isfinite(x)):
            mirror = np.flatnonzero(np.isclose(x, -x[j]))
            if mirror.size:
                assert W[i, j] == pytest.approx(W[i, mirror[0]], rel=1e-8)


def test_negative_control_the_exact_centroids_of_pegs_and_flat_differ():
    """The two routes would agree on any polytope; the floors give different means, far beyond rounding."""
    Pf = flat("layer", layers=3, width=3, overload=1.0)
    Pp = hexagonal_packing(3, 3, overload=1.0)
    cf, _ = exact_centroid(Pf.A.toarray(), Pf.b, Pf.t0)
    cp, _ = exact_centroid(Pp.A.toarray(), Pp.b, Pp.t0)
    assert np.abs(Pf.W(cf)[2] - Pp.W(cp)[2]).max() > 1e-3


def test_flat_floor_sampled_mean_matches_the_exact_centroid():
    """Four chains of coordinate hit-and-run, every contact force within 4 MCSE of the exact mean."""
    from mpiforce.analysis import summarize_chains
    from mpiforce.chains import ChainSettings, run_chains
    P = flat("walls", layers=2, width=5, overload=1.0)
    geo = Geometry(P)
    y, _ = vertex_centroid(geo.null, geo.f_part)
    exact = np.full(P.D.shape[0], np.nan)
    exact[geo.owned()] = geo.f_part + geo.null @ y
    keep = np.flatnonzero(np.isfinite(P.d0))
    Pf = P.with_observables(P.D[keep], P.d0[keep])
    res = run_chains(Pf, ChainSettings("coordinate-hit-and-run", 20000, 500, 11), range(4), 0, np.arange(keep.size))
    s = summarize_chains(res)
    vary = s.mcse > 0
    z = (s.mean[vary] - exact[keep][vary]) / s.mcse[vary]
    assert z.size > 0 and np.abs(z).max() < 4.0
    # Negative control: the pegs' exact mean is many sigma away.
    Pp = hexagonal_packing(2, 5, sides="walls", overload=1.0)
    cp, _ = exact_centroid(Pp.A.toarray(), Pp.b, Pp.t0)
    W_pegs = Pp.W(cp)[1]
    Wrow = np.arange(P.width, 2 * P.width)
    Ps = P.with_observables(P.C[Wrow], P.w0[Wrow])
    s2 = summarize_chains(run_chains(Ps, ChainSettings("coordinate-hit-and-run", 20000, 500, 11), range(4), 0,
                                     np.arange(Wrow.size)))
    ok = np.isfinite(W_pegs) & (s2.mcse > 0)
    assert np.abs((s2.mean[ok] - W_pegs[ok]) / s2.mcse[ok]).max() > 4.0


def test_flat_floor_refusals():
    with pytest.raises(SceneError, match="floor must be one of"):
        hexagonal_packing(3, floor="sand", overload=10.0)
    with pytest.raises(SceneError, match="no free force"):
        hexagonal_packing(1, floor="flat", overload=10.0)
    with pytest.raises(SceneError, match="no force network lies strictly inside"):
        hexagonal_packing(3, 7, floor="flat", overload=60.0)
    with pytest.raises(SceneError, match="a flat floor is not well-posed for the rectangular packing"):
        rectangular_packing(4, floor="flat", overload=3.0)


def test_flat_floor_scene_key_identity_and_run(write_scene, tmp_path):
    """``packing.floor``: "pegs" leaves a scene's identity and text as they were; "flat" runs and is recorded."""
    from mpi4py import MPI

    from mpiforce import load_scene, read_result, run_scene
    pegs = load_scene(write_scene("pegs.toml", name="s", packing={"floor": "pegs"}))
    old = load_scene(write_scene("old.toml", name="s"))
    assert pegs.identity() == old.identity() and "floor" not in old.scene.to_toml()
    plan = load_scene(write_scene("flat.toml", packing={"floor": "flat", "lateral_sum": "global"},
                                  sampler={"chains": 2, "sweeps": 200, "burn_in": 20}))
    assert plan.identity()["scene"]["packing.floor"] == "flat" and 'floor = "flat"' in plan.scene.to_toml()
    assert plan.identity() != load_scene(write_scene("g.toml", packing={"lateral_sum": "global"})).identity()
    out = tmp_path / "flat.h5"
    run_scene(plan, MPI.COMM_SELF, out_path=out)
    r = read_result(out)
    np.testing.assert_allclose(np.nansum(r.G, axis=1), 1.0, atol=1e-9)  # the sum rule, network by network
    assert 'floor = "flat"' in r.scene


def test_flat_floor_scene_errors_name_the_key(write_scene):
    from mpiforce import load_scene
    with pytest.raises(SceneError, match=r"^packing.floor = 'flat': a flat floor is not well-posed") as e:
        load_scene(write_scene(packing={"kind": "rectangular", "floor": "flat"}))
    assert "\n" not in str(e.value)
    with pytest.raises(SceneError, match="packing.floor must be one of 'pegs', 'flat'"):
        load_scene(write_scene(packing={"floor": "sand"}))
    with pytest.raises(SceneError, match="packing.floor must be str"):
        load_scene(write_scene(packing={"floor": 1}))


def rectangular_flat_floor_system(L, M, F=3.0, theta=45.0):
    """Balance (x, z, torque) of every grain of a rectangular packing on a flat frictionless floor; (E, rhs).

    Unknowns: ``Na, Ta, Nb, Tb`` of the contacts between layers (docs/model.md's sign conventions) and one
    vertical reaction per bottom grain (through its centre: no tangential force, no torque).
    """
    c, s = math.cos(math.radians(theta)), math.sin(math.radians(theta))
    n = 4 * (L - 1) * M + M
    col = lambda i, j, q: 4 * (i * M + j % M) + q  # noqa: E731
    E, rhs = [], []
    for i in range(L):
        for j in range(M):
            ex, ez, et = np.zeros(n), np.zeros(n), np.zeros(n)
            if i < L - 1:  # its lower contacts: forces on it
                for q, (fx, fz, torque) in enumerate([(c, s, 0), (-s, c, 1), (-c, s, 0), (-s, -c, 1)]):
                    ex[col(i, j, q)] += fx
                    ez[col(i, j, q)] += fz
                    et[col(i, j, q)] += torque
            else:
                ez[4 * (L - 1) * M + j] = 1.0
            if i > 0:  # the opposite forces from the contacts of the two grains above
                for (jj, q), (fx, fz) in zip([((j, 2)), ((j, 3)), ((j + 1, 0)), ((j + 1, 1))],
                                             [(-c, s), (-s, -c), (c, s), (-s, c)], strict=True):
                    ex[col(i - 1, jj, q)] -= fx
                    ez[col(i - 1, jj, q)] -= fz
                et[col(i - 1, j, 3)] += 1
                et[col(i - 1, j + 1, 1)] += 1
            E += [ex, ez, et]
            rhs += [0.0, (1.0 + (F if j == (M - 1) // 2 else 0.0)) if i == 0 else 0.0, 0.0]
    return np.array(E), np.array(rhs)


@pytest.mark.parametrize("L", [2, 3, 4])
def test_rectangular_flat_floor_count_behind_the_refusal(L):
    """docs/boundaries.md: two conditions per bottom grain eat two layers; none at all at L = 2 under a load."""
    M = 2 * L + 1
    E, rhs = rectangular_flat_floor_system(L, M)
    rank, augmented = np.linalg.matrix_rank(E), np.linalg.matrix_rank(np.c_[E, rhs])
    if L == 2:
        assert augmented == rank + 1  # inconsistent: no force network balances every bottom grain
    else:
        assert augmented == rank and E.shape[1] - rank == (L - 3) * M + 2
    # Negative control: without the overload the L = 2 system is consistent (the symmetric network exists).
    E0, rhs0 = rectangular_flat_floor_system(2, 5, F=0.0)
    assert np.linalg.matrix_rank(np.c_[E0, rhs0]) == np.linalg.matrix_rank(E0)
