"""The stress response (analysis/stress.py): mean forces from the mean W, grain stresses, the smoothed Laplacian."""

import numpy as np
import pytest
from conftest import interior_points

from mpiforce import hexagonal_packing
from mpiforce.analysis.stress import (ForcesFromW, grain_depths, grain_stress, smoothed_laplacian,
                                      uniform_forces)


def test_mean_forces_follow_from_the_mean_W_above_the_bottom_layer():
    P = hexagonal_packing(6, 13, overload=3.0)
    pts = interior_points(P, 6, seed=11)
    W = np.mean([P.C @ t + P.w0 for t in pts], axis=0).reshape(P.x.shape)
    f = np.mean([P.forces(t) for t in pts], axis=0)
    got = ForcesFromW(P)(W)
    assert np.isfinite(got[:-1]).all() and np.isnan(got[-1]).all()  # the bottom layer's h moves no W
    np.testing.assert_allclose(got[:-1], f[:-1], atol=1e-10)
    # Negative control: the map of another ensemble (another overload) gets the forces wrong.
    wrong = ForcesFromW(hexagonal_packing(6, 13, overload=1.0))(W)
    assert np.nanmax(np.abs(wrong[:-1] - f[:-1])) > 0.1


def test_a_global_lateral_sum_leaves_h_undetermined():
    P = hexagonal_packing(5, 11, overload=2.0, lateral_sum="global")
    det = ForcesFromW(P).determined
    assert not det[..., 0].any()          # h: each layer's mean is free
    assert det[:-1, :, 1:].all()          # a, b: fixed by W


def test_other_packings_are_refused():
    with pytest.raises(ValueError, match="periodic sides on pegs"):
        ForcesFromW(hexagonal_packing(4, 9, overload=1.0, sides="walls", lateral=1.5))


@pytest.mark.parametrize("k", [1.0, 2.0])
def test_uniform_state_stress(k):
    R = hexagonal_packing(5, 11, overload=0.0, lateral=k)
    s = grain_stress(uniform_forces(R), top=np.ones(11))
    np.testing.assert_allclose(s[2, 1:-1], 1.0, atol=1e-12)                  # sigma_zz = p
    np.testing.assert_allclose(s[0, 1:-1], (2 * k + 1) / 3, atol=1e-12)      # docs/model.md's ratio
    np.testing.assert_allclose(s[1], 0.0, atol=1e-12)


def test_layer_sums_of_the_stress_response_in_any_network():
    """sum_j d sigma_zz = F and sum_j d sigma_xx = F/3 per layer (the sum rule and the pinned layer sums)."""
    F, M = 2.5, 11
    P, R = hexagonal_packing(5, M, overload=F), hexagonal_packing(5, M, overload=0.0)
    top = np.zeros(M)
    top[(M - 1) // 2] = F
    for t in interior_points(P, 3, seed=5):
        d = grain_stress(P.forces(t) - uniform_forces(R), top=top)
        np.testing.assert_allclose(d[2, 1:].sum(axis=1), F, atol=1e-10)
        np.testing.assert_allclose(d[0, 1:].sum(axis=1), F / 3, atol=1e-10)
        np.testing.assert_allclose(d[1].sum(axis=1), 0.0, atol=1e-10)
    # Negative control: without the top load the top layer's vertical stress misses F.
    d = grain_stress(P.forces(P.t0) - uniform_forces(R))
    assert abs(d[2, 0].sum() - F) > 0.1


def test_lattice_line_response_is_the_hyperbolic_closure():
    """At t0 the load runs down the lattice lines: d sigma_xx / d sigma_zz = 1/3, d sigma_xz = +-d sigma_zz/sqrt 3."""
    F, M = 2.0, 13
    P, R = hexagonal_packing(6, M, overload=F), hexagonal_packing(6, M, overload=0.0)
    d = grain_stress(uniform_forces(P) - uniform_forces(R))[:, 1:-1]
    on = np.abs(d[2]) > 1e-9
    np.testing.assert_allclose(d[0][on] / d[2][on], 1 / 3, atol=1e-12)
    x = P.x[1:-1]
    np.testing.assert_allclose(np.abs(d[1][on] / d[2][on]), 1 / np.sqrt(3), atol=1e-12)
    assert np.all(np.sign(d[1][on]) == np.sign(x[on]))


def test_smoothed_laplacian_of_harmonic_and_non_harmonic_fields():
    L, M = 30, 61
    x = hexagonal_packing(L, M, overload=1.0).x
    z = np.broadcast_to(grain_depths(L)[:, None], x.shape)
    centres = np.array([[0.0, 12.0], [3.0, 13.0], [-2.5, 11.0]])
    harmonic = (x ** 2 - (z - 13) ** 2) / 10 + x * (z - 13)
    np.testing.assert_allclose(smoothed_laplacian(harmonic, x, z, centres, 2.0, period=M), 0.0, atol=2e-3)
    # Negative control: x^2 + z^2 has Laplacian 4 (0.4 after the 1/10).
    np.testing.assert_allclose(smoothed_laplacian((x ** 2 + (z - 13) ** 2) / 10, x, z, centres, 2.0, period=M),
                               0.4, atol=2e-3)
