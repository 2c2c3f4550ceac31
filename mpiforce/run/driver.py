"""One scene, end to end: lock, build, sample both ensembles in rounds, pool, write."""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

import numpy as np

from ..analysis.criteria import target_verdict
from ..analysis.response import response
from ..errors import SceneError
from ..store import (Checkpoint, CheckpointError, OutputFileError, RunResult, checkpoint_dir, has_parallel_hdf5,
                     write_result)
from .assemble import assemble_result
from .collective import JobStop, max_over_ranks, on_every_rank, on_root
from .ensemble import RankChains, pool, rhats_and_bulk_ess
from .output import OutputLock, create_checkpoint, prepare_output
from .progress import RunProgress

EXIT_STOPPED = 3  # stopped by a signal; resume to continue


@dataclass
class RunOutcome:
    """What :func:`run_scene` did.

    Attributes
    ----------
    status : str
        ``"complete"``, ``"stopped"`` (by a signal; checkpointed) or
        ``"already-complete"`` (``--resume`` on a finished output: nothing done).
    path : str
    result : RunResult or None
        What was written (per-chain rows: this rank's); None if nothing was.
    """

    status: str
    path: str
    result: RunResult | None = None


def run_scene(plan, comm, out_path=None, force=False, resume=False, stream=None,
              should_stop=None, resume_command=None) -> RunOutcome:
    """Run a scene on all ranks of ``comm`` and write its output file.

    Parameters
    ----------
    plan : RunPlan
        From :func:`~mpiforce.run.plan.load_scene`.
    comm : communicator
        ``mpi4py.MPI.COMM_WORLD`` under mpirun, or ``COMM_SELF``.
    out_path : str, optional
        Overrides ``output.path``.
    force : bool
        Replace an existing output file and start over an old checkpoint.
    resume : bool
        Continue from the checkpoint beside the output, if there is one.
    stream : file, optional
        Where rank 0 shows progress (default: ``sys.stderr`` at the time of the call).
    should_stop : callable, optional
        This rank's stop flag (a signal handler's), polled between blocks
        of sweeps.  When it turns true on any rank, every rank checkpoints
        its chains at its next block boundary (:class:`~mpiforce.run.collective.JobStop`)
        and the run stops with ``stop_reason = "signal"``.
    resume_command : callable, optional
        ``resume_command({key: (old, new)})``: the command line that resumes a
        checkpoint or output of other values, for the refusal's message
        (:func:`~mpiforce.run.output.mismatch_message`).

    Notes
    -----
    With ``sampler.target_G_err`` the chains run in rounds of ``sweeps``
    recorded sweeps, up to ``max_sweeps``; after each round the ranks pool
    their chains and stop once :func:`~mpiforce.analysis.criteria.target_verdict`
    says so.  Round ends are fixed sweep counts, so the decision, and the
    result, do not depend on the ranks or on interruptions.

    ``resume`` with more sweeps (a larger ``sampler.sweeps``, a smaller
    ``target_G_err`` or a larger ``max_sweeps``) extends the run: the same
    chains continue from their checkpoint, which a finished run keeps, and
    the result is bit for bit that of a run asked for the larger number
    from the start (:func:`~mpiforce.run.output.extension_refused`).
    """
    if out_path is not None:
        plan = plan.with_output(out_path)
    progress = RunProgress(comm, stream)
    lock = OutputLock(plan.output.path)
    try:
        status = on_root(comm, lambda: prepare_output(plan, force, resume, lock, resume_command))
        if status == "complete":
            return RunOutcome("already-complete", plan.output.path)
        # Built before a new checkpoint exists, so that a scene with no ensemble (walls too weak for the
        # load) leaves none behind.
        with progress.stage(_model_stage(plan)):
            polytopes = on_every_rank(comm, lambda: [plan.polytope()] + (
                [plan.polytope(reference=True)] if plan.sampler.baseline == "sampled" else []))
        if status == "fresh":
            on_root(comm, lambda: create_checkpoint(plan))
        return _sample(plan, polytopes, progress, comm, status, should_stop)
    finally:
        lock.release()


def choose_writer(wanted: str, comm) -> str:
    """``"mpio"`` or ``"gather"``: ``auto`` takes the parallel writer on more than one rank where h5py has it."""
    mpi_h5 = has_parallel_hdf5()
    if wanted == "mpio" and not mpi_h5:
        raise SceneError("output.writer = \"mpio\" needs h5py built with MPI; this h5py has none")
    if wanted == "auto":
        return "mpio" if (mpi_h5 and comm.size > 1) else "gather"
    return wanted


