"""Reading a run file back: :func:`read_result`, and :func:`read_status` for the run's checks before it starts.

A file that is not readable HDF5, not a run file, damaged (its digest does
not match) or inconsistent (shapes and types that :func:`~mpiforce.store.write_result`
could not have written) is refused with one line.
"""

from __future__ import annotations

import dataclasses
import stat
from pathlib import Path

import h5py
import numpy as np

from ..ensembles import ENSEMBLES
from .digest import DIGEST_ATTR, digest_of_file
from .files import OutputFileError, check_regular_input
from .layout import (_CHAIN_TABLES, _DIAGNOSTICS, _ESTIMATES, _NETWORK_ESTIMATES, _PER_CHAIN, _REQUIRED, _ROOT_ATTRS,
                     plain)
from .records import ChainTables, EnsembleResult, NetworkGeometry, RunResult, SamplingInfo

def read_status(path) -> dict | None:
    """``stop_reason`` and ``identity`` of an existing run file, or None if it is not one."""
    try:
        if not stat.S_ISREG(Path(path).stat().st_mode):
            return None  # a FIFO or a device is no run file (and opening a FIFO would block)
        with h5py.File(path, "r") as f:
            return {"stop_reason": plain(f.attrs.get("stop_reason")), "identity": plain(f.attrs.get("identity"))}
    except (OSError, ValueError):
        return None


def read_result(path) -> RunResult:
    """Read a run file written by :func:`write_result`.

    Raises
    ------
    OutputFileError
        If the file is not readable HDF5, or not an mpiforce run file.
    """
    path = check_regular_input(path, "an mpiforce run file")
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise OutputFileError(f"{path}: not a readable HDF5 file ({exc.__class__.__name__})") from None
    with f:
        missing = [name for name in _REQUIRED if name not in f] + [f"attribute {key}" for key in ("scene", "version")
                                                                    if key not in f.attrs]
        if missing:
            raise OutputFileError(f"{path}: not an mpiforce run file (no {missing[0]})")
        stored = plain(f.attrs.get(DIGEST_ATTR))
        try:
            matches = stored is None or digest_of_file(f) == stored
        except (KeyError, ValueError, TypeError, OSError, RuntimeError) as exc:
            raise OutputFileError(f"{path}: damaged mpiforce run file ({exc.__class__.__name__})") from None
        if not matches:
            raise OutputFileError(f"{path}: damaged mpiforce run file: its contents do not match the digest "
                                  "stored in it (a changed byte); run the scene again")
        try:
            ensembles = {name: _read_ensemble(f, name) for name in ENSEMBLES}
            root = {key: plain(f.attrs.get(key)) for key in _ROOT_ATTRS}
            warnings = root.pop("warnings")
            network = None
            if "geometry/position" in f:
                network = NetworkGeometry(**{key: f[f"geometry/{key}"][()] for key in
                                             ("position", "radius", "external", "contacts", "supports",
                                              "support_normal", "normal")},
                                          force=plain(f["geometry/force_label"][()]),
                                          f_bin=f["f_bin"][()] if "f_bin" in f else None)
            result = RunResult(x=f["geometry/x"][()], z=f["geometry/z"][()],
                             recorded=f["geometry/recorded"][()] if "geometry/recorded" in f
                             else np.ones(len(f["geometry/z"]), bool),
                             G=f["response/G"][()], G_err=f["response/G_err"][()], **ensembles,  # type: ignore[arg-type]  # keys: the ensemble fields
                             warnings=[] if warnings is None else ([warnings] if isinstance(warnings, str) else
                                                                   list(warnings)), network=network, **root)
        except (KeyError, ValueError, TypeError, OSError, AttributeError, IndexError) as exc:
            raise OutputFileError(f"{path}: damaged or incomplete mpiforce run file ({exc.__class__.__name__}: "
                                  f"{str(exc).splitlines()[0][:200] if str(exc) else ''})") from None
    try:
        problem = _inconsistency(result)
    except (ValueError, TypeError, AttributeError, IndexError) as exc:
        problem = f"{exc.__class__.__name__}"
    if problem:
        raise OutputFileError(f"{path}: not a consistent mpiforce run file ({problem})")
    return result


