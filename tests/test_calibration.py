"""Calibration: are the error bars honest?  Replicas of a scene with an exact answer.

R independent replicas (seeds) of a small hexagonal scene; the exact ``G``
comes from the exact centroid of the loaded ensemble and the exact baseline.
The z-scores ``(G - G_exact) / G_err`` must have mean about 0, standard
deviation about 1 and about 68% coverage of one sigma.  The tolerances
follow from the number of z-scores.  A negative control uses the naive iid
error ``sqrt(var / N)``, which ignores autocorrelation, and must fail.
"""

import numpy as np
import pytest

from mpiforce import hexagonal_packing
from mpiforce.analysis import exact_summary, response, summarize_chains
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.harness import exact_centroid

REPLICAS = 60


@pytest.fixture(scope="module")
def replicas():
    P = hexagonal_packing(3, 3, overload=4.0)
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    rows = np.arange(3, 9)  # depths 2 and 3: the random ones
    G_exact = ((P.C @ c + P.w0)[rows] - 1.0) / 4.0
    ref = exact_summary(np.ones(len(rows)))
    z, z_naive = [], []
    for r in range(REPLICAS):
        chains = run_chains(P, ChainSettings("coordinate-hit-and-run", 3000, 200, 1000 + r), range(4), 0, rows)
        s = summarize_chains(chains)
        G, G_err = response(s, ref, 4.0)
        z.append((G - G_exact) / G_err)
        z_naive.append((G - G_exact) / (np.sqrt(s.var / s.draws) / 4.0))
    return np.array(z), np.array(z_naive)


def calibrated(z):
    """Mean, sd and coverage within tolerances set by the effective number of z-scores."""
    # The 6 observables of a replica are correlated; count replicas, not z-scores, to be safe.
    n = z.shape[0]
    flat = z.ravel()
    mean, sd, cover = flat.mean(), flat.std(), np.mean(np.abs(flat) < 1)
    ok = (abs(mean) < 4 / np.sqrt(n)) and (abs(sd - 1) < 4 / np.sqrt(2 * n)) and \
         (abs(cover - 0.683) < 4 * np.sqrt(0.683 * 0.317 / n))
    return ok, (mean, sd, cover)


def test_error_bars_are_calibrated(replicas):
    z, _ = replicas
    ok, (mean, sd, cover) = calibrated(z)
    assert ok, f"z mean {mean:.3f}, sd {sd:.3f}, coverage {cover:.3f}"


def test_negative_control_naive_error_bars_are_caught(replicas):
    _, z_naive = replicas
    ok, (mean, sd, cover) = calibrated(z_naive)
    assert not ok, f"iid error bars passed: sd {sd:.3f}, coverage {cover:.3f}"
