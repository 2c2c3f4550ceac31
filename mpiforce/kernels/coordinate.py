"""Coordinate hit-and-run on a sparse H-polytope.

A step picks one coordinate ``k`` and moves ``t_k`` to a uniform point of the
chord ``{t + lam e_k}`` inside the polytope.  Only the nonzeros of column
``k`` of ``A`` bound the chord and change the slacks, so a step costs
O(nnz of the column), not O(m): the light cone of one parameter.

References
----------
Smith, R. L. (1984).  Efficient Monte Carlo procedures for generating points
uniformly distributed over bounded regions.  Operations Research 32, 1296.
Kaufman, D. E. and Smith, R. L. (1998).  Direction choice for accelerated
convergence in hit-and-run sampling.  Operations Research 46, 84.
"""

import numpy as np
from numba import njit



@njit(cache=True, nogil=True, inline="always")
def _move(t, slack, indptr, indices, data, k, lo, hi, u):
    """Move ``t_k`` to ``lo + u (hi - lo)`` and update column ``k``'s slacks; 1 if the chord is empty."""
    if not hi > lo:
        return 1
    lam = lo + u * (hi - lo)
    t[k] += lam
    for p in range(indptr[k], indptr[k + 1]):
        slack[indices[p]] += lam * data[p]
    return 0


@njit(cache=True, nogil=True)
def coordinate_hit_and_run(t, slack, indptr, indices, data, coords, uniforms):
    """Run ``len(coords)`` coordinate hit-and-run steps in place (the reference kernel).

    The chains use :func:`coordinate_hit_and_run_split`, the same moves on a
    column-split ``A``; this plain form is what the tests check it against.

    Parameters
    ----------
    t : ndarray, shape (d,)
        Current point, updated in place.
    slack : ndarray, shape (m,)
        ``A t + b``, updated in place.
    indptr, indices, data : ndarrays
        ``A`` in CSC form.
    coords : int64 ndarray, shape (n,)
        Coordinate of each step.
    uniforms : ndarray, shape (n,)
        ``U(0, 1)`` number of each step: the new point is
        ``lo + u (hi - lo)`` on the chord ``[lo, hi]``.

    Returns
    -------
    int
        Number of degenerate steps (a chord of zero or negative length, from
        rounding at a face); the point stays put on those.
    """
    degenerate = 0
    for s in range(coords.shape[0]):
        k = coords[s]
        lo = -np.inf
        hi = np.inf
        for p in range(indptr[k], indptr[k + 1]):
            a = data[p]
            v = -slack[indices[p]] / a
            if a > 0.0:
                if v > lo:
                    lo = v
            elif v < hi:
                hi = v
        degenerate += _move(t, slack, indptr, indices, data, k, lo, hi, uniforms[s])
    return degenerate


@njit(cache=True, nogil=True)
def coordinate_hit_and_run_split(t, slack, indptr, split, indices, data, neg_inv, coords, uniforms):
    """The same moves as :func:`coordinate_hit_and_run`, faster, on a column-split ``A``.

    Each column's entries are stored positives first: ``indptr[k] <=
    split[k] <= indptr[k+1]``.  ``neg_inv = -1 / data``.  The chord limits
    are then two branch-free max/min loops with a multiplication in place
    of a division.  The limits differ from the divided ones by at most an
    ulp, well inside the stated 1e-12 tolerance.

    Returns
    -------
    int
        Number of degenerate steps.
    """
    degenerate = 0
    for s in range(coords.shape[0]):
        k = coords[s]
        lo = -np.inf
        hi = np.inf
        for p in range(indptr[k], split[k]):
            v = slack[indices[p]] * neg_inv[p]
            lo = max(lo, v)
        for p in range(split[k], indptr[k + 1]):
            v = slack[indices[p]] * neg_inv[p]
            hi = min(hi, v)
        degenerate += _move(t, slack, indptr, indices, data, k, lo, hi, uniforms[s])
    return degenerate
