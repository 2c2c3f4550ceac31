"""Features of a response profile ``G(x, z)``: mirror averages, peaks, the crossover depth, the width's slope.

Definitions (also in the paper analysis' README):

- mirror average: ``Gm(|x|) = (G(x) + G(-x)) / 2``;
- peak of a depth: the ``|x|`` where ``Gm`` is largest, and that height;
- double-peaked at a depth: the peak is not at the smallest ``|x|`` of that
  depth (0 in layers with a grain on the axis, 1/2 in the others) and, when
  errors are given, it stands above that central value by more than
  :data:`SIGNIFICANCE` standard errors of the difference, so that noise on a
  flat deep profile does not count as two peaks;
- crossover depth ``z*``: the first depth below which every depth is
  single-peaked (NaN if the deepest depth is still double-peaked);
- ``dx(z)`` slope: least-squares slope of ``dx`` over the lower half of the
  packing (``z > L/2``).

Dependency rule: numpy and :mod:`~mpiforce.analysis.response`; inputs are plain arrays.
"""

from __future__ import annotations

import numpy as np

from .response import broadening

SIGNIFICANCE = 3.0  # 3, not 2: a depth offers ~L/2 places for a chance maximum


def _distance(x, i):
    """``|x|`` of layer ``i``'s slots, rounded so that mirror images match (NaN where no grain is)."""
    return np.round(np.abs(np.asarray(x[i], dtype=float)), 6)


def mirror(G, x, i):
    """``(|x| values, mirror-averaged G)`` of layer ``i``; shapes (K,), (K,)."""
    ax = _distance(x, i)
    keys = np.unique(ax[np.isfinite(ax)])
    return keys, np.array([G[i][ax == k].mean() for k in keys])


def mirror_error(G_err, x, i):
    """Standard error of each mirror average of layer ``i`` (independent errors assumed); shape (K,)."""
    ax = _distance(x, i)
    keys = np.unique(ax[np.isfinite(ax)])
    return np.array([np.sqrt((G_err[i][ax == k] ** 2).sum()) / (ax == k).sum() for k in keys])


def peaks(G, x, G_err=None):
    """Peak ``|x|``, peak height and double-peaked flag at every depth; arrays of shape (L,).

    Without ``G_err`` any off-centre maximum counts as double-peaked; with it,
    only one more than :data:`SIGNIFICANCE` standard errors above the centre.
    """
    L = G.shape[0]
    pos, height, double = np.zeros(L), np.zeros(L), np.zeros(L)
    for i in range(L):
        keys, gm = mirror(G, x, i)
        k = int(np.argmax(gm))
        margin = 0.0
        if G_err is not None:
            e = mirror_error(G_err, x, i)
            margin = SIGNIFICANCE * np.hypot(e[k], e[0])
        pos[i], height[i], double[i] = keys[k], gm[k], float(k > 0 and gm[k] - gm[0] > margin)
    return pos, height, double


def crossover(G, x, G_err=None) -> float:
    """``z*``: the first depth below which every depth is single-peaked (NaN if the deepest is not)."""
    _, _, double = peaks(G, x, G_err)
    if double[-1]:
        return np.nan
    last_double = np.flatnonzero(double > 0)
    return float(last_double[-1] + 2) if last_double.size else 1.0


def dx_slope(G, x, half_line=False) -> float:
    """Least-squares slope of ``dx(z)`` over ``z > L/2``."""
    dx = broadening(np.nan_to_num(G), x, half_line=half_line)
    z = np.arange(1, len(dx) + 1)
    deep = z > len(dx) / 2
    return float(np.polyfit(z[deep], dx[deep], 1)[0])


def crossing(ratio) -> float:
    """First depth ``z >= 2`` with ``ratio < 1`` (NaN if none); ``ratio`` has shape (L,)."""
    below = np.nonzero(np.asarray(ratio)[1:] < 1.0)[0]
    return float(below[0] + 2) if len(below) else np.nan


def lattice_line(values, x, z) -> float:
    """Mirror average of ``values[z - 1]`` over the grains at ``x = +-(z-1)/2``."""
    i = z - 1
    pick = np.isclose(np.abs(x[i]), (z - 1) / 2)
    return float(values[i][pick].mean())


def centre(values, x, z) -> float:
    """Mean of ``values[z - 1]`` over the grain(s) nearest ``x = 0``."""
    ax = np.abs(x[z - 1])
    return float(values[z - 1][ax == np.nanmin(ax)].mean())
