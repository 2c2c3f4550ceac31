"""Sampled means against exact centroids, within 4 sigma; and negative controls.

The observables are every contact force ``f = D t + d0`` (``W`` of the second
rectangular layer is constant, so forces test more): their exact mean is
``D c + d0`` for the polytope's centroid ``c``, computed by exact cone
decomposition (mpiforce.harness.exact_centroid).  ``sigma`` is the run's own batch-means MCSE.
"""


import numpy as np
import pytest

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis import summarize_chains
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.chains import samplers as samplers_mod
from mpiforce.harness import exact_centroid

K_SIGMA = 4.0
SWEEPS = {"coordinate-hit-and-run": 20000, "hit-and-run": 8000, "ball-walk": 20000}
POLYTOPES = {
    "hex-L3-M3": lambda: hexagonal_packing(3, 3, overload=4.0, lateral=1.0),
    "rect-L2-M3": lambda: rectangular_packing(2, 3, mu=0.5, overload=2.0),
    "hex-L2-M3-F-0.7": lambda: hexagonal_packing(2, 3, overload=-0.7, lateral=2.0),
}


@pytest.fixture(scope="module", params=list(POLYTOPES))
def case(request):
    P = POLYTOPES[request.param]()
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    return request.param, with_force_observables(P), P.D @ c + P.d0


def with_force_observables(P):
    """The same polytope, recording every contact force in place of W."""
    return P.with_observables(P.D, P.d0)


def z_scores(P, exact, method, seed, sweeps, scan="systematic", overrelaxation=0.0, slow_directions=0,
             burn_in=500):
    rows = np.arange(P.C.shape[0])
    # Options of coordinate moves only: the other methods have none (ChainSettings refuses them).
    options = dict(scan=scan, overrelaxation=overrelaxation, slow_directions=slow_directions) \
        if method == "coordinate-hit-and-run" else {}
    settings = ChainSettings(method, sweeps, burn_in, seed, **options)
    res = run_chains(P, settings, range(4), 0, rows)
    s = summarize_chains(res)
    varying = s.mcse > 0
    return (s.mean[varying] - exact[varying]) / s.mcse[varying], s


@pytest.mark.parametrize("seed", [11, 12])
@pytest.mark.parametrize("method", list(SWEEPS))
def test_sampled_mean_W_matches_exact_centroid(case, method, seed):
    name, P, exact = case
    z, s = z_scores(P, exact, method, seed, SWEEPS[method])
    assert z.size > 0
    assert np.max(np.abs(z)) < K_SIGMA, f"{name} {method}: worst |z| = {np.max(np.abs(z)):.2f}"


@pytest.mark.parametrize("seed", [11, 12])
def test_random_scan_matches_exact_centroid(case, seed):
    name, P, exact = case
    z, _ = z_scores(P, exact, "coordinate-hit-and-run", seed, 20000, scan="random")
    assert np.max(np.abs(z)) < K_SIGMA, f"{name}: worst |z| = {np.max(np.abs(z)):.2f}"


@pytest.mark.parametrize("seed", [11, 12])
@pytest.mark.parametrize("q", [0.9, 0.98])
def test_overrelaxed_moves_match_exact_centroid(case, seed, q):
    name, P, exact = case
    z, _ = z_scores(P, exact, "coordinate-hit-and-run", seed, 20000, overrelaxation=q)
    assert np.max(np.abs(z)) < K_SIGMA, f"{name} q = {q}: worst |z| = {np.max(np.abs(z)):.2f}"


@pytest.mark.parametrize("seed", [11, 12])
def test_slow_directions_match_exact_centroid(case, seed):
    """Two tICA directions learned from a 2000-sweep pilot, then frozen, with q = 0.95."""
    name, P, exact = case
    z, s = z_scores(P, exact, "coordinate-hit-and-run", seed, 20000, overrelaxation=0.95, slow_directions=2,
                    burn_in=4000)
    assert np.max(np.abs(z)) < K_SIGMA, f"{name}: worst |z| = {np.max(np.abs(z)):.2f}"


def test_slow_directions_are_learned_and_used():
    from mpiforce.chains import ChainRunner
    P = hexagonal_packing(3, 3, overload=4.0)
    runner = ChainRunner(P, ChainSettings("coordinate-hit-and-run", 100, 4000, 3, slow_directions=2), 0, np.arange(9))
    chain = runner.new_chain(0)
    runner.advance(chain)
    U = chain.state.directions
    assert U.shape == (2, P.dim) and chain.pilot is None
    np.testing.assert_allclose(np.linalg.norm(U, axis=1), 1.0)
    np.testing.assert_allclose(chain.state.A_directions, (P.A @ U.T).T)
    short = ChainRunner(P, ChainSettings("coordinate-hit-and-run", 100, 100, 3, slow_directions=2), 0, np.arange(9))
    c = short.new_chain(0)
    short.advance(c)
    assert c.state.directions.shape == (0, P.dim)  # a 50-draw pilot learns none


class _BiasedCoordinate(samplers_mod.CoordinateHitAndRun):
    """Negative control: never uses the top 3% of each chord (a one-sided safety margin), on every move: the
    coordinate steps, the fixed directions and the packing's sparse moves (wheels, layer waves)."""

    def draw(self, state, n_sweeps):
        fair = super().draw(state, n_sweeps)
        return fair._replace(uniforms=0.97 * fair.uniforms, chord_uniforms=0.97 * fair.chord_uniforms,
                             sparse_uniforms=0.97 * fair.sparse_uniforms)


@pytest.mark.parametrize("seed", [11, 12])
def test_negative_control_biased_sampler_is_caught(case, seed, monkeypatch):
    name, P, exact = case
    monkeypatch.setitem(samplers_mod.SAMPLERS, "coordinate-hit-and-run", _BiasedCoordinate)
    z, _ = z_scores(P, exact, "coordinate-hit-and-run", seed, 20000)
    assert np.max(np.abs(z)) > K_SIGMA, f"{name}: a biased sampler passed the 4-sigma test"


def test_negative_control_wrong_model_is_caught(case):
    """A model whose free parameters have the wrong range gives the wrong mean."""
    name, P, exact = case
    wrong = POLYTOPES[name]()
    wrong = (hexagonal_packing(wrong.layers, 3, overload=wrong.load.overload, lateral=1.05 * wrong.packing.lateral)
             if name.startswith("hex") else rectangular_packing(2, 3, mu=0.48, overload=2.0))
    z, _ = z_scores(with_force_observables(wrong), exact, "coordinate-hit-and-run", 11, 20000)
    assert np.max(np.abs(z)) > K_SIGMA
