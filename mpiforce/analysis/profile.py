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
- width slope: least-squares slope of the clipped width
  (:func:`~mpiforce.analysis.response.clipped_width`, or one peak's
  :func:`~mpiforce.analysis.response.clipped_half_width`) over the lower
  half of the packing (``z > L/2``).

That ``z*`` depends on precision: the margin is a multiple of the errors, so
an off-centre peak of a fixed height counts as one more depth the smaller the
errors are.  Two definitions that depend on the mean profile only (their
errors from :mod:`~mpiforce.analysis.bootstrap`):

- ``z*_curv`` (:func:`crossover_curvature`): ``c2`` is the curvature at the
  centre, the slope against ``x^2`` of a least-squares line through the
  mirror averages ``Gm(|x|)`` with ``|x| <= window`` (default 2.5: the grains
  at 0, 1, 2 or at 1/2, 3/2, 5/2).  ``c2 > 0``: the centre is a dip between
  two peaks.  ``z*_curv`` is the first depth where ``c2 <= 0``, from the
  depth where the lattice-line peaks ``|x| = (z - 1)/2`` reach the window's
  edge down (``z = 6`` for the default; inside the window a peak would read
  as a maximum at the centre), interpolated linearly between that depth and
  the one above.  For a crossover above ``z = 6`` use ``window = 1.5`` (two
  grains: noisier, from ``z = 4``);
- ``z*_line`` (:func:`crossover_line_centre`): the same for ``Gm`` on the
  lattice line ``|x| = (z - 1)/2`` minus ``Gm`` at the centre.

Both scan from the top, where the dip is deep, so the noise of the flat deep
profile (where ``c2`` is tiny) cannot move them; and both are continuous in
``G``, so a resampled ``G`` moves them a little, not by whole depths.  On a
profile whose peaks leave the lattice lines before they merge, ``z*_line``
comes first.

The paper's own criterion ("the two peaks disappear completely ... only a
broad central peak persists", Ostojic and Panja 2006) is stricter, and it is
:func:`crossover_single_peak`, ``z*_peak``:

- single-peaked at a depth: its mirror average ``Gm(|x|)`` has its maximum at
  the smallest ``|x|`` and does not increase outward, within errors: no
  ``Gm`` stands above the centre's by more than ``n_sigma`` standard errors of
  the difference, and no step ``Gm(next |x|) - Gm(|x|)`` outward is larger
  than ``n_sigma`` of its own standard error (default :data:`SIGNIFICANCE`);
  without errors, exactly;
- ``z*_peak``: the first depth below which every depth is single-peaked (NaN
  if the deepest is not).  A plateau flat within the errors passes, so read
  it beside the hump's contrast;
- hump minus centre (:func:`hump_centre_gap`): the largest ``Gm`` off the
  centre minus ``Gm`` at the centre, wherever the hump is; beside ``line
  minus centre`` (:func:`line_centre_gap`), which looks on the lattice line
  only and so misses humps that have left it.

Like ``z*`` (3 sigma), ``z*_peak`` moves with precision (smaller errors see
smaller humps); its chain-bootstrap error says how much.

