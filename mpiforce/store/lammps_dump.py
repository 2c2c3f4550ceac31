"""A LAMMPS dump pair as a network (docs/networks.md, "A LAMMPS dump"): grains, contacts, the scene's floor, weight.

Two text dumps of the same timestep (the last snapshot of each is read):

- the grains, ``packing.file``: ``dump custom`` with columns ``id x y radius`` (others are ignored), e.g.
  ``dump 1 all custom 1000 grains.dump id type x y radius``;
- the pairs, ``packing.contacts_file``: ``dump local`` of ``compute property/local patom1 patom2``, e.g.
  ``compute pairs all property/local patom1 patom2`` and ``dump 2 all local 1000 pairs.dump index
  c_pairs[1] c_pairs[2]``; the two atom-id columns are named ``c_<id>[1]``, ``c_<id>[2]`` (or ``patom1``,
  ``patom2`` by ``dump_modify colname``).  The compute lists every pair within the neighbour cutoff; a pair
  whose centres are farther apart than the sum of its radii does not touch and is left out.

Grain ``k`` of the network is the atom with the ``k``-th smallest id.  An ``x`` box bound of ``pp``
(periodic) in the grains' dump makes the network periodic in ``x`` with the box's width.  A dump carries no
supports or loads; the scene gives them:

- ``packing.floor_y``: a floor at that height; every grain with ``y - radius <= floor_y`` rests on it (a
  support pushing along ``(0, 1)``);
- ``packing.weight_per_area``: gravity, each grain's weight ``weight_per_area * pi radius^2`` downward
  (disks), the reference load (0 if not given).

Dependency rule: numpy and ``mpiforce.errors``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import SceneError
from .files import check_regular_input

SUFFIXES = (".dump", ".lammpstrj")
# The scene keys a dump needs (the file's own arrays hold them otherwise), by the reader's argument names.
KEYS = ("contacts_file", "floor_y", "weight_per_area")


def read_lammps_dump(path, contacts_file=None, floor_y=None, weight_per_area=None) -> dict:
    """The network arrays of a grains dump and a pairs dump (the module docstring), unchecked beyond parsing.

    Parameters
    ----------
    path : str or Path
        The grains' ``dump custom`` (``packing.file``).
    contacts_file : str or Path
        The pairs' ``dump local`` (``packing.contacts_file``); required.
    floor_y : float
        The floor's height (``packing.floor_y``); required.
    weight_per_area : float, optional
        Gravity (``packing.weight_per_area``), ``>= 0``; default 0.  ``floor_y`` and ``weight_per_area`` are
        checked (finite, ``>= 0``) by the scene's schema (``mpiforce.scene``), where the keys are defined.

    Returns
    -------
    dict
        ``position`` (n, 2), ``radius`` (n,), ``contacts`` (c, 2), ``supports`` (s,), ``support_normal``
        (s, 2), ``external`` (n, 2) and, for a periodic ``x``, ``periodic_x``.

    Raises
    ------
    SceneError
        One line naming the file (and its line) or the scene key: a missing key or file, a missing column, a
        value that is not a number or is NaN, a repeated id, a pair naming an id the grains' dump lacks or one
        atom twice, two dumps of different timesteps.
    """
    path = Path(path)
    if contacts_file is None:
        raise SceneError(f"{path}: a LAMMPS dump of grains needs packing.contacts_file, the dump local of its "
                         "contact pairs")
    if floor_y is None:
        raise SceneError(f"{path}: a LAMMPS dump carries no supports: give packing.floor_y, the floor's height")
    weight = 0.0 if weight_per_area is None else weight_per_area  # both numbers checked by the scene's schema
    grains = _last_snapshot(check_regular_input(path, "a LAMMPS dump of grains"), "ATOMS")
    pairs = _last_snapshot(check_regular_input(Path(contacts_file), "a LAMMPS dump of contact pairs"), "ENTRIES")
    if grains["timestep"] != pairs["timestep"]:
        raise SceneError(f"{contacts_file}: timestep {pairs['timestep']}, but {path} is of timestep "
                         f"{grains['timestep']}: the two dumps must be of the same state")
    ids, x, y, radius = (_column(grains, name, path, kind) for name, kind in
                         (("id", int), ("x", float), ("y", float), ("radius", float)))
    order = np.argsort(ids, kind="stable")
    ids, x, y, radius = ids[order], x[order], y[order], radius[order]
    if (np.diff(ids) == 0).any():
        raise SceneError(f"{path}: atom id {ids[np.flatnonzero(np.diff(ids) == 0)[0]]} is listed twice")
    first, second = _pair_columns(pairs, contacts_file)
    a, b = _column(pairs, first, contacts_file, int), _column(pairs, second, contacts_file, int)
    index = {}
    for name, atom in ((first, a), (second, b)):
        k = np.searchsorted(ids, atom).clip(0, len(ids) - 1)
        missing = np.flatnonzero(ids[k] != atom)
        if missing.size:
            m = int(missing[0])
            raise SceneError(f"{contacts_file}:{pairs['lines'][m]}: {name} names atom {atom[m]}, which {path} "
                             "does not hold")
        index[name] = k
    i, j = index[first], index[second]
    same = np.flatnonzero(i == j)
    if same.size:
        m = int(same[0])
        raise SceneError(f"{contacts_file}:{pairs['lines'][m]}: a pair of atom {a[m]} with itself")
    position = np.column_stack([x, y])
    periodic = grains["width"] if grains["periodic_x"] else None
    r = position[j] - position[i]
    if periodic is not None:
        r[:, 0] -= periodic * np.round(r[:, 0] / periodic)
    touching = np.hypot(*r.T) <= radius[i] + radius[j]
    floor = np.flatnonzero(y - radius <= floor_y)
    external = np.zeros((len(ids), 2))
    external[:, 1] = -weight * np.pi * radius ** 2
    out: dict[str, np.ndarray | np.float64] = {
        "position": position, "radius": radius, "contacts": np.column_stack([i, j])[touching],
        "supports": floor, "support_normal": np.tile([0.0, 1.0], (len(floor), 1)), "external": external}
    if periodic is not None:
        out["periodic_x"] = np.float64(periodic)
    return out


def _last_snapshot(path: Path, item: str) -> dict:
    """``{"timestep", "columns", "rows", "lines", "periodic_x", "width"}`` of the last snapshot of a text dump."""
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise SceneError(f"{path}: not a text file (a LAMMPS dump is text)") from None
    starts = [k for k, line in enumerate(lines) if line.strip() == "ITEM: TIMESTEP"]
    if not starts:
        raise SceneError(f"{path}: no 'ITEM: TIMESTEP' line: not a LAMMPS text dump")
    snap: dict = {"periodic_x": False, "width": None}
    k = starts[-1]
    count = None
    while k < len(lines):
        head = lines[k].strip()
        if head == "ITEM: TIMESTEP":
            snap["timestep"] = _number(lines, k + 1, path, int)
            k += 2
        elif head.startswith("ITEM: NUMBER OF"):
            count = _number(lines, k + 1, path, int)
            k += 2
        elif head.startswith("ITEM: BOX BOUNDS"):
            flags = head.split()[3:]
            snap["periodic_x"] = bool(flags) and flags[0] == "pp"
            bounds = lines[k + 1].split() if k + 1 < len(lines) else []
            try:
                snap["width"] = float(bounds[1]) - float(bounds[0])
            except (IndexError, ValueError):
                raise SceneError(f"{path}:{k + 2}: expected the box's x bounds 'xlo xhi'") from None
            k += 4
        elif head.startswith(f"ITEM: {item}"):
            snap["columns"] = head.split()[2:]
            if count is None:
                raise SceneError(f"{path}:{k + 1}: no 'ITEM: NUMBER OF ...' line before the {item} table")
            body = [(n + 1, lines[n].split()) for n in range(k + 1, min(k + 1 + count, len(lines)))]
            if len(body) < count:
                raise SceneError(f"{path}: the {item} table ends after {len(body)} of its {count} rows")
            for number, fields in body:
                if len(fields) != len(snap["columns"]):
                    raise SceneError(f"{path}:{number}: {len(fields)} values for the {len(snap['columns'])} columns "
                                     f"{' '.join(snap['columns'])}")
            snap["lines"] = [number for number, _ in body]
            snap["rows"] = [fields for _, fields in body]
            return snap
        else:
            raise SceneError(f"{path}:{k + 1}: unexpected line {lines[k].strip()[:60]!r} in a LAMMPS dump")
    raise SceneError(f"{path}: the last snapshot has no 'ITEM: {item}' table"
                     + (" (a dump local of pairs goes in packing.contacts_file)" if item == "ATOMS" else
                        " (packing.contacts_file must be a dump local)"))


def _number(lines, k, path, kind):
    try:
        return kind(lines[k].split()[0])
    except (IndexError, ValueError):
        raise SceneError(f"{path}:{k + 1}: expected a number after {lines[k - 1].strip()!r}") from None


def _column(snap: dict, name: str, path, kind) -> np.ndarray:
    """The values of column ``name`` as ``kind`` (int or finite float), one per row."""
    if name not in snap["columns"]:
        raise SceneError(f"{path}: no column {name!r} (it has {' '.join(snap['columns'])}; the grains' dump needs "
                         "id x y radius)")
    c = snap["columns"].index(name)
    out = []
    for number, fields in zip(snap["lines"], snap["rows"], strict=True):
        try:
            value = kind(fields[c])
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise SceneError(f"{path}:{number}: {name} = {fields[c]!r} is not {what}") from None
        if kind is float and not math.isfinite(value):
            raise SceneError(f"{path}:{number}: {name} = {fields[c]}: every value must be finite")
        out.append(value)
    return np.array(out, dtype=np.int64 if kind is int else float)


def _pair_columns(snap: dict, path) -> tuple[str, str]:
    """The two atom-id columns of a pairs dump: ``patom1 patom2``, or ``c_<id>[1] c_<id>[2]`` of one compute."""
    cols = snap["columns"]
    if "patom1" in cols and "patom2" in cols:
        return "patom1", "patom2"
    for name in cols:
        if name.startswith("c_") and name.endswith("[1]") and name[:-3] + "[2]" in cols:
            return name, name[:-3] + "[2]"
    raise SceneError(f"{path}: no pair of atom-id columns c_ID[1] c_ID[2] (compute property/local patom1 patom2) "
                     f"or patom1 patom2; it has {' '.join(cols)}")
