"""Crossover depths, widths and elasticity tests that do not depend on precision, on synthetic profiles.

Synthetic runs: ``C`` chains (or ``B`` batches) of a known profile plus
independent noise; the new measures must stay within ``K_SIGMA`` of their
noise-free values, with their own bootstrap or jackknife errors, at every
precision; each has a negative control that must fail (the old measure, or
another profile).
"""

import numpy as np
import pytest

from mpiforce.analysis import broadening
from mpiforce.analysis.bootstrap import BatchJackknife, ChainBootstrap
from mpiforce.analysis.elasticity import (collapse_residuals, flamant, linearity, profile_width_exponent,
                                          width_exponent)
from mpiforce.analysis.profile import crossover, crossover_curvature, crossover_line_centre, first_sign_change
from mpiforce.analysis.qmodel import qmodel_response
from mpiforce.analysis.response import clipped_width
from mpiforce.harness.fluctuations import DELTA_READINGS, excess_crossing
from mpiforce.model import grain_positions

K_SIGMA = 3.0
ERRORS = (0.002, 0.0005, 0.000125)


def two_peaks(L=30, M=61, cap=4.0):
    """Peaks on the lattice lines down to |x| = ``cap``, widening with depth until they merge; G sums to 1."""
    x = grain_positions(L, M)
    G = np.zeros((L, M))
    for i in range(L):
        sep, w = min(cap, i / 2), 0.2 + 0.22 * i
        g = np.exp(-(x[i] - sep) ** 2 / (2 * w * w)) + np.exp(-(x[i] + sep) ** 2 / (2 * w * w))
        G[i] = g / g.sum()
    G[0] = np.isclose(x[0], 0.0)
    return G, x


def noisy_chains(G, err, rng, chains=16):
    """``chains`` chain means whose average has standard error ``err`` per grain (layer 0 exact)."""
    means = G + rng.normal(0.0, err * np.sqrt(chains), (chains,) + G.shape)
    means[:, 0] = G[0]
    return means


def noisy_jackknife(G, err, rng, batches=32):
    """A :class:`BatchJackknife` of ``batches`` batches whose pooled mean has standard error ``err`` per grain."""
    b = G + rng.normal(0.0, err * np.sqrt(batches), (batches,) + G.shape)
    b[:, 0] = G[0]
    pooled = b.mean(axis=0)
    return BatchJackknife(pooled, [(batches * pooled - b) / (batches - 1)])


def test_first_sign_change_interpolates():
    assert first_sign_change([9.0, 3.0, 1.0, -1.0, 2.0, -5.0], first=2) == pytest.approx(3.5)
    assert first_sign_change([1.0, -2.0, 3.0], first=2) == 2.0
    assert np.isnan(first_sign_change([1.0, 2.0, 3.0]))


@pytest.mark.slow
@pytest.mark.parametrize("measure", [crossover_line_centre, crossover_curvature], ids=["line", "curvature"])
def test_new_crossovers_do_not_move_as_errors_shrink(measure):
    G, x = two_peaks()
    exact = measure(G, x)
    assert 10 < exact < 25
    rng = np.random.default_rng(1)
    spread = []
    for err in ERRORS:
        means = noisy_chains(G, err, rng)
        boot = ChainBootstrap(means.mean(axis=0), means, np.zeros(G.shape), 1.0)
        value, sigma = boot.estimate(lambda g: measure(g, x), 200, rng)
        assert abs(value - exact) < K_SIGMA * sigma + 0.02, (err, value, sigma, exact)
        spread.append(sigma)
    assert spread[-1] < spread[0]


def test_negative_control_the_three_sigma_crossover_moves_with_the_errors():
    G, x = two_peaks()
    rng = np.random.default_rng(1)
    old = []
    for err in ERRORS:
        noisy = noisy_chains(G, err, rng).mean(axis=0)
        old.append(crossover(noisy, x, np.full(G.shape, err)))
    assert old[-1] - old[0] >= 2, old  # deeper by whole depths as the errors shrink


def test_z_x_interpolated_and_its_readings():
    ratio = np.array([40.0, 9.0, 4.0, 2.0, 0.5, 0.2])
    assert excess_crossing(ratio, "std") == pytest.approx(4 + 1.0 / 1.5)
    assert excess_crossing(ratio, "range") == pytest.approx(3 + (4.0 - 3.4641016) / 2.0, rel=1e-6)
    assert DELTA_READINGS["range"] == pytest.approx(3.4641016)
    assert np.isnan(excess_crossing(np.array([5.0, 3.0, 2.0]), "std"))


