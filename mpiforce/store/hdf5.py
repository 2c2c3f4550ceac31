"""Write and read one run's HDF5 file."""

from __future__ import annotations

import json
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


def has_parallel_hdf5() -> bool:
    """True if this h5py was built against parallel HDF5 (the ``mpio`` driver)."""
    return bool(h5py.get_config().mpi)


def identity_text(identity: dict) -> str:
    """Canonical text of a run's identity (scene values and model version)."""
    return json.dumps(identity, sort_keys=True)


def run_status(path) -> dict | None:
    """``stop_reason`` and ``identity`` of an existing run file, or None if it is not one."""
    try:
        with h5py.File(path, "r") as f:
            return {"stop_reason": _plain(f.attrs.get("stop_reason")), "identity": _plain(f.attrs.get("identity"))}
    except (OSError, ValueError):
        return None


def _rows_array(shape, rows: dict):
    out = np.full(shape, np.nan)
    for index, value in rows.items():
        out[index] = value
    return out


def _attr(value):
    """A list of strings stays one, even when empty (h5py would store [] as float64)."""
    if isinstance(value, (list, tuple)):
        return np.array([str(v) for v in value], dtype=h5py.string_dtype())
    return value


def _set_attrs(f, attrs, group_attrs):
    for key, value in attrs.items():
        f.attrs[key] = _attr(value)
    for group, items in (group_attrs or {}).items():
        for key, value in items.items():
            f[group].attrs[key] = _attr(value)


def write_run(path, datasets: dict, attrs: dict, group_attrs: dict | None = None,
              per_chain: dict | None = None) -> None:
    """The ``"gather"`` writer: rank 0 alone writes everything, atomically.

    Parameters
    ----------
    datasets : dict
        ``{"/group/name": array}``.
    attrs, group_attrs : dict
        Root attributes, and ``{"/group": {name: value}}``.
    per_chain : dict
        ``{"/group/name": (shape, {chain index: row})}``: datasets with one
        row per global chain, gathered from all ranks.
    """
    path = Path(path)
    tmp = partial_path(path)
    try:
        with h5py.File(tmp, "w") as f:
            for name, value in datasets.items():
                f.create_dataset(name, data=value)
            for name, (shape, rows) in (per_chain or {}).items():
                f.create_dataset(name, data=_rows_array(shape, rows))
            _set_attrs(f, attrs, group_attrs)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputFileError(f"{path}: writing failed: {exc}") from None


def write_run_mpio(path, comm, datasets: dict, attrs: dict, group_attrs: dict | None, per_chain: dict) -> None:
    """The ``"mpio"`` writer: one file opened by all ranks with parallel HDF5.

    File structure (every ``create_dataset`` and attribute) is created
    collectively, in the same order on every rank.  Rank 0 writes the
    datasets that all ranks share; each rank writes the rows of its own
    chains.  ``per_chain`` is as for :func:`write_run`, each rank giving
    only its own rows.
    """
    path = Path(path)
    tmp = partial_path(path)
    error = None
    try:
        with h5py.File(tmp, "w", driver="mpio", comm=comm) as f:
            handles = {name: f.create_dataset(name, shape=np.shape(value), dtype=np.asarray(value).dtype)
                       for name, value in datasets.items()}
            chain_sets = {name: f.create_dataset(name, shape=shape, dtype="f8", fillvalue=np.nan)
                          for name, (shape, _) in per_chain.items()}
            _set_attrs(f, attrs, group_attrs)
            if comm.rank == 0:
                for name, value in datasets.items():
                    handles[name][...] = value
            for name, (_, rows) in per_chain.items():
                for index, value in rows.items():
                    chain_sets[name][index] = value
    except OSError as exc:
        error = f"{path}: writing failed: {exc}"
    errors = comm.allgather(error)
    if any(errors):
        if comm.rank == 0:
            tmp.unlink(missing_ok=True)
        raise OutputFileError(next(e for e in errors if e))
    if comm.rank == 0:
        os.replace(tmp, path)
    comm.barrier()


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
