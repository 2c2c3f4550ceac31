"""The exact-centroid helper itself, on polytopes whose centroid is known."""

import numpy as np

from mpiforce.harness import exact_centroid


def test_cube_centroid_and_volume():
    d = 4
    A = np.vstack([np.eye(d), -np.eye(d)])
    b = np.concatenate([np.zeros(d), 2 * np.ones(d)])  # 0 <= t <= 2
    c, vol = exact_centroid(A, b, np.full(d, 0.3))
    np.testing.assert_allclose(c, np.ones(d), atol=1e-12)
    np.testing.assert_allclose(vol, 2.0**d, rtol=1e-12)


def test_simplex_centroid_and_volume():
    d = 5
    A = np.vstack([np.eye(d), -np.ones((1, d))])
    b = np.concatenate([np.zeros(d), [1.0]])  # t >= 0, sum t <= 1
    c, vol = exact_centroid(A, b, np.full(d, 0.05))
    np.testing.assert_allclose(c, np.full(d, 1 / (d + 1)), atol=1e-12)
    np.testing.assert_allclose(vol, 1 / 120, rtol=1e-12)
