"""Draw docs/boundaries.png (the walled box's contacts) and docs/boundaries_flat.png (the flat floor), read off the model.

    PYTHONPATH=. .venv/bin/python docs/boundaries_figure.py [-o docs/boundaries.png] [--flat docs/boundaries_flat.png]

Grains are drawn where ``HexagonalPacking.positions`` puts them, and a line
for every contact the polytope owns (``contacts()``), coloured by its name;
each edge grain is labelled with its number of contacts.
"""

import argparse
import math
from pathlib import Path

import numpy as np

from mpiforce.harness import pyplot
from mpiforce.model import HexagonalPacking, Load

COLOURS = {"h": "tab:blue", "a": "tab:green", "b": "tab:orange", "wall": "tab:red", "floor": "tab:purple"}
DZ = math.sqrt(3.0) / 2


def draw(layers=4, width=9, path="docs/boundaries.png"):
    plt = pyplot()
    packing = HexagonalPacking(layers, width, sides="walls")
    P = packing.polytope(Load(3.0))
    x, has = packing.positions(), packing.contacts()
    L, M = layers, width
    fig, ax = plt.subplots(figsize=(9, 5.6))
    for i in range(L):
        for j in range(M):
            if not np.isfinite(x[i, j]):
                continue
            X, Z = x[i, j], -i * DZ
            ends = {"h": (X + 1, Z), "a": (X - 0.5, Z - DZ), "b": (X + 0.5, Z - DZ), "wall": (np.sign(X) * M / 2, Z)}
            for q, name in enumerate(P.force_names):
                if has[i, j, q]:
                    ax.plot([X, ends[name][0]], [Z, ends[name][1]], color=COLOURS[name], lw=2.2, zorder=1)
    # Every contact touches two grains (or a grain and a wall or the floor): count them per grain.
    touches = np.zeros((L, M), int)
    sites = {(i, round(2 * x[i, j])): (i, j) for i in range(L) for j in range(M) if np.isfinite(x[i, j])}
    for (i, x2), g in sites.items():
        for q, name in enumerate(P.force_names):
            if has[g][q]:
                touches[g] += 1
                if name in "hab":
                    other = sites.get((i + (name != "h"), x2 + {"h": 2, "a": -1, "b": 1}[name]))
                    if other is not None:
                        touches[other] += 1
    for (i, x2), g in sites.items():
        X, Z = x2 / 2, -i * DZ
        edge = g[1] in (0, int(np.isfinite(x[i]).sum()) - 1)
        ax.add_patch(plt.Circle((X, Z), 0.3, fc="#eee" if not edge else "#ffd", ec="k", lw=0.8, zorder=2))
        ax.text(X, Z, str(touches[g]), ha="center", va="center", fontsize=9, zorder=3)
    for side in (-1, 1):
        ax.plot([side * M / 2] * 2, [0.8, -L * DZ - 0.3], color="k", lw=3)
    floor = {round(2 * v) for v in np.arange(M - L % 2) - (M - 1) / 2 + (L % 2) / 2}
    ax.plot([v / 2 for v in floor], [-L * DZ] * len(floor), "k^", ms=7)
    ax.annotate("p + F", (0, 0.5), (0, 1.3), ha="center", arrowprops=dict(arrowstyle="->"))
    for name, colour in list(COLOURS.items())[:4]:
        ax.plot([], [], color=colour, lw=2.2, label={"h": "h: right neighbour", "a": "a: lower-left",
                                                    "b": "b: lower-right", "wall": "wall"}[name])
    ax.set_aspect("equal")
    ax.set_xlim(-M / 2 - 0.8, M / 2 + 0.8)
    ax.set_ylim(-L * DZ - 0.6, 2.0)
    ax.set_xlabel("x (grain diameters from the loaded grain)")
    ax.set_yticks([-i * DZ for i in range(L)], [f"z = {i + 1}" for i in range(L)])
    ax.legend(loc="upper left", ncol=2, fontsize=8)
    ax.set_title(f"walled box, L = {L}, M = {M}: contacts per grain (numbers; edge grains shaded), d = {P.dim}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return Path(path)


def draw_flat(layers=3, width=7, path="docs/boundaries_flat.png"):
    """Two panels, periodic sides and walls, on a flat floor: every contact the model owns, and ``d``."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    L, M = layers, width
    for ax, sides in zip(axes, ("periodic", "walls")):
        packing = HexagonalPacking(L, M, sides=sides, floor="flat", lateral_sum="global" if sides == "periodic" else None)
        P = packing.polytope(Load(3.0))
        x, has = packing.positions(), packing.contacts()
        for i in range(L):
            for j in range(M):
                if not np.isfinite(x[i, j]):
                    continue
                X, Z = x[i, j], -i * DZ
                ends = {"h": (X + 1, Z), "a": (X - 0.5, Z - DZ), "b": (X + 0.5, Z - DZ),
                        "wall": (np.sign(X) * M / 2, Z), "floor": (X, Z - 0.5)}
                for q, name in enumerate(P.force_names):
                    if has[i, j, q]:
                        ax.plot([X, ends[name][0]], [Z, ends[name][1]], color=COLOURS[name], lw=2.2, zorder=1)
                bottom = i == L - 1
                ax.add_patch(plt.Circle((X, Z), 0.3, fc="#ffd" if bottom else "#eee", ec="k", lw=0.8, zorder=2))
        ax.axhline(-(L - 1) * DZ - 0.5, color="k", lw=3)
        if sides == "walls":
            for side in (-1, 1):
                ax.plot([side * M / 2] * 2, [0.8, -(L - 1) * DZ - 0.5], color="k", lw=3)
        else:
            for side in (-1, 1):
                ax.plot([side * M / 2] * 2, [0.8, -(L - 1) * DZ - 0.5], color="k", lw=1, ls=":")
        ax.annotate("p + F", (0, 0.5), (0, 1.3), ha="center", arrowprops=dict(arrowstyle="->"))
        what = "periodic sides (seam dotted), one global sum" if sides == "periodic" else "walls"
        ax.set_title(f"flat floor, {what}: L = {L}, M = {M}, d = {P.dim}", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-M / 2 - 1.2, M / 2 + 1.2)
        ax.set_ylim(-(L - 1) * DZ - 0.9, 1.9)
        ax.set_yticks([-i * DZ for i in range(L)], [f"z = {i + 1}" for i in range(L)])
        ax.set_xlabel("x (grain diameters from the loaded grain)")
    for name, colour in COLOURS.items():
        axes[0].plot([], [], color=colour, lw=2.2, label={"h": "h: right neighbour", "a": "a: lower-left",
                                                         "b": "b: lower-right", "wall": "wall",
                                                         "floor": "floor: vertical reaction"}[name])
    fig.legend(loc="lower center", ncol=5, fontsize=8)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=120)
    return Path(path)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", default=str(Path(__file__).with_name("boundaries.png")))
    parser.add_argument("--flat", default=str(Path(__file__).with_name("boundaries_flat.png")))
    args = parser.parse_args()
    print(draw(path=args.out))
    print(draw_flat(path=args.flat))
