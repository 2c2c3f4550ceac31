"""One scene, end to end: build, sample both ensembles, estimate, write.

This is the layer under the command line.  It takes a validated
:class:`~mpiforce.scene.Scene` and a communicator, and uses every layer
below: model, chains, analysis and store.  Every decision that can fail is
taken on rank 0 and broadcast, so all ranks raise the same error together
instead of leaving the others waiting in a collective.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from . import __version__
from .analysis.diagnostics import EnsembleSummary, exact_summary, summarize_chains
from .analysis.response import response
from .chains.run import ChainRunner, ChainSettings, ProgressLine, chains_of_rank, gather_chains
from .errors import SceneError
from .model import MODEL_VERSION, hexagonal_packing, rectangular_packing
from .store import hdf5
from .store.checkpoint import Checkpoint, checkpoint_dir

RHAT_LIMIT = 1.01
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
    return ChainSettings(method=scene["sampler.method"], sweeps=scene["sampler.sweeps"],
                         burn_in=scene["sampler.burn_in"], seed=scene["sampler.seed"],
                         n_batches=scene["sampler.batches"],
                         refresh_every=scene["sampler.refresh_every"],
                         trace_draws=scene["sampler.trace_draws"])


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
        raise SceneError(error)
    return value


def _prepare_output(scene, out_path, force, resume):
    """Rank 0: check the output and the checkpoint; returns ``"fresh"``, ``"resume"`` or ``"complete"``."""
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

    def __init__(self, polytope, scene, ensemble, rows, comm):
        self.polytope, self.ensemble, self.comm = polytope, ensemble, comm
        self.runner = ChainRunner(polytope, chain_settings(scene), ensemble, rows)
        self.mine = chains_of_rank(scene["sampler.chains"], comm.rank, comm.size)
        self.n_chains = scene["sampler.chains"]
        self.local = []

    def run(self, ckpt, resume, every, should_stop, progress):
        last_saved = {}

        def on_block(chain):
            if progress is not None:
                progress(chain)
            if chain.done // every > last_saved[chain.index] // every:
                ckpt.save(chain)
                last_saved[chain.index] = chain.done

        for c in self.mine:
            chain = ckpt.load(self.ensemble, c) if resume else None
            chain = chain or self.runner.new_chain(c)
            self.local.append(chain)
            last_saved[c] = chain.done
            if chain.done >= self.runner.total():
                continue
            finished = self.runner.advance(chain, should_stop=should_stop, on_block=on_block)
            if last_saved[c] != chain.done:
                ckpt.save(chain)
            if not finished:
                break
        # Chains this rank never reached still belong in the result, as they were.
        started = {c.index for c in self.local}
        for c in self.mine:
            if c not in started:
                self.local.append((ckpt.load(self.ensemble, c) if resume else None) or self.runner.new_chain(c))

    def gather(self):
        """Light copies of every rank's chains (no traces), in chain order, on every rank."""
        light = [_light(c) for c in self.local]
        return gather_chains(self.comm, light)


