"""The analysis of analysis/paper: the delta variables, and the crossover definition."""

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import interior_points

from mpiforce import hexagonal_packing, rectangular_packing

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis" / "paper"))
from delta import crossing, fluctuation_rows  # noqa: E402


@pytest.mark.parametrize("build, expected", [
    (lambda: hexagonal_packing(4, 7, overload=3.0),
     lambda f: f[..., 0] - np.roll(f[..., 0], 1, axis=1)),        # h[i, j] - h[i, j-1]
    (lambda: rectangular_packing(4, 7, overload=3.0, mu=0.4),
     lambda f: f[..., 1]),                                          # Ta[i, j]
])
def test_fluctuation_rows_are_the_papers_variables(build, expected):
    P = build()
    D, d0 = fluctuation_rows(P)
    for t in interior_points(P, 5, seed=3):
        want = expected(P.forces(t)).ravel()
        np.testing.assert_allclose(D @ t + d0, want, atol=1e-12 * (1 + np.abs(want).max()))
        # Negative control: the neighbour on the other side is a different variable.
        if P.force_names[0] == "h":
            h = P.forces(t)[..., 0]
            wrong = (h - np.roll(h, -1, axis=1)).ravel()
            assert np.abs(D @ t + d0 - wrong).max() > 1e-3


def test_crossing_is_the_first_depth_below_one():
    assert crossing(np.array([9.0, 3.0, 1.5, 0.9, 2.0, 0.5])) == 4.0
    assert np.isnan(crossing(np.array([0.5, 2.0, 1.1])))  # depth 1 does not count


@pytest.mark.parametrize("seed", range(10))
def test_crossover_ignores_peaks_within_the_noise(seed):
    from figures import crossover
    P = hexagonal_packing(6, 13, overload=1.0)
    x, err = P.x, 0.002
    rng = np.random.default_rng(seed)
    # Two peaks on the lattice lines down to z = 3; below, flat but for a bump of one
    # standard error at |x| = 2, and bounded noise: no significant second peak.
    G = np.full(x.shape, 1.0 / x.shape[1])
    for i in range(3):
        G[i][np.isclose(np.abs(x[i]), i / 2)] += 0.3
    for i in range(3, 6):
        G[i][np.isclose(np.abs(x[i]), 2.0) | np.isclose(np.abs(x[i]), 2.5)] += err
    noisy = G + rng.uniform(-err / 4, err / 4, size=G.shape)
    assert crossover(noisy, x, np.full(x.shape, err)) == 4.0
    # Negative control: without the errors, the bump counts as two peaks to the floor.
    assert np.isnan(crossover(noisy, x))
