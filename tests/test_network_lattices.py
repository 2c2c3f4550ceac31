"""The hexagonal box between walls written as a network (docs/networks.md, "Checks").

A network file fixes each wall contact's force; the hexagonal kind fixes each wall's total
(docs/boundaries.md).  With one layer touching the walls (``L <= 2``) the two are the same ensemble: the
network reproduces the kind's polytope exactly and its ``G`` within errors.  Deeper, the network is the
kind's slice at those wall forces: exact centroids agree with the slice's, and not with another slice of
the same wall totals (the negative control).  Statistical checks are ``K_SIGMA`` batch-means MCSEs.
"""

import numpy as np
import pytest
import scipy.linalg as la

from mpiforce.analysis import summarize_chains
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.harness import exact_centroid
from mpiforce.harness.networks import hexagonal_walled_network
from mpiforce.model import HexagonalPacking, Load, NetworkLoad, network_packing
from mpiforce.model.polytope import deepest_interior_point

K_SIGMA = 4.0
F = 2.0


def _wall_rows(L, M):
    """The kind's ``D`` rows of the wall forces: left and right end of every even layer."""
    return np.array([4 * (i * M + j) + 3 for i in range(0, L, 2) for j in (0, M - 1)])


def _walls(L, M, values):
    walls = np.zeros((L, 2))
    walls[0::2] = np.asarray(values).reshape(-1, 2)
    return walls


def _kind_walls(L, M, lateral=1.0):
    """The wall forces of the kind's interior point (its totals are the kind's)."""
    R = HexagonalPacking(L, M, lateral, sides="walls").polytope(Load(F))
    return (R.D @ R.t0 + R.d0)[_wall_rows(L, M)]


def _network(L, M, wall_values, overload=F):
    arrays, rows, slots = hexagonal_walled_network(L, M, _walls(L, M, wall_values))
    return network_packing(arrays).polytope(NetworkLoad(overload, (M - 1) // 2)), rows, slots


def _sampled(P, rows, seed, sweeps=15000):
    res = run_chains(P, ChainSettings("coordinate-hit-and-run", sweeps, 500, seed), range(4), 0, rows)
    return summarize_chains(res)


def test_one_walled_layer_is_the_same_polytope():
    """L = 2: each wall has one contact, whose force is the wall's total: the kind's own ensemble."""
    L, M = 2, 5
    R = HexagonalPacking(L, M, sides="walls").polytope(Load(F))
    P, rows, slots = _network(L, M, _kind_walls(L, M))
    assert P.dim == R.dim == 5
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    cr, _ = exact_centroid(R.A.toarray(), R.b, R.t0)
    np.testing.assert_allclose(P.forces(c), (R.D @ cr + R.d0)[rows], atol=1e-9)
    np.testing.assert_allclose(P.W(c).ravel(), (R.C @ cr + R.w0)[slots], atol=1e-9)


def _G_network(L, M, walls, seed):
    loaded, ref = (_sampled(P, P.packing.recorded_rows()[:P.width], seed + e)
                   for e, P in enumerate(_network(L, M, walls, f)[0] for f in (F, 0.0)))
    return (loaded.mean - ref.mean) / F, np.hypot(loaded.mcse, ref.mcse) / F


def _G_kind(L, M, lateral, seed):
    kind = HexagonalPacking(L, M, lateral, sides="walls")
    slots = np.flatnonzero(kind.grains().ravel())
    loaded, ref = (_sampled(kind.polytope(Load(f)), slots, seed + e) for e, f in enumerate((F, 0.0)))
    return (loaded.mean - ref.mean) / F, np.hypot(loaded.mcse, ref.mcse) / F


def test_one_walled_layer_gives_the_kind_G():
    """Sampled both ways at L = 2, M = 5 (both baselines sampled); negative control: the kind at k = 0.6."""
    L, M = 2, 5
    G, err = _G_network(L, M, _kind_walls(L, M), 41)
    Gk, err_k = _G_kind(L, M, 1.0, 51)
    varying = (err > 0) & (err_k > 0)
    assert varying.sum() == M - 1  # the second layer; the top layer is the load itself
    z = (G - Gk)[varying] / np.hypot(err, err_k)[varying]
    assert np.max(np.abs(z)) < K_SIGMA, z
    np.testing.assert_allclose(G[~varying], Gk[~varying], atol=1e-9)
    Gw, err_w = _G_kind(L, M, 0.6, 51)  # its walls hold less: less load spreads sideways
    assert np.max(np.abs((G - Gw)[varying] / np.hypot(err, err_w)[varying])) > K_SIGMA


def _slice_centroid(L, M, wall_values):
    """Exact ``[W; f]`` at the centroid of the kind's polytope cut at fixed wall forces ``wall_values``."""
    R = HexagonalPacking(L, M, sides="walls").polytope(Load(F))
    rows = _wall_rows(L, M)
    Dw = R.D.toarray()[rows]
    tp = np.linalg.lstsq(Dw, wall_values - R.d0[rows], rcond=None)[0]
    N = la.null_space(Dw)
    A, b = R.A.toarray() @ N, R.A @ tp + R.b
    s0, margin = deepest_interior_point(A, b)
    assert margin > 1e-6
    t = tp + N @ exact_centroid(A, b, s0)[0]
    return R.C @ t + R.w0, R.D @ t + R.d0


def test_deeper_boxes_are_the_kind_cut_at_fixed_wall_forces():
    """L = 3, M = 5 (two walled layers, d = 7 against the kind's 9): the network's exact centroid is the slice's;
    another slice with the same wall totals (force moved from layer 0's walls to layer 2's) is not."""
    L, M = 3, 5
    walls = _kind_walls(L, M)
    P, rows, slots = _network(L, M, walls)
    assert P.dim == HexagonalPacking(L, M, sides="walls").polytope(Load(F)).dim - 2
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    W, f = _slice_centroid(L, M, walls)
    np.testing.assert_allclose(P.forces(c), f[rows], atol=1e-9)
    np.testing.assert_allclose(P.W(c).ravel(), W[slots], atol=1e-9)
    moved = walls + 0.05 * np.array([-1, -1, 1, 1])  # same totals per wall
    W2, f2 = _slice_centroid(L, M, moved)
    assert np.abs(P.forces(c) - f2[rows]).max() > 1e-3
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(P.W(c).ravel(), W2[slots], atol=1e-6)
