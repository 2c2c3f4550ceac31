"""The guard against a run still moving away from its start (``analysis.drift.drift_warnings``, issue 26).

A short run must warn, from the dispersed starts (the default) and from the
common interior start ``t0``; a converged small run (its negative control)
must not.  On synthetic traces: a drift that split R-hat lets pass is still
caught; chains coming in from different sides are caught when each is
compared with its own start (and, the negative control, not when their
moves are simply averaged); stationary draws are not flagged.
"""

import numpy as np
import pytest
from conftest import scene_text
from helpers import finished_run

from mpiforce import read_result
from mpiforce.analysis.convergence import rank_diagnostics
from mpiforce.analysis.criteria import DRIFT_LIMIT, RHAT_LIMIT
from mpiforce.analysis.drift import drift_warnings, drift_z


def _run(tmp_path, name, **sampler):
    layers, overload = sampler.pop("layers"), sampler.pop("overload")
    out = finished_run(tmp_path, scene_text(name, packing={"kind": "hexagonal", "layers": layers},
                                            load={"overload": overload},
                                            sampler=dict(chains=4, trace_draws=128, **sampler)), f"{name}.h5")
    return read_result(out)


def _moving(r):
    return [w for w in r.warnings if "W still moving" in w]


@pytest.mark.parametrize("start", ["dispersed", "interior"])
def test_a_short_run_warns(tmp_path, start):
    # L = 20, F = 10, 50 sweeps, no burn-in; t0 puts the whole overload on the lattice lines.  (At L = 10 the
    # default's seam and wheel moves relax t0 within 20 sweeps: no drift is left there to catch.)
    r = _run(tmp_path, f"short-{start}", layers=20, overload=10.0, sweeps=50, burn_in=0, seed=1, start=start)
    moving = _moving(r)
    assert len(moving) == 1 and moving[0].startswith("loaded:")
    assert "away from the chains' starts" in moving[0]


def test_a_converged_run_does_not_warn(tmp_path):
    # Negative control: small, long, burnt in; converged by the package's own R-hat.
    r = _run(tmp_path, "converged", layers=4, overload=5.0, sweeps=4000, burn_in=400, seed=2)
    assert np.nanmax(r.loaded.rhat_W) <= RHAT_LIMIT
    assert _moving(r) == []


def _synthetic(trend, seed=0, chains=4, draws=512, n_obs=50):
    rng = np.random.default_rng(seed)
    ramp = np.linspace(-0.5, 0.5, draws)[None, :, None]
    return rng.standard_normal((chains, draws, n_obs)) + trend * ramp


def test_a_drift_that_split_rhat_passes_is_caught():
    # Every chain moves by 0.3 sigma over the run, together: the rank-normalised split R-hat stays below its limit.
    traces = _synthetic(0.3, draws=2048)
    assert np.nanmax(rank_diagnostics(traces)["rhat"]) <= RHAT_LIMIT
    z, _ = drift_z(traces)
    assert np.median(np.abs(z)) > DRIFT_LIMIT
    assert len(drift_warnings("loaded", traces, start=np.full(50, -1.0))) == 1


def _coming_in(seed=0, chains=4, draws=1024, n_obs=50, tau=400.0, height=1.5):
    """Chains relaxing (time constant ``tau`` draws) from starts at +-height, alternately, and their starts."""
    rng = np.random.default_rng(seed)
    side = np.where(np.arange(chains) % 2 == 0, 1.0, -1.0)[:, None, None]
    relax = height * side * np.exp(-np.arange(draws) / tau)[None, :, None]
    start = np.broadcast_to(height * side[:, 0], (chains, n_obs))
    return rng.standard_normal((chains, draws, n_obs)) + relax, start


def test_chains_coming_in_from_different_sides_are_caught_against_their_own_starts():
    traces, start = _coming_in()
    assert len(drift_warnings("loaded", traces, start=start)) == 1
    # Negative control: their moves averaged without their starts cancel, and nothing is seen.
    assert drift_warnings("loaded", traces) == []
    assert np.sqrt(np.nanmean(drift_z(traces)[0] ** 2)) < 2


@pytest.mark.parametrize("seed", range(3))
def test_stationary_draws_from_dispersed_starts_are_not_flagged(seed):
    _, start = _coming_in(seed)
    traces = _synthetic(0.0, seed=seed, draws=1024)
    assert drift_warnings("loaded", traces, start=start) == []


@pytest.mark.parametrize("seed", range(5))
def test_stationary_draws_are_not_flagged(seed):
    traces = _synthetic(0.0, seed=seed)
    z, _ = drift_z(traces)
    assert 0.7 < np.sqrt(np.mean(z ** 2)) < 1.4  # z is a standard score
    assert drift_warnings("loaded", traces) == []


def test_too_short_a_trace_says_nothing():
    assert drift_z(_synthetic(5.0, draws=40))[0] is None
    assert drift_warnings("loaded", _synthetic(5.0, draws=40)) == []
