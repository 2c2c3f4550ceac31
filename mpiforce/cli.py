"""The command line (docs/reference.md, "Commands").

``mpiforce run | export | export-arviz | report | slurm``.  The only place that takes
``MPI.COMM_WORLD``; every layer below gets the communicator passed in.  A
user error prints one line and exits with status 2, never a traceback.
The grammar is :mod:`mpiforce.cli_parser`'s, the process's signals and exit
:mod:`mpiforce.process`'s, the ``.npz`` format of ``export``
:mod:`mpiforce.store.polytope_file`'s.
"""

from __future__ import annotations

import sys

from .cli_parser import ARGUMENT_HELP, EXAMPLES, _parser, with_help  # noqa: F401
from .errors import SceneError
from .process import (Interrupted, InterruptOnSignal, StopFlag, exit_process, launcher_rank,  # noqa: F401
                      mpi_world, on_rank_zero, one_line, os_write_stderr)


def refuse_conflicting_flags(args) -> None:
    """Options that contradict each other are a user error, not a silent choice."""
    if getattr(args, "resume", False) and getattr(args, "force", False):
        raise SceneError("--resume and --force contradict each other: --resume continues the checkpoint and keeps "
                         "the output, --force discards both and starts over; give one of them")


def _checked_plan(args):
    """The run's plan, after the checks each rank makes alone: the scene, and an output that is not the scene."""
    from .run import load_scene
    from .store import check_not_input
    plan = load_scene(args.scene, args.set)
    if args.output is not None:
        plan = plan.with_output(args.output)
    check_not_input(plan.output.path, [args.scene])
    return plan


EXIT_NOT_CONVERGED = 4  # with --require-converged


def run_command(args, changes=(), resume=True) -> str:
    """The ``mpiforce run`` command line of ``args``, ``--resume``, with ``changes`` ``{key: value}`` as ``--set``.

    The user's own ``--set`` of a changed key is dropped; a value of None
    (a key the scene should not set) is said after the command.
    """
    import shlex

    from .scene import parse_override, toml_value
    changes = dict(changes)
    sets = [text for text in args.set if parse_override(text)[0] not in changes]
    sets += [f"{k}={toml_value(v)}" for k, v in changes.items() if v is not None]
    words = ["mpiforce", "run", args.scene] + (["-o", args.output] if args.output else []) + \
        (["--resume"] if resume else []) + [w for text in sets for w in ("--set", text)]
    unset = [k for k, v in changes.items() if v is None]
    return shlex.join(words) + (f" (with {', '.join(unset)} not set in the scene)" if unset else "")


def ranks_notice(plan, comm) -> str | None:
    """A note when more ranks run than there are chains: the extra ranks have nothing to do."""
    chains = plan.sampler.chains
    if comm.size <= chains:
        return None
    idle = comm.size - chains
    return (f"note: {comm.size} ranks but sampler.chains = {chains}: {idle} rank{'s' if idle > 1 else ''} will "
            f"sit idle (chains are not split over ranks); set sampler.chains >= {comm.size} to use them all")


def last_line(args, result, status) -> tuple[str, bool]:
    """The run's one closing line (its verdict, and what to do) and whether it converged."""
    from .analysis.verdict import extension, run_verdict
    v = run_verdict(result)
    if v.converged:
        return v.line(), True
    if status == "stopped":
        return v.line(f"resume: {run_command(args)}"), False
    ext = extension(result)
    if ext is not None:
        key, value = ext
        return v.line(f"extend it (an estimate, from G_err ~ 1/sqrt(sweeps), the bulk ESS and tau): "
                      f"{run_command(args, {key: value})}"), False
    return v.line("see the warnings above"), False


