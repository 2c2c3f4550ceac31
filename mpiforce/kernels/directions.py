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

from numba import njit

from .linalg import chord


@njit(cache=True, nogil=True)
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
        u = uniforms[k]
        if u < q:
            lam = lo + hi
        else:
            lam = lo + ((u - q) / (1.0 - q)) * (hi - lo)
        for i in range(t.shape[0]):
            t[i] += lam * U[k, i]
        for r in range(slack.shape[0]):
            slack[r] += lam * AU[k, r]
    return degenerate
