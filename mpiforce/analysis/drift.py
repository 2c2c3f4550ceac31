"""The drift guard: a run still moving away from its start, whatever R-hat says.

All chains start at the same point, so they can drift together while
agreeing with each other; :func:`drift_z` compares the first and the last
third of the recorded traces, and :func:`drift_warnings` warns beyond
:data:`~mpiforce.analysis.criteria.DRIFT_LIMIT` (the criteria own the
thresholds).

Dependency rule: numpy and :mod:`~mpiforce.analysis.criteria`; inputs are plain arrays.
"""

from __future__ import annotations

import numpy as np

from .criteria import DRIFT_BATCHES, DRIFT_LIMIT, DRIFT_MIN_DRAWS


def drift_z(traces, n_batches: int = DRIFT_BATCHES):
    """How far the last third of the traces has moved from the first third, in standard errors.

    For every observable, ``D`` is the mean over chains of (mean of the last
    third of the chain's draws minus mean of its first third).  Each third
    of each chain is cut into ``n_batches`` batches; the variance of a
    batch mean, pooled over chains and both thirds (``C * 2 * (n_batches
    - 1)`` degrees of freedom), gives ``var(D) = 2 s^2 / (n_batches C)``.
    Batches shorter than the correlation time make the errors too small
    and ``z`` too large: a run that short is not converged either.

    Parameters
    ----------
    traces : ndarray, shape (chain, draw, n_obs)
        Evenly thinned draws of the recorded sweeps, in order.
    n_batches : int

    Returns
    -------
    z : ndarray, shape (n_obs,) or None
        ``D / sqrt(var(D))``; NaN for an observable that does not vary;
        None with fewer than :data:`DRIFT_MIN_DRAWS` draws a chain.
    D : ndarray, shape (n_obs,) or None
    """
    traces = np.asarray(traces, dtype=float)
    C, N, n_obs = traces.shape
    if N < max(DRIFT_MIN_DRAWS, 6 * n_batches):
        return None, None
    n = (N // 3) // n_batches * n_batches
    first = traces[:, :n].reshape(C, n_batches, n // n_batches, n_obs).mean(axis=2)
    last = traces[:, N - n:].reshape(C, n_batches, n // n_batches, n_obs).mean(axis=2)
    D = (last.mean(axis=1) - first.mean(axis=1)).mean(axis=0)
    s2 = (((first - first.mean(axis=1, keepdims=True)) ** 2).sum(axis=(0, 1))
          + ((last - last.mean(axis=1, keepdims=True)) ** 2).sum(axis=(0, 1))) / (C * 2 * (n_batches - 1))
    err = np.sqrt(2 * s2 / (n_batches * C))
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(err > 0, D / err, np.where(D == 0, np.nan, np.inf))
    return z, D


def drift_warnings(name: str, traces, start=None, labels=None) -> list[str]:
    """A warning when an ensemble's recorded ``W`` is still moving, whatever R-hat says.

    Warns when some observable's :func:`drift_z` exceeds :data:`DRIFT_LIMIT`
    in size: between the first and the last third the mean has moved by
    more than its errors allow, so the chains have not yet forgotten their
    common start (the burn-in or the run is too short).  The limit is a
    many-grain one: with ``C * 2 * (DRIFT_BATCHES - 1)`` = 56 degrees of
    freedom (4 chains), a chance excursion beyond 5 has a probability of
    about 1e-5 per grain.

    Parameters
    ----------
    name : str
        ``"loaded"`` or ``"reference"``.
    traces : ndarray, shape (chain, draw, n_obs)
    start : ndarray, shape (n_obs,), optional
        The observables at the chains' starting point: the warning then
        says how many of the moving ones move away from it.
    labels : list of str, optional
        A name for each observable, for the worst one.
    """
    z, D = drift_z(traces)
    if z is None:
        return []
    use = ~np.isnan(z)
    if not use.any():
        return []
    size = np.where(use, np.abs(z), 0.0)
    k = int(np.argmax(size))
    if not size[k] > DRIFT_LIMIT:
        return []
    moving = size > 3.0
    worst = f"{labels[k]}" if labels is not None else f"observable {k}"
    line = (f"{name}: W still moving: the last third of the recorded trace differs from the first by "
            f"{size[k]:.1f} standard errors at {worst} (> {DRIFT_LIMIT:g}; {int(moving.sum())} of "
            f"{int(use.sum())} grains beyond 3)")
    if start is not None:
        traces = np.asarray(traces, dtype=float)
        first = traces[:, :traces.shape[1] // 3].mean(axis=(0, 1))
        away = moving & (np.sign(D) == np.sign(first - np.asarray(start, dtype=float)))
        line += f", {int(away.sum())} of those moving away from the chains' start"
    return [line + ": the chains have not forgotten their start; burn in and run longer, whatever R-hat says"]
