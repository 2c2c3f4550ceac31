"""One scene, end to end: build, sample both ensembles, estimate, write.

This is the layer under the command line.  It takes a validated
:class:`~mpiforce.scene.Scene` and a communicator, and uses every layer
below: model, chains, analysis and store.  Every decision that can fail is
taken on rank 0 and broadcast, so all ranks raise the same error together
instead of leaving the others waiting in a collective.
"""

from __future__ import annotations

import copy
import os
import socket
import sys
import time

import numpy as np

from . import __version__
from .analysis.convergence import autocorrelation_times, rank_diagnostics
from .analysis.diagnostics import EnsembleSummary, exact_summary, summarize_chains
from .analysis.response import response
from .chains.run import ENSEMBLES, Chain, ChainRunner, ChainSettings, ProgressLine, chains_of_rank, gather_chains
from .errors import SceneError
from .model import MODEL_VERSION, hexagonal_packing, rectangular_packing
from .store import hdf5
from .store.checkpoint import Checkpoint, checkpoint_dir

RHAT_LIMIT = 1.01
ESS_TARGET = 400
CHECKPOINT_FORMAT = 1
EXIT_STOPPED = 3  # stopped by a signal; resume to continue


def build_polytope(scene, overload=None):
    """The scene's ensemble; ``overload=0`` gives its reference ensemble."""
    kw = scene.packing_kwargs()
    if overload is not None:
        kw["overload"] = overload
    builder = hexagonal_packing if scene.kind == "hexagonal" else rectangular_packing
    return builder(**kw)


def chain_settings(scene) -> ChainSettings:
    """A target run's chains may go to ``max_sweeps``; rounds stop them earlier."""
    target_run = scene["sampler.target_G_err"] is not None
    return ChainSettings(method=scene["sampler.method"],
                         sweeps=scene["sampler.max_sweeps"] if target_run else scene["sampler.sweeps"],
                         burn_in=scene["sampler.burn_in"], seed=scene["sampler.seed"],
                         n_batches=scene["sampler.batches"],
                         refresh_every=scene["sampler.refresh_every"],
                         trace_draws=scene["sampler.trace_draws"], scan=scene["sampler.scan"])


def identity(scene) -> dict:
    """What a checkpoint or a finished output must match to belong to this run."""
    values = {k: v for k, v in scene.values.items() if not k.startswith("output.")}
    return {"format": CHECKPOINT_FORMAT, "model_version": MODEL_VERSION, "scene": values}


def _on_root(comm, fn):
    """Run ``fn`` on rank 0; raise its SceneError on every rank; return its value everywhere."""
    value, error = None, None
    if comm.rank == 0:
        try:
            value = fn()
        except SceneError as exc:
            error = str(exc)
    value, error = comm.bcast((value, error), root=0)
    if error is not None:
        exc = SceneError(error)
        exc.collective = True
        raise exc
    return value


class OutputLock:
    """An exclusive ``flock`` on ``OUT.h5.lock``, held by rank 0 for the whole run.

    The kernel releases it when the process ends, however it ends, so a
    killed run never leaves a stale lock; a second run aimed at the same
    output is refused while the first is alive.
    """

    def __init__(self, out_path):
        self.path = hdf5.Path(str(out_path) + ".lock")
        self.fh = None

    def acquire(self):
        import fcntl
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fh = open(self.path, "a+")
        except OSError as exc:
            raise SceneError(f"{self.path.with_suffix('')}: cannot create the output's lock file "
                             f"({exc.strerror or exc})") from None
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise SceneError(f"{self.path.with_suffix('')}: another mpiforce run ({holder}) is writing this output")
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()}")
        fh.flush()
        self.fh = fh
        return self

    def release(self):
        if self.fh is not None:
            self.fh.close()
            self.fh = None


def _prepare_output(scene, out_path, force, resume, lock):
    """Rank 0: lock, check the output and the checkpoint; ``"fresh"``, ``"resume"`` or ``"complete"``."""
    if hdf5.Path(out_path).is_dir():
        raise SceneError(f"{out_path}: output path is a directory")
    lock.acquire()
    ckpt = Checkpoint(checkpoint_dir(out_path), identity(scene))
    existing = hdf5.run_status(out_path) if hdf5.Path(out_path).exists() else None
    if resume:
        if existing is not None and existing.get("stop_reason") != "signal":
            if existing.get("identity") == hdf5.identity_text(identity(scene)):
                return "complete"
            raise SceneError(f"{out_path}: output exists and belongs to another scene; not resuming over it")
        if ckpt.exists():
            ckpt.validate()
            hdf5.check_writable(out_path, force=True)
            return "resume"
    elif ckpt.exists() and not force:
        raise SceneError(f"{ckpt.directory}: a checkpoint of an unfinished run exists; "
                         "pass --resume to continue it or --force to start over")
    hdf5.check_writable(out_path, force=force or (resume and existing is not None))
    ckpt.create()
    return "fresh"


