"""A checkpoint that several processes share, each running some of its chains.

:class:`~mpiforce.store.checkpoint.Checkpoint` belongs to one run, which
starts it afresh (:meth:`~mpiforce.store.checkpoint.Checkpoint.create`
removes an old one).  The fluctuation chains of the studies
(:mod:`mpiforce.harness.fluctuations`) are split instead between processes
started side by side on one directory: each runs its own chains, saves them
there, and reads the others' files.  :meth:`SharedCheckpoint.join` starts
such a checkpoint or joins it, and never removes anything.  The chain files
are the ordinary ones (identity record, shapes and digest, checked by
:meth:`~mpiforce.store.checkpoint.Checkpoint.load`), so a file of another
scene or length, or a damaged one, is refused in the same one line.

Dependency rule: as the store layer (:mod:`mpiforce.store`).
"""

from __future__ import annotations

import json
import os
import secrets

from .checkpoint import Checkpoint, CheckpointError
from .files import create_exclusive, fsync_dir


class SharedCheckpoint(Checkpoint):
    """The checkpoint directory of chains that several processes run side by side.

    Parameters
    ----------
    directory : Path
    identity : dict
        As for :class:`~mpiforce.store.checkpoint.Checkpoint`: the scene's
        values (here with the chains' number and length) and the model and
        format versions.
    """

    def join(self) -> None:
        """Start the checkpoint if there is none, else refuse it unless it is this identity's.

        Of two processes started at once, one publishes ``meta.json``, whole,
        through a hard link (which fails if the name exists), and the other
        finds it and compares.

        Raises
        ------
        CheckpointError
            If the directory holds anything else, or a checkpoint of another
            scene, length, model or format version (naming what differs).
        """
        self.check_place()
        meta = self.directory / "meta.json"
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            if not os.path.lexists(meta):
                tmp = self.directory / f"meta.json.{os.getpid()}-{secrets.token_hex(4)}.tmp"
                try:
                    with os.fdopen(create_exclusive(tmp), "wb") as fh:
                        fh.write(json.dumps({**self.identity, "replacing": None}, indent=1).encode())
                        fh.flush()
                        os.fsync(fh.fileno())
                    os.link(tmp, meta)
                    fsync_dir(self.directory)
                except FileExistsError:
                    pass  # another process was first: compare with its meta.json below
                finally:
                    tmp.unlink(missing_ok=True)
        except OSError as exc:
            raise CheckpointError(f"{self.directory}: cannot create the checkpoint directory "
                                  f"({exc.strerror or exc})") from None
        self.validate()
