"""Refuse, before anything is built, a run that would not fit in this machine's memory."""

from __future__ import annotations

from ..errors import SceneError
from .collective import on_every_rank

MEMINFO = "/proc/meminfo"


def available_memory(meminfo: str = MEMINFO) -> int | None:
    """Bytes the kernel says can be had without swapping (``MemAvailable``), or None where unknown."""
    try:
        with open(meminfo) as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def ranks_on_this_node(comm) -> int:
    """How many ranks of ``comm`` share this rank's memory (collective)."""
    if comm.size == 1:
        return 1
    from mpi4py import MPI
    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    try:
        return node.size
    finally:
        node.Free()


def check_memory(plan, comm, available=None) -> None:
    """Collective: refuse the run if the ranks on any node would need more than its available memory.

    Parameters
    ----------
    plan : RunPlan
    comm : communicator
    available : int, optional
        Bytes available (default: this node's ``MemAvailable``; unknown: no check).

    Raises
    ------
    SceneError
        On every rank, naming the estimate and what is available.
    """
    here = ranks_on_this_node(comm)

    def check():
        free = available_memory() if available is None else available
        need = plan.memory_need(comm.size)
        if free is not None and here * need.total > free:
            per_rank = f"; per rank {need.describe()}" if here > 1 else f": {need.describe()}"
            raise SceneError(f"scene {plan.name!r} would need about {here * need.total / 2 ** 30:.3g} GB of memory "
                             f"on this node{per_rank}; {free / 2 ** 30:.3g} GB is available (MemAvailable); "
                             "reduce sampler.chains, sampler.trace_draws, sampler.batches, sampler.layers or the "
                             "packing")
    on_every_rank(comm, check)


def export_need(plan, dense: bool) -> int:
    """Bytes ``export`` needs, from the scene alone: one polytope, the runtime, and the dense arrays it writes.

    Dense: ``A`` (m x d), ``C`` (L M x d) and ``D`` (rows of D x d), 8 bytes
    each, twice (the array and ``np.savez``'s copy); sparse: the CSR parts.
    """
    from .plan import MODEL_BYTES_PER_NONZERO, RUNTIME_BYTES
    size = plan.packing.size()
    model = MODEL_BYTES_PER_NONZERO * size.nnz_A + RUNTIME_BYTES
    if dense:
        cells = (size.n_constraints + size.n_grains + size.n_forces) * size.dim
        return model + 2 * 8 * cells
    return model + 2 * 12 * (size.nnz_A + size.nnz_C + size.nnz_D)


def check_export_memory(plan, dense: bool, available=None) -> None:
    """Refuse an ``export`` that would not fit in this machine's memory, before anything is built."""
    free = available_memory() if available is None else available
    need = export_need(plan, dense)
    if free is not None and need > free:
        hint = "; --sparse needs less" if dense else ""
        raise SceneError(f"export of scene {plan.name!r} would need about {need / 2 ** 30:.3g} GB of memory, "
                         f"{free / 2 ** 30:.3g} GB is available (MemAvailable){hint}")
