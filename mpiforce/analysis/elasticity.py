"""Tests of elasticity on a response ``G(x, z)``: Flamant's collapse, the width's exponent, linearity.

- **Collapse.** A point force on an isotropic elastic half-plane spreads as
  Flamant's solution (Johnson, "Contact Mechanics", 1985, eq. 2.19): the
  vertical stress at depth ``s`` below the force is ``G = 2 s^3 / (pi (x^2 +
  s^2)^2)``, so ``s G`` is one curve of ``u = x / s``, ``2 / (pi (1 + u^2)^2)``.
  A diffusive (q-model) response collapses instead as ``sqrt(s) G`` against
  ``x / sqrt(s)``.
- **Exponent.** ``dx ~ s^alpha``: ``alpha = 1`` for elasticity (any
  self-similar ``G = f(x / s) / s``), ``1/2`` for the q-model
  (:mod:`~mpiforce.analysis.qmodel`, binomial: ``dx = sqrt(s) / 2``).
  The width is :func:`~mpiforce.analysis.response.clipped_width`, which keeps
  the exponent of a self-similar profile.
- **Linearity.** Linear elasticity gives ``G(F) = G(-F)``; the difference in
  units of its error.

Depth is measured from the loaded grain, ``s = (z - origin) * spacing`` with ``origin = 1``
(the loaded layer): the source of the response is the loaded grain, and the
q-model's width is exactly ``sqrt(z - 1) / 2``.

Dependency rule: numpy, matplotlib, :mod:`~mpiforce.analysis.response`.
"""

from __future__ import annotations

import numpy as np

from .response import CLIP, clipped_width

__all__ = ["collapse", "collapse_residuals", "fig_collapse", "flamant", "flamant_scaled", "linearity",
           "profile_width_exponent", "width_exponent"]

ORIGIN = 1.0


def flamant(x, s):
    """Flamant's ``G = 2 s^3 / (pi (x^2 + s^2)^2)`` at horizontal distance ``x``, depth ``s`` below the force."""
    x = np.asarray(x, dtype=float)
    return 2.0 * s**3 / (np.pi * (x * x + s * s) ** 2)


def flamant_scaled(u):
    """Flamant's collapse curve ``s G = 2 / (pi (1 + u^2)^2)`` against ``u = x / s``."""
    u = np.asarray(u, dtype=float)
    return 2.0 / (np.pi * (1.0 + u * u) ** 2)


def collapse(G, x, depths, G_err=None, origin: float = ORIGIN, spacing: float = 1.0):
    """``(u, s G, s G_err)`` of each depth in ``depths``, for the collapse against Flamant.

    Parameters
    ----------
    G, x : ndarray, shape (L, M)
        ``x`` NaN where a slot holds no grain (those are dropped).
    depths : iterable of int
        Depths ``z > origin``.
    G_err : ndarray, shape (L, M), optional
    origin : float
    spacing : float
        The packing's ``layer_spacing`` (vertical distance between layers in
        grain spacings, the unit of ``x``), so that ``s = (z - origin) *
        spacing`` and ``x`` are lengths in one unit, as Flamant's solution
        needs; 1 compares in lattice units.

    Returns
    -------
    list of tuple of ndarray
        Per depth, sorted by ``u``: ``u = x / s``, ``s G`` and its error (NaN without ``G_err``).
    """
    out = []
    for z in depths:
        i, s = z - 1, (z - origin) * spacing
        keep = np.isfinite(x[i])
        order = np.argsort(x[i][keep])
        u = x[i][keep][order] / s
        err = np.full(u.shape, np.nan) if G_err is None else s * G_err[i][keep][order]
        out.append((u, s * G[i][keep][order], err))
    return out


def collapse_residuals(G, G_err, x, depths, origin: float = ORIGIN, spacing: float = 1.0):
    """Per depth, ``sqrt(mean(((s G - Flamant) / (s G_err))^2))`` over the grains.

    1 where Flamant holds within errors.
    """
    out = []
    for u, sg, err in collapse(G, x, depths, G_err, origin, spacing):
        ok = np.isfinite(sg) & (err > 0)
        out.append(float(np.sqrt(np.mean(((sg[ok] - flamant_scaled(u[ok])) / err[ok]) ** 2))))
    return np.array(out)


