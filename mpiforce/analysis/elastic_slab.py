"""The isotropic elastic slab on a rigid base under a point load: the continuum null model of a packing.

A packing of ``L`` layers stands on a floor, so the elastic answer to compare
its response with is not Flamant's half-plane but a layer of thickness ``H``
on a rigid base.  This module solves that layer in two dimensions by a Fourier
transform in ``x`` (the method of Burmister, J. Appl. Phys. 16, 89 (1945), for
layered systems; Sneddon, "Fourier Transforms", 1951, ch. 10; Johnson,
"Contact Mechanics", 1985, sec. 2.2 for the half-plane):

- the top ``z = 0`` (``z`` down) carries a vertical point force ``P`` at
  ``x = 0`` (``sigma_zz(x, 0) = P delta(x)``, compression positive) and no shear;
- the base ``z = H`` is rigid and **rough** (no slip: ``u_x = u_z = 0``) or
  **smooth** (free slip: ``u_z = 0``, ``sigma_xz = 0``).

For each wavenumber ``k`` Navier's equations give ``u = (a + b z) exp(+-k z)``
(two double roots); the four constants follow from the four boundary
conditions (a 4 x 4 linear system, written with ``exp(-k z)`` and ``exp(-k (H -
z))`` so that it stays well conditioned at large ``k H``), and the stresses
are summed back over ``k``: an integral for a slab infinite in ``x``
(:func:`slab_stress`), a Fourier series for a periodic strip of width ``M``
(:func:`periodic_slab_stress`, the packing's periodic sides).

**Plane strain or plane stress.**  Both are one in-plane law,
``sigma = lambda' tr(eps) + 2 mu eps``, with the two-dimensional Poisson
ratio ``nu_2d = lambda' / (lambda' + 2 mu)``: ``nu_2d = nu`` in plane stress and
``nu / (1 - nu)`` in plane strain (:func:`nu_2d`).  The stresses depend on
``nu_2d`` alone (a traction load on a rigid base: the modulus drops out).  A
triangular network of central springs, the hexagonal packing's lattice, has
``nu_2d = 1/3``.

Signs: ``x`` to the right, ``z`` down from the loaded surface, compression
positive.  Flamant's half-plane (:func:`flamant_stress`) is then
``sigma_zz, sigma_xz, sigma_xx = (2 P / pi) z (z^2, x z, x^2) / r^4``: the ratio
``sigma_xx : sigma_xz : sigma_zz = u^2 : u : 1`` with ``u = x / z``, and
``sigma_xx + sigma_zz = 2 P z / (pi r^2)`` is harmonic, as in every isotropic
elastic body without body force.

Dependency rule: numpy only.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BASES", "flamant_stress", "nu_2d", "periodic_slab_stress", "slab_stress", "slab_transform"]

BASES = ("rough", "smooth")
_K_MAX = 60.0  # the integral over k stops at k = _K_MAX / z (the integrand falls as exp(-k z))


def nu_2d(nu: float, plane: str = "strain") -> float:
    """The two-dimensional Poisson ratio of a material of Poisson ratio ``nu``: ``nu`` (plane stress), ``nu / (1 - nu)``
    (plane strain)."""
    if plane == "stress":
        return float(nu)
    if plane == "strain":
        return float(nu) / (1.0 - float(nu))
    raise ValueError(f"plane must be 'strain' or 'stress', not {plane!r}")


def flamant_stress(x, z, P: float = 1.0):
    """Flamant's half-plane ``(sigma_xx, sigma_xz, sigma_zz)`` at ``(x, z)``, ``z > 0`` down, compression positive.

    Parameters
    ----------
    x, z : array_like, broadcastable
    P : float
        The point force, downward, at the origin.

    Returns
    -------
    tuple of ndarray
        ``(2 P / pi) z x^2 / r^4``, ``(2 P / pi) z^2 x / r^4``, ``(2 P / pi) z^3 / r^4``.
    """
    x, z = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(z, dtype=float))
    c = 2.0 * P / np.pi / (x * x + z * z) ** 2
    return c * z * x * x, c * z * z * x, c * z ** 3


def _check(H, nu2, base):
    if not H > 0:
        raise ValueError(f"the slab's thickness H must be positive, not {H!r}")
    if not -1.0 < nu2 < 1.0:
        raise ValueError(f"the two-dimensional Poisson ratio must lie in (-1, 1), not {nu2!r}")
    if base not in BASES:
        raise ValueError(f"base must be one of {BASES}, not {base!r}")


def slab_transform(k, z, H: float, nu2: float = 1.0 / 3.0, base: str = "rough"):
    """The Fourier transforms ``(s_xx, s_xz, s_zz)`` of the stresses at wavenumbers ``k > 0`` and depths ``z``.

    With ``sigma(x, z) = (1 / 2 pi) int s(k, z) exp(i k x) dk`` for a unit point
    force (``P = 1``), compression positive; ``s_xx``, ``s_zz`` are real and even
    in ``k``, ``s_xz`` imaginary and odd.

    Parameters
    ----------
    k : ndarray, shape (n,)
        Positive wavenumbers.
    z : ndarray, shape (q,)
        Depths, ``0 <= z <= H``.
    H : float
    nu2 : float
        Two-dimensional Poisson ratio (:func:`nu_2d`).
    base : str
        ``"rough"`` or ``"smooth"``.

    Returns
    -------
    s_xx, s_xz, s_zz : ndarray, shape (n, q)
        ``s_xz`` complex (purely imaginary), the others real.
    """
    _check(H, nu2, base)
    k = np.asarray(k, dtype=float)[:, None, None]    # (n, 1, 1)
    # lambda' / mu from nu_2d = lambda' / (lambda' + 2 mu); mu = 1 (the stresses do not depend on it).
    lam, mu = 2.0 * nu2 / (1.0 - nu2), 1.0
    kappa = (lam + 3.0 * mu) / (lam + mu)

    def fields(zz):
        """u_x, u_z, sigma_xx, sigma_xz, sigma_zz (tension positive) of the four basis solutions at depths zz.

        Basis j = (sigma, which): sigma = -1 decays from the top, exp(-k z); sigma = +1 from the base,
        exp(-k (H - z)); which = a (the constant part) or b (the part growing as k zeta).
        u_x = (a + b k zeta) e, u_z = i (-sigma a + kappa b - sigma b k zeta) e, zeta = z or z - H.
        """
        zz = np.asarray(zz, dtype=float)[None, :, None]  # (1, q, 1)
        out = []
        for sigma, zeta in ((-1.0, zz), (1.0, zz - H)):
            e = np.exp(sigma * k * zeta)
            kz = k * zeta
            for a, b in ((1.0, 0.0), (0.0, 1.0)):
                ux = (a + b * kz) * e
                uz = 1j * (-sigma * a + kappa * b - sigma * b * kz) * e
                dux = k * (sigma * a + b + sigma * b * kz) * e                      # d u_x / dz
                duz = 1j * k * (-sigma * b - a + sigma * kappa * b - b * kz) * e    # d u_z / dz
                sxx = (lam + 2 * mu) * 1j * k * ux + lam * duz
                szz = lam * 1j * k * ux + (lam + 2 * mu) * duz
                sxz = mu * (dux + 1j * k * uz)
                out.append(np.stack(np.broadcast_arrays(ux, uz, sxx, sxz, szz), axis=-1)[..., 0, :])
        return np.stack(out, axis=-1)   # (n, q, 5, 4)

    top, bottom = fields([0.0]), fields([H])
    rows = [top[:, 0, 4], top[:, 0, 3]]                 # sigma_zz, sigma_xz at the top
    rows += [bottom[:, 0, 0], bottom[:, 0, 1]] if base == "rough" else [bottom[:, 0, 1], bottom[:, 0, 3]]
    A = np.stack(rows, axis=1)                          # (n, 4, 4)
    rhs = np.zeros((k.shape[0], 4), complex)
    rhs[:, 0] = -1.0                                    # sigma_zz = -P delta(x), tension positive
    coef = np.linalg.solve(A, rhs[..., None])[..., 0]   # (n, 4)
    f = fields(z)                                       # (n, q, 5, 4)
    s = np.einsum("nqcj,nj->nqc", f, coef)
    return -s[..., 2].real, -s[..., 3], -s[..., 4].real


def slab_stress(x, z, H: float, nu2: float = 1.0 / 3.0, base: str = "rough", P: float = 1.0, n_k: int = 4000):
    """``(sigma_xx, sigma_xz, sigma_zz)`` of a slab infinite in ``x`` at positions ``x`` and depths ``z``.

    ``sigma(x, z) = (P / pi) int_0^inf Re(s(k, z) exp(i k x)) dk``, by the
    trapezoidal rule on ``n_k`` geometrically spaced points of ``k`` from ``10^-6 / H``
    to ``60 / z`` (the integrand falls as ``exp(-k z)`` and is finite at ``k -> 0``).

    Parameters
    ----------
    x : ndarray, shape (p,)
    z : ndarray, shape (q,)
        Depths ``0 < z <= H``.
    H : float
    nu2 : float
        Two-dimensional Poisson ratio (:func:`nu_2d`; ``1/3``: plane stress at ``nu = 1/3``, plane strain at ``1/4``).
    base : str
        ``"rough"`` (no slip) or ``"smooth"`` (free slip).
    P : float
    n_k : int

    Returns
    -------
    sigma_xx, sigma_xz, sigma_zz : ndarray, shape (q, p)
        Compression positive; ``sigma_zz / P`` is the continuum ``G``.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    z = np.atleast_1d(np.asarray(z, dtype=float))
    if np.any(z <= 0) or np.any(z > H):
        raise ValueError("depths must lie in (0, H]")
    out = np.zeros((3, len(z), len(x)))
    for q, zq in enumerate(z):
        k = np.geomspace(1e-6 / H, _K_MAX / zq, n_k)      # both scales: k ~ 1 / H and k ~ 1 / z
        sxx, sxz, szz = (v[:, 0] for v in slab_transform(k, [zq], H, nu2, base))
        phase = np.exp(1j * np.outer(k, x))              # (n, p)
        for c, s in enumerate((sxx, sxz, szz)):
            out[c, q] = np.trapezoid((s[:, None] * phase).real, k, axis=0) * P / np.pi
    return out[0], out[1], out[2]


