"""The digest of a run file's contents, so that a changed byte is found where the file is read.

The same SHA-256 whether computed from a result about to be written
(each rank of the ``mpio`` writer hashes its own chains' rows) or from the
file read back: every dataset's values, every attribute of the root and
of ``/ensembles/*``.
"""

from __future__ import annotations

import hashlib
import json

import h5py
import numpy as np

from ..ensembles import ENSEMBLES
from .files import OutputFileError, check_regular_input
from .layout import _PER_CHAIN, plain
from .records import PerRank

# The root attribute holding the digest of a run file's contents (every dataset's values, every attribute of
# the root and of /ensembles/*), so that a changed byte is found where the file is read.
DIGEST_ATTR = "content_sha256"


def _canon(value):
    """An attribute's value as plain JSON-able data, the same before writing and after reading it back."""
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    if isinstance(value, np.ndarray):
        return [_canon(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_canon(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _array_hash(a) -> bytes:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(f"{a.dtype.str}|{a.shape}|".encode() + a.tobytes()).digest()


def _row_hashes(rows: dict, shape) -> dict:
    """``{chain index: hash}`` of a per-chain dataset's rows (float64)."""
    return {i: _array_hash(np.asarray(v, dtype=np.float64).reshape(shape[1:])) for i, v in rows.items()}


def content_digest(datasets: dict, per_chain_rows: dict, root: dict, groups: dict) -> str:
    """SHA-256 of a run file's contents, the same whether computed from a result or from the file.

    Parameters
    ----------
    datasets : dict
        ``{path: array}`` of every dataset but the per-chain ones.
    per_chain_rows : dict
        ``{path: (shape, [hash of row 0, row 1, ...])}`` of the per-chain
        datasets (``trace``, ``final_t``), so that the ranks of the
        ``mpio`` writer each hash their own rows.
    root, groups : dict
        Root attributes (without the digest) and ``{group: attributes}``.
    """
    h = hashlib.sha256()
    for path in sorted(set(datasets) | set(per_chain_rows)):
        h.update(path.encode() + b"|")
        if path in per_chain_rows:
            shape, rows = per_chain_rows[path]
            h.update(f"rows|{tuple(shape)}|".encode() + b"".join(rows))
        else:
            h.update(_array_hash(datasets[path]))
    attrs = {"/": {k: _canon(v) for k, v in root.items() if k != DIGEST_ATTR},
             **{g: {k: _canon(v) for k, v in a.items()} for g, a in groups.items()}}
    h.update(json.dumps(attrs, sort_keys=True, default=str).encode())
    return h.hexdigest()


def digest_of_result(datasets, per_chain, root, groups, comm) -> str:
    """:func:`content_digest` of what is about to be written; per-chain rows hashed where they are (collective)."""
    rows = {}
    for name, value in per_chain.items():
        if isinstance(value, PerRank):
            mine = _row_hashes(value.rows, value.shape)
            parts = comm.allgather(mine) if comm is not None and comm.size > 1 else [mine]
            merged: dict = {}
            for part in parts:
                merged.update(part)
            nan_row = _array_hash(np.full(value.shape[1:], np.nan))
            rows[name] = (value.shape, [merged.get(i, nan_row) for i in range(value.shape[0])])
        else:
            full = np.asarray(value, dtype=np.float64)
            rows[name] = (full.shape, [_array_hash(r) for r in full])
    return content_digest(datasets, rows, root, groups)


def digest_of_file(f) -> str:
    """:func:`content_digest` of an open run file."""
    datasets, rows = {}, {}
    names = []
    f.visititems(lambda name, obj: names.append("/" + name) if isinstance(obj, h5py.Dataset) else None)
    for path in names:
        value = f[path][()]
        if path.startswith("/chains/") and path.rsplit("/", 1)[1] in _PER_CHAIN:
            full = np.asarray(value, dtype=np.float64)
            rows[path] = (full.shape, [_array_hash(r) for r in full])
        else:
            datasets[path] = value
    groups = {f"/ensembles/{name}": dict(f[f"ensembles/{name}"].attrs) for name in ENSEMBLES
              if f"ensembles/{name}" in f}
    return content_digest(datasets, rows, dict(f.attrs), groups)


def verify_digest(path) -> str | None:
    """Why the run file at ``path`` does not match its stored digest, or None (it does, or it has none)."""
    try:
        with h5py.File(check_regular_input(path, "an mpiforce run file"), "r") as f:
            stored = plain(f.attrs.get(DIGEST_ATTR))
            if stored is None:
                return None
            return None if digest_of_file(f) == stored else "its contents do not match the digest stored in it"
    except (OSError, ValueError, KeyError, TypeError, RuntimeError, OutputFileError) as exc:
        return f"unreadable ({exc.__class__.__name__})"