def _warm_up(polytope, scene, rows):
    """Compile (or load from numba's cache) the kernels before the clock starts."""
    if polytope.exact_point:
        return
    settings = ChainSettings(scene["sampler.method"], 2, 1, 0, n_batches=1, refresh_every=1, trace_draws=2)
    runner = ChainRunner(polytope, settings, 0, rows[:1])
    runner.advance(runner.new_chain(0))


class _Ensemble:
    """The chains of one ensemble on this rank, and what they report."""

    def __init__(self, polytope, scene, ensemble, rows, comm, ckpt, resume):
        self.polytope, self.ensemble, self.comm, self.ckpt = polytope, ensemble, comm, ckpt
        self.runner = ChainRunner(polytope, chain_settings(scene), ensemble, rows)
        self.n_chains = scene["sampler.chains"]
        self.every = scene["sampler.checkpoint_every"]
        mine = chains_of_rank(self.n_chains, comm.rank, comm.size)
        self.local = [self._restore(c) if resume else self.runner.new_chain(c) for c in mine]
        self.saved = {c.index: c.done for c in self.local}

    def _restore(self, index):
        arrays = self.ckpt.load(self.ensemble, index)
        if arrays is None:
            return self.runner.new_chain(index)
        try:
            return Chain.from_arrays(arrays)
        except (KeyError, ValueError) as exc:
            raise SceneError(f"{self.ckpt.chain_path(self.ensemble, index)}: checkpoint file is damaged "
                             f"({exc.__class__.__name__})") from None

    @property
    def sampled(self) -> bool:
        return not self.polytope.exact_point

    def furthest(self) -> int:
        """Most sweeps done by any chain of this ensemble, over all ranks."""
        return self.comm.allreduce(max((c.done for c in self.local), default=0), op=_max_op())

    def run(self, until, should_stop, progress) -> None:
        """Advance every local chain to ``until`` sweeps, checkpointing as it goes."""
        def on_block(chain):
            if progress is not None:
                progress(chain)
            if chain.done // self.every > self.saved[chain.index] // self.every:
                self.save(chain)

        for chain in self.local:
            if chain.done < until:
                reached = self.runner.advance(chain, until=until, should_stop=should_stop, on_block=on_block)
                chain.max_violation = max(chain.max_violation, self.polytope.max_violation(chain.state.t))
                self.save(chain)
                if not reached:
                    return

    def save(self, chain):
        if self.saved[chain.index] != chain.done:
            self.ckpt.save(chain.ensemble, chain.index, chain.to_arrays())
            self.saved[chain.index] = chain.done

    def gather(self):
        """Copies of every rank's chains in chain order, on every rank, without their sampler state."""
        return gather_chains(self.comm, [_light(c) for c in self.local])


def _light(chain):
    c = copy.copy(chain)
    c.radius = chain.state.radius
    c.state = None
    return c


def _summary(chains, polytope, rows):
    if polytope.exact_point:
        return exact_summary(polytope.C[rows] @ polytope.t0 + polytope.w0[rows])
    recorded = [c for c in chains if c.batches.recorded > 0]
    if not recorded:
        n = len(rows)
        nan = np.full(n, np.nan)
        return EnsembleSummary(nan, nan.copy(), nan.copy(), np.zeros(n), nan.copy(), 0)
    return summarize_chains(recorded)


def _trace_diagnostics(chains, n_obs) -> dict:
    """arviz's rank R-hat and bulk/tail ESS, and tau in sweeps, from the chains' traces."""
    draws = min(c.trace.n_draws for c in chains)
    thin = {c.trace.thin for c in chains}
    out = {k: np.full(n_obs, np.nan) for k in ("rhat", "ess_bulk", "ess_tail", "tau")}
    out["tau_status"] = ["no trace"] * n_obs
    if draws < 4 or len(thin) != 1:
        return out
    traces = np.stack([c.trace.values[:draws] for c in chains])
    out.update(rank_diagnostics(traces))
    out["tau"], out["tau_status"] = autocorrelation_times(traces, thin.pop())
    return out


