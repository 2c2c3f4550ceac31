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
  warned about on its own, since it names a different failure.

:func:`ess_too_small` and :func:`rhat_too_large` colour the report's cells
with the same numbers.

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


# A checked point outside the polytope by more than this (relative to its constraint's scale: -s / (|b| + |A| |t|))
# is not rounding: slacks recomputed from scratch are good to a few eps of that scale.
VIOLATION_LIMIT = 1e-9


def unknown_error_warning(G, G_err, present) -> list[str]:
    """A warning where ``G`` or ``G_err`` is not a finite number at a recorded grain (``present``: those grains).

    A NaN ``G_err`` is a diagnostic that could not be computed (too few
    batches, no recorded sweep, chains that never moved a varying ``W``,
    squares that overflowed); it is never read as a small error.
    """
    present = np.asarray(present, bool)
    bad = present & ~(np.isfinite(np.asarray(G, float)) & np.isfinite(np.asarray(G_err, float)))
    if not bad.any():
        return []
    return [f"G or G_err is not a finite number at {int(bad.sum())} of {int(present.sum())} recorded grains: its "
            "error could not be computed (too few recorded batches, no recorded sweep, chains that never moved, or "
            "forces so large that their squares overflow); not converged"]


def sampling_warnings(name: str, degenerate: int, chords: int, max_violation: float, violating: int | None = None,
                      chains: int | None = None) -> list[str]:
    """Warnings about the points of one sampled ensemble: degenerate chords and points outside the polytope.

    Parameters
    ----------
    name : str
        ``"loaded"`` or ``"reference"``.
    degenerate, chords : int
        Zero-length chords drawn, of all chords over the recorded sweeps.
    max_violation : float
        Worst relative violation of a checked point (negative: inside).
    violating, chains : int, optional
        Chains whose points left the polytope beyond :data:`VIOLATION_LIMIT`, of all chains.
    """
    out = []
    if degenerate > 0:
        out.append(f"{name}: {degenerate} of {chords} chords ({degenerate / max(chords, 1):.2%}) were degenerate (zero "
                   "length): the chains could not move along them, so the draws may not cover the polytope; the "
                   "result is not to be trusted (forces of very different magnitudes in one scene?)")
    if not max_violation <= VIOLATION_LIMIT:  # NaN too
        count = f" in {violating} of {chains} chains" if violating is not None else ""
        out.append(f"{name}: points left the polytope by up to {max_violation:.3g} (relative) > {VIOLATION_LIMIT:g}"
                   f"{count}: the polytope is too thin for double precision here; the result is not to be trusted")
    return out


def target_verdict(worst_err: float, target: float, rhats: list, bulk_ess: list) -> tuple[bool, str]:
    """Whether a target run may stop, and a one-line account.

    Parameters
    ----------
    worst_err : float
        Largest ``G_err`` at depth 2 and below; NaN if any of them is NaN
        (an error that cannot be computed never passes).
    target : float
    rhats : list of ndarray
        Every R-hat array of every sampled ensemble.
    bulk_ess : list of ndarray
        Every bulk-ESS array of every sampled ensemble.
    """
    worst_rhat = finite_max(rhats, default=1.0)
    min_ess = finite_min(bulk_ess, default=np.inf)
    ok = bool(worst_err <= target and worst_rhat <= RHAT_LIMIT and min_ess >= TARGET_MIN_ESS)  # NaN fails
    line = (f"worst G_err {worst_err:.3g} (target {target}), worst R-hat {worst_rhat:.4f}, "
            f"smallest bulk ESS {min_ess:.0f}")
    return ok, line
