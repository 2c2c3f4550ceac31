"""How the ranks of a job agree: the one home of every MPI agreement the package makes.

Three kinds, each used by the layers above (the run's decisions, the run
file's writers, the stop and the progress messages):

- a decision taken once (:func:`on_root`) or by every rank on its own
  (:func:`on_every_rank`): a user error on any rank is raised on every rank
  as one ``collective`` error, so no rank is left waiting in a collective
  call the others have left;
- a failure agreed on without blocking forever (:func:`first_failure`): a
  rank whose step failed waits a bounded time for the others to hear of it
  (they may be stuck inside a collective call it left), then gives up
  (:class:`Stranded`);
- messages that never block the sender (:class:`Mailbox`): non-blocking
  point-to-point sends, taken in with ``iprobe`` at the receiver's own
  pace; messages from one sender arrive in the order sent.

Every function takes the communicator (anything with ``rank``, ``size`` and
mpi4py's lower-case collectives; ``None`` for no MPI), so the same code
runs under ``COMM_SELF`` and under ``mpirun``.

Dependency rule: ``mpiforce.errors`` only (mpi4py and numpy are imported
where needed).
"""

from __future__ import annotations

import time

from .errors import SceneError


def _collective(kind, message: str):
    exc = kind(message)
    exc.collective = True
    return exc


def on_root(comm, fn, catch=SceneError):
    """Run ``fn`` on rank 0; raise its error on every rank; return its value everywhere.

    A decision that can fail (a refused output, a damaged checkpoint) is
    taken once, so all ranks raise the same error together instead of
    leaving the others waiting in a collective.

    Parameters
    ----------
    comm : communicator or None
    fn : callable
    catch : type
        The errors (a :class:`~mpiforce.errors.SceneError` class) that are
        agreed on; the one raised everywhere is of this class, ``collective``.
    """
    value, error = None, None
    if comm is None or comm.rank == 0:
        try:
            value = fn()
        except catch as exc:
            error = str(exc)
    if comm is not None and comm.size > 1:
        value, error = comm.bcast((value, error), root=0)
    if error is not None:
        raise _collective(catch, error)
    return value


def on_every_rank(comm, fn, catch=SceneError, say_rank: bool = True):
    """Run ``fn`` on every rank; if it raised on any, raise the first (in rank order) on all.

    For checks every rank makes on its own (its chains' checkpoints, its
    node's memory, its part of a file): all ranks fail together, with one
    message, instead of one rank aborting the job.

    Parameters
    ----------
    comm : communicator or None
    fn : callable
    catch : type
        As for :func:`on_root`.
    say_rank : bool
        Prefix the message of an error first raised on rank ``r > 0`` with ``on rank r:``.
    """
    value, error = None, None
    try:
        value = fn()
    except catch as exc:
        error = str(exc)
    if comm is not None and comm.size > 1:
        errors = comm.allgather(error)
        first = next((r for r, e in enumerate(errors) if e is not None), None)
        error = None if first is None else (
            f"on rank {first}: {errors[first]}" if first and say_rank else errors[first])
    if error is not None:
        raise _collective(catch, error)
    return value


def max_over_ranks(comm, value):
    """The largest ``value`` of any rank, on every rank."""
    if comm is None or comm.size == 1:
        return value
    from mpi4py import MPI
    return comm.allreduce(value, op=MPI.MAX)


class Stranded(Exception):
    """This rank's step failed and the other ranks did not come to hear of it in time."""


def first_failure(comm, error, wait_seconds: float):
    """Every rank's ``error`` (None where it had none) agreed on; the first one in rank order, or None.

    A rank with an error waits at most ``wait_seconds`` for the others to
    arrive (they may be inside a collective call it left) and raises
    :class:`Stranded` if they do not; a rank without one waits for all.
    """
    if comm is None or comm.size == 1:
        return error
    import numpy as np
    flags = np.zeros(comm.size, np.int8)
    request = comm.Iallgather(np.array([error is not None], np.int8), flags)
    if error is None:
        request.Wait()
    else:
        deadline = time.monotonic() + wait_seconds
        while not request.Test():
            if time.monotonic() > deadline:
                raise Stranded(error)
            time.sleep(0.01)
    if not flags.any():
        return None
    return next(e for e in comm.allgather(error) if e)


class Mailbox:
    """Non-blocking point-to-point messages of one kind (one ``tag``) on ``comm``.

    The sender posts and goes on (:meth:`post`); the receiver takes in
    whatever has arrived when it likes (:meth:`take`), or waits for one
    more (:meth:`wait_one`).  Before MPI ends, every posted send must be
    completed (:meth:`settle`) and every message sent received, so none
    is left in flight.

    Parameters
    ----------
    comm : communicator
        Use a duplicate (``comm.Dup()``) where other messages on ``comm``
        could have the same tag.
    tag : int
    """

    def __init__(self, comm, tag: int):
        self.comm, self.tag = comm, tag
        self._sends: list = []

    def post(self, message, dest: int) -> None:
        """Send ``message`` to rank ``dest`` without waiting (completed sends are forgotten)."""
        self._sends = [r for r in self._sends if not r.Test()]
        self._sends.append(self.comm.isend(message, dest=dest, tag=self.tag))

    def take(self) -> list:
        """``[(source rank, message), ...]``: every message that has arrived, without waiting."""
        from mpi4py import MPI
        status = MPI.Status()
        out = []
        while self.comm.iprobe(source=MPI.ANY_SOURCE, tag=self.tag, status=status):
            source = status.Get_source()
            out.append((source, self.comm.recv(source=source, tag=self.tag)))
        return out

    def wait_one(self) -> tuple:
        """``(source rank, message)`` of the next message, waiting for it."""
        from mpi4py import MPI
        status = MPI.Status()
        message = self.comm.recv(source=MPI.ANY_SOURCE, tag=self.tag, status=status)
        return status.Get_source(), message

    def settle(self) -> None:
        """Wait until every message this rank posted has been sent."""
        for request in self._sends:
            request.wait()
        self._sends = []
