"""When a run has converged: the one place that says so.

The stopping rule of a target run, the warnings written into the run file
and the red cells of the report all use these thresholds and functions.

- R-hat (the classic split R-hat from the Welford batches, and arviz's
  rank-normalised one) at most :data:`RHAT_LIMIT` everywhere;
- a target run also needs the smallest bulk ESS (arviz, on the traces) at
  least :data:`TARGET_MIN_ESS`, and every ``G_err`` at depth 2 and below at
  most its target;
- a batch-means ESS below :data:`WARN_MIN_ESS` makes the MCSE itself
  uncertain, and is warned about.

Dependency rule: numpy only; inputs are plain arrays.
"""

from __future__ import annotations

import numpy as np

RHAT_LIMIT = 1.01
TARGET_MIN_ESS = 400
WARN_MIN_ESS = 100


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


def ensemble_warnings(name: str, rhats: list, ess) -> list[str]:
    """Warnings for one sampled ensemble.

    Parameters
    ----------
    name : str
        ``"loaded"`` or ``"reference"``.
    rhats : list of ndarray
        Its R-hat arrays (split, and rank-normalised where there is one).
    ess : ndarray
        Its batch-means ESS.
    """
    out = []
    worst = finite_max(rhats)
    if worst is not None and worst > RHAT_LIMIT:
        out.append(f"{name}: worst R-hat {worst:.3f} > {RHAT_LIMIT}: not converged, error bars are not to be trusted")
    smallest = finite_min(ess)
    if smallest is not None and smallest < WARN_MIN_ESS:
        out.append(f"{name}: smallest ESS {smallest:.0f} < {WARN_MIN_ESS}: MCSE is itself uncertain")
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