def gaussian(L, M, width):
    x = grain_positions(L, M)
    G = np.exp(-x**2 / (2 * width**2))
    return G / G.sum(axis=1, keepdims=True), x


def test_clipped_width_of_a_clean_gaussian_is_the_truncated_second_moment():
    G, x = gaussian(4, 201, 6.0)
    np.testing.assert_allclose(clipped_width(G, x), 0.9866 * 6.0, rtol=5e-3)  # the window edge falls between grains
    np.testing.assert_allclose(broadening(G, x), 6.0, rtol=1e-6)


def test_clipped_width_with_far_field_noise_is_within_its_error_and_the_old_width_is_not():
    G, x = gaussian(12, 81, 4.0)
    known = clipped_width(G, x)
    jack = noisy_jackknife(G, 0.004, np.random.default_rng(3))
    dx, err = jack.estimate(lambda g: clipped_width(g, x))
    assert np.isfinite(dx).all() and (err > 0).all()
    assert np.max(np.abs(dx - known) / err) < K_SIGMA
    # Negative control: the whole-layer width clamps or strays (far-field noise weighted by x^2).
    old, old_err = jack.estimate(lambda g: broadening(g, x))
    assert (old == 0).any() or np.max(np.abs(old - 4.0) / np.maximum(old_err, 1e-12)) > K_SIGMA


def test_jackknife_error_of_G_is_the_batch_standard_error():
    G, x = gaussian(3, 21, 2.0)
    jack = noisy_jackknife(G, 0.01, np.random.default_rng(4))
    _, err = jack.estimate(lambda g: g)
    assert 0.75 < np.median(err[1:] / 0.01) < 1.25


def flamant_profile(L, M, origin=1.0, spacing=1.0):
    x = grain_positions(L, M)
    G = np.zeros((L, M))
    G[0] = np.isclose(x[0], 0.0)
    for i in range(1, L):
        g = flamant(x[i], (i + 1 - origin) * spacing)
        G[i] = g / g.sum()
    return G, x


def qmodel_profile(L, M):
    mean, _ = qmodel_response(L, M)
    return mean, grain_positions(L, M)


@pytest.mark.parametrize("profile,alpha,other", [(flamant_profile, 1.0, 0.5), (qmodel_profile, 0.5, 1.0)],
                         ids=["flamant", "qmodel"])
def test_width_exponent_tells_elastic_from_diffusive(profile, alpha, other):
    G, x = profile(30, 241)
    z_range = (8, 30)
    jack = noisy_jackknife(G, 0.0005, np.random.default_rng(5))
    a, a_err = jack.estimate(lambda g: profile_width_exponent(g, x, z_range))
    assert 0 < a_err < 0.05
    assert abs(a - alpha) < K_SIGMA * a_err + 0.01, (a, a_err)
    assert abs(a - other) > 5 * a_err                                # negative control: the other law is rejected
    # The weighted fit on dx with its jackknife errors agrees.
    dx, dx_err = jack.estimate(lambda g: clipped_width(g, x))
    b, b_err, _ = width_exponent(np.arange(1, 31), dx, dx_err, z_range)
    assert abs(b - alpha) < K_SIGMA * b_err + 0.01


def test_flamant_collapse_holds_within_errors_and_the_qmodel_does_not_collapse():
    G, x = flamant_profile(20, 161)
    err = np.full(G.shape, 1e-4)
    err[0] = 0.0
    noisy = G + np.random.default_rng(6).normal(0.0, 1.0, G.shape) * err
    depths = [6, 10, 15, 20]
    assert np.all(collapse_residuals(noisy, err, x, depths) < 1.3)
    Q, _ = qmodel_profile(20, 161)
    assert np.all(collapse_residuals(Q, err, x, depths) > 10)


@pytest.mark.parametrize("kind", ["hexagonal", "rectangular"])
def test_flamant_collapse_uses_the_packings_layer_spacing(kind):
    from mpiforce.model import HexagonalPacking, RectangularPacking
    h = (HexagonalPacking(20) if kind == "hexagonal" else RectangularPacking(20)).layer_spacing
    assert h == pytest.approx(np.sqrt(3) / 2 if kind == "hexagonal" else 0.5)
    G, x = flamant_profile(20, 161, spacing=h)          # an elastic half-plane with the packing's aspect
    err = np.full(G.shape, 1e-4)
    err[0] = 0.0
    depths = [6, 10, 15, 20]
    assert np.all(collapse_residuals(G, err, x, depths, spacing=h) < 0.5)
    assert np.all(collapse_residuals(G, err, x, depths) > 10)   # negative control: lattice units do not collapse it


