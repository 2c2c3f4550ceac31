"""Where results are written: checks before any work, and the write-then-rename rule.

Every output of mpiforce goes to ``PATH.partial`` and is renamed onto
``PATH`` only when complete, so a crash never leaves a half-written result
where a good one was.  Nothing is replaced unless the caller said so
(``--force``): without it the rename is a hard link that fails if ``PATH``
appeared meanwhile.  No command writes onto one of its own inputs, even with
``--force``.
"""

from __future__ import annotations

import errno
import os
import shutil
import stat
from contextlib import contextmanager
from pathlib import Path

from ..errors import SceneError


class OutputFileError(SceneError):
    """An output file that cannot be written, or an input file that is not what it should be."""


def partial_path(path) -> Path:
    """``PATH.partial``: where ``PATH`` is written before it is renamed into place."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def parent_problem(path) -> str | None:
    """Why no file can be made at ``path`` because of its folders (one of them is a file), or None.

    ``a/file/out.h5`` where ``a/file`` is a regular file gives
    ``"a/file is a file, not a directory"``, the cause that ``mkdir`` and
    ``open`` only report as "File exists" or "Not a directory".
    """
    for parent in reversed(Path(path).parents):
        if parent.exists() and not parent.is_dir():
            return f"{parent} is a file, not a directory"
        if not parent.exists():
            return None
    return None


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except (OSError, ValueError):
        return False


def check_not_input(path, inputs=()) -> None:
    """Refuse an output path that is one of the command's input files."""
    for source in inputs:
        if _same_file(Path(path), Path(source)):
            raise OutputFileError(f"{path}: is this command's input {source}; choose another output")


def check_writable(path, force: bool, inputs=()) -> Path:
    """Refuse an existing output (unless ``force``), an input, or an unwritable place, before any work."""
    path = Path(path)
    check_not_input(path, inputs)
    if path.is_dir():
        raise OutputFileError(f"{path}: output path is a directory")
    if path.exists() and not force:
        raise OutputFileError(f"{path}: output file exists; pass --force to replace it")
    parent = path.parent if str(path.parent) else Path(".")
    problem = parent_problem(path)
    if problem:
        raise OutputFileError(f"{path}: cannot create the output: {problem}")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFileError(f"{path}: cannot create output directory: {exc.strerror}") from None
    if not parent.is_dir():
        raise OutputFileError(f"{path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK):
        raise OutputFileError(f"{path}: output directory {parent} is not writable")
    return path


def check_space(path, nbytes: int) -> None:
    """Refuse, before anything is written, a file of about ``nbytes`` that its file system has no room for."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        free = shutil.disk_usage(parent).free
    except OSError:
        return  # unknown: the write itself will say
    if nbytes > free:
        raise OutputFileError(f"{path}: needs about {nbytes / 2 ** 20:.3g} MB, its file system has "
                              f"{free / 2 ** 20:.3g} MB free; nothing was written")


def check_regular_input(path, what: str) -> Path:
    """Refuse an input that is missing or not a regular file (a FIFO would block forever)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except OSError as exc:
        raise OutputFileError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise OutputFileError(f"{path}: is a directory, not {what}")
    if not stat.S_ISREG(mode):
        raise OutputFileError(f"{path}: not a regular file, not {what}")
    return path


def publish(tmp, path, replace: bool) -> None:
    """Move the finished ``tmp`` onto ``path``: fsynced; without ``replace``, never over an existing file."""
    tmp, path = Path(tmp), Path(path)
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    if replace:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise OutputFileError(f"{path}: output file appeared while it was written; pass --force to replace it")
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        if path.exists():  # a file system without hard links: check, then rename
            raise OutputFileError(f"{path}: output file appeared while it was written; pass --force to replace it")
        os.replace(tmp, path)
        return
    tmp.unlink()


# What a writer can raise on a full, read-only or vanished file system (h5py and netCDF say RuntimeError).
WRITE_ERRORS = (OSError, RuntimeError)


@contextmanager
def written_new(path, force: bool):
    """``with written_new(PATH, force) as tmp:`` write ``tmp``; on success it becomes ``PATH``.

    On any write error the partial file is removed and one
    :class:`OutputFileError` names ``PATH`` and the reason.
    """
    path = Path(path)
    tmp = partial_path(path)
    try:
        yield tmp
        publish(tmp, path, replace=force)
    except WRITE_ERRORS as exc:
        _discard(tmp)
        raise OutputFileError(f"{path}: writing failed ({write_error_reason(exc)})") from None
    except BaseException:
        _discard(tmp)
        raise


def write_error_reason(exc: BaseException) -> str:
    """A short reason for a failed write: the OS's words, or the first line of the library's message."""
    text = getattr(exc, "strerror", None) or str(exc).strip()
    return text.splitlines()[0] if text else exc.__class__.__name__


def _discard(tmp: Path) -> None:
    try:
        tmp.unlink(missing_ok=True)
    except OSError:
        pass