def _inconsistency(r: RunResult) -> str | None:
    """What makes a read result not one that :func:`write_result` could have written (shapes, types), or None.

    A hand-made or edited file that looks like a run file is refused here,
    with one line, instead of failing somewhere in a report.
    """
    import tomllib
    if np.ndim(r.x) != 2 or 0 in np.shape(r.x):
        return f"geometry/x has shape {np.shape(r.x)}, not (L, M)"
    L, M = np.shape(r.x)
    for name, value, shape in (("geometry/z", r.z, (L,)), ("geometry/recorded", r.recorded, (L,)),
                               ("response/G", r.G, (L, M)), ("response/G_err", r.G_err, (L, M))):
        if np.shape(value) != shape:
            return f"{name} has shape {np.shape(value)}, not {shape}"
    for name, value in (("geometry/x", r.x), ("response/G", r.G), ("response/G_err", r.G_err)):
        if np.asarray(value).dtype.kind not in "fiu":
            return f"{name} is not numeric"
    if np.asarray(r.z).dtype.kind not in "iu" or np.asarray(r.recorded).dtype.kind not in "b":
        return "geometry/z or geometry/recorded has the wrong type"
    for ens_name, ens in r.ensembles.items():
        for key in _ESTIMATES + _DIAGNOSTICS:
            value = getattr(ens, key)
            if value is not None and (np.shape(value) != (L, M) or np.asarray(value).dtype.kind not in "fiu"):
                return f"ensembles/{ens_name}/{key} has shape {np.shape(value)}, not {(L, M)}"
        c = ens.chains
        if c is not None:
            C, B, n = (np.shape(c.batch_mean) + (None, None, None))[:3] if np.ndim(c.batch_mean) == 3 else (0, 0, 0)
            if not C:
                return f"chains/{ens_name}/batch_mean is not (chains, batches, grains)"
            expect: dict[str, tuple]  # name -> shape
            expect = {"sweeps_done": (C,), "batch_size": (C,), "trace_thin": (C,), "trace_draws": (C,),
                      "batch_count": (C, B), "batch_m2": (C, B, n), "recorded_grains": (n,)}
            for key in _CHAIN_TABLES + _PER_CHAIN:
                if np.asarray(getattr(c, key)).dtype.kind not in "fiu":
                    return f"chains/{ens_name}/{key} is not numeric"
            for key, shape in expect.items():
                if np.shape(getattr(c, key)) != shape:
                    return f"chains/{ens_name}/{key} has shape {np.shape(getattr(c, key))}, not {shape}"
            if np.ndim(c.trace) != 3 or np.shape(c.trace)[::2] != (C, n) or np.ndim(c.final_t) != 2 \
                    or np.shape(c.final_t)[0] != C:
                return f"chains/{ens_name}/trace or final_t does not match its {C} chains and {n} grains"
            grains = np.asarray(c.recorded_grains)
            rows = L * M + (len(r.network.force) if r.network is not None else 0)  # a network's forces follow
            if grains.dtype.kind not in "iu" or (grains.size and (grains.min() < 0 or grains.max() >= rows)):
                return f"chains/{ens_name}/recorded_grains are not grains of the {L} x {M} packing"
            if np.asarray(c.trace_draws).dtype.kind not in "iu" or np.any(np.asarray(c.trace_draws) < 0) \
                    or np.any(np.asarray(c.trace_draws) > np.shape(c.trace)[1]):
                return f"chains/{ens_name}/trace_draws do not fit its trace"
    for key, kinds in (("ranks", (int,)), ("segments", (int,)), ("steps", (int,)), ("wall_seconds", (int, float))):
        if isinstance(getattr(r, key), bool) or not isinstance(getattr(r, key), kinds):
            return f"attribute {key} is not a number"
    for key in ("scene", "version", "stop_reason", "baseline"):
        if not isinstance(getattr(r, key), str):
            return f"attribute {key} is not text"
    if not all(isinstance(w, str) for w in r.warnings):
        return "attribute warnings is not text"
    try:
        scene = tomllib.loads(r.scene)
    except (tomllib.TOMLDecodeError, RecursionError):
        return "its scene attribute is not TOML"
    overload = scene.get("load", {}).get("overload") if isinstance(scene.get("load"), dict) else None
    if isinstance(overload, bool) or not isinstance(overload, (int, float)) or not np.isfinite(overload) \
            or overload == 0:
        return "its scene has no [load] overload"
    return None


def _read_ensemble(f, name) -> EnsembleResult:
    g = f[f"ensembles/{name}"]
    # the required ones are there (read_result checked), the others where the file has them
    values = {key: g[key][()] for key in _ESTIMATES + _DIAGNOSTICS + _NETWORK_ESTIMATES if key in g}
    attrs = {k: plain(v) for k, v in g.attrs.items()}
    info = None
    if "tau_status" in attrs:
        info = SamplingInfo(**{fld.name: attrs[fld.name] for fld in dataclasses.fields(SamplingInfo)
                               if fld.name in attrs})
    chains = None
    if f"chains/{name}" in f:
        c = f[f"chains/{name}"]
        chains = ChainTables(**{key: c[key][()] for key in _CHAIN_TABLES + _PER_CHAIN},
                             radius=c["radius"][()] if "radius" in c else None)
    return EnsembleResult(sampled=bool(attrs.get("sampled")), draws=int(attrs.get("draws", 0)), info=info,
                          chains=chains, **values)
