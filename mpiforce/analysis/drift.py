"""The drift guard: a run whose recorded ``W`` is still moving away from its start, whatever R-hat says.

The first and last thirds of the recorded traces are compared grain by
grain (:func:`drift_z`); a difference of more than
:data:`~mpiforce.analysis.criteria.DRIFT_LIMIT` standard errors at some
grain is warned about (:func:`drift_warnings`).  Each chain's move is
counted from its own start towards the ensemble, so chains from a common
start that drift together while agreeing with each other are caught, and so
are chains from dispersed starts that are still coming in from different
sides.  The limit and the batches are the criteria's
(:mod:`~mpiforce.analysis.criteria`, the one owner of the thresholds).

Dependency rule: numpy and :mod:`~mpiforce.analysis.criteria`; inputs are plain arrays.
"""

from __future__ import annotations

import numpy as np

from .criteria import DRIFT_BATCHES, DRIFT_LIMIT, DRIFT_MIN_DRAWS


def drift_z(traces, n_batches: int = DRIFT_BATCHES, signs=None):
    """How far the last third of the traces has moved from the first third, in standard errors.

    For every observable, ``D`` is the mean over chains of (mean of the last
    third of the chain's draws minus mean of its first third), each chain's
    difference multiplied by its ``signs`` where they are given.  Each third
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
    signs : ndarray, shape (chain, n_obs), optional
        +1 or -1 (0: leave the chain out of ``D``) for each chain and
        observable: the direction in which a move counts as positive.
        Chains from different starts move in different directions while they
        forget them; signed by their own start, their moves add up instead of
        cancelling (:func:`drift_warnings`).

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
    diff = last.mean(axis=1) - first.mean(axis=1)
    if signs is not None:
        diff = diff * np.broadcast_to(np.asarray(signs, dtype=float), diff.shape)
    D = diff.mean(axis=0)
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
    starts (the burn-in or the run is too short).  With ``start`` given,
    each chain's move is signed by the way from its own start to the
    ensemble's mean (the mean of all the traces), positive away from its
    start: chains that start apart and come in from different sides then
    add up instead of cancelling, and a common start gives the unsigned
    test (the same sign for every chain).  The limit is a
    many-grain one: with ``C * 2 * (DRIFT_BATCHES - 1)`` = 56 degrees of
    freedom (4 chains), a chance excursion beyond 5 has a probability of
    about 1e-5 per grain.

    Parameters
    ----------
    name : str
        ``"loaded"`` or ``"reference"``.
    traces : ndarray, shape (chain, draw, n_obs)
    start : ndarray, shape (n_obs,) or (chain, n_obs), optional
        The observables at the chains' starting points (one row a chain,
        or one row for a common start): the moves are signed by them, and
        the warning says how many of the moving grains move away from them.
    labels : list of str, optional
        A name for each observable, for the worst one.
    """
    traces = np.asarray(traces, dtype=float)
    signs = None
    if traces.ndim != 3 or traces.shape[1] < max(DRIFT_MIN_DRAWS, 6 * DRIFT_BATCHES):  # as drift_z: too short
        return []
    if start is not None:
        start = np.broadcast_to(np.asarray(start, dtype=float), (traces.shape[0], traces.shape[2]))
        signs = np.sign(traces.mean(axis=(0, 1)) - start)  # from each chain's start towards the ensemble
    z, D = drift_z(traces, signs=signs)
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
        away = moving & (z > 0)
        line += f", {int(away.sum())} of those moving away from the chains' starts (each chain from its own)"
    return [line + ": the chains have not forgotten their start; burn in and run longer, whatever R-hat says"]
