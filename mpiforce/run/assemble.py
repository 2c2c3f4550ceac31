"""From pooled chains to the run's :class:`~mpiforce.store.RunResult`: the response, the warnings, the tables."""

from __future__ import annotations

import numpy as np

from ..analysis import network as network_analysis
from ..analysis.criteria import (SINGLE_POINT_NOTE, VIOLATION_LIMIT, ensemble_warnings, learning_note,
                                 sampling_warnings, unknown_error_warning)
from ..analysis.drift import drift_warnings
from ..analysis.response import response
from ..chains.directions import MIN_PILOT_DRAWS, MIN_PILOT_TIMESCALES
from ..store import (ENSEMBLES, STATISTICS, ChainTables, EnsembleResult, NetworkGeometry, PerRank, RunResult,
                     SamplingInfo, identity_text)
from ..version import __version__
from .ensemble import grid


def warnings_of(pooled, single_point: bool) -> list[str]:
    """The run's warnings about convergence (the thresholds are :mod:`~mpiforce.analysis.criteria`'s)."""
    out = []
    if single_point:
        out.append(f"{SINGLE_POINT_NOTE}; it was computed exactly, nothing sampled")
    for name, s, diag in zip(ENSEMBLES, pooled.summaries, pooled.diagnostics + [None], strict=False):
        if not s.exact:
            values = {stat.name: v for stat, v in _statistics(s, diag).items()}
            out += ensemble_warnings(name, values, trace_draws=diag.draws if diag else 0)
    return out


def _statistics(summary, diag) -> dict:
    """``{statistic: per-grain array}`` of one ensemble (:data:`~mpiforce.store.STATISTICS`): those of its
    batches from ``summary``, those of its traces from ``diag`` where it has them; each by its one name."""
    sources = {"batches": summary, "traces": diag}
    return {s: getattr(sources[s.source], s.name) for s in STATISTICS if sources[s.source] is not None}


def chain_warnings(name: str, chains, dim: int) -> list[str]:
    """Degenerate chords and points outside the polytope of one sampled ensemble's chains (all ranks')."""
    return sampling_warnings(name, degenerate=sum(c.degenerate for c in chains),
                             chords=sum(c.batches.recorded for c in chains) * dim,
                             max_violation=max(c.max_violation for c in chains),
                             violating=sum(not c.max_violation <= VIOLATION_LIMIT for c in chains),
                             chains=len(chains))


def learning_notes(ensembles, pooled) -> list[str]:
    """Notes on chains with fewer slow directions than asked (:func:`~mpiforce.analysis.criteria.learning_note`)."""
    out = []
    for e, ens in enumerate(ensembles):
        settings = ens.runner.settings
        if not (ens.sampled and settings.learns_directions and e < len(pooled.chains)):
            continue
        done = [c for c in pooled.chains[e] if c.done >= settings.burn_in]
        out += learning_note(ENSEMBLES[e], settings.options["slow_directions"], [c.n_directions for c in done],
                             settings.burn_in - settings.pilot_start, MIN_PILOT_TIMESCALES, MIN_PILOT_DRAWS)
    return out


def drift_warnings_of(pooled, polytope, rows) -> list[str]:
    """Warnings for sampled ensembles whose recorded ``W`` still moves.

    See :func:`~mpiforce.analysis.drift.drift_warnings`.

    The traces are cut to the shortest chain's draws, as for the trace
    diagnostics.  Each chain's move is signed by the way from its own start
    (``Chain.start_W``; the loaded ensemble's ``t0`` for a chain restored
    from a checkpoint that did not keep it) to the ensemble, and the
    warning says how many of the moving grains move away from the starts.
    """
    out = []
    x = polytope.x.ravel()
    keep = [i for i, r in enumerate(rows) if r < x.size]  # the grains' W (a network also records its forces)
    rows = [rows[i] for i in keep]
    labels = [f"z = {r // polytope.width + 1}, x = {x[r]:g}" for r in rows]
    t0_W = polytope.C[rows] @ polytope.t0 + polytope.w0[rows]
    for e, (name, s) in enumerate(zip(ENSEMBLES, pooled.summaries, strict=True)):
        chains = pooled.chains[e] if e < len(pooled.chains) else []
        if s.exact or not chains or len({c.trace.thin for c in chains}) != 1:
            continue
        draws = min(c.trace.n_draws for c in chains)
        traces = np.stack([c.trace.values[:draws][:, keep] for c in chains])
        starts = [c.start_W[keep] if getattr(c, "start_W", None) is not None else t0_W if e == 0 else None
                  for c in chains]
        start = np.array(starts, dtype=float) if all(x is not None for x in starts) else None
        out += drift_warnings(name, traces, start=start, labels=labels)
    return out