def cmd_run(args, comm, stream=None, should_stop=None):
    from .run import EXIT_STOPPED, check_memory, on_every_rank, run_scene
    stream = stream or sys.stderr
    plan = on_every_rank(comm, lambda: _checked_plan(args))
    check_memory(plan, comm)
    notice = ranks_notice(plan, comm)
    if notice and comm.rank == 0:
        print(f"mpiforce: {notice}", file=stream, flush=True)
    outcome = run_scene(plan, comm, force=args.force, resume=args.resume, stream=stream, should_stop=should_stop,
                        resume_command=lambda differ: run_command(args, {k: old for k, (old, _) in differ.items()}))
    converged = True
    if outcome.status == "already-complete":
        from .store import read_result
        if comm.rank == 0:
            line, converged = last_line(args, read_result(outcome.path), "complete")
            print(f"mpiforce: {outcome.path} is already complete; nothing to do", file=stream)
            print(f"mpiforce: {line}", file=stream)
    else:
        r = outcome.result
        assert r is not None  # a run that sampled (completed or stopped by a signal) has its result
        if comm.rank == 0:
            verb = "wrote" if outcome.status == "complete" else "stopped by a signal; checkpointed and wrote partial"
            print(f"mpiforce: {verb} {outcome.path} ({r.steps} steps, {r.wall_seconds:.2f} s sampling)", file=stream)
            for w in r.warnings:
                print(f"mpiforce: warning: {w}", file=stream)
            line, converged = last_line(args, r, outcome.status)
            print(f"mpiforce: {line}", file=stream)
        if outcome.status == "stopped":
            return EXIT_STOPPED
    if comm.size > 1:
        converged = comm.bcast(converged, root=0)
    return EXIT_NOT_CONVERGED if args.require_converged and not converged else 0


def cmd_export(args):
    from .run import check_export_memory, load_scene
    from .store import check_writable
    from .store.polytope_file import check_dense, polytope_arrays, write_polytope_file
    plan = load_scene(args.scene, args.set, allow_reference=True)
    out = check_writable(args.output or default_output(plan.output.path, ".npz"), force=args.force,
                         inputs=[args.scene])
    if not args.sparse:  # before anything is built: the dense matrices' sizes are known exactly
        check_dense(plan.packing.size())
    check_export_memory(plan, dense=not args.sparse)
    P = plan.polytope()
    write_polytope_file(out, polytope_arrays(P, plan.scene.to_toml(), args.sparse), args.force, inputs=[args.scene])
    print(export_summary(out, plan, P, args.sparse), file=sys.stderr)
    return 0


def default_output(path, suffix: str) -> str:
    """``path`` with ``suffix`` in place of ``.h5`` (or added).

    The default ``-o`` of ``export`` and ``export-arviz``.
    """
    from pathlib import Path
    path = Path(path)
    return str(path.with_suffix(suffix) if path.suffix == ".h5" else path.with_name(path.name + suffix))


def export_summary(path, plan, polytope, sparse: bool) -> str:
    """The line ``export`` prints: what it wrote, and how big."""
    m, d = polytope.A.shape
    return (f"mpiforce: wrote {path}: {plan.scene.kind} L = {polytope.layers}, M = {polytope.width}, "
            f"F = {plan.load.overload:g}; A is {m} x {d} ({'CSR parts' if sparse else 'dense'}), "
            f"{polytope.A.nnz} nonzeros; W = C t + w0 over {polytope.layers * polytope.width} grains")


def cmd_slurm(args, stream=None):
    import os
    from pathlib import Path

    from .run import load_scene
    from .slurm import render_sbatch
    from .version import __version__
    if args.output and len(args.scenes) > 1:
        raise SceneError("slurm: -o names one output; a job array writes each scene's own output.path")
    names = []
    for path in args.scenes:
        names.append(load_scene(path).name)  # refuse a bad scene now, not on the cluster
    outputs = [str(Path(args.output).resolve())] if args.output else None
    text = render_sbatch(
        [str(Path(p).resolve()) for p in args.scenes], outputs, ntasks=args.ntasks, time=args.time,
        partition=args.partition, account=args.account, mem=args.mem, nodes=args.nodes, preamble=args.preamble,
        launcher=args.launcher, job_name=names[0] if len(names) == 1 else "mpiforce-array",
        workdir=str(Path.cwd()), python=sys.executable, version=__version__, run_as_root=(os.geteuid() == 0))
    (stream or sys.stdout).write(text)
    return 0


