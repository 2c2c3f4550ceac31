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
  :data:`DRIFT_LIMIT` standard errors at some grain, whatever R-hat says.
  Each chain's move is counted from its own start towards the ensemble, so
  chains from a common start that drift together while agreeing with each
  other are caught, and so are chains from dispersed starts that are still
  coming in from different sides.

One verdict (:func:`verdict`) ends every run, heads the report and decides
``--require-converged``: *converged* when every R-hat is at most
:data:`RHAT_LIMIT`, the smallest bulk ESS at least :data:`TARGET_MIN_ESS`
(every run, not only target runs), every ``G_err`` at most its target where
one is set, and no warning of the run file says otherwise (a warning that
is only a note, :data:`NOTES`, does not); else *NOT converged*, naming the
worst offender and what to do, with :func:`sweeps_needed`'s estimate.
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


def sweeps_needed(recorded: int, worst_rhat=None, min_bulk_ess=None, worst_err=None, target=None,
                  max_tau=None, chains: int = 1) -> int | None:
    """Recorded sweeps per chain a run of ``recorded`` seems to need to meet the limits (an estimate), or None.

    - ``G_err`` falls as ``1 / sqrt(sweeps)``: ``recorded (worst_err / target)^2``;
    - the bulk ESS grows as the sweeps: ``recorded TARGET_MIN_ESS / min_bulk_ess``;
    - so does the ESS ``chains sweeps / tau`` of the slowest ``W``: ``TARGET_MIN_ESS tau / chains``;
    - ``R-hat^2 - 1`` falls about as ``1 / sweeps`` once the chains mix
      (the between-chain variance of their means):
      ``recorded (R-hat^2 - 1) / (RHAT_LIMIT^2 - 1)``.

    The largest of these, at least ``recorded + 1``, rounded up to two
    significant digits.  Chains far from mixing (an R-hat well above 1.1)
    may need more than any estimate from their own draws says.
    """
    if recorded <= 0:
        return None
    need = [float(recorded)]
    if target and worst_err is not None and np.isfinite(worst_err) and worst_err > target:
        need.append(recorded * (worst_err / target) ** 2)
    if min_bulk_ess is not None and np.isfinite(min_bulk_ess) and 0 < min_bulk_ess < TARGET_MIN_ESS:
        need.append(recorded * TARGET_MIN_ESS / min_bulk_ess)
    if max_tau is not None and np.isfinite(max_tau) and max_tau > 0:
        need.append(TARGET_MIN_ESS * max_tau / max(chains, 1))
    if worst_rhat is not None and np.isfinite(worst_rhat) and worst_rhat > RHAT_LIMIT:
        need.append(recorded * (worst_rhat ** 2 - 1) / (RHAT_LIMIT ** 2 - 1))
    n = max(need)
    if n <= recorded:
        return None
    digits = 10 ** max(0, int(np.floor(np.log10(n))) - 1)
    return int(-(-n // digits) * digits)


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
