"""Collective helpers: decisions taken on rank 0, maxima and chains gathered over the ranks.

Every helper takes the communicator (anything with ``rank``, ``size`` and
mpi4py's lower-case collectives), so the same code runs under
``COMM_SELF`` and under ``mpirun``.
"""

from __future__ import annotations

import time

from ..errors import SceneError

STOP_TAG = 31337  # the tag of the stop messages of :class:`JobStop`


def _collective(message: str) -> SceneError:
    exc = SceneError(message)
    exc.collective = True
    return exc


def on_root(comm, fn):
    """Run ``fn`` on rank 0; raise its SceneError on every rank; return its value everywhere.

    A decision that can fail (a refused output, a damaged checkpoint) is
    taken once, so all ranks raise the same error together instead of
    leaving the others waiting in a collective.
    """
    value, error = None, None
    if comm.rank == 0:
        try:
            value = fn()
        except SceneError as exc:
            error = str(exc)
    value, error = comm.bcast((value, error), root=0)
    if error is not None:
        raise _collective(error)
    return value


def on_every_rank(comm, fn):
    """Run ``fn`` on every rank; if it raised a SceneError on any, raise the first (in rank order) on all.

    For checks every rank makes on its own (its chains' checkpoints, its
    node's memory): all ranks fail together, with one message, instead of
    one rank aborting the job.
    """
    value, error = None, None
    try:
        value = fn()
    except SceneError as exc:
        error = str(exc)
    if comm.size > 1:
        errors = comm.allgather(error)
        first = next((r for r, e in enumerate(errors) if e is not None), None)
        error = None if first is None else (errors[first] if first == 0 else f"on rank {first}: {errors[first]}")
    if error is not None:
        raise _collective(error)
    return value


def max_over_ranks(comm, value):
    """The largest ``value`` of any rank, on every rank."""
    if comm.size == 1:
        return value
    from mpi4py import MPI
    return comm.allreduce(value, op=MPI.MAX)


def gather_chains(comm, local: list) -> list:
    """All chains of all ranks, on every rank, in order of global chain index."""
    everything = comm.allgather(local) if comm.size > 1 else [local]
    return sorted((c for part in everything for c in part), key=lambda c: c.index)


class JobStop:
    """A stop asked of any rank (a signal), passed to every rank without a blocking collective.

    Polled at block boundaries (``stop()``): when this rank's own flag is
    set for the first time it sends a small message to every other rank;
    every poll takes in the messages that have arrived (``Iprobe``).  So a
    signal to one rank stops all ranks at their next block boundary, and no
    rank waits on one that is in the middle of a block.  Where the chains
    stop does not change what they compute (block ends depend on the sweep
    index only), so the result stays rank-invariant and resumes bit for bit.

    Parameters
    ----------
    comm : communicator
    local : callable or None
        This rank's own stop flag (a signal handler's, or a test's).
    """

    def __init__(self, comm, local=None):
        self.comm, self.local = comm, local
        self.announced = False
        self.heard = 0
        self._sends = []
        self.closed = False

    def __call__(self) -> bool:
        if self.closed:
            return self.announced or self.heard > 0
        if not self.announced and self.local is not None and self.local():
            self.announced = True
            if self.comm.size > 1:
                self._sends = [self.comm.isend(self.comm.rank, dest=r, tag=STOP_TAG)
                               for r in range(self.comm.size) if r != self.comm.rank]
        if self.comm.size > 1:
            while self.comm.iprobe(tag=STOP_TAG):
                self.comm.recv(tag=STOP_TAG)
                self.heard += 1
        return self.announced or self.heard > 0

    def max_over_ranks(self, value, poll_seconds: float = 0.005):
        """:func:`max_over_ranks`, waiting without blocking: stops keep being passed on while ranks arrive."""
        if self.comm.size > 1:
            arrived = self.comm.Ibarrier()
            while not arrived.Test():
                self()
                time.sleep(poll_seconds)
        return max_over_ranks(self.comm, value)

    def close(self) -> None:
        """Collective: take in every stop message still on its way, so none is left when MPI ends."""
        if self.closed:
            return
        self.closed = True
        if self.comm.size == 1:
            return
        senders = sum(self.comm.allgather(self.announced)) - int(self.announced)
        while self.heard < senders:
            self.comm.recv(tag=STOP_TAG)
            self.heard += 1
        for request in self._sends:
            request.wait()
