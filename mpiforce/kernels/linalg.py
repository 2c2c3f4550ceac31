"""Sparse helpers shared by the kernels (numba, no I/O)."""

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def csc_matvec(indptr, indices, data, u, out):
    """``out = A u`` for ``A`` in CSC form; ``out`` has shape (m,)."""
    out[:] = 0.0
    for k in range(u.shape[0]):
        uk = u[k]
        if uk != 0.0:
            for p in range(indptr[k], indptr[k + 1]):
                out[indices[p]] += data[p] * uk


@njit(cache=True, nogil=True, inline="always")
def chord_step(lo, hi, u, q):
    """The step ``lam`` on the chord ``[lo, hi]`` from one ``U(0, 1)`` ``u``: ``u < q`` reflects through the
    chord's midpoint (``lo + hi``), otherwise ``lo + ((u - q) / (1 - q)) (hi - lo)``, uniform on the chord."""
    if u < q:
        return lo + hi
    return lo + ((u - q) / (1.0 - q)) * (hi - lo)


@njit(cache=True, nogil=True)
def chord(slack, Au):
    """Limits ``(lo, hi)`` of ``lam`` with ``slack + lam * Au >= 0``.

    Rows with ``Au == 0`` do not bound the chord.  A bounded polytope gives
    finite limits for every nonzero direction.
    """
    lo = -np.inf
    hi = np.inf
    for r in range(slack.shape[0]):
        a = Au[r]
        if a > 0.0:
            v = -slack[r] / a
            if v > lo:
                lo = v
        elif a < 0.0:
            v = -slack[r] / a
            if v < hi:
                hi = v
    return lo, hi


@njit(cache=True, nogil=True)
def refresh_slack(t, slack, indptr, indices, data, b, absdata):
    """Recompute ``slack = A t + b`` from scratch, in place.

    Parameters
    ----------
    t : ndarray, shape (d,)
    slack : ndarray, shape (m,)
        The incrementally updated slacks; overwritten with the exact ones.
    indptr, indices, data : CSC parts of ``A``
    b : ndarray, shape (m,)
    absdata : ndarray
        ``abs(data)``, for the scale ``|b| + |A| |t|`` of each row.

    Returns
    -------
    drift : float
        ``max_r |old_r - new_r| / scale_r``, the relative drift that the
        incremental updates had accumulated.
    violation : float
        ``max_r -new_r / scale_r``: positive if the point is outside.
    """
    m = slack.shape[0]
    exact = b.copy()
    scale = np.abs(b)
    for k in range(t.shape[0]):
        tk = t[k]
        atk = abs(tk)
        for p in range(indptr[k], indptr[k + 1]):
            r = indices[p]
            exact[r] += data[p] * tk
            scale[r] += absdata[p] * atk
    drift = 0.0
    violation = -np.inf
    for r in range(m):
        sc = scale[r] if scale[r] > 0.0 else 1.0
        dr = abs(slack[r] - exact[r]) / sc
        if dr > drift:
            drift = dr
        v = -exact[r] / sc
        if v > violation:
            violation = v
        slack[r] = exact[r]
    return drift, violation
