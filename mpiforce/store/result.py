"""The run file (docs/reference.md, "The run file"): :func:`write_result` and :func:`read_result`.

Every other module, script and test goes through these two.  The file's
parts each have their module in this package:

- :mod:`~mpiforce.store.records`: what a run file holds in memory (:class:`RunResult`);
- :mod:`~mpiforce.store.statistics`: the per-grain statistics of an ensemble, one table;
- :mod:`~mpiforce.store.layout`: the only code that spells the file's dataset and attribute names;
- :mod:`~mpiforce.store.writers`: the writers, backends behind one interface (``gather``, ``mpio``);
- :mod:`~mpiforce.store.digest`: the digest of the contents;
- :mod:`~mpiforce.store.reader`: reading a file back, refusing a damaged one.

The writers give the same datasets and values (only the ``writer``
attribute differs).  Either writes ``PATH.partial`` and renames it over
``PATH`` when complete.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..ensembles import ENSEMBLES
from .digest import DIGEST_ATTR, content_digest, digest_of_result, verify_digest
from .layout import describe, describe_dataset, dataset_path, layout
from .reader import read_result, read_status
from .records import ChainTables, EnsembleResult, NetworkGeometry, PerRank, RunResult, SamplingInfo
from .writers import WRITERS, has_parallel_hdf5

__all__ = ["DIGEST_ATTR", "ENSEMBLES", "ChainTables", "EnsembleResult", "NetworkGeometry", "PerRank", "RunResult",
           "SamplingInfo", "content_digest", "dataset_path", "describe", "describe_dataset", "has_parallel_hdf5",
           "identity_text", "read_result", "read_status", "verify_digest", "write_result"]


def identity_text(identity: dict) -> str:
    """Canonical text of a run's identity (scene values and model version)."""
    return json.dumps(identity, sort_keys=True)


def write_result(path, result: RunResult, comm=None) -> None:
    """Write ``result`` to ``path`` with the writer ``result.writer`` names (:data:`~mpiforce.store.writers.WRITERS`).

    Parameters
    ----------
    path : str or Path
    result : RunResult
        Its per-chain datasets (``trace``, ``final_t``) may be
        :class:`PerRank`: each rank gives only its own chains' rows.
    comm : communicator, optional
        Needed for the ``"mpio"`` writer on more than one rank, and for
        ``"gather"`` on more than one rank (rank 0 then collects the rows
        and writes alone).  Call on every rank.

    Raises
    ------
    OutputFileError
        On every rank alike (``collective``): the file system has no room
        for the file (checked before anything is written), or a write
        failed.  Nothing is left behind but the old ``path``, if any.
    """
    contents = layout(result)
    contents.root[DIGEST_ATTR] = digest_of_result(contents.datasets, contents.per_chain, contents.root,
                                                  contents.groups, comm)
    WRITERS.get(result.writer, WRITERS["gather"]).write(Path(path), contents, comm)
