"""The q-model reference against its binomial mean and a direct Monte Carlo."""

import math

import numpy as np
import pytest

from mpiforce.analysis.qmodel import qmodel_monte_carlo, qmodel_response
from mpiforce.model import grain_positions


def test_mean_is_binomial_on_the_lattice():
    L, M = 6, 13
    mean, _ = qmodel_response(L, M)
    x = grain_positions(L, M)
    for i in range(L):
        for k in range(i + 1):
            j = int(np.flatnonzero(np.isclose(x[i], -i / 2 + k))[0])
            assert mean[i, j] == pytest.approx(math.comb(i, k) / 2**i, abs=1e-15)
        np.testing.assert_allclose(mean[i].sum(), 1.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_mean_and_variance_match_direct_monte_carlo(seed):
    L, M, n = 6, 7, 40000  # M = 7 < L: the response wraps around the periodic packing
    mean, var = qmodel_response(L, M)
    mc = qmodel_monte_carlo(L, M, n, np.random.default_rng(seed))
    se_mean = np.sqrt(var / n)
    assert np.all(np.abs(mc.mean(axis=0) - mean) <= 4 * se_mean + 1e-12)
    # Var of the sample variance ~ (mu4 - var^2) / n; estimate mu4 from the sample.
    dev = mc - mc.mean(axis=0)
    se_var = np.sqrt(np.maximum((dev**4).mean(axis=0) - var**2, 0) / n)
    assert np.all(np.abs(mc.var(axis=0) - var) <= 4 * se_var + 1e-12)


def test_negative_control_a_wrong_q_distribution_is_caught():
    """q fixed at 1/2 has the same mean but no variance: the variance check must fail."""
    L, M, n = 5, 11, 20000
    _, var = qmodel_response(L, M)
    w = np.zeros((n, M))
    w[:, (M - 1) // 2] = 1.0
    for _ in range(L - 1):
        w = 0.5 * w + np.roll(0.5 * w, -1, axis=1)
    assert np.max(np.abs(w.var(axis=0) - var[-1])) > 0.01