def run_scene(scene, comm, out_path=None, force=False, resume=False, stream=sys.stderr,
              should_stop=None) -> dict:
    """Run a scene on all ranks of ``comm`` and write its output file.

    Parameters
    ----------
    scene : Scene
    comm : communicator
        ``mpi4py.MPI.COMM_WORLD`` under mpirun, or ``COMM_SELF``.
    out_path : str, optional
        Overrides ``output.path``.
    force : bool
        Replace an existing output file and start over an old checkpoint.
    resume : bool
        Continue from the checkpoint beside the output, if there is one.
    stream : file
        Where rank 0 prints progress lines.
    should_stop : callable, optional
        Polled between blocks of sweeps (a signal flag); when true the
        chains are checkpointed and the run stops with ``stop_reason =
        "signal"``.

    Returns
    -------
    dict
        ``status`` (``"complete"``, ``"stopped"`` or ``"already-complete"``),
        ``path``, and the ``attrs`` and ``datasets`` written.

    Notes
    -----
    With ``sampler.target_G_err`` the chains run in rounds of ``sweeps``
    recorded sweeps, up to ``max_sweeps``; after each round the ranks pool
    their chains and stop once every recorded ``G_err`` (depth 2 and below)
    is at or below the target, the worst R-hat (classic split and rank
    normalised) is at or below 1.01 and the smallest bulk ESS is at least
    400.  Round ends are fixed sweep counts, so the decision, and the result,
    do not depend on the ranks or on interruptions.
    """
    out_path = str(out_path or scene["output.path"])
    lock = OutputLock(out_path)
    try:
        status = _on_root(comm, lambda: _prepare_output(scene, out_path, force, resume, lock))
        if status == "complete":
            return {"status": "already-complete", "path": out_path, "attrs": {}, "datasets": {}}
        return _run(scene, comm, out_path, status == "resume", stream, should_stop)
    finally:
        lock.release()


