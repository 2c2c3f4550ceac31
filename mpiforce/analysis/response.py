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


def _grains(G_layer, x_layer):
    """The layer's grains only: a slot whose ``x`` is NaN holds none (an odd layer between walls)."""
    x_layer = np.asarray(x_layer, dtype=float)
    keep = np.isfinite(x_layer)
    return np.asarray(G_layer, dtype=float)[keep], x_layer[keep]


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
        ``x`` is NaN where a slot holds no grain; such slots are left out.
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
        g, xx = _with_seam(*_grains(G[i], x[i]), width)
        if half_line:
            keep = xx > 0
            g, xx = g[keep], xx[keep]
            g = g / g.sum()
        mean = np.sum(xx * g)
        out[i] = np.sqrt(max(np.sum(xx * xx * g) - mean**2, 0.0))
    return out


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
