"""From pooled chains to the run's :class:`~mpiforce.store.RunResult`: the response, the warnings, the tables."""

from __future__ import annotations

import numpy as np

from ..analysis.criteria import (SINGLE_POINT_NOTE, VIOLATION_LIMIT, drift_warnings, ensemble_warnings,
                                 sampling_warnings, unknown_error_warning)
from ..analysis.response import response
from ..store import ENSEMBLES, ChainTables, EnsembleResult, PerRank, RunResult, SamplingInfo, identity_text
from ..version import __version__
from .ensemble import grid


def warnings_of(pooled, single_point: bool) -> list[str]:
    """The run's warnings about convergence (the thresholds are :mod:`~mpiforce.analysis.criteria`'s)."""
    out = []
    if single_point:
        out.append(f"{SINGLE_POINT_NOTE}; it was computed exactly, nothing sampled")
    for name, s, diag in zip(ENSEMBLES, pooled.summaries, pooled.diagnostics + [None]):
        if not s.exact:
            out += ensemble_warnings(name, [s.rhat] + ([diag.rhat] if diag else []), s.ess,
                                     ess_bulk=diag.ess_bulk if diag else None,
                                     rhat_tail=diag.rhat_tail if diag else None,
                                     trace_draws=diag.draws if diag else 0)
    return out


def chain_warnings(name: str, chains, dim: int) -> list[str]:
    """Degenerate chords and points outside the polytope of one sampled ensemble's chains (all ranks')."""
    return sampling_warnings(name, degenerate=sum(c.degenerate for c in chains),
                             chords=sum(c.batches.recorded for c in chains) * dim,
                             max_violation=max(c.max_violation for c in chains),
                             violating=sum(not c.max_violation <= VIOLATION_LIMIT for c in chains),
                             chains=len(chains))


def drift_warnings_of(pooled, polytope, rows) -> list[str]:
    """Warnings for sampled ensembles whose recorded ``W`` still moves (:func:`~mpiforce.analysis.criteria.drift_warnings`).

    The traces are cut to the shortest chain's draws, as for the trace
    diagnostics; the loaded ensemble's warning also says how many of the
    moving grains move away from the chains' start ``polytope.t0``.
    """
    out = []
    x = polytope.x.ravel()
    labels = [f"z = {r // polytope.width + 1}, x = {x[r]:g}" for r in rows]
    start = polytope.C[rows] @ polytope.t0 + polytope.w0[rows]
    for e, (name, s) in enumerate(zip(ENSEMBLES, pooled.summaries)):
        chains = pooled.chains[e] if e < len(pooled.chains) else []
        if s.exact or not chains or len({c.trace.thin for c in chains}) != 1:
            continue
        draws = min(c.trace.n_draws for c in chains)
        traces = np.stack([c.trace.values[:draws] for c in chains])
        out += drift_warnings(name, traces, start=start if e == 0 else None, labels=labels)
    return out


def _trace_rows(trace, draws):
    out = np.full((draws, trace.values.shape[1]), np.nan)
    n = trace.n_draws
    out[:n] = trace.values[:n]
    return out


