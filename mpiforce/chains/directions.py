"""Slow directions learned in burn-in: time-lagged independent component analysis (tICA).

During the second half of burn-in a chain keeps a thinned trace of its point
``t`` (the *pilot*).  At the end of burn-in the generalized eigenvectors ``v``
of the symmetrised lagged covariance ``C(lag)`` against ``C(0)`` with the
largest eigenvalues span the slowest linear modes of the chain (Molgedey and
Schuster 1994; Perez-Hernandez et al. 2013); the chain then moves along
``u = C(0) v`` (normalised), after every coordinate sweep, with the
directions frozen for the rest of the run, so every recorded sweep keeps the
uniform measure.  Moving along ``v`` itself was measured to be worse
(studies/results/overrelaxation.md, item 5).  The linear algebra runs on one BLAS thread, so the
directions, and hence the results, do not depend on the machine's load or
on the number of ranks.

References
----------
Molgedey, L. and Schuster, H. G. (1994).  Separation of a mixture of
independent signals using time delayed correlations.  Phys. Rev. Lett. 72, 3634.
Perez-Hernandez, G., Paul, F., Giorgino, T., De Fabritiis, G. and Noe, F.
(2013).  Identification of slow molecular order parameters for Markov model
construction.  J. Chem. Phys. 139, 015102.
"""

from __future__ import annotations

import numpy as np

# Fewer pilot draws than this give no directions (the covariances would be noise).
MIN_PILOT_DRAWS = 64
# A direction is kept only if the pilot spans at least this many of its implied timescales.
MIN_PILOT_TIMESCALES = 20.0


def slow_directions(pilot, lag: int, n_directions: int, min_timescales: float = MIN_PILOT_TIMESCALES):
    """The slowest tICA directions ``u = C(0) v`` of a pilot trace, at most ``n_directions``, that it resolves.

    A direction's eigenvalue ``lam`` (the lag-``lag`` autocorrelation of its
    projection) gives its implied timescale ``-lag / ln(lam)`` in pilot
    draws (Perez-Hernandez et al. 2013).  A pilot shorter than
    ``min_timescales`` of them has seen too few independent values of the
    mode to estimate its covariance: such directions are noise (their
    eigenvalues come out at or above 1 from a pilot of a few timescales) and
    cost a dense chord per sweep for nothing, so they are dropped
    (studies/results/speed_burn_in_rectangular_L10.md).

    Parameters
    ----------
    pilot : ndarray, shape (n, d)
        Successive (thinned) points of one chain.
    lag : int
        Lag in pilot draws, ``1 <= lag < n / 2``.
    n_directions : int
    min_timescales : float
        Implied timescales the pilot must span for a direction to be kept
        (0 keeps every direction, as before this check).

    Returns
    -------
    ndarray, shape (K, d)
        Unit directions, slowest first; ``K = 0`` (shape (0, d)) when the
        pilot is too short (fewer than :data:`MIN_PILOT_DRAWS` draws, or
        fewer than ``min_timescales`` implied timescales of every direction)
        or ``n_directions`` is 0.
    """
    import scipy.linalg as sla
    from threadpoolctl import threadpool_limits
    pilot = np.asarray(pilot, dtype=float)
    n, d = pilot.shape
    K = min(int(n_directions), d - 1)
    if K <= 0 or n < MIN_PILOT_DRAWS:
        return np.zeros((0, d))
    lag = int(min(max(1, lag), n // 2))
    with threadpool_limits(limits=1):
        X = pilot - pilot.mean(axis=0)
        C0 = X.T @ X / n
        Cl = X[:-lag].T @ X[lag:] / (n - lag)
        Cl = 0.5 * (Cl + Cl.T)
        reg = 1e-10 * max(float(np.trace(C0)) / d, 1e-300)
        lam, V = sla.eigh(Cl, C0 + reg * np.eye(d), subset_by_index=[d - K, d - 1])
        lam, V = lam[::-1], V[:, ::-1]
        U = (C0 @ V).T
    resolved = (lam > 0) & (lam < 1)
    timescale = np.full(K, np.inf)
    timescale[resolved] = -lag / np.log(lam[resolved])
    norms = np.linalg.norm(U, axis=1)
    covered = n >= min_timescales * timescale if min_timescales > 0 else np.ones(K, dtype=bool)
    keep = (norms > 0) & covered
    return np.ascontiguousarray(U[keep] / norms[keep, None])

