"""Crash-safe checkpoints: one file per chain, written new and then switched over.

A run's checkpoint is a directory ``OUT.h5.ckpt/`` beside its output, with
``meta.json`` (the scene and the model version it belongs to) and one
``E-CCCCCC.npz`` per chain (``E`` the ensemble, ``CCCCCC`` the global chain
index).  Each file is written to a temporary name, flushed and fsynced, and
renamed over the old one, so a kill at any instant leaves the last good
checkpoint of every chain readable.  Chains are independent, so any chain
can be resumed on any rank: a checkpoint does not depend on the number of
ranks that wrote it.
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np

from ..errors import SceneError


class CheckpointError(SceneError):
    """A checkpoint that cannot be written, or that belongs to another run."""


def checkpoint_dir(out_path) -> Path:
    out_path = Path(out_path)
    return out_path.with_name(out_path.name + ".ckpt")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise CheckpointError(f"{path}: checkpoint write failed ({exc.strerror or exc}); "
                              "the previous checkpoint is still valid") from None


class Checkpoint:
    """The checkpoint directory of one run.

    Parameters
    ----------
    directory : Path
    identity : dict
        What a checkpoint must match to be resumed: the scene's values
        (without its output path) and the model and format versions.
    """

    def __init__(self, directory, identity: dict):
        self.directory = Path(directory)
        self.identity = identity

    def exists(self) -> bool:
        return (self.directory / "meta.json").exists()

    def create(self) -> None:
        """Start a fresh checkpoint (removing any old one)."""
        if self.directory.exists():
            shutil.rmtree(self.directory)
        self.directory.mkdir(parents=True)
        _atomic_write(self.directory / "meta.json", lambda fh: fh.write(json.dumps(self.identity, indent=1).encode()))

    def validate(self) -> None:
        """Refuse a checkpoint of another scene or another model version."""
        try:
            stored = json.loads((self.directory / "meta.json").read_text())
        except (OSError, ValueError) as exc:
            raise CheckpointError(f"{self.directory}: checkpoint metadata unreadable ({exc.__class__.__name__})") from None
        for key in ("format", "model_version"):
            if stored.get(key) != self.identity.get(key):
                raise CheckpointError(f"{self.directory}: checkpoint was written with {key} {stored.get(key)!r}, "
                                      f"this is {self.identity.get(key)!r}; it cannot be resumed")
        old, new = stored.get("scene", {}), self.identity["scene"]
        differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        if differ:
            raise CheckpointError(f"{self.directory}: checkpoint belongs to another scene "
                                  f"(differs in {', '.join(differ)}); it cannot be resumed")

    def segments(self) -> list[float]:
        """Sampling seconds of the earlier segments of this run (each ended by a signal)."""
        try:
            return json.loads((self.directory / "segments.json").read_text())
        except (OSError, ValueError):
            return []

    def add_segment(self, seconds: float) -> None:
        done = self.segments() + [float(seconds)]
        _atomic_write(self.directory / "segments.json", lambda fh: fh.write(json.dumps(done).encode()))

    def chain_path(self, ensemble: int, index: int) -> Path:
        return self.directory / f"{ensemble}-{index:06d}.npz"

    def save(self, ensemble: int, index: int, arrays: dict) -> None:
        """Write one chain's named arrays, crash-safely."""
        _atomic_write(self.chain_path(ensemble, index), lambda fh: np.savez(fh, **arrays))

    def load(self, ensemble: int, index: int) -> dict | None:
        """The named arrays of the chain's last checkpoint (see ``Chain.to_arrays``), or None."""
        path = self.chain_path(ensemble, index)
        if not path.exists():
            return None
        try:
            with np.load(path) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
            raise CheckpointError(f"{path}: checkpoint file is damaged ({exc.__class__.__name__})") from None

    def remove(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)
