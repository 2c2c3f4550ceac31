"""The run's collectives: chains gathered over the ranks and the job-wide stop.

The agreements themselves (a decision on rank 0 or on every rank, maxima,
non-blocking messages) are :mod:`mpiforce.agreement`'s, re-exported here
for the run layer.
"""

from __future__ import annotations

import time

from ..agreement import Mailbox, max_over_ranks, on_every_rank, on_root

STOP_TAG = 31337  # the tag of the stop messages of :class:`JobStop`

__all__ = ["JobStop", "gather_chains", "max_over_ranks", "on_every_rank", "on_root"]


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
        self.mailbox = Mailbox(comm, STOP_TAG) if comm.size > 1 else None
        self.closed = False

    def __call__(self) -> bool:
        if self.closed:
            return self.announced or self.heard > 0
        if not self.announced and self.local is not None and self.local():
            self.announced = True
            if self.mailbox is not None:
                for r in range(self.comm.size):
                    if r != self.comm.rank:
                        self.mailbox.post(self.comm.rank, dest=r)
        if self.mailbox is not None:
            self.heard += len(self.mailbox.take())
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
        assert self.mailbox is not None  # made whenever comm.size > 1
        senders = sum(self.comm.allgather(self.announced)) - int(self.announced)
        while self.heard < senders:
            self.mailbox.wait_one()
            self.heard += 1
        self.mailbox.settle()