def cmd_report(args):
    from .analysis.report import write_report
    text, files = write_report(args.run, args.output, qmodel=args.qmodel, force=args.force)
    sys.stdout.write(text)
    for f in files:
        print(f"mpiforce: wrote {f}", file=sys.stderr)
    return 0


def main(argv=None, comm=None) -> int:
    """Entry point; see :func:`_main`.  numpy's RuntimeWarnings (overflow, NaN) are not shown: what they mean
    for a result is in its warnings (a NaN ``G_err`` is said there), and stderr keeps to one line per problem."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return _main(argv, comm)


def _main(argv=None, comm=None) -> int:
    """Entry point; returns the exit status (0; 2 for a user error; 3 stopped by a signal, checkpointed).

    Under mpirun a user error is decided on every rank alike: rank 0 prints
    the one line and every rank returns 2.  An error that only one rank
    meets while the others carry on (a full disk while it checkpoints)
    aborts the whole job instead, so that no rank waits forever.
    """
    comm = comm or mpi_world()
    flag = None
    try:
        try:
            args = _parser().parse_args(argv)
            refuse_conflicting_flags(args)
        except SceneError as exc:
            exc.collective = True  # every rank has the same command line
            raise
        if args.command == "run":
            flag = StopFlag().install()  # before the heavy imports: no signal is lost from here on
            if comm is None:
                from mpi4py import MPI
                comm = MPI.COMM_WORLD
            flag.loud = comm.rank == 0
            return cmd_run(args, comm, should_stop=flag)
        if args.command == "slurm":
            return cmd_slurm(args)
        flag = InterruptOnSignal().install()
        return on_rank_zero(comm, lambda: _file_command(args))
    except SceneError as exc:
        if comm is not None and comm.size > 1:
            if not exc.collective:
                # Only this rank failed: the others would wait for it forever.
                print(f"mpiforce: error on rank {comm.rank}: {one_line(str(exc))}", file=sys.stderr, flush=True)
                comm.Abort(2)
            if comm.rank != 0:
                return 2
        elif comm is None and exc.collective and launcher_rank() not in (None, 0):
            return 2  # MPI is not up yet (a bad command line): rank 0 of the launcher says it
        print(f"mpiforce: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Interrupted) as exc:
        import signal
        signum = getattr(exc, "signum", signal.SIGINT)
        kept = "; the last checkpoint is kept: run again with --resume" if flag.__class__ is StopFlag else ""
        print(f"\nmpiforce: interrupted by {signal.Signals(signum).name}; no output was written{kept}",
              file=sys.stderr, flush=True)
        if comm is not None and comm.size > 1 and flag.__class__ is StopFlag:
            comm.Abort(128 + signum)  # the other ranks may wait in a collective call for this one
        return 128 + signum
    except RecursionError:
        print("mpiforce: error: an input is nested too deeply to be read", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: one line all the same (MPIFORCE_TRACEBACK=1 shows where)
        import os
        if os.environ.get("MPIFORCE_TRACEBACK"):
            raise
        print(f"mpiforce: internal error: {exc.__class__.__name__}: {one_line(str(exc))[:300]} (please report it; "
              "MPIFORCE_TRACEBACK=1 shows the traceback)", file=sys.stderr)
        if comm is not None and comm.size > 1:
            comm.Abort(1)
        return 1
    finally:
        if flag is not None:
            flag.restore()


def _file_command(args) -> int:
    """``export``, ``export-arviz`` or ``report``: read files, write one output."""
    if args.command == "export":
        return cmd_export(args)
    if args.command == "export-arviz":
        from .analysis.arviz_export import export_arviz
        out = args.output or default_output(args.run, ".nc")
        print(f"mpiforce: wrote {export_arviz(args.run, out, force=args.force)}", file=sys.stderr)
        return 0
    return cmd_report(args)


def _console():  # pragma: no cover
    exit_process(main())
