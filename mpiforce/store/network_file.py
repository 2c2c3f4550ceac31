"""Network files (docs/networks.md, "File format"): the arrays of a contact network, and nothing else.

Three forms, read into the same ``{name: array}`` mapping, which the model
checks (:class:`~mpiforce.model.network.Network`):

- ``.npz`` (numpy): arrays ``position``, ``radius``, ``contacts``,
  ``supports``, ``support_normal``, ``external`` and optionally ``periodic_x``;
- ``.h5`` / ``.hdf5``: root datasets of the same names;
- ``.csv``: a contact list, the common output of DEM codes, as one table of
  rows ``kind,i,j,nx,ny`` with ``kind`` one of ``grain`` (``i`` the grain's
  index, ``nx, ny`` its centre, ``j`` unused), ``radius`` (``i``, radius in
  ``nx``), ``external`` (``i``, force ``nx, ny``), ``contact`` (pair ``i, j``),
  ``support`` (grain ``i``, inward normal ``nx, ny``), ``periodic_x`` (box
  width in ``nx``).  Lines starting with ``#`` and a header line starting with
  ``kind`` are skipped.  Every grain needs a grain and a radius row (at most one
  of each, and of external); a malformed row is refused with its line number;
- ``.dump`` / ``.lammpstrj``: a LAMMPS dump of grains with a dump of contact pairs, and the floor and weight
  the scene gives (:mod:`~mpiforce.store.lammps_dump`).

Dependency rule: numpy, h5py and ``mpiforce.errors``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..errors import SceneError
from . import lammps_dump
from .files import check_regular_input

NAMES = ("position", "radius", "contacts", "supports", "support_normal", "external", "periodic_x")
SUFFIXES = (".npz", ".h5", ".hdf5", ".csv") + lammps_dump.SUFFIXES


def read_network_file(path, **dump) -> dict:
    """The arrays of a network file, by name (unchecked beyond being arrays: the model checks them).

    ``dump`` holds the scene's keys that only a LAMMPS dump takes (:data:`~mpiforce.store.lammps_dump.KEYS`:
    its contacts file, floor and weight); another file holds its own and refuses them.

    Raises
    ------
    SceneError
        One line: no such file, an unknown suffix, not readable as its suffix says, a dump's key for
        another file.
    """
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise SceneError(f"{path}: a network file ends in {', '.join(SUFFIXES)}")
    suffix = path.suffix.lower()
    if suffix not in lammps_dump.SUFFIXES and dump:
        raise SceneError(f"packing.{sorted(dump)[0]} applies to a LAMMPS dump ({', '.join(lammps_dump.SUFFIXES)}) "
                         f"only: {path} holds its own contacts, supports and external forces")
    path = check_regular_input(path, "a network file")
    try:
        if suffix in lammps_dump.SUFFIXES:
            return lammps_dump.read_lammps_dump(path, **dump)
        if suffix == ".npz":
            if not zipfile.is_zipfile(path):
                raise SceneError(f"{path}: not a .npz file (numpy's zip of arrays)")
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        if suffix == ".csv":
            return _read_csv(path)
        import h5py
        with h5py.File(path, "r") as f:
            out = {}
            for k in f:
                if not isinstance(f[k], h5py.Dataset):
                    raise SceneError(f"{path}: /{k} is a group; a network file holds datasets at its root")
                out[k] = f[k][()]
            return out
    except SceneError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise SceneError(f"{path}: not a readable {suffix[1:]} network file ({exc.__class__.__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None


def _read_csv(path: Path) -> dict:
    """The contact-list CSV of the module docstring."""
    grains: dict[int, tuple] = {}
    radius: dict[int, float] = {}
    external: dict[int, tuple] = {}
    contacts: list = []
    supports: list = []
    normals: list = []
    periodic = None
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#") or line.lower().startswith("kind"):
            continue
        parts = [p.strip() for p in line.split(",")]
        if len(parts) != 5:
            raise SceneError(f"{path}:{number}: expected 5 fields kind,i,j,nx,ny, got {len(parts)}")
        kind = parts[0].lower()
        try:
            i = int(parts[1]) if parts[1] else -1
            j = int(parts[2]) if parts[2] else -1
            a = float(parts[3]) if parts[3] else 0.0
            b = float(parts[4]) if parts[4] else 0.0
        except ValueError:
            raise SceneError(f"{path}:{number}: i, j must be integers and nx, ny numbers: {line!r}") from None
        needs = {"grain": "i", "radius": "i", "external": "i", "contact": "ij", "support": "i", "periodic_x": ""}
        if kind not in needs:
            raise SceneError(f"{path}:{number}: unknown kind {parts[0]!r} (grain, radius, external, contact, "
                             "support, periodic_x)")
        for field, value in (("i", parts[1]), ("j", parts[2])):
            if field in needs[kind] and not value:
                raise SceneError(f"{path}:{number}: this {kind} row needs {field}: {line!r}")
        if kind in ("grain", "radius", "external"):
            tables: dict[str, dict] = {"grain": grains, "radius": radius, "external": external}
            table = tables[kind]
            if i in table:
                raise SceneError(f"{path}:{number}: a second {kind} row for grain {i}")
            if not (parts[3] and (kind == "radius" or parts[4])):
                raise SceneError(f"{path}:{number}: this {kind} row needs {'nx' if kind == 'radius' else 'nx, ny'}: "
                                 f"{line!r}")
            table[i] = a if kind == "radius" else (a, b)
        elif kind == "contact":
            contacts.append((i, j))
        elif kind == "support":
            supports.append(i)
            normals.append((a, b))
        else:
            if periodic is not None:
                raise SceneError(f"{path}:{number}: a second periodic_x row")
            periodic = a
    n = len(grains)
    if sorted(grains) != list(range(n)):
        raise SceneError(f"{path}: the grain rows must number the grains 0..n-1, each once")
    for name, table in (("radius", radius), ("external", external)):
        extra = sorted(set(table) - set(grains))
        if extra:
            raise SceneError(f"{path}: a {name} row names grain {extra[0]}, which has no grain row")
    missing = sorted(set(grains) - set(radius))
    if missing:
        raise SceneError(f"{path}: grain {missing[0]} has no radius row (every grain needs one)")
    out: dict[str, np.ndarray | np.float64] = {
        "position": np.array([grains[g] for g in range(n)], float).reshape(n, 2),
        "radius": np.array([radius.get(g, np.nan) for g in range(n)], float),
        "external": np.array([external.get(g, (0.0, 0.0)) for g in range(n)], float).reshape(n, 2),
        "contacts": np.array(contacts, np.int64).reshape(-1, 2),
        "supports": np.array(supports, np.int64),
        "support_normal": np.array(normals, float).reshape(-1, 2),
    }
    if periodic is not None:
        out["periodic_x"] = np.float64(periodic)
    return out


def write_network_file(path, arrays: dict) -> None:
    """Write a network's arrays as ``.npz`` or ``.h5`` (by the suffix); the inverse of :func:`read_network_file`."""
    path = Path(path)
    arrays = {k: np.asarray(v) for k, v in arrays.items() if v is not None}
    if path.suffix.lower() == ".npz":
        np.savez(path, **arrays)
        return
    import h5py
    with h5py.File(path, "w") as f:
        for k, v in arrays.items():
            f.create_dataset(k, data=v)