def test_linearity_in_sigma():
    G, x = two_peaks(10, 21)
    rng = np.random.default_rng(7)
    err = np.full(G.shape, 0.003)
    err[0] = 0
    a = G + rng.normal(0, 1, G.shape) * err
    b = G + rng.normal(0, 1, G.shape) * err
    z, worst, chi2 = linearity(a, err, b, err)
    assert z.shape == G.shape and np.isnan(z[0]).all()
    assert worst < 4.5 and 0.6 < chi2 < 1.5
    # Negative control: a response 5% stronger near the centre is caught.
    c = b.copy()
    c[:, np.abs(x[0]) < 2] *= 1.05
    assert linearity(a, err, c, err)[1] > 5


def two_gaussians(L, M, s, origin=1.0):
    """Two peaks of standard deviation ``s`` (grain units) on the lattice lines ``x = +-(z - 1)/2``."""
    x = grain_positions(L, M)
    G = np.zeros((L, M))
    G[0] = np.isclose(x[0], 0.0)
    for i in range(1, L):
        g = np.exp(-0.5 * ((np.abs(x[i]) - i / 2) / s) ** 2)
        G[i] = g / g.sum()
    return G, x


def test_clipped_half_width_measures_one_peak_not_their_separation():
    from mpiforce.analysis.response import clipped_half_width
    G, x = two_gaussians(30, 121, 1.5)
    half = clipped_half_width(G, x)
    assert np.isnan(half[0])
    # A Gaussian of s = 1.5 sampled on a unit grid, truncated at 3 widths: 0.9866 s.
    assert np.allclose(half[12:], 0.9866 * 1.5, rtol=0.01), half[12:]
    full = clipped_width(G, x)
    assert np.all(full[12:] > 2 * half[12:])  # negative control: the full width is the peaks' separation
    noisy = G + np.random.default_rng(8).normal(0.0, 2e-3, G.shape)   # far-field noise does not drag it
    assert np.allclose(clipped_half_width(noisy, x)[12:], half[12:], rtol=0.1)
    from mpiforce.analysis.response import broadening
    assert not np.allclose(broadening(noisy, x, half_line=True)[12:], half[12:], rtol=0.1)   # the old dx+ is dragged


def test_dx_slope_reads_the_clipped_width_through_far_field_noise():
    from mpiforce.analysis.profile import dx_slope
    x = grain_positions(30, 121)
    G = np.zeros((30, 121))
    G[0] = np.isclose(x[0], 0.0)
    for i in range(1, 30):
        g = np.exp(-0.5 * (x[i] / (0.5 + 0.25 * i)) ** 2)   # s(z) = 0.25 z + 0.25
        G[i] = g / g.sum()
    assert dx_slope(G, x) == pytest.approx(0.9866 * 0.25, rel=0.02)
    noisy = G + np.random.default_rng(9).normal(0.0, 2e-3, G.shape)
    assert dx_slope(noisy, x) == pytest.approx(0.9866 * 0.25, rel=0.1)
    # Negative control: docs/model.md's dx over the whole layer is dragged by the same noise.
    from mpiforce.analysis.response import broadening
    z = np.arange(1, 31)
    old = np.polyfit(z[15:], broadening(noisy, x)[15:], 1)[0]
    assert old != pytest.approx(0.9866 * 0.25, rel=0.1)
    # One peak of two: the half-line width's slope, not the separation's (0.5 a layer).
    G2, x2 = two_gaussians(30, 121, 1.5)
    assert abs(dx_slope(G2, x2, half_line=True)) < 0.01
    assert dx_slope(G2, x2) > 0.4
    # Depths without a width are left out; fewer than two left give NaN.
    holes = G.copy()
    holes[20:25] = 0.0
    assert dx_slope(holes, x) == pytest.approx(0.9866 * 0.25, rel=0.02)
    holes[15:29] = 0.0
    assert np.isnan(dx_slope(holes, x))


def humps_off_the_line(L=30, M=61, frac=0.5, w=1.2):
    """Two humps at |x| = ``frac`` (z - 1)/2, inside the lattice lines, narrow enough to leave a dip at the centre."""
    x = grain_positions(L, M)
    G = np.zeros((L, M))
    for i in range(L):
        sep = frac * i / 2
        g = np.exp(-(x[i] - sep) ** 2 / (2 * w * w)) + np.exp(-(x[i] + sep) ** 2 / (2 * w * w))
        G[i] = g / g.sum()
    G[0] = np.isclose(x[0], 0.0)
    return G, x


