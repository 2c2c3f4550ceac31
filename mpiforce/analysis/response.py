"""The mean response ``G(x, z)`` and its broadening (MODEL.md, "W, response")."""

from __future__ import annotations

import numpy as np


def response(loaded, reference, overload: float):
    """``G = (<W>_{p+F} - <W>_p) / F`` and its one-sigma error.

    Parameters
    ----------
    loaded, reference : EnsembleSummary
        Summaries of the same observables; independent streams, so their
        errors add in quadrature.
    overload : float
        ``F``.

    Returns
    -------
    G, G_err : ndarray, shape (n_obs,)
    """
    G = (loaded.mean - reference.mean) / overload
    G_err = np.hypot(loaded.mcse, reference.mcse) / abs(overload)
    return G, G_err


def _with_seam(G_layer, x_layer, width):
    """Split a grain sitting on the seam ``x = -M/2`` into halves at ``-M/2`` and ``+M/2``."""
    seam = np.isclose(x_layer, -width / 2)
    if not seam.any():
        return G_layer, x_layer
    g = np.concatenate([np.where(seam, G_layer / 2, G_layer), G_layer[seam] / 2])
    x = np.concatenate([x_layer, -x_layer[seam]])
    return g, x


def broadening(G, x, half_line: bool = False):
    """Width ``dx(z) = sqrt(sum x^2 G - (sum x G)^2)`` of every layer.

    Parameters
    ----------
    G, x : ndarray, shape (L, M)
    half_line : bool
        Use ``G+ = G / sum_{x>0} G`` over ``x > 0`` and its own mean (the
        paper's choice for ``mu = 0.3``).

    Returns
    -------
    ndarray, shape (L,)
    """
    G = np.asarray(G, dtype=float)
    width = G.shape[1]
    out = np.empty(G.shape[0])
    for i in range(G.shape[0]):
        g, xx = _with_seam(G[i], x[i], width)
        if half_line:
            keep = xx > 0
            g, xx = g[keep], xx[keep]
            g = g / g.sum()
        mean = np.sum(xx * g)
        out[i] = np.sqrt(max(np.sum(xx * xx * g) - mean**2, 0.0))
    return out


def broadening_error(G, G_err, x):
    """One-sigma error of :func:`broadening` by linear propagation of ``G_err``, shape (L,).

    With ``s1 = sum_x x G`` and ``s2 = sum_x x^2 G`` (a seam grain counted
    half at ``-M/2`` and half at ``+M/2``, so it adds to ``s2`` only),
    ``d dx / d G_k = (x_k^2 - 2 s1 x_k) / (2 dx)``, and the grains' errors
    are added in quadrature as if independent.  They are not quite (the
    sum rule ties them), so this is an estimate of the size of the error.
    Where ``dx = 0`` (the loaded layer) the error is 0 if that layer's
    ``G_err`` is, else NaN.

    Parameters
    ----------
    G, G_err, x : ndarray, shape (L, M)
    """
    G, G_err, x = (np.asarray(a, dtype=float) for a in (G, G_err, x))
    width = G.shape[1]
    seam = np.isclose(x, -width / 2)
    a, b = x * x, np.where(seam, 0.0, x)
    s1 = np.sum(b * G, axis=1, keepdims=True)
    dx = broadening(G, x)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        grad = (a - 2 * s1 * b) / (2 * dx)
        err = np.sqrt(np.sum((grad * G_err) ** 2, axis=1))
    exact = np.all(G_err == 0, axis=1)
    return np.where(exact, 0.0, np.where(dx[:, 0] > 0, err, np.nan))


def lattice_line_response(x):
    """The response when the overload runs only down the two lattice lines, shape (L, M).

    ``G = 1`` on the loaded grain, then ``1/2`` at ``x = +-(z - 1)/2``: the exact
    answer at ``mu = 0`` (rectangular) and at the hexagonal interior point
    (MODEL.md).  ``x`` is the grains' positions, shape (L, M).
    """
    x = np.asarray(x)
    G = np.zeros(x.shape)
    for i in range(x.shape[0]):
        line = np.isclose(np.abs(x[i]), i / 2)
        G[i][line] = 1.0 if i == 0 else 0.5
    return G