def _sampled_ensemble(summary, ens, chains, diag, floored, rows, shape, method) -> EnsembleResult:
    """A sampled ensemble's estimates, trace diagnostics and chain tables; this rank's rows only."""
    draws = ens.runner.settings.trace_draws
    tables = ChainTables(
        sweeps_done=np.array([c.done for c in chains]),
        batch_count=np.array([c.batches.count for c in chains]),
        batch_mean=np.array([c.batches.mean for c in chains]),
        batch_m2=np.array([c.batches.m2 for c in chains]),
        batch_size=np.array([c.batches.batch_size for c in chains]),
        trace_thin=np.array([c.trace.thin for c in chains]),
        trace_draws=np.array([c.trace.n_draws for c in chains]),
        recorded_grains=rows,
        trace=PerRank((ens.n_chains, draws, len(rows)), {c.index: _trace_rows(c.trace, draws) for c in ens.local}),
        final_t=PerRank((ens.n_chains, ens.polytope.dim), {c.index: c.state.t for c in ens.local}),
        radius=np.array([c.radius for c in chains]) if method == "ball-walk" else None)
    info = SamplingInfo(
        max_slack_drift=max(c.max_drift for c in chains), max_violation=max(c.max_violation for c in chains),
        degenerate_chords=sum(c.degenerate for c in chains),
        acceptance=sum(c.accepted for c in chains) / max(1, sum(c.batches.recorded for c in chains) * ens.polytope.dim),
        tau_status=diag.tau_status, trace_floor_grains=int(np.count_nonzero(floored)))
    return EnsembleResult(
        mean_W=grid(summary.mean, rows, shape), mcse_W=grid(summary.mcse, rows, shape),
        ess_W=grid(summary.ess, rows, shape), rhat_W=grid(summary.rhat, rows, shape),
        var_W=grid(summary.var, rows, shape), sampled=True, draws=summary.draws,
        rhat_rank_W=grid(diag.rhat, rows, shape), rhat_tail_W=grid(diag.rhat_tail, rows, shape),
        ess_bulk_W=grid(diag.ess_bulk, rows, shape),
        ess_tail_W=grid(diag.ess_tail, rows, shape), tau_W=grid(diag.tau, rows, shape), info=info, chains=tables)


def assemble_result(plan, comm, ensembles, pooled, *, stop_reason, wall_seconds, segments, writer,
                    polytope) -> RunResult:
    """The run's result, ready for :func:`~mpiforce.store.write_result` (per-chain rows: this rank's).

    Parameters
    ----------
    plan : RunPlan
    comm : communicator
    ensembles : list of RankChains
    pooled : Pooled
    stop_reason : str
    wall_seconds : float
        Sampling seconds of every segment of the run.
    segments : int
    writer : str
    polytope : ForcePolytope
        The loaded ensemble.
    """
    L, M = plan.packing.layers, plan.packing.width
    rows = plan.recorded_rows
    loaded, reference = pooled.summaries
    G, G_err = response(loaded, reference, plan.load.overload)
    warnings = warnings_of(pooled, polytope.is_single_point)
    warnings += drift_warnings_of(pooled, polytope, rows)
    if stop_reason == "signal":
        warnings.insert(0, "stopped by a signal before the end: partial result; resume to finish")
    if stop_reason == "max_sweeps":
        warnings.insert(0, f"target_G_err = {plan.sampler.target_G_err} not reached within max_sweeps = "
                           f"{plan.sampler.max_sweeps}")
    warnings += unknown_error_warning(G, G_err, np.ones(len(rows), bool))
    for e, name in enumerate(ENSEMBLES):
        if e < len(ensembles) and ensembles[e].sampled:
            warnings += chain_warnings(name, pooled.chains[e], ensembles[e].polytope.dim)
    results, steps = [], 0
    for e, summary in enumerate(pooled.summaries):
        if e < len(ensembles) and ensembles[e].sampled:
            chains = pooled.chains[e]
            results.append(_sampled_ensemble(summary, ensembles[e], chains, pooled.diagnostics[e], pooled.floored[e],
                                             rows, (L, M), plan.sampler.method))
            steps += sum(c.steps for c in chains)
        else:
            results.append(EnsembleResult(
                mean_W=grid(summary.mean, rows, (L, M)), mcse_W=grid(summary.mcse, rows, (L, M)),
                ess_W=grid(summary.ess, rows, (L, M)), rhat_W=grid(summary.rhat, rows, (L, M)),
                var_W=grid(summary.var, rows, (L, M)), sampled=not summary.exact, draws=summary.draws))
    return RunResult(
        x=polytope.x, z=np.arange(1, L + 1), recorded=np.isin(np.arange(1, L + 1), plan.sampler.depths),
        G=grid(G, rows, (L, M)), G_err=grid(G_err, rows, (L, M)), loaded=results[0], reference=results[1],
        scene=plan.scene.to_toml(), identity=identity_text(plan.identity()), version=__version__, ranks=comm.size,
        wall_seconds=wall_seconds, segments=segments, steps=int(steps), baseline=plan.sampler.baseline,
        writer=writer, estimator="exact" if polytope.is_single_point else "point", stop_reason=stop_reason,
        method=plan.sampler.method, warnings=warnings)
