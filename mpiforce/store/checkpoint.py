"""Crash-safe checkpoints: one file per chain, written new and then switched over, each bound to its run.

A run's checkpoint is a directory ``OUT.h5.ckpt/`` beside its output, with
``meta.json`` (the identity of the run it belongs to: the scene's values
and the model and format versions) and one ``E-CCCCCC.npz`` per chain
(``E`` the ensemble, ``CCCCCC`` the global chain index).  Each file is
written to a temporary name, flushed and fsynced, and renamed over the old
one, so a kill at any instant leaves the last good checkpoint of every
chain readable.  Chains are independent, so any chain can be resumed on any
rank: a checkpoint does not depend on the number of ranks that wrote it.

Every chain file carries its own identity record (array ``identity``):
the scene's name and the hash of the run's identity, the model and format
versions, its ensemble and chain index, the shape and dtype of every array
and a SHA-256 digest of their bytes.  :meth:`Checkpoint.load` checks all of
it against the run and against the file's own name, so a chain file copied
over another chain's, one of another scene, of another shape, or damaged in
any byte, is refused with one line naming the file and what it belongs to,
never resumed into a wrong result.

A finished run keeps its checkpoint, marked ``finished`` in ``meta.json``:
the chains' last states (or, where a run's end cut a block of sweeps short,
the states at that block's start) are what an extension of the run (more
sweeps, a smaller target) continues from.  Deleting the directory loses
nothing of the result, only the means to extend it.  When a run is
extended, :meth:`Checkpoint.extend` takes the new identity and keeps the
hashes of the earlier ones, so that chain files written before are still
its own.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np

from ..ensembles import ensemble_name
from ..errors import SceneError
from .files import NotRegular, OutputFileError, not_regular, open_regular, write_replacing
from .result import identity_text

_OWN_FILES = ("meta.json", "segments.json")  # besides E-CCCCCC.npz and *.tmp


class CheckpointError(SceneError):
    """A checkpoint that cannot be written, or that belongs to another run."""


def checkpoint_dir(out_path) -> Path:
    out_path = Path(out_path)
    return out_path.with_name(out_path.name + ".ckpt")


def _atomic_write(path: Path, write) -> None:
    """Write ``path`` through a temporary name unique to this process, created exclusively, never through a link."""
    try:
        write_replacing(path, write)
    except NotRegular as exc:
        raise CheckpointError(f"{path}: is {exc}, not a checkpoint file; move it away") from None
    except OSError as exc:
        raise CheckpointError(f"{path}: checkpoint write failed ({exc.strerror or exc}); "
                              "the previous checkpoint is still valid") from None


def scene_hash(identity: dict) -> str:
    """Short SHA-256 of a run's canonical identity text (scene values, model and format versions)."""
    return hashlib.sha256(identity_text(identity).encode()).hexdigest()[:16]


