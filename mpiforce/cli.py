"""The command line (docs/reference.md, "Commands").

``mpiforce run | export | export-arviz | report | slurm``.  The only place that takes
``MPI.COMM_WORLD``; every layer below gets the communicator passed in.  A
user error prints one line and exits with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from .errors import SceneError

DENSE_LIMIT = 5e7


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise SceneError(message)


def _parser():
    p = _Parser(prog="mpiforce", description="Sample force network ensembles; get G(x, z) with error bars.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="sample a scene and write its HDF5 output")
    r.add_argument("scene")
    r.add_argument("-o", "--output", help="output file (default: the scene's output.path)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    r.add_argument("--force", action="store_true",
                   help="replace an existing output file; discard a checkpoint (also one of another scene)")
    r.add_argument("--resume", action="store_true",
                   help="continue from the checkpoint beside the output (a finished output is left as it is); "
                        "with a larger sampler.sweeps, a smaller target_G_err or a larger max_sweeps, extend the run")
    r.add_argument("--require-converged", action="store_true",
                   help="exit with status 4 if the run ends NOT converged (its last line says why)")
    e = sub.add_parser("export", help="write the loaded ensemble's polytope as .npz")
    e.add_argument("scene")
    e.add_argument("-o", "--output")
    e.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    e.add_argument("--sparse", action="store_true", help="A, C and D as CSR parts (NAME_data, NAME_indices, "
                   "NAME_indptr, NAME_shape); C also dense while L M d <= 5e7")
    e.add_argument("--force", action="store_true", help="replace an existing output file")
    sl = sub.add_parser("slurm", help="print an sbatch script that runs the scenes to the end")
    sl.add_argument("scenes", nargs="+")
    sl.add_argument("--ntasks", type=int, default=1)
    sl.add_argument("--time", default="01:00:00")
    sl.add_argument("--partition")
    sl.add_argument("--account")
    sl.add_argument("--mem")
    sl.add_argument("--nodes")
    sl.add_argument("--launcher", choices=("mpirun", "srun"), default="mpirun")
    sl.add_argument("--preamble", action="append", default=[], metavar="LINE")
    sl.add_argument("-o", "--output", help="output file (one scene only)")
    ea = sub.add_parser("export-arviz", help="write the stored traces as an arviz InferenceData (netCDF)")
    ea.add_argument("run")
    ea.add_argument("-o", "--output")
    ea.add_argument("--force", action="store_true", help="replace an existing output file")
    rep = sub.add_parser("report", help="summary and figures of a run file")
    rep.add_argument("run")
    rep.add_argument("-o", "--output", help="directory for the report (default: RUN_report/)")
    rep.add_argument("--qmodel", action="store_true", help="draw the q-model's mean response beside G")
    rep.add_argument("--force", action="store_true", help="replace the files of an earlier report")
    return with_help(p)


# Help for the arguments that have none where they are added (by (command, dest), then by dest), and examples.
ARGUMENT_HELP = {
    ("export", "output"): "the .npz file to write (default: the scene's output.path with .npz for .h5)",
    ("export-arviz", "output"): "the netCDF file to write, which arviz.from_netcdf reads (default: RUN with .nc "
                                "for .h5)",
    "scene": "the scene file (TOML; every key and its default: docs/reference.md)",
    "scenes": "one or more scene files; several give a job array, one scene per task",
    "run": "a run file written by 'mpiforce run' (HDF5)",
    "output": "output file",
    "set": "override one scene key, the value in TOML (repeatable), e.g. sampler.sweeps=500",
    "ntasks": "MPI ranks of the job (default: 1)",
    "time": "wall time HH:MM:SS or D-HH:MM:SS (default: 01:00:00, at least 00:05:00); the job checkpoints "
            "120 s before it and is requeued",
    "partition": "Slurm partition (default: the cluster's)",
    "account": "Slurm account to charge (default: the cluster's)",
    "mem": "memory per node, as 4G (default: the cluster's)",
    "nodes": "nodes of the job, a count or MIN-MAX (default: Slurm's choice)",
    "launcher": "what starts the ranks, found on the job's PATH: mpirun -n NTASKS (default) or srun",
    "preamble": "a shell line run before the launcher, e.g. 'module load openmpi' (repeatable; a failing line "
                "ends the job with a log line)",
}
EXAMPLES = {
    "run": ["mpiforce run scenes/small.toml",
            "mpiforce run scenes/small.toml -o runs/test.h5 --set sampler.sweeps=500 --force",
            "mpirun -n 2 python -m mpi4py -m mpiforce run scenes/small.toml",
            "mpiforce run scenes/small.toml --resume     # after a signal (exit status 3)",
            "mpiforce run scenes/small.toml --resume --set sampler.sweeps=100000   # extend a finished run"],
    "export": ["mpiforce export scenes/small.toml -o poly.npz",
               "mpiforce export scenes/small.toml -o ref.npz --set load.overload=0 --sparse"],
    "export-arviz": ["mpiforce export-arviz runs/hex-L6-F10.h5 -o traces.nc"],
    "report": ["mpiforce report runs/hex-L6-F10.h5", "mpiforce report runs/hex-L6-F10.h5 -o report/ --qmodel"],
    "slurm": ["mpiforce slurm scenes/small.toml --ntasks 4 --time 02:00:00 > job.sh && sbatch job.sh",
              "mpiforce slurm scenes/*.toml --ntasks 2 > array.sh",
              "mpiforce slurm scenes/small.toml --launcher srun --account proj --mem 4G "
              "--preamble 'module load openmpi' > job.sh"],
}


def with_help(parser):
    """Add ``--version``, fill in missing help and put the examples under each command.

    The help comes from :data:`ARGUMENT_HELP`, the examples from :data:`EXAMPLES`.
    """
    from .version import __version__
    parser.add_argument("--version", action="version", version=f"mpiforce {__version__}")
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = ("examples:\n" + "\n".join(f"  {lines[0]}" for lines in EXAMPLES.values())
                     + "\n\n'mpiforce COMMAND -h' explains one command. Exit status: 0 done, 2 user error, "
                       "3 stopped by a signal (checkpointed; run again with --resume), 4 NOT converged "
                       "(with --require-converged).")
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    sub.help = sub.help or "what to do; 'mpiforce COMMAND -h' explains one"
    for name, command in sub.choices.items():
        command.formatter_class = argparse.RawDescriptionHelpFormatter
        command.epilog = "examples:\n" + "\n".join(f"  {line}" for line in EXAMPLES.get(name, []))
        for action in command._actions:
            if action.help is None:
                action.help = ARGUMENT_HELP.get((name, action.dest), ARGUMENT_HELP.get(action.dest))
    return parser


def refuse_conflicting_flags(args) -> None:
    """Options that contradict each other are a user error, not a silent choice."""
    if getattr(args, "resume", False) and getattr(args, "force", False):
        raise SceneError("--resume and --force contradict each other: --resume continues the checkpoint and keeps "
                         "the output, --force discards both and starts over; give one of them")


class Interrupted(BaseException):
    """A second Ctrl-C during a run, or SIGINT, SIGTERM or SIGHUP during a command that only reads and writes files.

    A ``BaseException``, like ``KeyboardInterrupt``: every writer's clean-up
    (its temporary files removed) runs on the way out, and :func:`main`
    turns it into one line and exit status ``128 + signum``.
    """

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _SignalHandlers:
    """Handlers ``_handle`` for the signals named in ``SIGNALS``; :meth:`restore` puts the previous ones back."""

    SIGNALS: tuple = ()
    previous: dict  # signal number -> the handler before ours

    def _handle(self, signum, frame) -> None:
        raise NotImplementedError

    def install(self):
        import signal
        for name in self.SIGNALS:
            sig = getattr(signal, name)
            self.previous[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        import signal
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        self.previous = {}


class StopFlag(_SignalHandlers):
    """Set by SIGTERM, SIGINT, SIGHUP, SIGUSR1 or SIGUSR2; polled by the chains between blocks of sweeps.

    Installed by :func:`main` before anything heavy is imported, so a signal
    during start-up also ends in a checkpoint and exit status 3.  SIGHUP (a
    closed terminal or ssh session) is a stop like SIGTERM.  A second SIGINT
    (Ctrl-C pressed again, say while the chains are pooled or the output
    written, when no checkpoint boundary comes) stops at once: it raises
    :class:`Interrupted`, the temporary files are removed and the last
    checkpoint is kept for ``--resume``.  With ``loud`` (rank 0), the first
    SIGINT says so on stderr.
    """

    SIGNALS = ("SIGTERM", "SIGINT", "SIGHUP", "SIGUSR1", "SIGUSR2")

    def __init__(self):
        self.signum = None
        self.previous = {}
        self.loud = True

    def __call__(self) -> bool:
        return self.signum is not None

    def _handle(self, signum, frame):
        import signal
        if signum == signal.SIGINT and self.signum is not None:
            raise Interrupted(signum)
        if signum == signal.SIGINT and self.loud:
            os_write_stderr("\nmpiforce: SIGINT: stopping at the next checkpoint (Ctrl-C again stops at once, "
                            "keeping the last checkpoint)\n")
        if self.signum is None:
            self.signum = signum



def os_write_stderr(text: str) -> None:
    """Write to stderr from a signal handler (unbuffered, never raising)."""
    import os
    try:
        os.write(2, text.encode())
    except OSError:
        pass


class InterruptOnSignal(_SignalHandlers):
    """For the commands that only read and write files: SIGTERM and SIGHUP interrupt them as Ctrl-C does."""

    SIGNALS = ("SIGTERM", "SIGHUP")

    def __init__(self):
        self.previous = {}

    def _handle(self, signum, frame):
        raise Interrupted(signum)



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

    from .scene import _toml_value, parse_override
    changes = dict(changes)
    sets = [text for text in args.set if parse_override(text)[0] not in changes]
    sets += [f"{k}={_toml_value(v)}" for k, v in changes.items() if v is not None]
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
    import numpy as np

    from .run import check_export_memory, load_scene
    from .store import OutputLock, check_writable, written_new
    plan = load_scene(args.scene, args.set, allow_reference=True)
    out = check_writable(args.output or default_output(plan.output.path, ".npz"), force=args.force,
                         inputs=[args.scene])
    size = plan.packing.size()
    if not args.sparse:  # before anything is built: the dense matrices' sizes are known exactly
        for name, rows in (("A", size.n_constraints), ("C", size.n_grains), ("D", size.n_forces)):
            if rows * size.dim > DENSE_LIMIT:
                raise SceneError(f"export: {name} would be dense {rows} x {size.dim} = {rows * size.dim:.3g} "
                                 f"entries > {DENSE_LIMIT:.0e}; use --sparse")
    check_export_memory(plan, dense=not args.sparse)
    P = plan.polytope()
    arrays: dict[str, Any] = dict(b=P.b, w0=P.w0, d0=P.d0, t0=P.t0)
    if args.sparse:
        for name, mat in (("A", P.A.tocsr()), ("C", P.C.tocsr()), ("D", P.D.tocsr())):
            arrays.update({f"{name}_data": mat.data, f"{name}_indices": mat.indices,
                           f"{name}_indptr": mat.indptr, f"{name}_shape": np.array(mat.shape)})
        if size.n_grains * size.dim <= DENSE_LIMIT:
            arrays["C"] = P.C.toarray()  # as before CSR parts of C existed, where it is small enough
    else:
        arrays.update(A=P.A.toarray(), C=P.C.toarray(), D=P.D.toarray())
    arrays.update(npz_description(plan, P))
    with OutputLock(out):  # one writer per output: a second export to it is refused, not interleaved
        check_writable(out, force=args.force, inputs=[args.scene])  # again, under the lock
        with written_new(out, args.force) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
        print(export_summary(out, plan, P, args.sparse), file=sys.stderr)
    return 0


def default_output(path, suffix: str) -> str:
    """``path`` with ``suffix`` in place of ``.h5`` (or added).

    The default ``-o`` of ``export`` and ``export-arviz``.
    """
    from pathlib import Path
    path = Path(path)
    return str(path.with_suffix(suffix) if path.suffix == ".h5" else path.with_name(path.name + suffix))


def npz_description(plan, polytope) -> dict:
    """What makes an exported ``.npz`` readable without the run file.

    ``L``, ``M``; ``x`` (L, M) and ``z`` (L,), the grains' positions and
    depths (``W = C t + w0`` is flat over them, row-major); ``force_names``,
    the forces of ``D`` per grain in order; ``scene``, the scene's TOML text
    with every default filled in.
    """
    import numpy as np
    L, M = polytope.layers, polytope.width
    return dict(L=np.int64(L), M=np.int64(M), x=polytope.x, z=np.arange(1, L + 1),
                force_names=np.array(polytope.force_names), scene=np.array(plan.scene.to_toml()))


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


def _world():
    """``MPI.COMM_WORLD`` if MPI is already up (``python -m mpi4py``, or an earlier import), else None."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is not None and mpi.Is_initialized() and not mpi.Is_finalized():
        return mpi.COMM_WORLD
    return None


