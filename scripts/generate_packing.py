#!/usr/bin/env python3
"""A bidisperse soft-disk packing settled under gravity by FIRE, written as a network file (docs/networks.md).

Disks of radii 0.5 and 0.7 (half each) fall under gravity into a box with a
floor and two side walls, with harmonic repulsion ``(k/2) delta^2`` between
overlapping disks, disks and walls, disks and the floor; FIRE (Bitzek,
Koskinen, Gaehler, Moseler and Gumbsch, PRL 97, 170201 (2006)) minimises the
energy until every grain's net force is below ``--ftol`` times its weight.

The network file: every overlapping pair is a contact; every floor contact a
support (normal ``(0, 1)``); the side walls' forces from the minimised state
are fixed external forces (so no self-stress runs from wall to wall), made
to cancel exactly; gravity ``(0, -g m)`` with ``m`` the disk's area is the
rest of the external force.  Grains without contacts are dropped.

Usage::

    python scripts/generate_packing.py -n 300 --seed 1 -o scenes/networks/bidisperse300.npz

numpy and scipy only.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def forces(x, r, width, k, g, mass):
    """Net force on every disk, the overlapping pairs, and the wall and floor overlaps."""
    d = x[:, None, :] - x[None, :, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(dist, np.inf)
    overlap = r[:, None] + r[None, :] - dist
    i, j = np.nonzero(np.triu(overlap > 0, 1))
    n = (x[j] - x[i]) / dist[i, j][:, None]
    fpair = k * overlap[i, j][:, None] * n  # on j, away from i
    F = np.zeros_like(x)
    np.add.at(F, j, fpair)
    np.add.at(F, i, -fpair)
    left = np.maximum(r - x[:, 0], 0.0)
    right = np.maximum(x[:, 0] + r - width, 0.0)
    floor = np.maximum(r - x[:, 1], 0.0)
    F[:, 0] += k * (left - right)
    F[:, 1] += k * floor - g * mass
    return F, (i, j), left, right, floor


def fire(x, r, width, k, g, mass, ftol, max_steps, dt0=0.05):
    """FIRE minimisation (the standard parameters of Bitzek et al. 2006); returns the settled positions."""
    v = np.zeros_like(x)
    dt, alpha, since = dt0, 0.1, 0
    dt_max = 10 * dt0
    for step in range(max_steps):
        F, *_ = forces(x, r, width, k, g, mass)
        if np.abs(F).max() < ftol * g * mass.min():
            return x, step
        P = float((F * v).sum())
        if P > 0:
            fn = np.linalg.norm(F)
            v = (1 - alpha) * v + alpha * np.linalg.norm(v) * F / max(fn, 1e-300)
            since += 1
            if since > 5:
                dt, alpha = min(1.1 * dt, dt_max), 0.99 * alpha
        else:
            v[:] = 0.0
            dt, alpha, since = 0.5 * dt, 0.1, 0
        v += dt * F / mass[:, None]
        x = x + dt * v
    raise SystemExit(f"FIRE did not converge in {max_steps} steps (max force {np.abs(F).max():.3g})")


def network(x, r, width, k, g, mass):
    """The network file's arrays from a settled state (see the module docstring)."""
    F, (i, j), left, right, floor = forces(x, r, width, k, g, mass)
    touched = np.zeros(len(x), bool)
    touched[i] = touched[j] = True
    touched |= (left > 0) | (right > 0) | (floor > 0)
    keep = np.flatnonzero(touched)
    new = -np.ones(len(x), int)
    new[keep] = np.arange(len(keep))
    external = np.zeros((len(keep), 2))
    external[:, 1] = -g * mass[keep]
    wl, wr = k * left[keep], k * right[keep]
    if wr.sum() > 0:
        wr *= wl.sum() / wr.sum()  # the two walls' totals cancel exactly
    external[:, 0] = wl - wr
    sup = np.flatnonzero(floor[keep] > 0)
    return dict(position=x[keep], radius=r[keep], contacts=np.column_stack([new[i], new[j]]),
                supports=sup, support_normal=np.tile([0.0, 1.0], (len(sup), 1)), external=external)


def loaded_grain(arrays, overload: float) -> int:
    """The highest grain in the middle third of the box that touches no wall, rests on two or more grains and can
    take ``overload`` downward in the frictionless ensemble (some frictionless grains cannot: their contacts
    below do not span the vertical, and the ensemble of the loaded packing is empty)."""
    from mpiforce.errors import ParameterError
    from mpiforce.model import NetworkLoad, network_packing
    x, y = arrays["position"].T
    lo, hi = np.quantile(x, [1 / 3, 2 / 3])
    i, j = arrays["contacts"].T
    below = np.zeros(len(x), int)
    np.add.at(below, np.where(y[i] < y[j], j, i), 1)  # the upper grain of each contact rests on the lower one
    ok = (x > lo) & (x < hi) & (arrays["external"][:, 0] == 0) & (below >= 2)
    packing = network_packing(arrays, mu=0.0)
    candidates = np.flatnonzero(ok)
    for g in candidates[np.argsort(-y[candidates])]:
        try:
            packing.polytope(NetworkLoad(overload, int(g)))
        except ParameterError:
            continue
        return int(g)
    raise SystemExit("no grain in the middle third can take the overload: try another --seed")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=300, help="disks (default 300)")
    ap.add_argument("--width", type=float, default=None, help="box width (default: about sqrt(n) big disks)")
    ap.add_argument("--gravity", type=float, default=2e-3, help="weight per unit area over the stiffness k = 1")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ftol", type=float, default=1e-7, help="stop at net forces below this times a weight")
    ap.add_argument("--max-steps", type=int, default=400000)
    ap.add_argument("-o", "--output", required=True, help="network file (.npz or .h5)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    n = args.n
    r = np.where(np.arange(n) % 2 == 0, 0.5, 0.7)
    rng.shuffle(r)
    width = args.width or round(1.2 * np.sqrt(n) * 1.1, 1)
    per_row = int(width // 1.5)
    rows = -(-n // per_row)
    x = np.column_stack([0.75 + 1.5 * (np.arange(n) % per_row) + rng.uniform(-0.05, 0.05, n),
                         0.75 + 1.5 * (np.arange(n) // per_row) + rng.uniform(-0.05, 0.05, n)])
    mass = np.pi * r ** 2
    x, steps = fire(x, r, width, 1.0, args.gravity, mass, args.ftol, args.max_steps)
    arrays = network(x, r, width, 1.0, args.gravity, mass)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from mpiforce.store import write_network_file
    write_network_file(args.output, arrays)
    c, s = len(arrays["contacts"]), len(arrays["supports"])
    m = len(arrays["position"])
    grain = loaded_grain(arrays, args.gravity * np.pi * 0.7 ** 2)
    print(f"{args.output}: {m} grains ({n - m} without contacts dropped), {c} contacts, {s} floor supports, "
          f"box width {width}, {rows} starting rows, FIRE {steps} steps; mean contacts per grain "
          f"{(2 * c + s) / m:.3f} (frictionless: d = {c + s - 2 * m} if the equations are independent); "
          f"top-centre grain {grain} at {arrays['position'][grain].round(3).tolist()} (the highest that can take "
          f"the weight of a large disk, {args.gravity * np.pi * 0.49:.4g}, frictionless)")


if __name__ == "__main__":
    main()