def _digest(arrays: dict) -> str:
    """SHA-256 over every array's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _shapes(arrays: dict) -> dict:
    return {name: list(np.shape(a)) for name, a in arrays.items()}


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
        self.hash = scene_hash(identity)

    def _name(self) -> str:
        return str(self.identity.get("scene", {}).get("name", "?"))

    def check_place(self) -> None:
        """Refuse a checkpoint path that holds something that is not an mpiforce checkpoint."""
        d = self.directory
        if d.is_symlink() or (d.exists() and not d.is_dir()):
            raise CheckpointError(f"{d}: exists and is not a checkpoint directory; move it away")
        if d.is_dir():
            try:
                names = [p.name for p in d.iterdir()]
            except OSError as exc:
                raise CheckpointError(f"{d}: checkpoint directory unreadable ({exc.strerror or exc})") from None
            strangers = [n for n in names if n not in _OWN_FILES and not n.endswith((".npz", ".tmp"))]
            if strangers:
                raise CheckpointError(f"{d}: holds {strangers[0]!r}, which is not part of an mpiforce checkpoint; "
                                      "move it away")
            for n in sorted(names):
                kind = not_regular(d / n)  # a FIFO would block its reader forever, a link lead elsewhere
                if kind is not None:
                    raise CheckpointError(f"{d / n}: is {kind}, not a checkpoint file; move it away")

    def clear_temporaries(self) -> None:
        """Remove the temporary files that writers killed mid-write left (``*.tmp``; call under the run's lock)."""
        if self.directory.is_dir() and not self.directory.is_symlink():
            for tmp in self.directory.glob("*.tmp"):
                if not_regular(tmp) is None:
                    tmp.unlink(missing_ok=True)

    def exists(self) -> bool:
        return (self.directory / "meta.json").is_file()

    def has_chains(self) -> bool:
        """True if any chain has been checkpointed (something a fresh start would lose)."""
        return self.directory.is_dir() and any(self.directory.glob("*.npz"))

    def create(self, replacing: dict | None = None) -> None:
        """Start a fresh checkpoint (removing any old one).

        Parameters
        ----------
        replacing : dict, optional
            :func:`file_fingerprint` of the output this run was allowed to
            replace (with ``--force``), so that ``--resume`` knows it may.
        """
        self.check_place()
        try:
            if self.directory.exists():
                shutil.rmtree(self.directory)
            self.directory.mkdir(parents=True)
        except OSError as exc:
            raise CheckpointError(f"{self.directory}: cannot create the checkpoint directory "
                                  f"({exc.strerror or exc})") from None
        meta = {**self.identity, "replacing": replacing}
        _atomic_write(self.directory / "meta.json", lambda fh: fh.write(json.dumps(meta, indent=1).encode()))

    def _meta(self) -> dict:
        try:
            with open_regular(self.directory / "meta.json", "a checkpoint's meta.json") as fh:
                meta = json.loads(fh.read().decode())
        except OutputFileError as exc:
            raise CheckpointError(str(exc)) from None
        except (OSError, ValueError, RecursionError) as exc:
            raise CheckpointError(f"{self.directory}: checkpoint metadata unreadable "
                                  f"({exc.__class__.__name__})") from None
        if not isinstance(meta, dict):
            raise CheckpointError(f"{self.directory}: checkpoint metadata is not an mpiforce record")
        return meta

    def validate(self) -> None:
        """Refuse a checkpoint of another scene or another model version."""
        differ = self.differences()
        if differ:
            raise CheckpointError(f"{self.directory}: checkpoint belongs to another scene "
                                  f"(differs in {', '.join(differ)}); it cannot be resumed")

    def differences(self) -> dict:
        """``{key: (stored value, this run's value)}`` of the scene keys in which the checkpoint differs.

        Raises
        ------
        CheckpointError
            For a checkpoint of another format or model version (no scene value makes it resumable).
        """
        stored = self._meta()
        for key in ("format", "model_version", "network_sha256", "network_basis"):  # a network: its file, its basis
            if stored.get(key) != self.identity.get(key):
                raise CheckpointError(f"{self.directory}: checkpoint was written with {key} {stored.get(key)!r}, "
                                      f"this is {self.identity.get(key)!r}; it cannot be resumed")
        scene = stored.get("scene", {})
        if not isinstance(scene, dict):
            raise CheckpointError(f"{self.directory}: checkpoint metadata is not an mpiforce record")
        new = self.identity["scene"]
        return {k: (scene.get(k), new.get(k)) for k in self._differ(scene)}

    def stored_identity(self) -> dict:
        """The identity of the run that wrote the checkpoint (as :meth:`differences` compares it)."""
        meta = self._meta()
        return {k: meta.get(k) for k in ("format", "model_version", "scene")}

    def is_finished(self) -> bool:
        """True once the run that owns it has written its complete output (the checkpoint is kept to extend it)."""
        try:
            return bool(self.exists() and self._meta().get("finished"))
        except CheckpointError:
            return False

    def finish(self, seconds: float | None = None) -> None:
        """Mark the checkpoint as that of a finished run (and count the last segment's ``seconds``)."""
        if seconds is not None:
            self.add_segment(seconds)
        self._write_meta({**self._meta(), "finished": True})

    def extend(self, replacing: dict | None = None) -> None:
        """Take this run's identity for a checkpoint of the same chains asked to run further.

        The chain files keep the identity hash they were written with; the
        earlier hashes are kept in ``meta.json`` (``extends``) and accepted
        by :meth:`load`.  ``replacing``: the output the extension may replace.
        """
        meta = self._meta()
        earlier = list(meta.get("extends", [])) + [scene_hash(self.stored_identity())]
        self._write_meta({**self.identity, "replacing": replacing, "extends": earlier, "finished": False})

    def _write_meta(self, meta: dict) -> None:
        _atomic_write(self.directory / "meta.json", lambda fh: fh.write(json.dumps(meta, indent=1).encode()))
        self._accepted: set | None = None

    def accepted_hashes(self) -> set:
        """This run's identity hash and those of the runs it extends (read once from ``meta.json``)."""
        accepted = getattr(self, "_accepted", None)
        if accepted is None:
            try:
                extends = self._meta().get("extends", []) if self.exists() else []
            except CheckpointError:
                extends = []
            accepted = self._accepted = {self.hash} | {h for h in extends if isinstance(h, str)}
        return accepted

    def _differ(self, scene: dict) -> list[str]:
        """The scene keys in which ``scene`` differs from this run's."""
        new = self.identity["scene"]
        return sorted(k for k in set(scene) | set(new) if scene.get(k) != new.get(k))

    def may_replace(self, fingerprint: dict | None) -> bool:
        """True if the run that started this checkpoint was allowed to replace the file now at the output."""
        return fingerprint is not None and self._meta().get("replacing") == fingerprint

    def segments(self) -> list[float]:
        """Sampling seconds of the earlier segments of this run (each ended by a signal)."""
        try:
            with open_regular(self.directory / "segments.json", "a checkpoint's segments.json") as fh:
                done = json.loads(fh.read().decode())
            return [float(s) for s in done]
        except (OSError, ValueError, TypeError, RecursionError, OutputFileError):
            return []

    def add_segment(self, seconds: float) -> None:
        done = self.segments() + [float(seconds)]
        _atomic_write(self.directory / "segments.json", lambda fh: fh.write(json.dumps(done).encode()))

    def chain_path(self, ensemble: int, index: int) -> Path:
        return self.directory / f"{ensemble}-{index:06d}.npz"

    def save(self, ensemble: int, index: int, arrays: dict) -> None:
        """Write one chain's named arrays with their identity record, crash-safely."""
        record = {"scene_name": self._name(), "scene_hash": self.hash, "scene": self.identity.get("scene"),
                  "format": self.identity.get("format"),
                  "model_version": self.identity.get("model_version"), "ensemble": ensemble, "chain": index,
                  "shapes": _shapes(arrays), "digest": _digest(arrays)}
        blob = np.frombuffer(json.dumps(record, sort_keys=True).encode(), dtype=np.uint8)
        _atomic_write(self.chain_path(ensemble, index), lambda fh: np.savez(fh, identity=blob, **arrays))

    def load(self, ensemble: int, index: int, shapes: dict | None = None) -> dict | None:
        """The named arrays of the chain's last checkpoint (see ``Chain.to_arrays``), or None if it has none.

        Parameters
        ----------
        ensemble, index : int
            The chain asked for; the file must say it is that chain.
        shapes : dict, optional
            ``{name: shape}`` the run expects for each array (``meta`` aside).

        Raises
        ------
        CheckpointError
            If the file is damaged, or belongs to another scene, model
            version, ensemble, chain or shape.
        """
        path = self.chain_path(ensemble, index)
        if not os.path.lexists(path):
            return None
        arrays, record = self._read(path)
        what = f"chain {record.get('chain')} of the {ensemble_name(record.get('ensemble'))} ensemble of scene " \
               f"{record.get('scene_name')!r} (#{record.get('scene_hash')})"
        same_scene = (record.get("scene_hash") in self.accepted_hashes()
                      or record.get("scene") == self.identity.get("scene"))
        if not same_scene or (record.get("model_version"), record.get("format")) != \
                (self.identity.get("model_version"), self.identity.get("format")):
            scene = record.get("scene")
            differ = self._differ(scene) if isinstance(scene, dict) else []
            because = f" (differs in {', '.join(differ)})" if differ else ""
            raise CheckpointError(f"{path}: belongs to {what}, not to this run's scene {self._name()!r} "
                                  f"(#{self.hash}){because}; it cannot be resumed")
        if (record.get("ensemble"), record.get("chain")) != (ensemble, index):
            raise CheckpointError(f"{path}: belongs to {what}, not to chain {index} of the "
                                  f"{ensemble_name(ensemble)} ensemble; it cannot be resumed")
        if shapes is not None:
            for name, shape in shapes.items():
                if name in arrays and list(arrays[name].shape) != list(shape):
                    raise CheckpointError(f"{path}: its {name} has shape {tuple(arrays[name].shape)}, this run's "
                                          f"chains have {tuple(shape)}; it cannot be resumed")
        return arrays

    @staticmethod
    def _read(path: Path) -> tuple[dict, dict]:
        """A chain file's arrays and identity record, checked against its shapes and digest."""
        def damaged(reason):
            return CheckpointError(f"{path}: checkpoint file is damaged ({reason}); "
                                   "delete it to restart that chain from its seed")
        try:
            fh = open_regular(path, "a chain checkpoint")  # never blocks on a FIFO, never reads a device
        except OutputFileError as exc:
            raise CheckpointError(f"{exc}; move it away to restart that chain from its seed") from None
        try:
            with fh, np.load(fh, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            record = json.loads(bytes(arrays.pop("identity")).decode())
        except KeyError:
            raise damaged("no identity record: written by an older mpiforce, or not a chain checkpoint") from None
        except Exception as exc:  # a damaged zip or npy can fail in many ways; every one means "damaged"
            raise damaged(exc.__class__.__name__) from None
        if not isinstance(record, dict):
            raise damaged("identity record unreadable")
        if record.get("shapes") != _shapes(arrays) or record.get("digest") != _digest(arrays):
            raise damaged("its arrays do not match their digest")
        return arrays, record

    def remove(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)