Dependency rule: numpy and :mod:`~mpiforce.analysis.response`; inputs are plain arrays.
"""

from __future__ import annotations

import numpy as np

from .response import clipped_half_width, clipped_width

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
    """Least-squares slope of the width over ``z > L/2``, per layer.

    The width is :func:`~mpiforce.analysis.response.clipped_width`, or with
    ``half_line`` :func:`~mpiforce.analysis.response.clipped_half_width` (one
    lattice-line peak, ``x > 0``): robust to far-field noise, never clamped.
    Depths where it is NaN are left out; NaN with fewer than two left.

    Parameters
    ----------
    G, x : ndarray, shape (L, M)
    half_line : bool
    """
    width = clipped_half_width if half_line else clipped_width
    dx = width(np.nan_to_num(G), x)
    z = np.arange(1, len(dx) + 1)
    use = (z > len(dx) / 2) & np.isfinite(dx)
    return float(np.polyfit(z[use], dx[use], 1)[0]) if use.sum() >= 2 else float("nan")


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


CURVATURE_WINDOW = 2.5


def centre_curvature(G, x, window: float = CURVATURE_WINDOW):
    """``c2`` of every depth: slope of ``Gm`` against ``x^2`` over ``|x| <= window``; shape (L,).

    NaN where the window holds fewer than two distinct ``|x|``.
    """
    out = np.full(G.shape[0], np.nan)
    for i in range(G.shape[0]):
        keys, gm = mirror(G, x, i)
        near = keys <= window + 1e-9
        if near.sum() >= 2:
            out[i] = np.polyfit(keys[near] ** 2, gm[near], 1)[0]
    return out


def first_sign_change(values, first: int = 1) -> float:
    """The first depth from ``first`` down where ``values`` turns from ``> 0`` to ``<= 0``, interpolated; (L,) in.

    With ``k`` the first depth ``>= first`` where ``values[k-1] > 0`` and
    ``values[k] <= 0``, the zero of the line through ``(k, values[k-1])`` and
    ``(k + 1, values[k])``.  ``first`` if ``values`` is not positive there; NaN if it never turns.
    """
    v = np.asarray(values, dtype=float)[first - 1:]
    if not v[0] > 0:
        return float(first)
    turns = np.flatnonzero((v[:-1] > 0) & (v[1:] <= 0))
    if not turns.size:
        return np.nan
    k = turns[0]
    return float(first + k + v[k] / (v[k] - v[k + 1]))


def crossover_curvature(G, x, window: float = CURVATURE_WINDOW) -> float:
    """``z*_curv``: the first depth from :func:`curvature_start` down where the centre stops being a dip.

    That is ``c2 <= 0``, interpolated.
    """
    return first_sign_change(centre_curvature(G, x, window), first=curvature_start(window))


def curvature_start(window: float = CURVATURE_WINDOW) -> int:
    """First depth :func:`crossover_curvature` looks at.

    Where the lattice-line peaks ``|x| = (z - 1)/2`` reach the window's edge.
    """
    return max(3, int(np.floor(2 * window + 1e-9)) + 1)


def line_centre_gap(G, x):
    """``Gm`` on the lattice line minus ``Gm`` at the centre at every depth; shape (L,), NaN for ``z < 3``."""
    out = np.full(G.shape[0], np.nan)
    for z in range(3, G.shape[0] + 1):
        out[z - 1] = lattice_line(G, x, z) - centre(G, x, z)
    return out


def crossover_line_centre(G, x) -> float:
    """``z*_line``: the first depth from ``z = 3`` down where the centre carries as much as the lattice line.

    Interpolated.
    """
    return first_sign_change(line_centre_gap(G, x), first=3)


def single_peaked(G, x, G_err=None, n_sigma: float = SIGNIFICANCE):
    """Whether each depth is single-peaked (maximum at the centre, non-increasing outward, within errors); (L,) bool.

    Parameters
    ----------
    G, x : ndarray, shape (L, M)
    G_err : ndarray, shape (L, M), optional
        Standard errors of ``G`` (independent between grains); without them
        the test is exact (no tolerance).
    n_sigma : float
        Tolerance in standard errors of each difference.
    """
    L = G.shape[0]
    out = np.ones(L, bool)
    for i in range(L):
        keys, gm = mirror(G, x, i)
        e = mirror_error(G_err, x, i) if G_err is not None else np.zeros_like(gm)
        above_centre = gm[1:] - gm[0] > n_sigma * np.hypot(e[1:], e[0])
        rises = np.diff(gm) > n_sigma * np.hypot(e[1:], e[:-1])
        out[i] = not (above_centre.any() or rises.any())
    return out


def crossover_single_peak(G, x, G_err=None, n_sigma: float = SIGNIFICANCE) -> float:
    """``z*_peak``: the first depth below which every depth is :func:`single_peaked` (NaN if the deepest is not)."""
    ok = single_peaked(G, x, G_err, n_sigma)
    if not ok[-1]:
        return np.nan
    bad = np.flatnonzero(~ok)
    return float(bad[-1] + 2) if bad.size else 1.0


def hump_centre_gap(G, x):
    """The largest ``Gm`` off the centre minus ``Gm`` at the centre, at every depth.

    Shape (L,), NaN with one ``|x|``.
    """
    out = np.full(G.shape[0], np.nan)
    for i in range(G.shape[0]):
        _, gm = mirror(G, x, i)
        if gm.size > 1:
            out[i] = np.max(gm[1:]) - gm[0]
    return out


def hump_position(G, x):
    """The ``|x|`` of the largest ``Gm`` off the centre at every depth; shape (L,), NaN with one ``|x|``."""
    out = np.full(G.shape[0], np.nan)
    for i in range(G.shape[0]):
        keys, gm = mirror(G, x, i)
        if gm.size > 1:
            out[i] = keys[1 + int(np.argmax(gm[1:]))]
    return out
