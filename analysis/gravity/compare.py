"""Gravity against pressure, and both against the q-model (issue: the seed's other loadings).

Usage: .venv/bin/python analysis/gravity/compare.py   (after running the three scenes, see README.md)

For each run: the distance between G and the q-model's mean at three depths
(the largest |G - q| over x, and the RMS over x of (G - q) / G_err), and for
the two hexagonal runs the difference between the gravity- and the
pressure-loaded G, in units of its error.  Writes results.md beside this file.
"""

from pathlib import Path

import h5py
import numpy as np

from mpiforce.analysis.qmodel import qmodel_response
from mpiforce.analysis.response import broadening

HERE = Path(__file__).parent
RUNS = Path("runs/gravity")


def load(name):
    with h5py.File(RUNS / f"{name}.h5") as f:
        return dict(G=f["/response/G"][()], E=f["/response/G_err"][()], x=f["/geometry/x"][()],
                    rhat=float(np.nanmax(f["/ensembles/loaded/rhat_W"][()])), warnings=list(f.attrs["warnings"]))


def main():
    lines = ["| run | z | max abs(G - q) | its G_err | RMS of (G - q)/G_err | dx(G) | dx(q) |", "|---|---|---|---|---|---|---|"]
    runs = {n: load(n) for n in ("hex-L10-F10-pressure", "hex-L10-F10-gravity", "rect-L10-F3-mu0.5")}
    for name, r in runs.items():
        q, _ = qmodel_response(*r["G"].shape)
        dxg, dxq = broadening(r["G"], r["x"]), broadening(q, r["x"])
        for z in (3, 6, 10):
            i = z - 1
            diff = r["G"][i] - q[i]
            k = int(np.argmax(np.abs(diff)))
            lines.append(f"| {name} | {z} | {abs(diff[k]):.4f} | {r['E'][i][k]:.4f} | "
                         f"{np.sqrt(np.mean((diff / r['E'][i]) ** 2)):.1f} | {dxg[i]:.3f} | {dxq[i]:.3f} |")
    p, g = runs["hex-L10-F10-pressure"], runs["hex-L10-F10-gravity"]
    lines += ["", "| z | max abs(G_gravity - G_pressure) | its error | max over x of abs(diff)/error |", "|---|---|---|---|"]
    for z in (2, 3, 6, 10):
        i = z - 1
        diff = g["G"][i] - p["G"][i]
        err = np.hypot(g["E"][i], p["E"][i])
        k = int(np.argmax(np.abs(diff)))
        lines.append(f"| {z} | {abs(diff[k]):.4f} | {err[k]:.4f} | {np.max(np.abs(diff) / err):.1f} |")
    lines += ["", "Worst R-hat: " + ", ".join(f"{n} {r['rhat']:.4f}" for n, r in runs.items())]
    (HERE / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