def fig_collapse(G, x, depths, G_err=None, origin: float = ORIGIN, spacing: float = 1.0):
    """``s G`` against ``x / s`` at several depths, beside Flamant's curve; a matplotlib figure."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4))
    u_max = 0.0
    for z, (u, sg, err) in zip(depths, collapse(G, x, depths, G_err, origin, spacing), strict=True):
        line, = ax.plot(u, sg, marker="o", ms=3, lw=0.8, label=f"z = {z}")
        if np.isfinite(err).any():
            ax.fill_between(u, sg - err, sg + err, color=line.get_color(), alpha=0.25)
        u_max = max(u_max, float(np.nanmax(np.abs(u))))
    uu = np.linspace(-u_max, u_max, 400)
    ax.plot(uu, flamant_scaled(uu), "k--", lw=1.2, label="Flamant: 2 / (pi (1 + u^2)^2)")
    s = f"(z - {origin:g})" if spacing == 1.0 else f"{spacing:.3g} (z - {origin:g})"
    ax.set_xlabel(f"u = x / s, s = {s}")
    ax.set_ylabel("s G")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def width_exponent(z, dx, dx_err=None, z_range=None, origin: float = ORIGIN):
    """Weighted least-squares fit ``log dx = log A + alpha log(z - origin)``.

    Parameters
    ----------
    z, dx : ndarray, shape (n,)
    dx_err : ndarray, shape (n,), optional
        One-sigma errors of ``dx`` (equal weights without them).
    z_range : (float, float), optional
        Depths to fit, inclusive (for "below z*": from just below the crossover down).
    origin : float

    Returns
    -------
    alpha, alpha_err, amplitude : float
        ``alpha_err`` from the fit's covariance, scaled up by ``sqrt(chi^2 / dof)`` when that is above 1;
        with errors that are correlated between depths prefer a jackknife of :func:`profile_width_exponent`.
    """
    z, dx = np.asarray(z, dtype=float), np.asarray(dx, dtype=float)
    err = np.ones_like(dx) if dx_err is None else np.asarray(dx_err, dtype=float)
    keep = np.isfinite(dx) & (dx > 0) & (z > origin) & np.isfinite(err) & (err > 0)
    if z_range is not None:
        keep &= (z >= z_range[0]) & (z <= z_range[1])
    X = np.column_stack([np.ones(keep.sum()), np.log(z[keep] - origin)])
    y, sigma = np.log(dx[keep]), err[keep] / dx[keep]
    Wt = 1.0 / sigma**2
    cov = np.linalg.inv(X.T @ (X * Wt[:, None]))
    beta = cov @ (X.T @ (Wt * y))
    dof = keep.sum() - 2
    if dx_err is None:
        scale = np.sum((y - X @ beta) ** 2) / dof if dof > 0 else np.nan
    else:
        scale = max(1.0, np.sum(Wt * (y - X @ beta) ** 2) / dof) if dof > 0 else 1.0
    return float(beta[1]), float(np.sqrt(cov[1, 1] * scale)), float(np.exp(beta[0]))


def profile_width_exponent(G, x, z_range, origin: float = ORIGIN, clip: float = CLIP) -> float:
    """``alpha`` of :func:`width_exponent` on the :func:`clipped_width` of ``G`` (unweighted), a function of ``G``.

    For a resampled or jackknifed ``G``, so that the error of ``alpha`` carries
    the correlations between depths.
    """
    dx = clipped_width(G, x, clip)
    z = np.arange(1, len(dx) + 1)
    return width_exponent(z, dx, None, z_range, origin)[0]


def linearity(G_a, err_a, G_b, err_b):
    """``(G_a - G_b) / sqrt(err_a^2 + err_b^2)`` per grain, and its worst absolute value and ``chi^2 / n``.

    For ``G(F)`` against ``G(-F)`` of two runs of the same packing: linear
    response means they agree within errors.  Grains with zero combined error
    (the loaded layer) or NaN are left out of the summary.

    Returns
    -------
    z : ndarray, shape of ``G_a``
    worst : float
    chi2_per_grain : float
    """
    diff = np.asarray(G_a, dtype=float) - np.asarray(G_b, dtype=float)
    sigma = np.hypot(err_a, err_b)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(sigma > 0, diff / sigma, np.nan)
    ok = np.isfinite(z)
    return z, float(np.max(np.abs(z[ok]))), float(np.mean(z[ok] ** 2))
