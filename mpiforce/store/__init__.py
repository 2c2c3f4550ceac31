"""Store layer: the files of a run, and nothing about sampling.

Dependency rule: h5py, numpy and the modules under every layer
(``mpiforce.errors``, ``mpiforce.ensembles``, ``mpiforce.agreement``) only.  This layer alone
knows the layouts: the run file (:mod:`~mpiforce.store.result`: its
records, its per-grain statistics, its layout, the only code that spells its
dataset and attribute names, its writers as backends, its digest and its
reader) and the checkpoint directory (:mod:`~mpiforce.store.checkpoint`; shared by processes:
:mod:`~mpiforce.store.shared_checkpoint`).  Every file is written to
``PATH.partial`` (or a temporary name) and renamed over ``PATH`` only when
complete, so a crash never leaves a half-written result where a good one
was.  The communicator, where one is needed, is passed in.
"""

from .checkpoint import Checkpoint, CheckpointError, checkpoint_dir
from .files import (OutputFileError, check_not_input, file_fingerprint, check_regular_input, check_space,
                    check_writable, open_regular, parent_problem, partial_path, written_new, written_together)
from .lock import OutputLock
from .network_file import read_network_file, write_network_file
from .result import (ENSEMBLES, ChainTables, EnsembleResult, NetworkGeometry, PerRank, RunResult, SamplingInfo,
                     dataset_path, describe, describe_dataset, has_parallel_hdf5, identity_text, read_result,
                     read_status, verify_digest, write_result)
from .statistics import STATISTICS, GrainStatistic, statistic
from .writers import WRITERS, Writer

__all__ = ["ENSEMBLES", "STATISTICS", "WRITERS", "ChainTables", "Checkpoint", "CheckpointError", "EnsembleResult",
           "GrainStatistic", "NetworkGeometry", "OutputFileError", "PerRank", "Writer", "dataset_path", "describe",
           "statistic", "verify_digest",
           "RunResult", "SamplingInfo", "check_not_input", "check_regular_input", "check_space", "check_writable",
           "checkpoint_dir", "describe_dataset", "file_fingerprint", "has_parallel_hdf5", "identity_text",
           "parent_problem", "partial_path", "read_network_file", "read_result", "read_status", "write_network_file",
           "write_result", "written_new", "OutputLock", "open_regular", "written_together"]
