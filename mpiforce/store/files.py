"""Where results are written: checks before any work, and the write-then-rename rule.

Every output of mpiforce goes to ``PATH.partial`` and is renamed over
``PATH`` only when complete, so a crash never leaves a half-written result
where a good one was, and nothing is replaced unless the caller said so.
"""

from __future__ import annotations

import os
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


def check_writable(path, force: bool) -> Path:
    """Refuse an existing output (unless ``force``) or an unwritable place, before any work."""
    path = Path(path)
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
    if not os.access(parent, os.W_OK):
        raise OutputFileError(f"{path}: output directory {parent} is not writable")
    return path
