"""Store layer: the HDF5 output file (INTERFACE.md, "Output file").

Dependency rule: h5py and numpy only; knows the file layouts (the run file
and the checkpoint directory of named arrays), nothing about sampling.  A file is written to ``PATH.partial`` and renamed over ``PATH``
only when complete, so a crash never leaves a half-written result where a
good one was.
"""

from .checkpoint import Checkpoint, CheckpointError, checkpoint_dir
from .hdf5 import OutputFileError, read_run, write_run, write_run_mpio

__all__ = ["Checkpoint", "CheckpointError", "OutputFileError", "checkpoint_dir", "read_run", "write_run",
           "write_run_mpio"]
