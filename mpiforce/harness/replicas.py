"""Chains run in this process for measurements: replicas, running means at checkpoints, mixing summaries.

A *replica* is one chain with its own seed, run from the interior point.
Its efficiency, ``1 / (var x CPU s)`` where ``var`` is the spread of an
estimate over replicas, is what benchmarks compare (docs/performance.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..analysis.convergence import autocorrelation_times, rank_diagnostics
from ..analysis.diagnostics import summarize_chains
from ..chains import ChainRunner, ChainSettings, merge_many


def geometric_checkpoints(total: int, n: int = 8) -> list[int]:
    """Up to ``n`` sweep counts spaced geometrically from ``total / 64`` to ``total``."""
    return sorted(set(np.unique(np.geomspace(max(1, total // 64), total, n).astype(int)).tolist()))


def running_mean(chain) -> np.ndarray:
    """The mean of every recorded ``W`` of ``chain`` so far, shape (n_obs,)."""
    _, mean, _ = merge_many(*chain.batches.used())
    return mean


@dataclass
class Replica:
    """One replica: its chain, and ``(CPU s, recorded sweeps, running mean)`` at each checkpoint."""

    chain: object
    checkpoints: list = field(default_factory=list)

    @property
    def cpu_seconds(self) -> float:
        return self.checkpoints[-1][0] if self.checkpoints else 0.0


def run_replica(polytope, settings: ChainSettings, rows, index: int, checkpoints=None) -> Replica:
    """Run chain ``index`` through burn-in and ``settings.sweeps``, timing it (CPU) from the start of burn-in.

    ``checkpoints`` are recorded-sweep counts at which the running mean is kept
    (default: only the end).
    """
    runner = ChainRunner(polytope, settings, 0, rows)
    runner.warm_up()
    chain = runner.new_chain(index)
    out = Replica(chain)
    t0 = time.process_time()
    runner.advance(chain, until=settings.burn_in)
    for k in checkpoints or [settings.sweeps]:
        runner.advance(chain, until=settings.burn_in + k)
        out.checkpoints.append((time.process_time() - t0, k, running_mean(chain)))
    return out


def run_chains_timed(polytope, settings: ChainSettings, rows, n_chains: int, ensemble: int = 0,
                     recorded_only: bool = False):
    """``n_chains`` chains one after another; returns ``(chains, CPU seconds)``, compilation excluded.

    ``recorded_only``: the clock runs over the recorded sweeps alone, each chain's burn-in left out.
    """
    runner = ChainRunner(polytope, settings, ensemble, rows)
    runner.warm_up()
    cpu = 0.0
    chains = []
    for c in range(n_chains):
        chain = runner.new_chain(c)
        if recorded_only:
            runner.advance(chain, until=settings.burn_in)
        t0 = time.process_time()
        runner.advance(chain)
        cpu += time.process_time() - t0
        chains.append(chain)
    return chains, cpu


def run_interleaved(variants, rows, n_chains: int = 4):
    """Chains of several variants, interleaved chain by chain in this process, so that a load on the machine
    falls on each alike; the clock runs over the recorded sweeps alone.

    Parameters
    ----------
    variants : list of (ForcePolytope, ChainSettings)
    rows : ndarray of int
        The recorded ``W`` rows (the same for every variant).

    Returns
    -------
    chains : list of list of Chain
        ``n_chains`` chains per variant.
    cpu : ndarray, shape (len(variants),)
        CPU seconds of each variant's recorded sweeps.
    """
    runners = []
    for polytope, settings in variants:
        runner = ChainRunner(polytope, settings, 0, rows)
        runner.warm_up()
        runners.append((runner, settings))
    chains: list[list] = [[] for _ in variants]
    cpu = np.zeros(len(variants))
    for c in range(n_chains):
        for v, (runner, settings) in enumerate(runners):
            chain = runner.new_chain(c)
            runner.advance(chain, until=settings.burn_in)
            t0 = time.process_time()
            runner.advance(chain)
            cpu[v] += time.process_time() - t0
            chains[v].append(chain)
    return chains, cpu


def slowest_w(chains, cpu_seconds: float, sweeps: int) -> dict:
    """What ``studies/hexagonal_wheels.py``'s tables report of one variant's chains: CPU ms per recorded sweep
    (``ms``), tau of the slowest ``W`` (``tau``, Sokal's window on the pooled traces), the worst grain's
    ``var_W x tau`` (``var_tau``), the worst rank-normalised R-hat (``rhat``) and smallest bulk ESS (``ess``)."""
    traces = np.array([c.trace.used() for c in chains])
    taus, _ = autocorrelation_times(traces, chains[0].trace.thin)
    var = traces.reshape(-1, traces.shape[2]).var(axis=0)
    rank = rank_diagnostics(traces)
    return dict(ms=1e3 * cpu_seconds / (len(chains) * sweeps), tau=float(np.nanmax(taus)),
                var_tau=float(np.nanmax(var * taus)), rhat=float(np.nanmax(rank["rhat"])),
                ess=float(np.nanmin(rank["ess_bulk"])))


def mixing_summary(chains, rows, cpu_seconds: float, width: int) -> dict:
    """The slowest recorded ``W`` of a set of chains, and what it costs.

    Returns a dict with: the slowest grain (smallest batch-means ESS) and its
    depth, its integrated autocorrelation time in sweeps (or why not), the
    largest tau of any grain, the smallest batch-means and bulk ESS, the
    worst R-hats, steps per CPU second, and ``worst_var_tau`` (the slowest
    grain's variance times its tau: the asymptotic variance of its mean per
    sweep) and ``efficiency`` (``1 / (var x tau x CPU s per sweep)`` of that grain).
    """
    s = summarize_chains(chains)
    draws = min(ch.trace.n_draws for ch in chains)
    traces = np.stack([ch.trace.values[:draws] for ch in chains])
    rank = rank_diagnostics(traces)
    taus, status = autocorrelation_times(traces, chains[0].trace.thin)
    live = np.isfinite(s.ess)
    k = int(np.nanargmin(np.where(live, s.ess, np.nan)))
    sweeps = sum(ch.batches.recorded for ch in chains)
    steps = sum(ch.steps for ch in chains)
    tau_k = float(taus[k]) if np.isfinite(taus[k]) else None
    per_sweep = cpu_seconds / max(1, sum(ch.done for ch in chains))
    return dict(slowest_grain=int(rows[k]), slowest_z=int(rows[k] // width + 1),
                tau_sweeps=tau_k, tau_status=status[k],
                tau_max=float(np.nanmax(taus)) if np.isfinite(taus).any() else None,
                min_ess_batch=float(np.nanmin(s.ess[live])), min_ess_bulk=float(np.nanmin(rank["ess_bulk"])),
                worst_rhat=float(np.nanmax(s.rhat)), worst_rank_rhat=float(np.nanmax(rank["rhat"])),
                sweeps_per_chain=sweeps // len(chains), cpu_seconds=cpu_seconds, steps_per_second=steps / cpu_seconds,
                worst_var=float(s.var[k]), worst_var_tau=None if tau_k is None else float(s.var[k]) * tau_k,
                efficiency=None if tau_k is None else 1.0 / (float(s.var[k]) * tau_k * per_sweep),
                ess_per_cpu_second=float(np.nanmin(s.ess[live])) / cpu_seconds, thin=chains[0].trace.thin)
