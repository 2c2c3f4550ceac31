"""Where results are written: checks before any work, and the write-then-rename rule.

Every output of mpiforce goes to a temporary name unique to the process,
``PATH.<pid>-<token>.partial``, created with ``O_CREAT | O_EXCL |
O_NOFOLLOW`` (so never through a link planted there, never onto a file of
another process), and is renamed onto ``PATH`` only when complete, so a
crash never leaves a half-written result where a good one was.  Nothing is
replaced unless the caller said so (``--force``): without it the rename is a
hard link that fails if ``PATH`` appeared meanwhile.  Nothing is replaced
that is not a regular file: a symbolic link, a device, a FIFO or a socket at
``PATH`` is refused, with ``--force`` too.  No command writes onto one of
its own inputs, even with ``--force``.  Every command that writes holds
:class:`~mpiforce.store.lock.OutputLock` on ``PATH.lock`` while it does.
"""

from __future__ import annotations

import errno
import os
import secrets
import shutil
import stat
from contextlib import contextmanager
from pathlib import Path

from ..errors import SceneError


class OutputFileError(SceneError):
    """An output file that cannot be written, or an input file that is not what it should be."""


def partial_path(path) -> Path:
    """``PATH.<pid>-<token>.partial``: a temporary name for ``PATH`` unique to this process and call.

    Create it with :func:`create_exclusive` (as :func:`reserve_partial` does)
    before anything writes to it.
    """
    path = Path(path)
    return path.with_name(f"{path.name}.{os.getpid()}-{secrets.token_hex(4)}.partial")


def create_exclusive(path, mode: int = 0o644) -> int:
    """A new regular file at ``path``, opened for writing: never an existing file, never through a link.

    Returns the file descriptor.  ``FileExistsError`` if anything (a
    symbolic link included) is at ``path``.
    """
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, mode)


def reserve_partial(path) -> Path:
    """Create the empty temporary file of ``path`` (:func:`partial_path`) exclusively; returns its name."""
    for _ in range(8):
        tmp = partial_path(path)
        try:
            os.close(create_exclusive(tmp))
            return tmp
        except FileExistsError:
            continue  # a planted name, or a clash of tokens: another name
        except OSError as exc:
            raise OutputFileError(f"{path}: cannot create the output ({parent_problem(path) or exc.strerror or exc})"
                                  ) from None
    raise OutputFileError(f"{path}: cannot create a temporary file beside it (every name tried exists)")


def not_regular(path) -> str | None:
    """What ``path`` is if something other than a regular file is there (not following a link), else None."""
    try:
        mode = os.lstat(path).st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode):
        return None
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


_KINDS = {stat.S_IFLNK: "a symbolic link", stat.S_IFDIR: "a directory", stat.S_IFCHR: "a character device",
          stat.S_IFBLK: "a block device", stat.S_IFIFO: "a FIFO", stat.S_IFSOCK: "a socket"}


def check_replaceable(path) -> None:
    """Refuse an output path that holds something that is not a regular file (mpiforce replaces only those)."""
    kind = not_regular(path)
    if kind == "a directory":
        raise OutputFileError(f"{path}: output path is a directory")
    if kind is not None:
        raise OutputFileError(f"{path}: is {kind}, not a regular file; mpiforce writes only regular files and "
                              "never through a link (give the real path, or move it away)")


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
    check_replaceable(path)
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


def open_regular(path, what: str):
    """``path`` opened for reading in binary mode, only if it is a regular file (a FIFO would block forever).

    The check is on the opened file itself (``O_NONBLOCK``, then ``fstat``),
    so nothing swapped in after a check is read.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise OutputFileError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OutputFileError(f"{path}: not a regular file, not {what}")
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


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
    fd = os.open(tmp, os.O_RDONLY | os.O_NOFOLLOW)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    check_replaceable(path)  # again: something may have been put there while it was written
    if replace:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise OutputFileError(f"{path}: output file appeared while it was written; "
                              "pass --force to replace it") from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        if path.exists():  # a file system without hard links: check, then rename
            raise OutputFileError(f"{path}: output file appeared while it was written; "
                                  "pass --force to replace it") from exc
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
    tmp = reserve_partial(path)
    try:
        yield tmp
        publish(tmp, path, replace=force)
    except WRITE_ERRORS as exc:
        _discard(tmp)
        raise OutputFileError(f"{path}: writing failed ({write_error_reason(exc)})") from None
    except BaseException:
        _discard(tmp)
        raise


@contextmanager
def written_together(force: bool):
    """``with written_together(force) as new:`` ``tmp = new(PATH)`` for each file, write them; all published at the end.

    Nothing is published unless every file was written: an error or an
    interruption (Ctrl-C) on the way removes every temporary file and
    leaves the earlier files as they were.  A write error is one
    :class:`OutputFileError` naming the file and the reason.
    """
    pairs = []

    def new(path) -> Path:
        tmp = reserve_partial(path)
        pairs.append((tmp, Path(path)))
        return tmp
    current = None
    try:
        yield new
        for tmp, path in pairs:
            current = path
            publish(tmp, path, replace=force)
    except WRITE_ERRORS as exc:
        for tmp, _ in pairs:
            _discard(tmp)
        where = current or (pairs[-1][1] if pairs else "output")
        raise OutputFileError(f"{where}: writing failed ({write_error_reason(exc)})") from None
    except BaseException:
        for tmp, _ in pairs:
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


def fsync_dir(path: Path) -> None:
    """Flush a directory's entries to disk (a rename in it survives a crash); silent where it cannot be opened."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class NotRegular(OutputFileError):
    """What :func:`write_replacing` found at its path instead of a regular file (the message: its kind)."""


def write_replacing(path: Path, write) -> None:
    """Write ``path`` through a temporary name unique to this process, created exclusively, never through a link.

    ``write(fh)`` fills the temporary file, which is flushed, fsynced and
    renamed over ``path`` (the directory fsynced too), so a kill at any
    instant leaves the old file or the new one.  The temporary is removed on
    any failure: :class:`NotRegular` (``path`` is a link, a directory, ...),
    or the ``OSError`` of the write.
    """
    tmp = path.with_name(f"{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    try:
        with os.fdopen(create_exclusive(tmp), "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        kind = not_regular(path)
        if kind is not None:
            raise NotRegular(kind)
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


def file_fingerprint(path) -> dict | None:
    """Size, modification time and inode of an existing file (to recognise it later), or None."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "inode": st.st_ino}
