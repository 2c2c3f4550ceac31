"""The run file's writers: backends behind one interface (:class:`Writer`), chosen by the run's ``writer``.

Both give the same datasets and values (only the ``writer`` attribute
differs), from the same :class:`~mpiforce.store.layout.Contents`:

- :class:`GatherWriter` (``"gather"``): rank 0 collects every chain's rows
  and writes alone;
- :class:`MpioWriter` (``"mpio"``): all ranks open the file with parallel
  HDF5; the structure is created collectively, each rank writes its own
  chains' rows.

Either checks the room for the file first, writes ``PATH.partial`` and
renames it over ``PATH`` when complete, and raises the same collective
:class:`~mpiforce.store.OutputFileError` on every rank when it cannot.  A
new writer subclasses :class:`Writer` and adds itself to :data:`WRITERS`
(``tests/test_writers.py`` runs every test over every writer).  The ranks
agree through :mod:`mpiforce.agreement`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..agreement import Stranded, first_failure, on_every_rank
from . import files
from .files import WRITE_ERRORS, OutputFileError, publish, reserve_partial, write_error_reason, written_new
from .layout import Contents, set_attrs
from .records import PerRank

# h5py says "file write failed" as a ValueError when a dataset's allocation meets a full disk.
H5_WRITE_ERRORS = WRITE_ERRORS + (ValueError,)
# How long a rank whose write failed waits for the others to hear of it before it aborts the job
# (they may be stuck inside a collective HDF5 call that it left).
AGREE_SECONDS = 10.0


def shared(comm, fn) -> None:
    """Run ``fn`` (an action of rank 0, or of each rank); its OutputFileError is raised on every rank."""
    on_every_rank(comm, fn, catch=OutputFileError, say_rank=False)


def has_parallel_hdf5() -> bool:
    """True if this h5py was built against parallel HDF5 (the ``mpio`` driver)."""
    return bool(h5py.get_config().mpi)


class Writer:
    """How a run file is written: one backend.

    Attributes
    ----------
    name : str
        The run file's ``writer`` attribute, and the scene's ``output.writer``.
    """

    name = ""

    def available(self) -> bool:
        """Whether this installation can use it."""
        return True

    def write(self, path: Path, contents: Contents, comm) -> None:
        """Write ``contents`` to ``path`` (replacing it), on every rank of ``comm`` (None: this process alone).

        Raises
        ------
        OutputFileError
            On every rank alike (``collective``): no room for the file, or a
            write failed; nothing is left behind but the old ``path``.
        """
        raise NotImplementedError


class GatherWriter(Writer):
    """Rank 0 collects every chain's rows and writes the file alone."""

    name = "gather"

    def write(self, path, contents, comm):
        size = 1 if comm is None else comm.size
        gathered = {}
        for name, rows in contents.per_chain.items():
            if isinstance(rows, PerRank):
                parts = comm.gather(rows.rows, root=0) if size > 1 else [rows.rows]
                if parts is not None:
                    merged: dict = {}
                    for part in parts:
                        merged.update(part)
                    rows = PerRank(rows.shape, merged).full()
            gathered[name] = rows

        def write_on_root():
            if comm is None or comm.rank == 0:
                files.check_space(path, contents.nbytes())
                with written_new(path, force=True) as tmp:  # the run decided beforehand that it may replace ``path``
                    with h5py.File(tmp, "w") as f:
                        for name, value in contents.datasets.items():
                            f.create_dataset(name, data=value)
                        for name, value in gathered.items():
                            f.create_dataset(name, data=value)
                        set_attrs(f, contents.root, contents.groups)
        shared(comm, write_on_root)


