"""Calibration: are the error bars honest?  Replicas of a scene with an exact answer.

R independent replicas (seeds) of a small hexagonal scene; the exact ``G``
comes from the exact centroid of the loaded ensemble and the exact baseline.
The z-scores ``(G - G_exact) / G_err`` must have mean about 0, standard
deviation about 1 and about 68% coverage of one sigma.  The tolerances
follow from the number of replicas.  ``G_err`` is the run's own estimator:
batch means with the traces' floor (``estimate_ensemble``).

- Converged runs (about 300 tau), plain (no overrelaxation, no slow directions): the negative control is the naive
  iid error ``sqrt(var / N)``, which ignores autocorrelation.
- Converged runs, overrelaxed (``q = 0.9``, no slow directions), and with
  ``q = 0.95`` and slow directions learned in a 200-sweep pilot (5 of them: d = 6): reflections make
  lag-1 correlations negative and the slow directions decorrelate the chain, so the naive error is no longer
  too small; the negative control is the exact answer of a slightly wrong
  model (lateral stress 3% off), which the same check must reject.
- Short runs (60 sweeps, 6 to 25 tau: the slowest W has tau of about 9
  sweeps): the negative control is the batch means alone, whose batches
  (one or two sweeps) are far shorter than tau.
- These four run in the contacts basis without wheels (``basis = "closing"``,
  ``wheels = 0``), the chains their tau was measured for.  Converged runs of
  the package's default (the cut sums with seam and wheel moves), whose
  chains at this size are nearly independent sweep to sweep: the negative
  control is the wrong model's answer.
"""

import numpy as np
import pytest

from mpiforce import hexagonal_packing
from mpiforce.analysis import exact_summary, response, summarize_chains
from mpiforce.analysis.diagnostics import estimate_ensemble
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.harness import exact_centroid

REPLICAS = 60
PLAIN = dict(overrelaxation=0.0, slow_directions=0, wheels=0)
CASES = {"converged": dict(sweeps=3000, **PLAIN),
         "converged, overrelaxed": dict(sweeps=3000, overrelaxation=0.9, wheels=0),
         "converged, slow directions": dict(sweeps=3000, overrelaxation=0.95, slow_directions=8, wheels=0),
         "converged, default": dict(sweeps=3000, basis=None),
         "short": dict(sweeps=60, **PLAIN)}


# The converged cases (60 replicas of 3000 sweeps each) are slow; the short one stays in the fast lane.
@pytest.fixture(scope="module", params=[pytest.param(k, marks=pytest.mark.slow) if k.startswith("converged") else k
                                        for k in CASES])
def replicas(request):
    case = dict(CASES[request.param])
    basis = case.pop("basis", "closing")
    P = hexagonal_packing(3, 3, overload=4.0, basis=basis)
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    rows = np.arange(3, 9)  # depths 2 and 3: the random ones
    G_exact = ((P.C @ c + P.w0)[rows] - 1.0) / 4.0
    ref = exact_summary(np.ones(len(rows)))
    W = hexagonal_packing(3, 3, overload=4.0, lateral=1.03, basis=basis)
    G_wrong = ((W.C @ exact_centroid(W.A.toarray(), W.b, W.t0)[0] + W.w0)[rows] - 1.0) / 4.0
    z, z_naive, z_batch, z_wrong = [], [], [], []
    for r in range(REPLICAS):
        settings = ChainSettings("coordinate-hit-and-run", case["sweeps"], 50 if case["sweeps"] < 200 else 400,
                                 1000 + r, **{k: v for k, v in case.items() if k != "sweeps"})
        chains = run_chains(P, settings, range(4), 0, rows)
        s, _, _ = estimate_ensemble(chains, P, rows)
        G, G_err = response(s, ref, 4.0)
        z.append((G - G_exact) / G_err)
        z_naive.append((G - G_exact) / (np.sqrt(s.var / s.draws) / 4.0))
        batches = summarize_chains(chains)
        z_batch.append((G - G_exact) / response(batches, ref, 4.0)[1])
        z_wrong.append((G - G_wrong) / G_err)
    controls = {"converged": z_naive, "converged, overrelaxed": z_wrong, "converged, slow directions": z_wrong,
                "converged, default": z_wrong, "short": z_batch}
    return request.param, np.array(z), np.array(controls[request.param])


def calibrated(z):
    """Mean, sd and coverage within tolerances set by the number of replicas."""
    # The 6 observables of a replica are correlated; count replicas, not z-scores, to be safe.
    n = z.shape[0]
    flat = z.ravel()
    mean, sd, cover = flat.mean(), flat.std(), np.mean(np.abs(flat) < 1)
    ok = (abs(mean) < 4 / np.sqrt(n)) and (abs(sd - 1) < 4 / np.sqrt(2 * n)) and \
         (abs(cover - 0.683) < 4 * np.sqrt(0.683 * 0.317 / n))
    return ok, (mean, sd, cover)


def test_error_bars_are_calibrated(replicas):
    name, z, _ = replicas
    ok, (mean, sd, cover) = calibrated(z)
    assert ok, f"{name}: z mean {mean:.3f}, sd {sd:.3f}, coverage {cover:.3f}"


def test_negative_control_is_caught(replicas):
    """Naive iid errors, a wrong model's answer, or the batch means alone (short runs) fail the same check."""
    name, _, control = replicas
    ok, (mean, sd, cover) = calibrated(control)
    assert not ok, f"{name}: the negative control passed: sd {sd:.3f}, coverage {cover:.3f}"