def _light(chain):
    import copy
    c = copy.copy(chain)
    c.radius = chain.state.radius
    c.trace = None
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
    """
    out_path = str(out_path or scene["output.path"])
    status = _on_root(comm, lambda: _prepare_output(scene, out_path, force, resume))
    if status == "complete":
        return {"status": "already-complete", "path": out_path, "attrs": {}, "datasets": {}}
    resuming = status == "resume"
    ckpt = Checkpoint(checkpoint_dir(out_path), identity(scene))
    writer = _choose_writer(scene, comm)

    L, M = scene["packing.layers"], scene["packing.width"]
    F = float(scene["load.overload"])
    p, w = float(scene["load.pressure"]), float(scene["load.gravity"])
    depths = scene.recorded_depths()
    rows = np.concatenate([(z - 1) * M + np.arange(M) for z in depths])
    method = scene["sampler.method"]
    sampled_reference = scene["sampler.baseline"] == "sampled"

    polytopes = [build_polytope(scene)]
    if sampled_reference:
        polytopes.append(build_polytope(scene, overload=0.0))
    _warm_up(polytopes[0], scene, rows)
    ensembles = [_Ensemble(P, scene, e, rows, comm) for e, P in enumerate(polytopes)]

    comm.barrier()
    start = time.perf_counter()
    for ens, label in zip(ensembles, ("loaded", "reference")):
        if ens.polytope.exact_point:
            continue
        progress = (ProgressLine(label, ens.n_chains, ens.runner.total(), stream)
                    if comm.rank == 0 else None)
        ens.run(ckpt, resuming, scene["sampler.checkpoint_every"], should_stop, progress)
    wall = comm.allreduce(time.perf_counter() - start, op=_max_op())
    earlier = _on_root(comm, ckpt.segments) if resuming else []

    gathered = [ens.gather() for ens in ensembles]
    summaries = [_summary(g, ens.polytope, rows) for g, ens in zip(gathered, ensembles)]
    loaded = summaries[0]
    reference = summaries[1] if sampled_reference else exact_summary(np.repeat(p + (np.asarray(depths) - 1) * w, M))
    total = ensembles[0].runner.total()
    stopped = any(c.done < total for g, ens in zip(gathered, ensembles) if not ens.polytope.exact_point for c in g)

    G, G_err = response(loaded, reference, F)
    warnings = _warnings(loaded, reference, polytopes[0])
    if stopped:
        warnings.insert(0, "stopped by a signal before the end: partial result; resume to finish")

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
    group_attrs = {}
    per_chain = {}
    steps = 0
    for e, name in enumerate(("loaded", "reference")):
        summary = loaded if e == 0 else reference
        g = f"/ensembles/{name}"
        datasets[f"{g}/mean_W"] = grid(summary.mean)
        datasets[f"{g}/mcse_W"] = grid(summary.mcse)
        datasets[f"{g}/ess_W"] = grid(summary.ess)
        datasets[f"{g}/rhat_W"] = grid(summary.rhat)
        datasets[f"{g}/var_W"] = grid(summary.var)
        attrs_g = {"sampled": not summary.exact, "draws": summary.draws}
        if e < len(ensembles) and not ensembles[e].polytope.exact_point:
            chains, ens = gathered[e], ensembles[e]
            steps += sum(c.steps for c in chains)
            c_dir = f"/chains/{name}"
            datasets[f"{c_dir}/sweeps_done"] = np.array([c.done for c in chains])
            datasets[f"{c_dir}/batch_count"] = np.array([c.batches.count for c in chains])
            datasets[f"{c_dir}/batch_mean"] = np.array([c.batches.mean for c in chains])
            datasets[f"{c_dir}/batch_m2"] = np.array([c.batches.m2 for c in chains])
            datasets[f"{c_dir}/batch_size"] = np.array([c.batches.batch_size for c in chains])
            datasets[f"{c_dir}/recorded_grains"] = rows
            if method == "ball-walk":
                datasets[f"{c_dir}/radius"] = np.array([c.radius for c in chains])
            n_obs = len(rows)
            draws = ens.runner.settings.trace_draws
            per_chain[f"{c_dir}/trace"] = ((ens.n_chains, draws, n_obs),
                                           {c.index: _trace_rows(c.trace, draws) for c in ens.local})
            per_chain[f"{c_dir}/trace_thin"] = ((ens.n_chains,), {c.index: c.trace.thin for c in ens.local})
            per_chain[f"{c_dir}/final_t"] = ((ens.n_chains, ens.polytope.dim),
                                             {c.index: c.state.t for c in ens.local})
            attrs_g.update(max_slack_drift=max(c.max_drift for c in chains),
                           max_violation=max(c.max_violation for c in chains),
                           degenerate_chords=sum(c.degenerate for c in chains),
                           acceptance=sum(c.accepted for c in chains)
                           / max(1, sum(c.batches.recorded for c in chains) * ens.polytope.dim))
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
        "stop_reason": "signal" if stopped else "sweeps",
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


def _warnings(loaded, reference, polytope) -> list[str]:
    out = []
    if polytope.exact_point:
        out.append("mu = 0: the ensemble is a single point; it was computed exactly, nothing sampled")
    for name, s in (("loaded", loaded), ("reference", reference)):
        if s.exact:
            continue
        finite = s.rhat[np.isfinite(s.rhat)]
        if finite.size and finite.max() > RHAT_LIMIT:
            out.append(f"{name}: worst R-hat {finite.max():.3f} > {RHAT_LIMIT}: not converged, "
                       "error bars are not to be trusted")
        ess = s.ess[np.isfinite(s.ess)]
        if ess.size and ess.min() < 100:
            out.append(f"{name}: smallest ESS {ess.min():.0f} < 100: MCSE is itself uncertain")
    return out
