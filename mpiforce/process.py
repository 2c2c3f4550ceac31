"""The command line's process: its signals, its place under an MPI launcher, its one-line errors and its exit.

- :class:`StopFlag` (``mpiforce run``): a signal stops the chains at their
  next checkpoint; a second Ctrl-C stops at once (:class:`Interrupted`);
- :class:`InterruptOnSignal` (the commands that only read and write
  files): SIGTERM and SIGHUP interrupt them as Ctrl-C does;
- :func:`on_rank_zero`: a file command runs on rank 0 only, every rank gets its status;
- :func:`exit_process`: leave without MPI's finalization where that could hang.

Imports nothing heavy (numpy, mpi4py) at the top: :mod:`mpiforce.cli`
installs the handlers before those are loaded.

Dependency rule: ``mpiforce.errors`` only.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from .errors import SceneError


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
    previous: dict  # signal number -> the handler it had before install()
    _handle: Callable[[int, Any], None]  # defined by each subclass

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


def mpi_world():
    """``MPI.COMM_WORLD`` if MPI is already up (``python -m mpi4py``, or an earlier import), else None."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is not None and mpi.Is_initialized() and not mpi.Is_finalized():
        return mpi.COMM_WORLD
    return None


def launcher_rank() -> int | None:
    """This process's rank as mpirun (Open MPI, MPICH, PMIx) says it in the environment, or None."""
    import os
    for name in ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"):
        if os.environ.get(name, "").isdigit():
            return int(os.environ[name])
    return None


def on_rank_zero(comm, command) -> int:
    """Run ``command`` on rank 0 only (under mpirun the ranks would race for one output); every rank gets its status.

    Without MPI initialised (the console script under mpirun), the ranks
    the launcher numbers 1, 2, ... do nothing and return 0; rank 0 does
    the work and its status is the job's.
    """
    if comm is None or comm.size == 1:
        if comm is None and launcher_rank() not in (None, 0):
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
