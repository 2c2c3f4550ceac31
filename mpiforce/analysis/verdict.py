"""A run file's verdict (:func:`~mpiforce.analysis.criteria.verdict`) and how to extend an unconverged run.

Reads only a :class:`~mpiforce.store.RunResult` (written, or just assembled
by the run), so the run's last line, ``--require-converged`` and the report's
banner say the same thing about the same file.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass

import numpy as np

from ..store import STATISTICS, statistic
from .criteria import RHAT_LIMIT, TARGET_MIN_ESS, Verdict, finite_max, finite_min, verdict

# The statistics the verdict's worst R-hat pools (those of the R-hat warning: split and rank) and its smallest
# bulk ESS is taken over (those held to the converged run's ESS), from the table.
VERDICT_RHATS = tuple(s for s in STATISTICS if s.warning == "rhat")
VERDICT_ESS = tuple(s for s in STATISTICS if s.criterion == "bulk_ess")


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
class RunNumbers:
    """What the verdict of a run is made of (None where the run has no such number)."""

    worst_rhat: float | None
    min_bulk_ess: float | None
    worst_err: float | None
    target: float | None
    where: dict
    recorded: int
    max_tau: float | None
    chains: int
    sweeps: int | None
    max_sweeps: int | None


def _at(run, grid, pick) -> str:
    """``"z = 3, x = +1.0"`` of the grain where ``pick`` (nanargmax or nanargmin) finds ``grid``'s worst value."""
    values = np.where(np.isfinite(grid), grid, np.nan)
    if not np.isfinite(values).any():
        return ""
    i, j = np.unravel_index(pick(values), values.shape)
    return f"z = {int(run.z[i])}, x = {float(run.x[i, j]):+.1f}"


def run_numbers(run) -> RunNumbers:
    """The worst R-hat (split and rank), smallest bulk ESS and worst ``G_err`` (depth 2 and below; every grain of a
    network, as its target run judges) of a run."""
    sampled = [e for e in run.ensembles.values() if e.sampled]

    def grids(stats):
        return [g for e in sampled for s in stats if (g := getattr(e, s.dataset)) is not None]
    rhats = grids(VERDICT_RHATS)
    bulk = grids(VERDICT_ESS)
    taus = grids([statistic("tau")])
    worst_rhat, min_bulk = finite_max(rhats), finite_min(bulk)
    where = {}
    if worst_rhat is not None:
        where["rhat"] = next(_at(run, g, np.nanargmax) for g in rhats if finite_max(g) == worst_rhat)
    if min_bulk is not None:
        where["ess"] = next(_at(run, g, np.nanargmin) for g in bulk if finite_min(g) == min_bulk)
    deep = np.asarray(run.G_err, dtype=float).copy()
    if getattr(run, "network", None) is None:  # a lattice's depth 1 is the load itself; a network's grains all count
        deep[np.asarray(run.z) < 2] = np.nan
    worst_err = finite_max(deep)
    if worst_err is not None:
        where["err"] = _at(run, deep, np.nanargmax)
    try:
        sampler = tomllib.loads(str(run.scene)).get("sampler", {})
    except tomllib.TOMLDecodeError:
        sampler = {}
    chains = [e.chains for e in sampled if e.chains is not None]
    burn_in = int(sampler.get("burn_in", 0))
    recorded = int(min(np.min(c.sweeps_done) for c in chains)) - burn_in if chains else 0
    return RunNumbers(worst_rhat, min_bulk, worst_err, sampler.get("target_G_err"), where, max(recorded, 0),
                      finite_max(taus), int(sampler.get("chains", 1)), sampler.get("sweeps"),
                      sampler.get("max_sweeps"))


def run_verdict(run, warnings=None) -> Verdict:
    """The verdict of a run file: its limits (:mod:`~mpiforce.analysis.criteria`) and its warnings.

    ``warnings``: the run's warnings (default: the file's own); the report
    passes those it also reads off the stored data.
    """
    n = run_numbers(run)
    return verdict(n.worst_rhat, n.min_bulk_ess, n.worst_err, n.target,
                   run.warnings if warnings is None else warnings, n.where)


def extension(run) -> tuple[str, int] | None:
    """``(key, value)`` that extends an unconverged run to about the sweeps it needs, or None.

    A run of fixed length asks a larger ``sampler.sweeps``; a target run
    that hit its cap a larger ``sampler.max_sweeps``.  The estimate is
    :func:`sweeps_needed`'s; a run stopped by a
    signal only needs ``--resume``, a converged one nothing.
    """
    if run.stop_reason == "signal":
        return None
    n = run_numbers(run)
    need = sweeps_needed(n.recorded, n.worst_rhat, n.min_bulk_ess, n.worst_err, n.target, n.max_tau, n.chains)
    if need is None:
        return None
    if n.target is not None:
        return ("sampler.max_sweeps", max(need, (n.max_sweeps or 0) + (n.sweeps or 1)))
    return ("sampler.sweeps", need)
