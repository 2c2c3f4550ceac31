"""One scene, end to end: lock, build, sample both ensembles in rounds, pool, write."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np

from ..analysis.criteria import target_verdict
from ..analysis.response import response
from ..errors import SceneError
from ..store import ENSEMBLES, Checkpoint, OutputFileError, RunResult, checkpoint_dir, has_parallel_hdf5, write_result
from .assemble import assemble_result
from .collective import JobStop, max_over_ranks, on_every_rank, on_root
from .ensemble import RankChains, pool, rhats_and_bulk_ess
from .output import OutputLock, prepare_output
from .progress import ProgressLine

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


def run_scene(plan, comm, out_path=None, force=False, resume=False, stream=sys.stderr,
              should_stop=None) -> RunOutcome:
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
    stream : file
        Where rank 0 prints progress lines.
    should_stop : callable, optional
        This rank's stop flag (a signal handler's), polled between blocks
        of sweeps.  When it turns true on any rank, every rank checkpoints
        its chains at its next block boundary (:class:`~mpiforce.run.collective.JobStop`)
        and the run stops with ``stop_reason = "signal"``.

    Notes
    -----
    With ``sampler.target_G_err`` the chains run in rounds of ``sweeps``
    recorded sweeps, up to ``max_sweeps``; after each round the ranks pool
    their chains and stop once :func:`~mpiforce.analysis.criteria.target_verdict`
    says so.  Round ends are fixed sweep counts, so the decision, and the
    result, do not depend on the ranks or on interruptions.
    """
    if out_path is not None:
        plan = plan.with_output(out_path)
    lock = OutputLock(plan.output.path)
    try:
        status = on_root(comm, lambda: prepare_output(plan, force, resume, lock))
        if status == "complete":
            return RunOutcome("already-complete", plan.output.path)
        return _sample(plan, comm, status == "resume", stream, should_stop)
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


def _sample(plan, comm, resuming, stream, should_stop) -> RunOutcome:
    """The body of :func:`run_scene`, once the output is locked and checked."""
    out_path = plan.output.path
    ckpt = Checkpoint(checkpoint_dir(out_path), plan.identity())
    writer = on_every_rank(comm, lambda: choose_writer(plan.output.writer, comm))
    s = plan.sampler
    rows = plan.recorded_rows
    polytopes = [plan.polytope()] + ([plan.polytope(reference=True)] if s.baseline == "sampled" else [])
    exact_reference = None if s.baseline == "sampled" else polytopes[0].exact_baseline().ravel()[rows]
    ensembles = on_every_rank(comm, lambda: [RankChains(P, s, e, rows, comm, ckpt, resuming)
                                             for e, P in enumerate(polytopes)])
    ensembles[0].runner.warm_up()  # compile before the clock starts
    sampled = [ens for ens in ensembles if ens.sampled]
    ends = s.round_ends()
    if s.target_run:
        furthest = max([ens.furthest() for ens in sampled], default=0)
        ends = [e for e in ends if e >= furthest] or ends[-1:]

    stop = JobStop(comm, should_stop)
    comm.barrier()
    start = time.perf_counter()
    stop_reason, pooled = "sweeps", None  # pooled: the chains of the last completed round (target runs)
    for until in ends:
        for ens, label in zip(ensembles, ENSEMBLES):
            if ens.sampled:
                progress = ProgressLine(label, ens.n_chains, until, stream) if comm.rank == 0 else None
                ens.run(until, stop, progress)
        if stop.max_over_ranks(any(c.done < until for ens in sampled for c in ens.local)):
            stop_reason = "signal"
            break
        if s.target_run:
            pooled = pool(ensembles, rows, exact_reference)
            reached, line = _target_verdict(plan, pooled, rows)
            if comm.rank == 0:
                print(f"mpiforce: round at {until - s.burn_in} sweeps: {line}", file=stream, flush=True)
            if reached:
                stop_reason = "target"
                break
            if until == ends[-1]:
                stop_reason = "max_sweeps"
    stop.close()
    wall = max_over_ranks(comm, time.perf_counter() - start)
    earlier = on_root(comm, ckpt.segments) if resuming else []

    if pooled is None or stop_reason == "signal":
        pooled = pool(ensembles, rows, exact_reference)
    result = assemble_result(plan, comm, ensembles, pooled, stop_reason=stop_reason,
                             wall_seconds=wall + sum(earlier), segments=len(earlier) + 1, writer=writer,
                             polytope=polytopes[0])
    try:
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
            ckpt.remove()
    return RunOutcome("stopped" if stopped else "complete", out_path, result)


def _target_verdict(plan, pooled, rows):
    """Whether a target run may stop after this round, and a one-line account of why not."""
    loaded, reference = pooled.summaries
    _, G_err = response(loaded, reference, plan.load.overload)
    deep = rows >= plan.packing.width  # depth 1 is the load itself
    worst_err = float(np.nanmax(G_err[deep])) if deep.any() else 0.0
    rhats, ess = rhats_and_bulk_ess(pooled)
    return target_verdict(worst_err, plan.sampler.target_G_err, rhats, ess)
