"""The ball walk (Lovasz and Simonovits 1993; Lovasz and Vempala 2006).

A step proposes a uniform point of the ball of radius ``delta`` around the
current point and moves there if it lies in the polytope; otherwise it stays.
The proposal is symmetric, so the uniform measure is invariant for any fixed
``delta``.  The radius is tuned during burn-in only and then frozen (see
``mpiforce.chains``), so the recorded chain is exactly invariant.

References
----------
Lovasz, L. and Simonovits, M. (1993).  Random walks in a convex body and an
improved volume algorithm.  Random Struct. Algorithms 4, 359.
Vempala, S. (2005).  Geometric random walks: a survey.  MSRI Publications 52.
"""

import numpy as np
from numba import njit

from .linalg import csc_matvec


@njit(cache=True, nogil=True, inline="always")
def ball_walk(t, slack, indptr, indices, data, directions, radial, delta, Av):
    """Run ``len(radial)`` ball-walk proposals in place.

    Parameters
    ----------
    t : ndarray, shape (d,)
    slack : ndarray, shape (m,)
        ``A t + b``, updated in place on acceptance.
    indptr, indices, data : ``A`` in CSC form.
    directions : ndarray, shape (n, d)
        Standard normal vectors, normalised here to unit length.
    radial : ndarray, shape (n,)
        ``U(0, 1)`` numbers; the step length is ``delta * radial ** (1/d)``.
    delta : float
        Ball radius.
    Av : ndarray, shape (m,)
        Work space.

    Returns
    -------
    int
        Number of accepted proposals.
    """
    d = t.shape[0]
    m = slack.shape[0]
    accepted = 0
    for s in range(radial.shape[0]):
        u = directions[s]
        norm = 0.0
        for k in range(d):
            norm += u[k] * u[k]
        if norm == 0.0:
            continue
        step = delta * radial[s] ** (1.0 / d) / np.sqrt(norm)
        csc_matvec(indptr, indices, data, u, Av)
        inside = True
        for r in range(m):
            if slack[r] + step * Av[r] < 0.0:
                inside = False
                break
        if inside:
            accepted += 1
            for k in range(d):
                t[k] += step * u[k]
            for r in range(m):
                slack[r] += step * Av[r]
    return accepted
