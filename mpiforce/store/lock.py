"""The output's lock: one process writes an output at a time (``OUT.lock``), however the others were started."""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import stat
from pathlib import Path

from ..errors import SceneError
from .files import not_regular, parent_problem


class OutputLock:
    """An exclusive ``flock`` on ``OUT.lock``, held by the one process that writes ``OUT`` (rank 0 of a run).

    Every command that writes takes it (``run``, ``export``,
    ``export-arviz``; ``report`` on its directory's ``report.lock``), so two
    commands aimed at the same output never write it at once: the second is
    refused with one line naming the first.  The file is opened with
    ``O_NOFOLLOW`` and must be a regular file, so a link planted at its name
    is refused, never followed.  The kernel releases the lock when the
    process ends, however it ends, so a killed run never leaves a stale
    lock.  :meth:`release` removes the file (a clean exit leaves none),
    while still holding the lock; so :meth:`acquire` checks, once it has the
    lock, that the file it locked is still the one at the path (else it
    locked a file just removed, and tries again on the new one).  Only a
    process killed outright leaves the file, unlocked and harmless.
    """

    def __init__(self, out_path):
        self.path = Path(str(out_path) + ".lock")
        self.fh = None

    def acquire(self) -> OutputLock:
        while True:
            fh = self._open()
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                holder = fh.read(200).strip() or "another process"
                fh.close()
                raise SceneError(f"{self.path.with_suffix('')}: another mpiforce run or export ({holder}) is "
                                 "writing this output") from None
            if self._still_at_path(fh):
                break
            fh.close()  # its holder removed it before we locked it: lock the new one
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()}")
        fh.flush()
        self.fh = fh
        return self

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def _open(self):
        def refuse(cause):
            return SceneError(f"{self.path.with_suffix('')}: cannot create the output's lock file {self.path.name} "
                              f"({cause})")
        kind = not_regular(self.path)
        if kind is not None:
            raise refuse(f"it is {kind}; move it away")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            cause = parent_problem(self.path) or ("it is a symbolic link; move it away" if exc.errno == errno.ELOOP
                                                  else exc.strerror or str(exc))
            raise refuse(cause) from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise refuse("it is not a regular file; move it away")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "a+")

    def _still_at_path(self, fh) -> bool:
        try:
            here, held = os.lstat(self.path), os.fstat(fh.fileno())
            return (here.st_dev, here.st_ino) == (held.st_dev, held.st_ino)
        except FileNotFoundError:
            return False

    def release(self) -> None:
        if self.fh is not None:
            try:
                if self._still_at_path(self.fh):
                    self.path.unlink()
            except OSError:
                pass  # the lock is released below all the same
            self.fh.close()
            self.fh = None
