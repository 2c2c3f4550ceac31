"""When a run has converged: the one place that says so.

The stopping rule of a target run, the warnings written into the run file
and the red cells of the report all use these thresholds and functions.

- R-hat (the classic split R-hat from the Welford batches, and arviz's
  rank-normalised one) at most :data:`RHAT_LIMIT` everywhere;
- a target run also needs the smallest bulk ESS (arviz, on the traces) at
  least :data:`TARGET_MIN_ESS`, and every ``G_err`` at depth 2 and below at
  most its target;
- a batch-means ESS below :data:`WARN_MIN_ESS` makes the MCSE itself
  uncertain, and is warned about; so is a bulk ESS (arviz, on the traces)
  below the same number, where the traces cannot confirm convergence;
- the tail R-hat (arviz's folded split R-hat, Vehtari et al. 2021: chains
  that agree in location but not in spread) above :data:`RHAT_LIMIT` is
  warned about on its own, since it names a different failure;
- a run still moving away from its start (:func:`drift_warnings`): the
  first and last thirds of the recorded traces disagree by more than
  :data:`DRIFT_LIMIT` standard errors at some grain, whatever R-hat says.  All chains start at the same point, so they can
  drift together while agreeing with each other.

:func:`ess_too_small` and :func:`rhat_too_large` colour the report's cells
with the same numbers.

Dependency rule: numpy only; inputs are plain arrays.
"""

from __future__ import annotations

import numpy as np

RHAT_LIMIT = 1.01
TARGET_MIN_ESS = 400
WARN_MIN_ESS = 100
DRIFT_LIMIT = 5.0
DRIFT_BATCHES = 8  # batches per third and chain, for the thirds' standard errors
DRIFT_MIN_DRAWS = 6 * DRIFT_BATCHES  # trace draws per chain below which the thirds are too short to compare


def finite_max(values, default=None):
    """Largest finite entry of ``values`` (an array or a list of arrays), or ``default``."""
    arrays = [np.asarray(v, dtype=float) for v in (values if isinstance(values, (list, tuple)) else [values])]
    found = [float(a[np.isfinite(a)].max()) for a in arrays if np.isfinite(a).any()]
    return max(found) if found else default


def finite_min(values, default=None):
    """Smallest finite entry of ``values`` (an array or a list of arrays), or ``default``."""
    arrays = [np.asarray(v, dtype=float) for v in (values if isinstance(values, (list, tuple)) else [values])]
    found = [float(a[np.isfinite(a)].min()) for a in arrays if np.isfinite(a).any()]
    return min(found) if found else default


def rhat_too_large(rhat) -> bool:
    """True where an R-hat (a number, NaN allowed) is above the limit."""
    return bool(np.isfinite(rhat) and rhat > RHAT_LIMIT)


def ess_too_small(ess) -> bool:
    """True where an ESS (a number, NaN allowed) is below :data:`WARN_MIN_ESS`."""
    return bool(np.isfinite(ess) and ess < WARN_MIN_ESS)


def ensemble_warnings(name: str, rhats: list, ess, ess_bulk=None, rhat_tail=None, trace_draws: int = 0) -> list[str]:
    """Warnings for one sampled ensemble.

    Parameters
    ----------
    name : str
        ``"loaded"`` or ``"reference"``.
    rhats : list of ndarray
        Its R-hat arrays (split, and rank-normalised where there is one).
    ess : ndarray
        Its batch-means ESS.
    ess_bulk : ndarray, optional
        arviz's bulk ESS on the thinned traces.
    rhat_tail : ndarray, optional
        arviz's folded (tail) split R-hat on the thinned traces.
    trace_draws : int
        Trace draws behind ``ess_bulk``, all chains together (said in the warning).
    """
    out = []
    worst = finite_max(rhats)
    if worst is not None and worst > RHAT_LIMIT:
        out.append(f"{name}: worst R-hat {worst:.3f} > {RHAT_LIMIT}: not converged, error bars are not to be trusted")
    tail = finite_max(rhat_tail) if rhat_tail is not None else None
    if tail is not None and tail > RHAT_LIMIT:
        out.append(f"{name}: worst tail R-hat {tail:.3f} > {RHAT_LIMIT}: the chains disagree in their spread, "
                   "so quantiles and error bars are not to be trusted")
    smallest = finite_min(ess)
    if smallest is not None and smallest < WARN_MIN_ESS:
        out.append(f"{name}: smallest ESS {smallest:.0f} < {WARN_MIN_ESS}: MCSE is itself uncertain")
    bulk = finite_min(ess_bulk) if ess_bulk is not None else None
    if bulk is not None and bulk < WARN_MIN_ESS:
        out.append(f"{name}: smallest bulk ESS {bulk:.0f} < {WARN_MIN_ESS} (arviz, of {trace_draws} trace draws): "
                   "too few independent draws to confirm convergence")
    return out


def target_verdict(worst_err: float, target: float, rhats: list, bulk_ess: list) -> tuple[bool, str]:
    """Whether a target run may stop, and a one-line account.

    Parameters
    ----------
    worst_err : float
        Largest ``G_err`` at depth 2 and below.
    target : float
    rhats : list of ndarray
        Every R-hat array of every sampled ensemble.
    bulk_ess : list of ndarray
        Every bulk-ESS array of every sampled ensemble.
    """
    worst_rhat = finite_max(rhats, default=1.0)
    min_ess = finite_min(bulk_ess, default=np.inf)
    ok = worst_err <= target and worst_rhat <= RHAT_LIMIT and min_ess >= TARGET_MIN_ESS
    line = (f"worst G_err {worst_err:.3g} (target {target}), worst R-hat {worst_rhat:.4f}, "
            f"smallest bulk ESS {min_ess:.0f}")
    return ok, line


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