def _trace_rows(trace, draws):
    out = np.full((draws, trace.values.shape[1]), np.nan)
    n = trace.n_draws
    out[:n] = trace.values[:n]
    return out


def _on_grid(rows, shape):
    """``values`` over ``rows`` -> the ``(L, M)`` grid; rows past the grid (a network's forces) are left out."""
    keep = np.asarray(rows) < shape[0] * shape[1]
    return lambda values: grid(np.asarray(values)[keep], np.asarray(rows)[keep], shape)


def _forces(summary, rows, shape) -> dict:
    """A network's ``mean_f``, ``mcse_f``: the recorded rows past the grid; nothing for a lattice."""
    past = np.asarray(rows) >= shape[0] * shape[1]
    if not past.any():
        return {}
    return {"mean_f": np.asarray(summary.mean)[past], "mcse_f": np.asarray(summary.mcse)[past]}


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
    on = _on_grid(rows, shape)
    grains = {stat.dataset: on(values) for stat, values in _statistics(summary, diag).items()}
    return EnsembleResult(sampled=True, draws=summary.draws, info=info, chains=tables, **grains,
                          **_forces(summary, rows, shape))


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
    warnings += learning_notes(ensembles, pooled)
    results, steps = [], 0
    for e, summary in enumerate(pooled.summaries):
        if e < len(ensembles) and ensembles[e].sampled:
            chains = pooled.chains[e]
            results.append(_sampled_ensemble(summary, ensembles[e], chains, pooled.diagnostics[e], pooled.floored[e],
                                             rows, (L, M), plan.sampler.method))
            steps += sum(c.steps for c in chains)
        else:
            on = _on_grid(rows, (L, M))
            grains = {stat.dataset: on(values) for stat, values in _statistics(summary, None).items()}
            results.append(EnsembleResult(sampled=not summary.exact, draws=summary.draws, **grains,
                                          **_forces(summary, rows, (L, M))))
    on = _on_grid(rows, (L, M))
    geometry = _network_geometry(plan.packing)
    if geometry is not None:
        _network_observables(geometry, results, pooled, plan.packing)
    return RunResult(
        x=polytope.x, z=np.arange(1, L + 1), recorded=np.isin(np.arange(1, L + 1), plan.sampler.depths),
        G=on(G), G_err=on(G_err), loaded=results[0], reference=results[1],
        scene=plan.scene.to_toml(), identity=identity_text(plan.identity()), version=__version__, ranks=comm.size,
        wall_seconds=wall_seconds, segments=segments, steps=int(steps), baseline=plan.sampler.baseline,
        writer=writer, estimator="exact" if polytope.is_single_point else "point", stop_reason=stop_reason,
        method=plan.sampler.method, warnings=warnings, network=geometry)


def _network_observables(geometry, results, pooled, packing) -> None:
    """Each ensemble's grain stress (from ``mean_f``), its MCSE and, where sampled, ``P(f / <f>)`` (pooled traces)."""
    n, c = packing.width, len(packing.network.contacts)
    for e, ens in enumerate(results):
        s = network_analysis.stress(geometry, ens.mean_f)
        ens.stress = np.column_stack([s[:, 0, 0], s[:, 1, 1], 0.5 * (s[:, 0, 1] + s[:, 1, 0])])
        chains = pooled.chains[e] if e < len(pooled.chains) else []
        if chains:
            rows = np.asarray(packing.recorded_rows())
            force_cols = np.searchsorted(rows, n + np.arange(packing.n_forces))
            ens.stress_mcse = network_analysis.stress_mcse(geometry, [ch.batches.used()[:2] for ch in chains],
                                                            force_cols)
        else:  # exact (a single point): no error
            ens.stress_mcse = np.zeros_like(ens.stress)
        draws = min((ch.trace.n_draws for ch in chains), default=0)
        if draws > 0 and c:
            rows = np.asarray(packing.recorded_rows((1,)))
            cols = np.flatnonzero((rows >= n) & (rows < n + c))
            traces = np.array([ch.trace.values[:draws][:, cols] for ch in chains])
            edges, ens.P_f, ens.P_f_err = network_analysis.histograms(traces)
            geometry.f_bin = 0.5 * (edges[1:] + edges[:-1])


def _network_geometry(packing):
    """A network run's :class:`~mpiforce.store.NetworkGeometry`; None for a lattice."""
    if packing.network is None:
        return None
    net = packing.network
    return NetworkGeometry(position=net.position, radius=net.radius, external=net.external, contacts=net.contacts,
                           supports=net.supports, support_normal=net.support_normal, normal=net.normals(),
                           force=packing.force_labels())