def test_single_peak_criterion_on_constructed_profiles():
    from mpiforce.analysis.profile import crossover_single_peak, hump_centre_gap, hump_position, single_peaked
    G, x = gaussian(20, 41, 3.0)
    assert single_peaked(G, x).all() and crossover_single_peak(G, x) == 1.0
    assert (hump_centre_gap(G, x) < 0).all()
    # Two Gaussians at +-4 of width w = 0.2 + 0.22 i merge into one peak where w reaches 4 (i = 17.3):
    # on the lattice the first single-peaked depth is z = 19 or 20, and every deeper one is too.
    G, x = two_peaks()
    z_peak = crossover_single_peak(G, x)
    assert z_peak in (19.0, 20.0) and single_peaked(G, x)[int(z_peak) - 1:].all()
    assert not single_peaked(G, x)[int(z_peak) - 2]
    # Hump minus centre, by hand, at z = 13: the hump sits at |x| = 4, the centre at 0 (an odd z).
    i = 12
    want = G[i][np.isclose(x[i], 4.0)].mean() - G[i][np.isclose(x[i], 0.0)].mean()
    assert hump_centre_gap(G, x)[i] == pytest.approx(want) and hump_position(G, x)[i] == 4.0


def test_negative_control_humps_off_the_lattice_line_fool_z_line_not_z_peak():
    from mpiforce.analysis.profile import crossover_single_peak, hump_centre_gap, line_centre_gap
    G, x = humps_off_the_line()
    z_line = crossover_line_centre(G, x)
    assert np.isfinite(z_line) and z_line < 12  # the line carries less than the centre: "crossed"
    assert np.isnan(crossover_single_peak(G, x))  # but two humps remain down to the floor
    deep = slice(15, 30)
    assert (hump_centre_gap(G, x)[deep] > 0.01).all() and (line_centre_gap(G, x)[deep] < 0).all()


def test_single_peak_within_errors_and_naive_error_bars():
    """Noise on a single Gaussian: called single-peaked at every depth within 3 sigma; with no tolerance, not."""
    from mpiforce.analysis.profile import crossover_single_peak, single_peaked
    G, x = gaussian(20, 41, 3.0)
    rng = np.random.default_rng(5)
    err = 0.002
    noisy = noisy_chains(G, err, rng, chains=8).mean(axis=0)
    G_err = np.full(G.shape, err)
    assert single_peaked(noisy, x, G_err).mean() >= 0.95
    assert not single_peaked(noisy, x).all()  # negative control: exact comparison sees noise as humps
    assert crossover_single_peak(noisy, x, G_err) <= 3.0 or single_peaked(noisy, x, G_err)[-1]


@pytest.mark.slow
def test_hump_centre_bootstrap_over_eight_chains_covers_the_truth():
    from mpiforce.analysis.profile import hump_centre_gap
    G, x = two_peaks()
    exact = hump_centre_gap(G, x)
    rng = np.random.default_rng(6)
    means = noisy_chains(G, 0.001, rng, chains=8)
    boot = ChainBootstrap(means.mean(axis=0), means, np.zeros(G.shape), 1.0)
    value, sigma = boot.estimate(lambda g: hump_centre_gap(g, x), 200, rng)
    z = (value - exact)[2:] / sigma[2:]
    assert np.isfinite(z).all() and np.mean(np.abs(z) < 3.0) >= 0.9
    # Negative control: an error ten times too small (the error of one grain over sqrt(80)) does not cover it.
    assert np.mean(np.abs((value - exact)[2:]) < 3.0 * sigma[2:] / 10) < 0.6


def test_the_chain_bootstrap_of_a_run_stopped_in_burn_in_leaves_out_the_chains_with_no_batch():
    """A partial result whose chain 1 recorded nothing: its mean is not a zero (or a crash); one chain left
    gives no bootstrap error at all."""
    from types import SimpleNamespace

    from mpiforce.analysis.bootstrap import chain_means
    rng = np.random.default_rng(3)
    count = np.array([[5, 5, 0], [0, 0, 0], [4, 0, 0]])
    mean = rng.normal(size=(3, 3, 2))
    tables = SimpleNamespace(batch_count=count, batch_mean=mean, batch_m2=np.ones((3, 3, 2)),
                             recorded_grains=np.array([0, 1]))
    means = chain_means(tables, (1, 2))
    assert means.shape == (2, 1, 2)
    np.testing.assert_allclose(means[0, 0], mean[0, :2].mean(axis=0))
    np.testing.assert_allclose(means[1, 0], mean[2, 0])
    one = ChainBootstrap(means[0], means[:1], np.zeros((1, 2)), 1.0)
    value, err = one.estimate(lambda G: G.sum(), 20, rng)
    assert np.isfinite(value) and np.isnan(err)
