"""The output's lock and the checks before a run: may it start, resume, or is it done already?"""

from __future__ import annotations

import fcntl
import os
import socket
from pathlib import Path

from ..errors import SceneError
from ..store import Checkpoint, check_writable, checkpoint_dir, file_fingerprint, identity_text, read_status


class OutputLock:
    """An exclusive ``flock`` on ``OUT.h5.lock``, held by rank 0 for the whole run.

    The kernel releases it when the process ends, however it ends, so a
    killed run never leaves a stale lock; a second run aimed at the same
    output is refused while the first is alive.
    """

    def __init__(self, out_path):
        self.path = Path(str(out_path) + ".lock")
        self.fh = None

    def acquire(self) -> "OutputLock":
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fh = open(self.path, "a+")
        except OSError as exc:
            raise SceneError(f"{self.path.with_suffix('')}: cannot create the output's lock file "
                             f"({exc.strerror or exc})") from None
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise SceneError(f"{self.path.with_suffix('')}: another mpiforce run ({holder}) is writing this output")
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()}")
        fh.flush()
        self.fh = fh
        return self

    def release(self) -> None:
        if self.fh is not None:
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
        ``"fresh"`` (a new checkpoint was created), ``"resume"`` or
        ``"complete"`` (the output is finished and belongs to this scene).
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
    ckpt.create(replacing=file_fingerprint(out_path))
    return "fresh"