def _run(scene, comm, out_path, resuming, stream, should_stop):
    """The body of :func:`run_scene`, once the output is locked and checked."""
    ckpt = Checkpoint(checkpoint_dir(out_path), identity(scene))
    writer = _choose_writer(scene, comm)

    L, M = scene["packing.layers"], scene["packing.width"]
    F = float(scene["load.overload"])
    p, w = float(scene["load.pressure"]), float(scene["load.gravity"])
    depths = scene.recorded_depths()
    rows = np.concatenate([(z - 1) * M + np.arange(M) for z in depths])
    method = scene["sampler.method"]
    sampled_reference = scene["sampler.baseline"] == "sampled"
    target = scene["sampler.target_G_err"]

    polytopes = [build_polytope(scene)]
    if sampled_reference:
        polytopes.append(build_polytope(scene, overload=0.0))
    _warm_up(polytopes[0], scene, rows)
    ensembles = [_Ensemble(P, scene, e, rows, comm, ckpt, resuming) for e, P in enumerate(polytopes)]
    sampled = [ens for ens in ensembles if ens.sampled]
    burn_in, total = scene["sampler.burn_in"], ensembles[0].runner.total()
    if target is None:
        ends = [total]
    else:
        step = scene["sampler.sweeps"]
        ends = [burn_in + min(k * step, scene["sampler.max_sweeps"]) for k in range(1, 1 + -(-scene["sampler.max_sweeps"] // step))]
        furthest = max([ens.furthest() for ens in sampled], default=0)
        ends = [e for e in ends if e >= furthest] or ends[-1:]

    comm.barrier()
    start = time.perf_counter()
    stop_reason = "sweeps"
    state = None  # the pooled chains of the last completed round (target runs)
    for until in ends:
        for ens, label in zip(ensembles, ENSEMBLES):
            if ens.sampled:
                progress = ProgressLine(label, ens.n_chains, until, stream) if comm.rank == 0 else None
                ens.run(until, should_stop, progress)
        signalled = comm.allreduce(any(c.done < until for ens in sampled for c in ens.local), op=_max_op())
        if signalled:
            stop_reason = "signal"
            break
        if target is not None:
            state = _pool(ensembles, rows, p, w, depths, M)
            reached, line = _target_reached(state, F, target, M, rows)
            if comm.rank == 0:
                print(f"mpiforce: round at {until - burn_in} sweeps: {line}", file=stream, flush=True)
            if reached:
                stop_reason = "target"
                break
            if until == ends[-1]:
                stop_reason = "max_sweeps"
    wall = comm.allreduce(time.perf_counter() - start, op=_max_op())
    earlier = _on_root(comm, ckpt.segments) if resuming else []

    if state is None or stop_reason == "signal":
        state = _pool(ensembles, rows, p, w, depths, M)
    loaded, reference = state["summaries"]
    G, G_err = response(loaded, reference, F)
    diagnostics = state["diagnostics"]
    stopped = stop_reason == "signal"
    warnings = _warnings(loaded, reference, polytopes[0], diagnostics)
    if stopped:
        warnings.insert(0, "stopped by a signal before the end: partial result; resume to finish")
    if stop_reason == "max_sweeps":
        warnings.insert(0, f"target_G_err = {target} not reached within max_sweeps = {scene['sampler.max_sweeps']}")

    def grid(values, fill=np.nan):
        out = np.full(L * M, fill)
        out[rows] = values
        return out.reshape(L, M)

    datasets = {
        "/geometry/x": polytopes[0].x,
        "/geometry/z": np.arange(1, L + 1),
        "/geometry/recorded": np.isin(np.arange(1, L + 1), depths),
        "/response/G": grid(G),
        "/response/G_err": grid(G_err),
    }
    group_attrs, per_chain, steps = {}, {}, 0
    for e, name in enumerate(ENSEMBLES):
        summary = loaded if e == 0 else reference
        g = f"/ensembles/{name}"
        datasets[f"{g}/mean_W"] = grid(summary.mean)
        datasets[f"{g}/mcse_W"] = grid(summary.mcse)
        datasets[f"{g}/ess_W"] = grid(summary.ess)
        datasets[f"{g}/rhat_W"] = grid(summary.rhat)
        datasets[f"{g}/var_W"] = grid(summary.var)
        attrs_g = {"sampled": not summary.exact, "draws": summary.draws}
        if e < len(ensembles) and ensembles[e].sampled:
            ens, chains, diag = ensembles[e], state["chains"][e], diagnostics[e]
            for key in ("rhat", "ess_bulk", "ess_tail", "tau"):
                datasets[f"{g}/{key}_rank_W" if key == "rhat" else f"{g}/{key}_W"] = grid(diag[key])
            steps += sum(c.steps for c in chains)
            c_dir = f"/chains/{name}"
            datasets[f"{c_dir}/sweeps_done"] = np.array([c.done for c in chains])
            datasets[f"{c_dir}/batch_count"] = np.array([c.batches.count for c in chains])
            datasets[f"{c_dir}/batch_mean"] = np.array([c.batches.mean for c in chains])
            datasets[f"{c_dir}/batch_m2"] = np.array([c.batches.m2 for c in chains])
            datasets[f"{c_dir}/batch_size"] = np.array([c.batches.batch_size for c in chains])
            datasets[f"{c_dir}/trace_thin"] = np.array([c.trace.thin for c in chains])
            datasets[f"{c_dir}/trace_draws"] = np.array([c.trace.n_draws for c in chains])
            datasets[f"{c_dir}/recorded_grains"] = rows
            if method == "ball-walk":
                datasets[f"{c_dir}/radius"] = np.array([c.radius for c in chains])
            draws = ens.runner.settings.trace_draws
            per_chain[f"{c_dir}/trace"] = ((ens.n_chains, draws, len(rows)),
                                           {c.index: _trace_rows(c.trace, draws) for c in ens.local})
            per_chain[f"{c_dir}/final_t"] = ((ens.n_chains, ens.polytope.dim),
                                             {c.index: c.state.t for c in ens.local})
            attrs_g.update(max_slack_drift=max(c.max_drift for c in chains),
                           max_violation=max(c.max_violation for c in chains),
                           degenerate_chords=sum(c.degenerate for c in chains),
                           acceptance=sum(c.accepted for c in chains)
                           / max(1, sum(c.batches.recorded for c in chains) * ens.polytope.dim),
                           tau_status=diag["tau_status"])
        group_attrs[g] = attrs_g

    attrs = {
        "scene": scene.to_toml(),
        "identity": hdf5.identity_text(identity(scene)),
        "version": __version__,
        "ranks": comm.size,
        "wall_seconds": wall + sum(earlier),
        "segments": len(earlier) + 1,
        "steps": int(steps),
        "baseline": "sampled" if sampled_reference else "exact-symmetry",
        "writer": writer,
        "estimator": "exact" if polytopes[0].exact_point else "point",
        "stop_reason": stop_reason,
        "warnings": warnings,
        "method": method,
    }
    if writer == "mpio":
        hdf5.write_run_mpio(out_path, comm, datasets, attrs, group_attrs, per_chain)
    else:
        gathered_rows = {name: (shape, _merge_rows(comm, rows_)) for name, (shape, rows_) in per_chain.items()}
        if comm.rank == 0:
            hdf5.write_run(out_path, datasets, attrs, group_attrs, gathered_rows)
    comm.barrier()
    if comm.rank == 0:
        if stopped:
            ckpt.add_segment(wall)
        else:
            ckpt.remove()
    return {"status": "stopped" if stopped else "complete", "datasets": datasets, "attrs": attrs,
            "path": out_path}


def _pool(ensembles, rows, p, w, depths, M):
    """Pool all ranks' chains: summaries of both ensembles, trace diagnostics, the chains."""
    chains = [ens.gather() if ens.sampled else [] for ens in ensembles]
    summaries = [_summary(c, ens.polytope, rows) for c, ens in zip(chains, ensembles)]
    if len(summaries) == 1:
        summaries.append(exact_summary(np.repeat(p + (np.asarray(depths) - 1) * w, M)))
    diagnostics = [_trace_diagnostics(c, len(rows)) if ens.sampled else None
                   for c, ens in zip(chains, ensembles)]
    return {"chains": chains, "summaries": summaries, "diagnostics": diagnostics}


def _target_reached(state, F, target, M, rows):
    """Whether a target run may stop, and a one-line account of why not."""
    loaded, reference = state["summaries"]
    _, G_err = response(loaded, reference, F)
    deep = rows >= M  # depth 1 is the load itself
    worst_err = float(np.nanmax(G_err[deep])) if deep.any() else 0.0
    rhats, ess = [], []
    for summary, diag in zip(state["summaries"], state["diagnostics"]):
        if summary.exact or diag is None:
            continue
        rhats += [summary.rhat, diag["rhat"]]
        ess.append(diag["ess_bulk"])
    worst_rhat = max((float(np.nanmax(r)) for r in rhats if np.isfinite(r).any()), default=1.0)
    min_ess = min((float(np.nanmin(e)) for e in ess if np.isfinite(e).any()), default=np.inf)
    ok = worst_err <= target and worst_rhat <= RHAT_LIMIT and min_ess >= ESS_TARGET
    line = (f"worst G_err {worst_err:.3g} (target {target}), worst R-hat {worst_rhat:.4f}, "
            f"smallest bulk ESS {min_ess:.0f}")
    return ok, line


def _trace_rows(trace, draws):
    out = np.full((draws, trace.values.shape[1]), np.nan)
    n = trace.n_draws
    out[:n] = trace.values[:n]
    return out


def _merge_rows(comm, rows):
    """Rank 0 gets every rank's ``{chain: row}`` in one dict."""
    parts = comm.gather(rows, root=0) if comm.size > 1 else [rows]
    if comm.rank != 0:
        return None
    merged = {}
    for part in parts:
        merged.update(part)
    return merged


def _choose_writer(scene, comm) -> str:
    wanted = scene["output.writer"]
    mpi_h5 = hdf5.has_parallel_hdf5()
    if wanted == "mpio" and not mpi_h5:
        raise SceneError("output.writer = \"mpio\" needs h5py built with MPI; this h5py has none")
    if wanted == "auto":
        return "mpio" if (mpi_h5 and comm.size > 1) else "gather"
    return wanted


def _max_op():
    from mpi4py import MPI
    return MPI.MAX


def _warnings(loaded, reference, polytope, diagnostics) -> list[str]:
    out = []
    if polytope.exact_point:
        out.append("mu = 0: the ensemble is a single point; it was computed exactly, nothing sampled")
    for name, s, diag in zip(ENSEMBLES, (loaded, reference), diagnostics + [None]):
        if s.exact:
            continue
        worst = [r[np.isfinite(r)].max() for r in (s.rhat, diag["rhat"] if diag else np.array([]))
                 if np.isfinite(r).any()]
        if worst and max(worst) > RHAT_LIMIT:
            out.append(f"{name}: worst R-hat {max(worst):.3f} > {RHAT_LIMIT}: not converged, "
                       "error bars are not to be trusted")
        ess = s.ess[np.isfinite(s.ess)]
        if ess.size and ess.min() < 100:
            out.append(f"{name}: smallest ESS {ess.min():.0f} < 100: MCSE is itself uncertain")
    return out
