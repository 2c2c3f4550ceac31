"""Coordinate hit-and-run on a sparse H-polytope, with optional overrelaxation.

A step picks one coordinate ``k`` and moves ``t_k`` on the chord ``{t + lam
e_k}`` inside the polytope: to a uniform point of it, or (with probability
``q``, overrelaxation) to the current point's mirror image through the
chord's midpoint, ``lam = lo + hi``.  Both moves leave the uniform measure
on the chord invariant (the reflection is a measure-preserving bijection of
the chord, its own inverse), hence on the polytope; the uniform steps keep
the chain ergodic for any ``q < 1``.  Only the nonzeros of column ``k`` of
``A`` bound the chord and change the slacks, so a step costs O(nnz of the
column), not O(m): the light cone of one parameter.

One uniform ``u`` decides and places a step: ``u < q`` reflects, otherwise
the point is ``lo + ((u - q) / (1 - q)) (hi - lo)``, uniform on the chord.
At ``q = 0`` this is exactly the plain move.

References
----------
Smith, R. L. (1984).  Efficient Monte Carlo procedures for generating points
uniformly distributed over bounded regions.  Operations Research 32, 1296.
Kaufman, D. E. and Smith, R. L. (1998).  Direction choice for accelerated
convergence in hit-and-run sampling.  Operations Research 46, 84.
Adler, S. L. (1981).  Over-relaxation method for the Monte Carlo evaluation
of the partition function for multiquadratic actions.  Phys. Rev. D 23, 2901.
Neal, R. M. (1998).  Suppressing random walks in Markov chain Monte Carlo
using ordered overrelaxation.  In Learning in Graphical Models, 205.
"""

import numpy as np
from numba import njit

from .linalg import chord_step


@njit(cache=True, nogil=True, inline="always")
def _move(t, slack, indptr, indices, data, k, lo, hi, u, q):
    """Move ``t_k`` on the chord ``[lo, hi]`` (reflect if ``u < q``) and update column ``k``'s slacks.

    Returns 1 if the chord is empty (the point stays), else 0.
    """
    if not hi > lo:
        return 1
    lam = chord_step(lo, hi, u, q)
    t[k] += lam
    for p in range(indptr[k], indptr[k + 1]):
        slack[indices[p]] += lam * data[p]
    return 0


@njit(cache=True, nogil=True)
def coordinate_hit_and_run(t, slack, indptr, indices, data, coords, uniforms, q=0.0):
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
        ``U(0, 1)`` number of each step: with ``q = 0`` the new point is
        ``lo + u (hi - lo)`` on the chord ``[lo, hi]``.
    q : float
        Probability of an overrelaxed (reflected) step, ``0 <= q < 1``.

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
        degenerate += _move(t, slack, indptr, indices, data, k, lo, hi, uniforms[s], q)
    return degenerate


@njit(cache=True, nogil=True, inline="always")
def coordinate_hit_and_run_split(t, slack, indptr, split, indices, data, neg_inv, coords, uniforms, q=0.0):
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
        # _move, written out: LLVM compiles this loop up to 1.35x faster than with the call inlined
        # (studies/results/bench_chord_reduction.md); the moves are the same, bit for bit.
        if not hi > lo:
            degenerate += 1
            continue
        lam = chord_step(lo, hi, uniforms[s], q)
        t[k] += lam
        for p in range(indptr[k], indptr[k + 1]):
            slack[indices[p]] += lam * data[p]
    return degenerate
