"""Write and read one run's HDF5 file."""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from ..errors import SceneError


class OutputFileError(SceneError):
    """An output file that cannot be written, or an input file that is not a run."""


def partial_path(path: Path) -> Path:
    return path.with_name(path.name + ".partial")


def check_writable(path, force: bool) -> Path:
    """Refuse an existing output (unless ``force``) or an unwritable place, before any work."""
    path = Path(path)
    if path.is_dir():
        raise OutputFileError(f"{path}: output path is a directory")
    if path.exists() and not force:
        raise OutputFileError(f"{path}: output file exists; pass --force to replace it")
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFileError(f"{path}: cannot create output directory: {exc.strerror}") from None
    if not os.access(parent, os.W_OK):
        raise OutputFileError(f"{path}: output directory {parent} is not writable")
    return path


def write_run(path, datasets: dict, attrs: dict, group_attrs: dict | None = None) -> None:
    """Write ``{"/group/name": array}`` and root attributes, atomically.

    Rank 0 alone calls this (the ``"gather"`` writer).
    """
    path = Path(path)
    tmp = partial_path(path)
    try:
        with h5py.File(tmp, "w") as f:
            for name, value in datasets.items():
                f.create_dataset(name, data=value)
            for key, value in attrs.items():
                f.attrs[key] = value
            for group, items in (group_attrs or {}).items():
                for key, value in items.items():
                    f[group].attrs[key] = value
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputFileError(f"{path}: writing failed: {exc}") from None


def read_run(path) -> dict:
    """Every dataset (as arrays) and root attribute of a run file.

    Returns ``{"attrs": {...}, "/response/G": array, ...}``.
    """
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise OutputFileError(f"{path}: not a readable HDF5 file ({exc.__class__.__name__})") from None
    with f:
        if "response/G" not in f or "scene" not in f.attrs:
            raise OutputFileError(f"{path}: not an mpiforce run file (no /response/G or scene attribute)")
        out = {"attrs": {k: _plain(v) for k, v in f.attrs.items()}}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out["/" + name] = obj[()]
        f.visititems(visit)
    return out


def _plain(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray) and v.dtype.kind in "OS":
        return [x.decode() if isinstance(x, bytes) else x for x in v.tolist()]
    return v
