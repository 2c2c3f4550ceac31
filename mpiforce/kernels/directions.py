"""Hit-and-run chords along a few fixed directions (numba): the slow-direction move.

After each coordinate sweep a chain may also move along each of ``K``
directions ``u_k`` learned in burn-in and then frozen
(:mod:`mpiforce.chains.directions`): a hit-and-run step restricted to the
line ``t + lam u_k``, uniform on its chord, or (with probability ``q``)
reflected through the chord's midpoint.  For a fixed direction both keep
the uniform measure, as a coordinate step does (a coordinate is just one
more fixed direction).  ``A u_k`` is dense, so a chord costs ``O(m + d)``.

References
----------
Smith, R. L. (1984).  Efficient Monte Carlo procedures for generating points
uniformly distributed over bounded regions.  Operations Research 32, 1296.
"""

import numpy as np
from numba import njit

from .linalg import chord, chord_step


@njit(cache=True, nogil=True, inline="always")
def direction_chords(t, slack, U, AU, uniforms, q):
    """One chord along each row of ``U``, in order; returns the number of degenerate chords.

    Parameters
    ----------
    t : ndarray, shape (d,)
    slack : ndarray, shape (m,)
        ``A t + b``, updated in place.
    U : ndarray, shape (K, d)
        The directions.
    AU : ndarray, shape (K, m)
        ``A u_k`` of each direction.
    uniforms : ndarray, shape (K,)
        One ``U(0, 1)`` per chord: ``u < q`` reflects, otherwise the point is
        ``lo + ((u - q) / (1 - q)) (hi - lo)``.
    q : float
        Probability of a reflection.
    """
    degenerate = 0
    for k in range(U.shape[0]):
        lo, hi = chord(slack, AU[k])
        if not hi > lo:
            degenerate += 1
            continue
        lam = chord_step(lo, hi, uniforms[k], q)
        for i in range(t.shape[0]):
            t[i] += lam * U[k, i]
        for r in range(slack.shape[0]):
            slack[r] += lam * AU[k, r]
    return degenerate


@njit(cache=True, nogil=True, inline="always")
def sparse_chords(t, slack, t_ptr, t_idx, t_val, a_ptr, a_idx, a_val, a_neg_inv, uniforms, q):
    """One chord along each of ``n`` sparse fixed directions, in order; returns the number of degenerate chords.

    The same move as :func:`direction_chords` for directions with a few nonzeros: direction ``k`` is
    column ``k`` of ``V`` (CSC ``t_ptr, t_idx, t_val``, shape (d, n)), and ``A V`` its rows of ``A``
    (CSC ``a_ptr, a_idx, a_val``, shape (m, n)), so a chord costs O(nonzeros), not O(m + d).  The wheel
    moves of both lattices (``sparse_moves`` of :class:`~mpiforce.model.HexagonalPacking` and
    :class:`~mpiforce.model.RectangularPacking`) are such.

    Parameters
    ----------
    t : ndarray, shape (d,)
    slack : ndarray, shape (m,)
        ``A t + b``, updated in place.
    t_ptr, t_idx, t_val : ndarray
        The directions ``V`` in CSC form.
    a_ptr, a_idx, a_val : ndarray
        ``A V`` in CSC form.
    a_neg_inv : ndarray
        ``-1 / a_val`` (a product, not a division, bounds the chord).
    uniforms : ndarray, shape (n,)
        One ``U(0, 1)`` per chord: ``u < q`` reflects, otherwise the point is
        ``lo + ((u - q) / (1 - q)) (hi - lo)``.
    q : float
        Probability of a reflection.
    """
    degenerate = 0
    for k in range(t_ptr.shape[0] - 1):
        lo = -np.inf
        hi = np.inf
        for p in range(a_ptr[k], a_ptr[k + 1]):
            v = slack[a_idx[p]] * a_neg_inv[p]
            if a_neg_inv[p] < 0.0:
                lo = max(lo, v)
            else:
                hi = min(hi, v)
        if not hi > lo:
            degenerate += 1
            continue
        lam = chord_step(lo, hi, uniforms[k], q)
        for p in range(t_ptr[k], t_ptr[k + 1]):
            t[t_idx[p]] += lam * t_val[p]
        for p in range(a_ptr[k], a_ptr[k + 1]):
            slack[a_idx[p]] += lam * a_val[p]
    return degenerate