def _sample(plan, polytopes, progress, comm, status, should_stop) -> RunOutcome:
    """The body of :func:`run_scene`, once the output is locked and checked; ``polytopes``: loaded[, reference]."""
    out_path = plan.output.path
    resuming = status in ("resume", "extend")
    ckpt = Checkpoint(checkpoint_dir(out_path), plan.identity())
    writer = on_every_rank(comm, lambda: choose_writer(plan.output.writer, comm))
    s = plan.sampler
    rows = plan.recorded_rows
    exact_reference = None if s.baseline == "sampled" else polytopes[0].exact_baseline().ravel()[rows]
    with _starts_stage(progress, s, len(polytopes), resuming, polytopes[0].is_single_point):
        ensembles = on_every_rank(comm, lambda: [RankChains(P, s, e, rows, comm, ckpt, resuming)
                                                 for e, P in enumerate(polytopes)])
    with progress.stage("compiling the kernels (numba, cached after the first run)"):
        ensembles[0].runner.warm_up()  # compile before the clock starts
    sampled = [ens for ens in ensembles if ens.sampled]
    ends = s.round_ends()
    if s.target_run:
        furthest = max([ens.furthest() for ens in sampled], default=0)
        ends = [e for e in ends if e >= furthest] or ends[-1:]
    progress.start(sampled, s.burn_in, ends[-1])
    if status == "extend":
        progress.note(f"extending the run: the same chains continue from their checkpoint to {_extended_to(plan)}")

    stop = JobStop(comm, should_stop)
    comm.barrier()
    start = time.perf_counter()
    stop_reason, pooled = "sweeps", None  # pooled: the chains of the last completed round (target runs)
    all_ends = s.round_ends()
    for until in ends:
        round_no = all_ends.index(until) + 1  # counted from the run's start, also when resumed
        for ens in ensembles:
            if ens.sampled:
                ens.run(until, stop, progress.on_block)
        progress.end_round()
        if stop.max_over_ranks(any(c.done < until for ens in sampled for c in ens.local)):
            stop_reason = "signal"
            break
        if s.target_run:
            pooled = pool(ensembles, rows, exact_reference)
            reached, line, worst_err = _target_verdict(plan, pooled, rows)
            progress.note(f"round {round_no} at {until - s.burn_in} sweeps: {line}")
            _show_target(progress, plan, worst_err, until, ends, len(sampled), round_no)
            if reached:
                stop_reason = "target"
                progress.finish_target(f"target reached: worst G_err {worst_err:.3g} <= {s.target_G_err:g} "
                                       f"after round {round_no} ({until - s.burn_in} sweeps a chain)")
                break
            if until == ends[-1]:
                stop_reason = "max_sweeps"
                progress.finish_target(f"max_sweeps reached: worst G_err {worst_err:.3g} (target "
                                       f"{s.target_G_err:g}) after {until - s.burn_in} sweeps a chain")
    progress.close()
    stop.close()
    wall = max_over_ranks(comm, time.perf_counter() - start)
    earlier = on_root(comm, ckpt.segments) if resuming else []

    with progress.stage("pooling the chains and their diagnostics"):
        if pooled is None or stop_reason == "signal":
            pooled = pool(ensembles, rows, exact_reference)
        result = assemble_result(plan, comm, ensembles, pooled, stop_reason=stop_reason,
                                 wall_seconds=wall + sum(earlier), segments=len(earlier) + 1, writer=writer,
                                 polytope=polytopes[0])
    try:
        with progress.stage(f"writing {out_path}"):
            write_result(out_path, result, comm)
    except OutputFileError as exc:
        exc.args = (f"{exc}; the checkpoint is kept: make room and run again with --resume",)
        raise
    comm.barrier()
    stopped = stop_reason == "signal"
    if comm.rank == 0:
        if stopped:
            ckpt.add_segment(wall)
        else:
            try:
                ckpt.finish(wall)  # kept: the chains' states, to extend the run later
            except CheckpointError:
                pass  # the checkpoint went away during the run: the output stands, it cannot be extended
    return RunOutcome("stopped" if stopped else "complete", out_path, result)


def _target_verdict(plan, pooled, rows):
    """Whether a target run may stop after this round, a one-line account of why not, and the worst ``G_err``."""
    loaded, reference = pooled.summaries
    _, G_err = response(loaded, reference, plan.load.overload)
    deep = plan.packing.response_rows(rows)  # a lattice: below depth 1 (the load itself); a network: every W
    worst_err = float(np.max(G_err[deep])) if deep.any() else 0.0  # NaN where one cannot be computed: not reached
    rhats, ess = rhats_and_bulk_ess(pooled)
    return (*target_verdict(worst_err, plan.sampler.target_G_err, rhats, ess), worst_err)


def _extended_to(plan) -> str:
    """What an extended run now asks for, in its scene's keys."""
    s = plan.sampler
    if s.target_run:
        return f"sampler.target_G_err = {s.target_G_err:g}, sampler.max_sweeps = {s.max_sweeps}"
    return f"sampler.sweeps = {s.sweeps}"


def _starts_stage(progress, sampler, n_ensembles: int, resuming: bool, single_point: bool = False):
    """The stage of the dispersed starts' linear programmes (minutes on a large packing), or nothing."""
    if sampler.start != "dispersed" or single_point:
        return contextlib.nullcontext()
    if resuming:  # a chain that had not reached its first checkpoint starts again from its seed.  Written to a
        # log only once sampling starts: a tampered checkpoint found here stays the one line the command prints.
        return progress.stage("restoring the chains from their checkpoints (a dispersed start, one linear "
                              "programme, for each chain that has none)")
    n = sampler.chains * n_ensembles
    return progress.stage(f"choosing {n} dispersed starting points (a linear programme each)", now=True)


def _model_stage(plan) -> str:
    """What the first start-up stage says: the packing being built."""
    return f"building the model ({plan.packing.describe()})"


def _show_target(progress, plan, worst_err, until, ends, n_sampled, round_no) -> None:
    """A target run's round and precision against its target, on the progress display."""
    s = plan.sampler
    later = [e for e in ends if e > until]
    progress.target(worst_err, s.target_G_err, until - s.burn_in, s.burn_in, later[0] if later else until, ends[-1],
                    n_sampled * s.chains, round_no)
