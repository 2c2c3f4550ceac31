"""The mean response ``G(x, z)``, its broadening (docs/model.md, "What is measured") and a width robust to noise.

:func:`broadening` is docs/model.md's ``dx``, over the whole layer; its variance is
clamped at 0 where far-field noise, weighted by ``x^2``, makes it negative.
:func:`clipped_width` is the width of the central part only, never clamped
(docs: its docstring); the report shows it with a batch-jackknife error.
"""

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


def _grains(G_layer, x_layer) -> tuple[np.ndarray, np.ndarray]:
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


CLIP = 3.0  # the window of clipped_width, in units of the width itself


def clipped_width(G, x, clip: float = CLIP, max_iter: int = 100):
    """Width of every layer from the grains within ``clip`` widths of the loaded grain only; shape (L,).

    ``dx_c`` is the standard deviation of ``G`` over the grains with
    ``|x| <= clip * dx_c``, found by iterating that window from the
    lattice-line cone ``|x| <= (z - 1)/2 + 1`` (iterative clipping, as in
    sigma clipping, but on the profile's own width rather than on its errors).
    The window follows the profile, not the errors, so the measure does not
    move as errors shrink, and the far field, where ``G`` is mostly noise and
    ``x^2`` weights it most, is left out: no clamping is needed.
    Where the window's variance is negative (or its load not positive) the
    value is NaN, never clamped to 0; a single grain's window gives 0.

    For a Gaussian profile of standard deviation ``s``, ``dx_c = 0.9866 s``
    at ``clip = 3`` (the truncated second moment); a self-similar profile
    ``G = f(x / s) / s`` gives ``dx_c`` proportional to ``s``, so power laws of
    ``dx_c`` against depth are those of the profile.

    Parameters
    ----------
    G, x : ndarray, shape (L, M)
        ``x`` is NaN where a slot holds no grain; a periodic seam grain counts half at each end.
    clip : float
    max_iter : int
        Iterations of the window at most; where the window cycles between
        grain sets, the mean width over the cycle is returned.

    Returns
    -------
    ndarray, shape (L,)
        0 for a layer whose response is a single grain (the loaded layer).
    """
    G = np.asarray(G, dtype=float)
    out = np.full(G.shape[0], np.nan)
    for i in range(G.shape[0]):
        g, xx = _with_seam(*_grains(G[i], x[i]), G.shape[1])
        order = np.argsort(np.abs(xx), kind="stable")
        g, xx = g[order], xx[order]
        ax, rank = np.abs(xx), np.arange(len(xx))

        def nearest(width, ax=ax, rank=rank):   # the grains within ``width`` of the loaded one, at least one
            return rank < max(1, int(np.searchsorted(ax, width + 1e-9, side="right")))

        out[i] = _iterated_width(g, xx, nearest(i / 2 + 1), lambda mean, sd, f=nearest: f(clip * sd),
                                 zero_allowed=True, max_iter=max_iter)
    return out


def _iterated_width(g, xx, window, next_window, zero_allowed: bool, max_iter: int) -> float:
    """The standard deviation of ``g`` over ``xx`` in ``window`` (a boolean mask), with the window
    moved to ``next_window(mean, sd)`` until it stays put; the mean over a cycle if it cycles,
    over the last two at ``max_iter``.  NaN where the window holds no positive load or its
    variance is negative (or zero, unless ``zero_allowed``)."""
    seen: list = []
    widths: list = []
    for _ in range(max_iter):
        key = window.tobytes()
        if key in seen:
            return float(np.mean(widths[seen.index(key):]))
        w, v = g[window], xx[window]
        total = w.sum()
        if not total > 0:
            return np.nan
        mean = np.sum(v * w) / total
        var = np.sum((v - mean) ** 2 * w) / total
        if not (var >= 0 if zero_allowed else var > 0):
            return np.nan
        seen.append(key)
        widths.append(np.sqrt(var))
        window = next_window(mean, np.sqrt(var))
    return float(np.mean(widths[-2:]))

def clipped_half_width(G, x, clip: float = CLIP, max_iter: int = 100):
    """Width of every layer's response on the half-line ``x > 0`` alone, clipped about its own centre; shape (L,).

    The paper's Fig. 5 measures ``mu = 0.3`` on ``x > x0`` only, the width
    of one lattice-line peak rather than the peaks' separation.  Here: the
    standard deviation of ``G`` over the grains with ``x > 0`` and ``|x -
    m| <= clip * dx``, ``m`` the centre of ``G`` over that window, iterated
    from ``0 < x <= z`` (twice the lattice-line cone) as in :func:`clipped_width`
    (no clamping; NaN where the window holds no positive load, and where it
    cycles the mean width over the cycle).

    Parameters
    ----------
    G, x : ndarray, shape (L, M)
    clip : float
    max_iter : int

    Returns
    -------
    ndarray, shape (L,)
        NaN for the loaded layer (no grain with ``x > 0`` carries its load).
    """
    G = np.asarray(G, dtype=float)
    out = np.full(G.shape[0], np.nan)
    for i in range(G.shape[0]):
        g, xx = _with_seam(*_grains(G[i], x[i]), G.shape[1])
        right = xx > 0
        g, xx = g[right], xx[right]
        # From twice the cone: the whole of a peak on the line, whatever its width.
        out[i] = _iterated_width(g, xx, xx <= i + 1 + 1e-9,
                                 lambda mean, sd, xx=xx: np.abs(xx - mean) <= clip * sd + 1e-9,
                                 zero_allowed=False, max_iter=max_iter)
    return out


def lattice_line_response(x):
    """The response when the overload runs only down the two lattice lines, shape (L, M).

    ``G = 1`` on the loaded grain, then ``1/2`` at ``x = +-(z - 1)/2``: the exact
    answer at ``mu = 0`` (rectangular) and at the hexagonal interior point
    (docs/model.md).  ``x`` is the grains' positions, shape (L, M).
    """
    x = np.asarray(x)
    G = np.zeros(x.shape)
    for i in range(x.shape[0]):
        line = np.isclose(np.abs(x[i]), i / 2)
        G[i][line] = 1.0 if i == 0 else 0.5
    return G
