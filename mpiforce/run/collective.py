"""Collective helpers: decisions taken on rank 0, maxima and chains gathered over the ranks.

Every helper takes the communicator (anything with ``rank``, ``size`` and
mpi4py's lower-case collectives), so the same code runs under
``COMM_SELF`` and under ``mpirun``.
"""

from __future__ import annotations

from ..errors import SceneError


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
        exc = SceneError(error)
        exc.collective = True
        raise exc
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