def _launcher_rank() -> int | None:
    """This process's rank as mpirun (Open MPI, MPICH, PMIx) says it in the environment, or None."""
    import os
    for name in ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"):
        if os.environ.get(name, "").isdigit():
            return int(os.environ[name])
    return None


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
    comm = comm or _world()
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
        return _on_rank_zero(comm, lambda: _file_command(args))
    except SceneError as exc:
        if comm is not None and comm.size > 1:
            if not exc.collective:
                # Only this rank failed: the others would wait for it forever.
                print(f"mpiforce: error on rank {comm.rank}: {one_line(str(exc))}", file=sys.stderr, flush=True)
                comm.Abort(2)
            if comm.rank != 0:
                return 2
        elif comm is None and exc.collective and _launcher_rank() not in (None, 0):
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
        from .analysis.interop import export_arviz
        out = args.output or default_output(args.run, ".nc")
        print(f"mpiforce: wrote {export_arviz(args.run, out, force=args.force)}", file=sys.stderr)
        return 0
    return cmd_report(args)


def _on_rank_zero(comm, command) -> int:
    """Run ``command`` on rank 0 only (under mpirun the ranks would race for one output); every rank gets its status.

    Without MPI initialised (the console script under mpirun), the ranks
    the launcher numbers 1, 2, ... do nothing and return 0; rank 0 does
    the work and its status is the job's.
    """
    if comm is None or comm.size == 1:
        if comm is None and _launcher_rank() not in (None, 0):
            return 0
        return command()
    status = None
    if comm.rank == 0:
        try:
            status = command()
        except SceneError as exc:
            print(f"mpiforce: error: {one_line(str(exc))}", file=sys.stderr)
            status = 2
        except (KeyboardInterrupt, Interrupted) as exc:
            import signal
            signum = getattr(exc, "signum", signal.SIGINT)
            print(f"\nmpiforce: interrupted by {signal.Signals(signum).name}; no output was written",
                  file=sys.stderr, flush=True)
            status = 128 + signum
        except Exception as exc:  # a bug: the other ranks must not wait for rank 0 forever
            print(f"mpiforce: internal error: {exc.__class__.__name__}: {one_line(str(exc))[:300]}", file=sys.stderr)
            status = 1
    return comm.bcast(status, root=0)


def one_line(text: str) -> str:
    """The message with control characters (newlines in a file name, say) escaped."""
    import unicodedata
    return "".join(ch if unicodedata.category(ch)[0] != "C" else ch.encode("unicode_escape").decode()
                   for ch in text)


def exit_process(status: int):
    """Leave the process with ``status``.

    Under ``python -m mpi4py`` a non-zero ``SystemExit`` becomes
    ``MPI_Abort`` (and its banner).  A non-zero status is reached by every
    rank alike (a collective user error, or a stop by a signal once every
    rank has written its part), so the process leaves directly instead,
    without MPI's finalization, which can wait forever on a file that a
    failed parallel write left open.  mpirun still prints its own notice of
    a non-zero exit status unless it runs with ``--quiet``.
    """
    mpi = sys.modules.get("mpi4py.MPI")
    if status and mpi is not None and mpi.Is_initialized() and not mpi.Is_finalized():
        import os
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)


def _console():  # pragma: no cover
    exit_process(main())
