"""The hard cases of docs/model.md at CI size (larger versions: studies/hard_cases.py).

For each case: no point outside the polytope beyond 1e-12 of its rows'
scale, slack drift below 1e-12, the sum rule and mirror symmetry in the
estimates, and the known answers where they are known.
"""

import math

import numpy as np
import pytest

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis import exact_summary, lattice_line_response, response, summarize_chains
from mpiforce.chains import ChainSettings, run_chains

VIOLATION_TOL = 1e-12
DRIFT_TOL = 1e-12
K = 4.0


def sample(P, method="coordinate-hit-and-run", sweeps=20000, seed=3, chains=4, start="dispersed", **options):
    rows = np.arange(P.layers * P.width)
    settings = ChainSettings(method, sweeps, sweeps // 10, seed, refresh_every=25, start=start, **options)
    out = run_chains(P, settings, range(chains), 0, rows)
    s = summarize_chains(out)
    ref = exact_summary(P.exact_baseline().ravel())
    G, G_err = response(s, ref, P.load.overload)
    return out, s, G.reshape(P.layers, P.width), G_err.reshape(P.layers, P.width)


def check_common(P, out, s, G, G_err, rhat_limit=1.05):
    # Converged first, so that a failure below is about the estimate, not about mixing.
    assert np.nanmax(s.rhat) <= rhat_limit
    assert max(c.max_violation for c in out) <= VIOLATION_TOL
    assert max(c.max_drift for c in out) <= DRIFT_TOL
    for c in out:
        assert P.max_violation(c.state.t) <= VIOLATION_TOL
    np.testing.assert_allclose(G.sum(axis=1), 1.0, atol=1e-9)
    # Mirror symmetry G(x) = G(-x), within K sigma of the difference.
    for i in range(P.layers):
        x = P.x[i]
        for j in range(P.width):
            k = int(np.argmin(np.abs(x + x[j]) % P.width))
            err = math.hypot(G_err[i, j], G_err[i, k])
            if err > 0:
                assert abs(G[i, j] - G[i, k]) <= K * err + 1e-12


def lattice_lines(P):
    return lattice_line_response(P.x)


@pytest.mark.parametrize("mu", [1e-6, 1e-3, 0.95, 0.99])
def test_friction_extremes(mu):
    P = rectangular_packing(4, mu=mu, angle=45.0, overload=3.0)
    out, s, G, G_err = sample(P)
    check_common(P, out, s, G, G_err)
    if mu <= 1e-3:
        # mu -> 0: the lattice-line response, up to O(mu) and the sampling error.
        dev = np.abs(G - lattice_lines(P))
        assert np.all(dev <= K * G_err + 20 * mu)


NEARLY_EMPTY = pytest.mark.xfail(strict=True, reason="F -> -p from dispersed starts: a slow mode, R-hat "
                                  "1.10 (closing) and 1.13 (pairs, the default's seam, wheel and layer-wave moves) "
                                  "after 20000 sweeps (docs/starting-point.md, 'Not resolved'); strict, so a fix shows")


@pytest.mark.parametrize("F,start,basis", [(100.0, "dispersed", None), (1000.0, "dispersed", None),
                                           (-0.9, "dispersed", None), (-0.9, "dispersed", "closing"),
                                           (-0.999, "interior", "closing"),
                                           pytest.param(-0.999, "dispersed", "closing", marks=NEARLY_EMPTY),
                                           pytest.param(-0.999, "dispersed", "pairs", marks=NEARLY_EMPTY)])
def test_overload_extremes(F, start, basis):
    P = hexagonal_packing(4, overload=F, basis=basis)
    out, s, G, G_err = sample(P, start=start)
    check_common(P, out, s, G, G_err)
    if F < 0:
        # F -> -p: the loaded grain carries p + F, and its two lower forces vanish with it.
        j0 = (P.width - 1) // 2
        for c in out:
            f = P.forces(c.state.t)[0, j0]
            assert -1e-15 <= f[1] <= 2 * (1 + F) / math.sqrt(3) + 1e-15
            assert -1e-15 <= f[2] <= 2 * (1 + F) / math.sqrt(3) + 1e-15


@pytest.mark.parametrize("basis", ["pairs", "closing"])
def test_nearly_empty_grain_is_flagged_from_dispersed_starts(basis):
    """The slow mode of F -> -p shows in R-hat from dispersed starts, in either basis (with the pairs' default
    seam, wheel and layer-wave moves); from the common start ``t0`` the cut sums' chains without those moves agree with
    each other and hide it (the negative control: R-hat near 1 while the mirror-symmetric G is 4 sigma
    asymmetric), which is why the dispersed start is the default."""
    P = hexagonal_packing(4, overload=-0.999, basis=basis)
    out, s, G, G_err = sample(P, start="dispersed")
    assert np.nanmax(s.rhat) > 1.05  # seed 3: 1.10 (closing), 1.13 (pairs); check_common's limit is 1.05
    if basis == "pairs":
        out, s, G, G_err = sample(P, start="interior", wheels=0, layer_modes=0)
        assert np.nanmax(s.rhat) < 1.01
        with pytest.raises(AssertionError):
            check_common(P, out, s, G, G_err)


@pytest.mark.parametrize("k", [0.01, 100.0])
def test_lateral_far_from_one(k):
    P = hexagonal_packing(4, lateral=k, overload=10.0)
    out, s, G, G_err = sample(P)
    check_common(P, out, s, G, G_err)


def test_rectangular_large_F_and_gravity():
    P = rectangular_packing(4, mu=0.5, overload=100.0, gravity=0.5)
    out, s, G, G_err = sample(P)
    check_common(P, out, s, G, G_err)
    # Random directions on the same hard case: inside and without drift (too slow here to converge).
    out, *_ = sample(P, "hit-and-run", sweeps=300)
    assert max(c.max_violation for c in out) <= VIOLATION_TOL and max(c.max_drift for c in out) <= DRIFT_TOL


@pytest.mark.slow
@pytest.mark.parametrize("build,F", [(hexagonal_packing, 10.0), (rectangular_packing, 3.0)],
                         ids=["hexagonal_packing", "rectangular_packing"])
def test_L60_stays_sparse_and_samples(build, F):
    P = build(60, overload=F)
    assert P.dim > 3000
    nnz = np.diff(P.A.indptr)
    assert nnz.mean() < 0.1 * P.n_constraints  # a column is a light cone, not all m rows (rectangular: 8.7%)
    assert P.A.nnz * 12 < 0.2 * 8 * P.A.shape[0] * P.A.shape[1]  # CSC is under a fifth of dense (rectangular: 13%)
    out, s, G, G_err = sample(P, sweeps=20, chains=2, start="interior")  # dispersed: ~40 s a chain at L = 60
    assert max(c.max_violation for c in out) <= VIOLATION_TOL
    assert max(c.max_drift for c in out) <= DRIFT_TOL
    np.testing.assert_allclose(G.sum(axis=1), 1.0, atol=1e-9)


def test_a_long_chain_stays_inside_and_does_not_drift():
    """1e7 coordinate steps on the F = 1000 hexagonal packing (1e8: studies/hard_cases.py)."""
    P = hexagonal_packing(4, overload=1000.0)
    sweeps = int(1e7 // P.dim)
    out = run_chains(P, ChainSettings("coordinate-hit-and-run", sweeps, 0, 9, refresh_every=1000), [0], 0,
                     np.arange(P.width, 2 * P.width))
    c = out[0]
    assert c.steps >= 1e7 - P.dim
    assert c.max_violation <= VIOLATION_TOL and c.max_drift <= DRIFT_TOL
