"""Recording ``W`` once per sweep: a Welford accumulator and a thinned trace (numba).

References
----------
Welford, B. P. (1962).  Note on a method for calculating corrected sums of
squares and products.  Technometrics 4, 419.
"""

from typing import NamedTuple

import numpy as np
from numba import njit


class Recorder(NamedTuple):
    """Where a block of sweeps records ``W = R x + w0`` (one Welford batch, one trace).

    ``x`` is the point ``t`` (``R`` = rows of ``C``) or, with ``from_slack``,
    the slack vector ``s = A t + b``: most packings' ``W`` is a short
    combination of the forces just above, which the slacks hold, so ``R``
    then has a few nonzeros per row instead of a light cone's.

    Attributes
    ----------
    c_indptr, c_indices, c_data : ndarray
        ``R`` in CSR form, ``n_obs`` rows.
    w0 : ndarray, shape (n_obs,)
        An empty ``w0`` records nothing (burn-in).
    count : ndarray, shape (1,)
        The batch's count, a view so that it is updated in place.
    mean, m2 : ndarray, shape (n_obs,)
        The batch's running mean and sum of squared deviations.
    work : ndarray, shape (n_obs,)
        Scratch for the current ``W``.
    trace : ndarray, shape (max_draws, n_obs)
    thin : int
        Sweeps between stored trace rows.
    k0 : int
        Recorded-sweep index of the block's first sweep.
    from_slack : bool
        ``R`` acts on the slacks, not on ``t``.
    """

    c_indptr: np.ndarray
    c_indices: np.ndarray
    c_data: np.ndarray
    w0: np.ndarray
    count: np.ndarray  # type: ignore[assignment]  # a field named like tuple.count (numba reads it by name)
    mean: np.ndarray
    m2: np.ndarray
    work: np.ndarray
    trace: np.ndarray
    thin: int
    k0: int
    from_slack: bool


def idle_recorder() -> Recorder:
    """A recorder that records nothing (``w0`` is empty): for burn-in."""
    return Recorder(np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(1),
                    np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 0)), 1, 0, False)


@njit(cache=True, nogil=True, inline="always")
def record_welford(x, rec, k):
    """Add ``W = R x + w0`` to the recorder's Welford batch, and to its trace.

    Parameters
    ----------
    x : ndarray
        The point ``t``, shape (d,), or the slacks, shape (m,) (``rec.from_slack``).
    rec : Recorder
    k : int
        The chain's recorded-sweep index; when ``(k + 1) % thin == 0`` the
        values also go to row ``(k + 1) // thin - 1`` of ``rec.trace``.
    """
    n = rec.count[0] + 1.0
    rec.count[0] = n
    mean, m2, work = rec.mean, rec.m2, rec.work
    for r in range(rec.w0.shape[0]):
        v = rec.w0[r]
        for p in range(rec.c_indptr[r], rec.c_indptr[r + 1]):
            v += rec.c_data[p] * x[rec.c_indices[p]]
        work[r] = v
        delta = v - mean[r]
        mean[r] += delta / n
        m2[r] += delta * (v - mean[r])
    if (k + 1) % rec.thin == 0:
        row = (k + 1) // rec.thin - 1
        for r in range(rec.w0.shape[0]):
            rec.trace[row, r] = work[r]
