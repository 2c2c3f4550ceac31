"""The output's lock and the checks before a run: may it start, resume, or is it done already?"""

from __future__ import annotations

import fcntl
import os
import socket
from pathlib import Path

from ..errors import SceneError
from ..store import Checkpoint, check_writable, checkpoint_dir, file_fingerprint, identity_text, parent_problem, read_status


class OutputLock:
    """An exclusive ``flock`` on ``OUT.h5.lock``, held by rank 0 for the whole run.

    The kernel releases it when the process ends, however it ends, so a
    killed run never leaves a stale lock; a second run aimed at the same
    output is refused while the first is alive.  :meth:`release` removes
    the file (a clean exit leaves none), while still holding the lock; so
    :meth:`acquire` checks, once it has the lock, that the file it locked
    is still the one at the path (else it locked a file just removed, and
    tries again on the new one).  Only a run killed outright leaves the
    file, unlocked and harmless.
    """

    def __init__(self, out_path):
        self.path = Path(str(out_path) + ".lock")
        self.fh = None

    def acquire(self) -> "OutputLock":
        while True:
            fh = self._open()
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                holder = fh.read().strip() or "another process"
                fh.close()
                raise SceneError(f"{self.path.with_suffix('')}: another mpiforce run ({holder}) is writing this output")
            if self._still_at_path(fh):
                break
            fh.close()  # its holder removed it before we locked it: lock the new one
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()}")
        fh.flush()
        self.fh = fh
        return self

    def _open(self):
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            return open(self.path, "a+")
        except OSError as exc:
            cause = parent_problem(self.path) or exc.strerror or str(exc)
            raise SceneError(f"{self.path.with_suffix('')}: cannot create the output's lock file {self.path.name} "
                             f"({cause})") from None

    def _still_at_path(self, fh) -> bool:
        try:
            here, held = os.stat(self.path), os.fstat(fh.fileno())
            return (here.st_dev, here.st_ino) == (held.st_dev, held.st_ino)
        except FileNotFoundError:
            return False

    def release(self) -> None:
        if self.fh is not None:
            try:
                self.path.unlink()
            except OSError:
                pass  # the lock is released below all the same
            self.fh.close()
            self.fh = None


def prepare_output(plan, force: bool, resume: bool, lock: OutputLock) -> str:
    """Rank 0: lock, check the output and the checkpoint.

    ``--resume`` acts only on an output of the same scene: it continues a
    checkpoint of this scene, or finds the output finished, or (the
    checkpoint lost) starts the same scene over from its seeds.  An output
    or checkpoint of another scene is refused unless ``force`` discards it.
    A resumed checkpoint may replace the output its run was started over
    (with ``--force``), and nothing else.

    Returns
    -------
    str
        ``"fresh"`` (the caller creates the new checkpoint once the ensembles
        are built), ``"resume"`` or ``"complete"`` (the output is finished and
        belongs to this scene).
    """
    out_path = plan.output.path
    if Path(out_path).is_dir():
        raise SceneError(f"{out_path}: output path is a directory")
    lock.acquire()
    ckpt = Checkpoint(checkpoint_dir(out_path), plan.identity())
    ckpt.check_place()
    exists = Path(out_path).exists()
    existing = read_status(out_path) if exists else None
    same = existing is not None and existing.get("identity") == identity_text(plan.identity())
    finished = same and existing.get("stop_reason") != "signal"
    if resume:
        ours = False
        if ckpt.exists():
            try:
                ckpt.validate()
                ours = True
            except SceneError as exc:
                if not force:
                    raise SceneError(f"{exc}; pass --force to discard it") from None
        if finished:
            if ours:
                ckpt.remove()  # killed after the output was complete: nothing left to resume
            return "complete"
        if exists and not same and not force and not (ours and ckpt.may_replace(file_fingerprint(out_path))):
            what = "belongs to another scene" if existing is not None else "is not an mpiforce run file"
            raise SceneError(f"{out_path}: output exists and {what}; not resuming over it "
                             "(pass --force to replace it)")
        if ours:
            check_writable(out_path, force=True)
            return "resume"
    elif ckpt.has_chains() and not force:
        raise SceneError(f"{ckpt.directory}: a checkpoint of an unfinished run exists; "
                         "pass --resume to continue it or --force to start over")
    check_writable(out_path, force=force or (resume and same))
    return "fresh"


def create_checkpoint(plan) -> None:
    """Rank 0, for a fresh run once its ensembles are built: a new checkpoint, which may replace this output only."""
    out_path = plan.output.path
    Checkpoint(checkpoint_dir(out_path), plan.identity()).create(replacing=file_fingerprint(out_path))