class MpioWriter(Writer):
    """All ranks: structure collectively, in the same order; rank 0 the shared data, each rank its rows.

    Every step is followed by an agreement on whether it failed anywhere
    (:func:`~mpiforce.agreement.first_failure`), so no rank goes on to the
    next collective call alone: a failure seen by all ranks (the usual full
    disk) is raised on every rank as the same collective
    :class:`OutputFileError`.  A rank that fails inside a collective call
    the others are still in (so they cannot hear of it) removes the partial
    file and raises a rank-local error, on which the command line aborts
    the job.
    """

    name = "mpio"

    def available(self) -> bool:
        return has_parallel_hdf5()

    def write(self, path, contents, comm):
        if comm is None:
            from mpi4py import MPI
            comm = MPI.COMM_SELF
        shared(comm, lambda: files.check_space(path, contents.nbytes()) if comm.rank == 0 else None)
        datasets, per_chain = contents.datasets, contents.per_chain
        reserved: dict = {}
        shared(comm, lambda: reserved.update(tmp=reserve_partial(path)) if comm.rank == 0 else None)
        tmp = Path(comm.bcast(str(reserved.get("tmp")), root=0))  # one name, unique to rank 0's process
        state: dict[str, Any] = {"file": None}
        handles: dict = {}
        chain_sets: dict = {}

        def open_file():
            state["file"] = h5py.File(tmp, "w", driver="mpio", comm=comm)

        def create(name, shape, dtype, table, **kw):
            def action():
                table[name] = state["file"].create_dataset(name, shape=shape, dtype=dtype, **kw)
            return action

        def write_rows():
            if comm.rank == 0:
                for name, value in datasets.items():
                    handles[name][...] = value
            for name, rows in per_chain.items():
                for index, value in _rows(rows, comm.rank).items():
                    chain_sets[name][index] = value

        steps = [open_file]
        steps += [create(name, np.shape(value), np.asarray(value).dtype, handles) for name, value in datasets.items()]
        steps += [create(name, _shape(rows), "f8", chain_sets, fillvalue=np.nan) for name, rows in per_chain.items()]
        steps += [lambda: set_attrs(state["file"], contents.root, contents.groups), write_rows,
                  lambda: state["file"].close()]
        failure = None
        try:
            for action in steps:
                error = None
                try:
                    action()
                except H5_WRITE_ERRORS as exc:
                    error = write_error_reason(exc)
                failure = first_failure(comm, error, AGREE_SECONDS)
                if failure is not None:
                    break
        except Stranded as exc:
            tmp.unlink(missing_ok=True)
            raise OutputFileError(f"{path}: writing failed on rank {comm.rank} ({exc}); nothing was written") from None
        if failure is None:
            shared(comm, lambda: _publish_or_fail(tmp, path) if comm.rank == 0 else None)
            return
        # On more than one rank the file is left open: after a failed collective write, HDF5's close can wait
        # forever on the other ranks.  The process ends soon (the command line exits without finalizing HDF5).
        # Alone, there is nobody to wait for: it is closed (else h5py closes it after MPI has ended).
        if comm.size == 1 and state["file"] is not None:
            try:
                state["file"].close()
            except Exception:  # noqa: BLE001  (a file that cannot be closed is removed all the same)
                pass
        if comm.rank == 0:
            tmp.unlink(missing_ok=True)
        err = OutputFileError(f"{path}: writing failed ({failure}); nothing was written")
        err.collective = True
        raise err


def _rows(value, rank: int) -> dict:
    """``{chain index: row}`` that this rank writes of a per-chain dataset (rank 0 all, where every rank has all)."""
    if isinstance(value, PerRank):
        return value.rows
    return dict(enumerate(np.asarray(value))) if rank == 0 else {}


def _shape(value) -> tuple:
    return tuple(value.shape) if isinstance(value, PerRank) else np.shape(value)


def _publish_or_fail(tmp, path):
    try:
        publish(tmp, path, replace=True)
    except WRITE_ERRORS as exc:
        tmp.unlink(missing_ok=True)
        raise OutputFileError(f"{path}: writing failed ({write_error_reason(exc)})") from None


WRITERS = {w.name: w for w in (GatherWriter(), MpioWriter())}
