"""The elastic slab on a rigid base (analysis/elastic_slab.py): Flamant's limit, the issue's numbers, equilibrium."""

import numpy as np
import pytest

from mpiforce.analysis.elastic_slab import flamant_stress, nu_2d, periodic_slab_stress, slab_stress

S_OVER_H = np.array([0.2, 0.45, 0.7, 0.95])
ROUGH = np.array([0.640, 0.666, 0.726, 0.803])   # issue 20: s G(0), rough base, nu = 1/3
SMOOTH_095 = 0.878                               # and a smooth base at s/H = 0.95


def test_thick_slab_is_flamants_half_plane():
    x = np.linspace(-4, 4, 17)
    got = slab_stress(x, [1.0, 2.0], 1e5)
    want = flamant_stress(x[None, :], np.array([[1.0], [2.0]]))
    for g, w in zip(got, want, strict=False):
        np.testing.assert_allclose(g, w, atol=2e-5)
    # Negative control: a slab twice as thick as the depth is not a half-plane.
    thin = slab_stress(x, [1.0], 2.0)
    assert np.abs(thin[2][0] - want[2][0]).max() > 0.02  # 6% of the peak; 1000 times the tolerance


def test_the_issues_numbers_at_nu_one_third():
    s_g = S_OVER_H * slab_stress([0.0], S_OVER_H, 1.0, nu_2d(1 / 3, "stress"), "rough")[2][:, 0]
    np.testing.assert_allclose(s_g, ROUGH, atol=0.0025)
    smooth = 0.95 * slab_stress([0.0], [0.95], 1.0, nu_2d(1 / 3, "stress"), "smooth")[2][0, 0]
    assert abs(smooth - SMOOTH_095) < 0.0025
    # Negative controls: Flamant's 2/pi, and the other base, miss the deep value.
    assert abs(2 / np.pi - ROUGH[-1]) > 0.1
    assert abs(smooth - ROUGH[-1]) > 0.05


def test_the_smooth_base_does_not_depend_on_nu_and_the_rough_one_does():
    z = [0.7, 0.95]
    a = slab_stress([0.0, 0.3], z, 1.0, 0.2, "smooth")[2]
    b = slab_stress([0.0, 0.3], z, 1.0, 0.5, "smooth")[2]
    np.testing.assert_allclose(a, b, rtol=1e-6)
    ra = slab_stress([0.0], [0.7], 1.0, 0.2, "rough")[2]
    rb = slab_stress([0.0], [0.7], 1.0, 0.5, "rough")[2]
    assert abs(ra - rb).max() > 1e-3


@pytest.mark.parametrize("base", ["rough", "smooth"])
def test_equilibrium_and_a_harmonic_trace(base):
    """d sxx/dx + d sxz/dz = 0 and d sxz/dx + d szz/dz = 0; lap(sxx + szz) = 0, lap(szz) is not."""
    H, e = 1.0, 2e-3
    x0, z0 = 0.17, 0.4
    xs = x0 + e * np.array([-1.0, 0.0, 1.0])
    zs = z0 + e * np.array([-1.0, 0.0, 1.0])
    xx, xz, zz = slab_stress(xs, zs, H, 1 / 3, base, n_k=3000)   # (z, x)
    d = lambda f, axis: (np.take(f, 2, axis) - np.take(f, 0, axis)) / (2 * e)  # noqa: E731
    scale = zz[1, 1] / z0
    assert abs(d(xx, 1)[1] + d(xz, 0)[1]) < 1e-4 * scale
    assert abs(d(xz, 1)[1] + d(zz, 0)[1]) < 1e-4 * scale
    lap = lambda f: (f[1, 0] + f[1, 2] + f[0, 1] + f[2, 1] - 4 * f[1, 1]) / e ** 2  # noqa: E731
    assert abs(lap(xx + zz)) < 1e-2 * abs(lap(zz))
    # Negative control: a wrong sign of the shear breaks the balance.
    assert abs(d(xx, 1)[1] - d(xz, 0)[1]) > 0.1 * scale


def test_loads_carried_through_every_depth():
    H = 2.0
    x = np.linspace(-12 * H, 12 * H, 1201)  # sigma falls as exp(-pi |x| / 2H) on a rigid base
    xx, xz, zz = slab_stress(x, [0.5, 1.9], H, n_k=1500)
    np.testing.assert_allclose(np.trapezoid(zz, x, axis=1), 1.0, atol=2e-3)
    np.testing.assert_allclose(np.trapezoid(xz, x, axis=1), 0.0, atol=1e-6)
    # Periodic strip: the sum over one period is the load, and sigma_xx's sum is nu_2d times it.
    M = 21
    xs = np.arange(M) - (M - 1) / 2
    pxx, pxz, pzz = periodic_slab_stress(xs, [2.0, 3.0, 8.0], 8.5, M, nu2=0.25)  # z >= 2 spacings: the grid resolves it
    np.testing.assert_allclose(pzz.sum(axis=1), 1.0, atol=1e-3)
    np.testing.assert_allclose(pxx.sum(axis=1), 0.25, atol=1e-3)
    np.testing.assert_allclose(pzz, pzz[:, ::-1], atol=1e-9)       # mirror symmetric
    np.testing.assert_allclose(pxz, -pxz[:, ::-1], atol=1e-9)      # shear odd


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="base"):
        slab_stress([0.0], [0.5], 1.0, base="sticky")
    with pytest.raises(ValueError, match="depths"):
        slab_stress([0.0], [1.5], 1.0)
    with pytest.raises(ValueError, match="Poisson"):
        slab_stress([0.0], [0.5], 1.0, nu2=1.0)
    assert nu_2d(1 / 3, "strain") == pytest.approx(0.5)
    with pytest.raises(ValueError, match="plane"):
        nu_2d(0.3, "sheet")