def periodic_slab_stress(x, z, H: float, width: float, nu2: float = 1.0 / 3.0, base: str = "rough", P: float = 1.0,
                         n_max: int | None = None):
    """As :func:`slab_stress` for a strip periodic in ``x`` with period ``width`` (one point force per period).

    ``sigma(x, z) = (P / width) (s(0) + 2 sum_{n >= 1} Re(s(k_n, z) exp(i k_n x)))``,
    ``k_n = 2 pi n / width``.  The mean (``k = 0``) mode is a uniform
    compression ``sigma_zz = P / width`` with ``sigma_xx = nu_2d sigma_zz``: the
    width is fixed, so the mean horizontal strain is zero (both bases), and
    ``int sigma_xx dx = nu_2d P`` at every depth.

    Parameters
    ----------
    x : ndarray, shape (p,)
    z : ndarray, shape (q,)
    H, width : float
    nu2 : float
    base : str
    P : float
    n_max : int, optional
        Harmonics summed; default enough that ``k z`` reaches 60 at the smallest depth.

    Returns
    -------
    sigma_xx, sigma_xz, sigma_zz : ndarray, shape (q, p)
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    z = np.atleast_1d(np.asarray(z, dtype=float))
    if np.any(z <= 0) or np.any(z > H):
        raise ValueError("depths must lie in (0, H]")
    if n_max is None:
        n_max = int(np.ceil(_K_MAX * width / (2 * np.pi * z.min()))) + 1
    k = 2 * np.pi * np.arange(1, n_max + 1) / width
    sxx, sxz, szz = slab_transform(k, z, H, nu2, base)   # (n, q)
    phase = np.exp(1j * np.outer(k, x))                  # (n, p)
    mean = np.array([nu2, 0.0, 1.0])
    out = []
    for c, s in enumerate((sxx, sxz, szz)):
        series = 2 * np.einsum("nq,np->qp", s, phase).real
        out.append(P / width * (mean[c] + series))
    return tuple(out)
