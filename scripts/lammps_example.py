#!/usr/bin/env python3
"""The tiny LAMMPS example of docs/networks.md ("A LAMMPS dump"): a dump pair and the same network as .npz.

Three rows of four disks (radius 0.505, so touching neighbours overlap by 0.01) in a box periodic in ``x``
(width 4.8), each row shifted by half a spacing (1.2) from the one below and 0.8 above it, so that a disk
touches two below and two above; the bottom row rests on a floor at ``y = 0``; gravity ``0.1`` per unit
area.  Written as LAMMPS would: ``scenes/networks/lammps_strip.grains.dump`` (``dump custom`` of ``id type x y
radius``, atoms out of id order, ids from 101), ``lammps_strip.pairs.dump`` (``dump local`` of ``index
c_pairs[1] c_pairs[2]`` from ``compute pairs all property/local patom1 patom2``, with the horizontal
neighbours too, which are within the cutoff but do not touch), and ``lammps_strip.npz``, the network the
reader must give (grain ``k`` = the ``k``-th smallest id; supports: the floor under the bottom row).

Usage::

    python scripts/lammps_example.py [--out scenes/networks]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROWS, PER_ROW, SPACING, RISE, RADIUS, WEIGHT = 3, 4, 1.2, 0.8, 0.505, 0.1
TIMESTEP = 250000


def network() -> dict:
    """The network's arrays, grain ``k`` = row ``k // 4``, column ``k % 4``."""
    width = PER_ROW * SPACING
    pos = np.array([((c + 0.5 * (r % 2)) * SPACING, 0.5 + r * RISE) for r in range(ROWS) for c in range(PER_ROW)])
    n = len(pos)
    contacts = []
    for g in range(PER_ROW, n):
        r, c = divmod(g, PER_ROW)
        below = (r - 1) * PER_ROW
        shift = 0 if r % 2 else -1  # an odd row sits over columns c, c + 1; an even row over c - 1, c
        for dc in (0, 1):
            contacts.append((below + (c + dc + shift) % PER_ROW, g))
    external = np.zeros((n, 2))
    external[:, 1] = -WEIGHT * math.pi * RADIUS ** 2
    floor = np.arange(PER_ROW)
    return dict(position=pos, radius=np.full(n, RADIUS), contacts=np.array(contacts), supports=floor,
                support_normal=np.tile([0.0, 1.0], (len(floor), 1)), external=external,
                periodic_x=np.float64(width))


def dumps(net: dict) -> tuple[str, str]:
    """The grains' ``dump custom`` and the pairs' ``dump local`` text of ``net``."""
    pos, n = net["position"], len(net["position"])
    ids = 101 + np.arange(n)
    order = np.random.default_rng(7).permutation(n)  # LAMMPS writes atoms in no particular order
    width = float(net["periodic_x"])
    box = f"ITEM: BOX BOUNDS pp ff pp\n0 {width!r}\n0 10\n-0.5 0.5\n"
    grains = [f"ITEM: TIMESTEP\n{TIMESTEP}\nITEM: NUMBER OF ATOMS\n{n}\n{box}ITEM: ATOMS id type x y radius"]
    grains += [f"{ids[g]} 1 {float(pos[g, 0])!r} {float(pos[g, 1])!r} {RADIUS!r}" for g in order]
    pairs = [(int(i), int(j)) for i, j in net["contacts"]]
    pairs += [(r * PER_ROW + c, r * PER_ROW + (c + 1) % PER_ROW) for r in range(ROWS) for c in range(PER_ROW)]
    lines = [f"ITEM: TIMESTEP\n{TIMESTEP}\nITEM: NUMBER OF ENTRIES\n{len(pairs)}\n{box}"
             "ITEM: ENTRIES index c_pairs[1] c_pairs[2]"]
    lines += [f"{k + 1} {ids[i]} {ids[j]}" for k, (i, j) in enumerate(pairs)]
    return "\n".join(grains) + "\n", "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "scenes" / "networks"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    net = network()
    grains, pairs = dumps(net)
    (out / "lammps_strip.grains.dump").write_text(grains)
    (out / "lammps_strip.pairs.dump").write_text(pairs)
    np.savez(out / "lammps_strip.npz", **net)
    print(f"wrote {out}/lammps_strip.grains.dump, lammps_strip.pairs.dump, lammps_strip.npz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
