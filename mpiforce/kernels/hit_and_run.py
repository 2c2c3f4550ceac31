"""Random-direction hit-and-run (Smith 1984).

A step draws a direction uniformly on the sphere and moves to a uniform point
of the chord through the current point.  A step costs O(nnz(A)): the
direction's image ``A u`` touches every row.

References
----------
Smith, R. L. (1984).  Efficient Monte Carlo procedures for generating points
uniformly distributed over bounded regions.  Operations Research 32, 1296.
Lovasz, L. and Vempala, S. (2006).  Hit-and-run from a corner.  SIAM J.
Comput. 35, 985.
"""

from numba import njit

from .linalg import chord, csc_matvec


@njit(cache=True, nogil=True, inline="always")
def hit_and_run(t, slack, indptr, indices, data, directions, uniforms, Au):
    """Run ``len(uniforms)`` hit-and-run steps in place.

    Parameters
    ----------
    t : ndarray, shape (d,)
    slack : ndarray, shape (m,)
        ``A t + b``, updated in place.
    indptr, indices, data : ``A`` in CSC form.
    directions : ndarray, shape (n, d)
        Standard normal vectors; their length does not matter, since the
        point is uniform on the chord whatever the scale of the direction.
    uniforms : ndarray, shape (n,)
    Au : ndarray, shape (m,)
        Work space.

    Returns
    -------
    int
        Number of degenerate steps (zero-length chord); the point stays.
    """
    degenerate = 0
    for s in range(uniforms.shape[0]):
        u = directions[s]
        csc_matvec(indptr, indices, data, u, Au)
        lo, hi = chord(slack, Au)
        if not hi > lo:
            degenerate += 1
            continue
        lam = lo + uniforms[s] * (hi - lo)
        for k in range(t.shape[0]):
            t[k] += lam * u[k]
        for r in range(slack.shape[0]):
            slack[r] += lam * Au[r]
    return degenerate
