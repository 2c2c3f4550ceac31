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
- a run still moving away from its start: the first and last thirds of
  the recorded traces disagree by more than :data:`DRIFT_LIMIT` standard
  errors at some grain, whatever R-hat says (the test is
  :mod:`~mpiforce.analysis.drift`'s, its limit and batches are here).

One verdict (:func:`verdict`) ends every run, heads the report and decides
``--require-converged``: *converged* when every R-hat is at most
:data:`RHAT_LIMIT`, the smallest bulk ESS at least :data:`TARGET_MIN_ESS`
(every run, not only target runs), every ``G_err`` at most its target where
one is set, and no warning of the run file says otherwise (a warning that
is only a note, :data:`NOTES`, does not); else *NOT converged*, naming the
worst offender and what to do, with
:func:`~mpiforce.analysis.verdict.sweeps_needed`'s estimate.
The stopping rule of a target run is the same test without the warnings.

The per-grain statistics (:data:`~mpiforce.store.STATISTICS`) name their
limit (``criterion``, a key of :data:`LIMITS`) and their warning
(``warning``, a key of :data:`WARNINGS`); :func:`beyond` colours the
report's cells with the same numbers.

Dependency rule: numpy and the statistics table (``mpiforce.store.statistics``);
inputs are plain arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..store.statistics import STATISTICS

RHAT_LIMIT = 1.01
TARGET_MIN_ESS = 400  # the smallest bulk ESS of a converged run (target or not)
WARN_MIN_ESS = 100
# Warnings that say something about a run without saying it has not converged (prefixes).
SINGLE_POINT_NOTE = "mu = 0: the ensemble is a single point"
LEARNING_NOTE = "fewer slow directions learned than asked"
NOTES = (SINGLE_POINT_NOTE, LEARNING_NOTE)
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


# The limits a grain's statistic is held to (a statistic's ``criterion`` in mpiforce.store.statistics): the number,
# and the side of it that fails.
LIMITS = {"rhat": (RHAT_LIMIT, "above"), "ess": (WARN_MIN_ESS, "below"), "bulk_ess": (TARGET_MIN_ESS, "below")}
# The warnings about an ensemble's worst value of a statistic (its ``warning``): the limit, and the text, with
# the fields name (the ensemble), value, limit and draws (trace draws, all chains together).
WARNINGS = {
    "rhat": ("rhat", "{name}: worst R-hat {value:.3f} > {limit}: not converged, error bars are not to be trusted"),
    "rhat_tail": ("rhat", "{name}: worst tail R-hat {value:.3f} > {limit}: the chains disagree in their spread, so "
                          "quantiles and error bars are not to be trusted"),
    "ess": ("ess", "{name}: smallest ESS {value:.0f} < {limit}: MCSE is itself uncertain"),
    "ess_bulk": ("ess", "{name}: smallest bulk ESS {value:.0f} < {limit} (arviz, of {draws} trace draws): too few "
                        "independent draws to confirm convergence"),
}


def beyond(limit: str, value) -> bool:
    """True where ``value`` (a number, NaN allowed: never beyond) fails the limit :data:`LIMITS` calls ``limit``."""
    number, side = LIMITS[limit]
    return bool(np.isfinite(value) and (value > number if side == "above" else value < number))


def rhat_too_large(rhat) -> bool:
    """True where an R-hat (a number, NaN allowed) is above the limit."""
    return beyond("rhat", rhat)


def ess_too_small(ess) -> bool:
    """True where an ESS (a number, NaN allowed) is below :data:`WARN_MIN_ESS`."""
    return beyond("ess", ess)


def bulk_ess_too_small(ess) -> bool:
    """True where a bulk ESS (a number, NaN allowed) is below the converged run's :data:`TARGET_MIN_ESS`."""
    return beyond("bulk_ess", ess)


def worst_of(stat, arrays):
    """The worst finite value of a statistic (``stat.worst``: ``"max"`` or ``"min"``) over ``arrays``, or None."""
    return finite_max(arrays) if stat.worst == "max" else finite_min(arrays)


def ensemble_warnings(name: str, values: dict, trace_draws: int = 0) -> list[str]:
    """Warnings for one sampled ensemble: one per :data:`WARNINGS` entry its worst value fails.

    Parameters
    ----------
    name : str
        ``"loaded"`` or ``"reference"``.
    values : dict
        ``{statistic's name: ndarray}`` (:data:`~mpiforce.store.STATISTICS`): every per-grain
        statistic it has.  Statistics that share a ``warning`` pool into it
        (the split and the rank R-hat: one worst R-hat).
    trace_draws : int
        Trace draws behind the traces' statistics, all chains together (said in the warning).
    """
    out = []
    for key, (limit, text) in WARNINGS.items():
        stats = [s for s in STATISTICS if s.warning == key and values.get(s.name) is not None]
        if not stats:
            continue
        worst = worst_of(stats[0], [values[s.name] for s in stats])
        if worst is not None and beyond(limit, worst):
            out.append(text.format(name=name, value=worst, limit=LIMITS[limit][0], draws=trace_draws))
    return out


def learning_note(name: str, asked: int, learned, pilot_sweeps: int, min_timescales: float,
                  min_draws: int) -> list[str]:
    """A note (:data:`LEARNING_NOTE`) on the chains that learned fewer slow directions than asked; empty if none.

    A chain keeps only the directions its burn-in's pilot resolves
    (``mpiforce.chains.directions.slow_directions``); the others would be
    noise.  Its recorded sweeps are then those of a sampler with fewer
    directions, which keep the uniform measure: the run's convergence is
    judged by its R-hat and ESS as always, so this is a note, not a reason to
    distrust the result.

    Parameters
    ----------
    name : str
        ``"loaded"`` or ``"reference"``.
    asked : int
        ``sampler.slow_directions`` of the run.
    learned : sequence of int
        Directions each chain past its burn-in learned.
    pilot_sweeps : int
        Sweeps of the pilot (the second half of burn-in).
    min_timescales : float
        Implied timescales a pilot must span for a direction to be kept.
    min_draws : int
        Pilot draws below which no direction is kept.
    """
    learned = list(learned)
    short = [k for k in learned if k < asked]
    if not short:
        return []
    return [f"{LEARNING_NOTE} ({name}: {len(short)} of {len(learned)} chains, as few as {min(short)} of {asked}): "
            f"their pilot of {pilot_sweeps} sweeps (the second half of burn-in) spans fewer than {min_timescales:g} "
            f"of the missing directions' implied timescales (or holds fewer than {min_draws} draws), so they would "
            "be noise; the draws are uniform all the same, and a longer sampler.burn_in learns them"]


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
    ok = bool(worst_err <= target) and not failures(worst_rhat, min_ess, worst_err, target)  # NaN G_err fails
    line = (f"worst G_err {worst_err:.3g} (target {target}), worst R-hat {worst_rhat:.4f}, "
            f"smallest bulk ESS {min_ess:.0f}")
    return ok, line


def failures(worst_rhat, min_bulk_ess, worst_err=None, target=None, where=None) -> list[str]:
    """The limits a run misses, worst first in the order R-hat, bulk ESS, ``G_err``; empty when it meets them.

    ``None`` or NaN for a number the run has not (nothing sampled: no
    R-hat, no ESS) passes that limit; a NaN ``worst_err`` misses a target.  ``where``: ``{"rhat" | "ess" |
    "err": "z = 3, x = +1.0"}``, the grain of each worst number, said with it.
    """
    where = where or {}

    def at(key):
        return f" at {where[key]}" if where.get(key) else ""
    out = []
    if worst_rhat is not None and np.isfinite(worst_rhat) and worst_rhat > RHAT_LIMIT:
        out.append(f"worst R-hat {worst_rhat:.4f}{at('rhat')} > {RHAT_LIMIT}")
    if min_bulk_ess is not None and np.isfinite(min_bulk_ess) and min_bulk_ess < TARGET_MIN_ESS:
        out.append(f"smallest bulk ESS {min_bulk_ess:.0f}{at('ess')} < {TARGET_MIN_ESS}")
    if target is not None and worst_err is not None and not worst_err <= target:  # NaN misses the target too
        out.append(f"worst G_err {worst_err:.3g}{at('err')} > target {target:g}")
    return out


@dataclass(frozen=True)
class Verdict:
    """A run's verdict: converged, or the worst offender and what to do.

    Attributes
    ----------
    converged : bool
    offender : str
        The first limit missed (or warning), empty when converged.
    others : int
        How many more limits or warnings count against it.
    limits : str
        The limits applied, said in the converged line.
    """

    converged: bool
    offender: str = ""
    others: int = 0
    limits: str = ""

    def line(self, advice: str = "") -> str:
        """``converged (...)`` or ``NOT converged: <offender> [and N more]; <advice>``."""
        if self.converged:
            return f"converged ({self.limits})"
        more = f" (and {self.others} more)" if self.others else ""
        return f"NOT converged: {self.offender}{more}" + (f"; {advice}" if advice else "")


def is_note(warning: str) -> bool:
    """True for a warning that is only a note (:data:`NOTES`), not a reason to distrust the result."""
    return warning.startswith(NOTES)


def verdict(worst_rhat, min_bulk_ess, worst_err=None, target=None, warnings=(), where=None) -> Verdict:
    """The one verdict of a run: :func:`failures` of its limits, then its warnings that are not notes.

    Parameters
    ----------
    worst_rhat : float or None
        Largest finite R-hat (split and rank) of every sampled ensemble.
    min_bulk_ess : float or None
        Smallest finite bulk ESS of every sampled ensemble.
    worst_err : float or None
        Largest ``G_err`` at depth 2 and below.
    target : float or None
        ``sampler.target_G_err``, where one is set.
    warnings : list of str
        The run's warnings (the file's ``warnings``): every one that is not
        a note counts against it (so conditions other code warns about,
        such as a constraint violation, flow into the verdict).
    where : dict, optional
        The grains of the worst numbers (:func:`failures`).
    """
    reasons = failures(worst_rhat, min_bulk_ess, worst_err, target, where)
    said = [w for w in warnings if not is_note(w)]
    # A warning that repeats a limit already named (R-hat, bulk ESS) adds nothing new; the others count.
    extra = [w for w in said if not (reasons and ("R-hat" in w or "bulk ESS" in w or "target_G_err" in w))]
    everything = reasons + extra
    limits = f"every R-hat <= {RHAT_LIMIT}, bulk ESS >= {TARGET_MIN_ESS}" + \
        (f", G_err <= {target:g}" if target is not None else "")
    if not everything:
        return Verdict(True, limits=limits)
    return Verdict(False, everything[0], len(everything) - 1, limits)
