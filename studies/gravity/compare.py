"""Gravity against pressure, and both against the q-model (issue: the seed's other loadings).

Usage: .venv/bin/python studies/gravity/compare.py   (after running the three scenes, see README.md)

For each run: the distance between G and the q-model's mean at three depths
(the largest |G - q| over x, and the RMS over x of (G - q) / G_err), and for
the two hexagonal runs the difference between the gravity- and the
pressure-loaded G, in units of its error.  Writes results.md beside this file.
"""

from pathlib import Path

import numpy as np

from mpiforce import read_result
from mpiforce.analysis.qmodel import qmodel_response
from mpiforce.analysis.response import broadening
from mpiforce.harness import pyplot, save_figure, write_table

HERE = Path(__file__).parent
RUNS = Path("runs/gravity")


def load(name):
    r = read_result(RUNS / f"{name}.h5")
    return dict(G=r.G, E=r.G_err, x=r.x, rhat=float(np.nanmax(r.loaded.rhat_W)), warnings=r.warnings)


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
    plt = pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6), sharey=True)
    q, _ = qmodel_response(*p["G"].shape)
    for ax, z in zip(axes, (2, 4, 7, 10)):
        i = z - 1
        order = np.argsort(p["x"][i])
        xs = p["x"][i][order]
        for r, label in ((p, "pressure p = 1"), (g, "gravity w = 1, p = 0")):
            line, = ax.plot(xs, r["G"][i][order], marker="o", ms=2.5, label=label)
            ax.fill_between(xs, (r["G"][i] - r["E"][i])[order], (r["G"][i] + r["E"][i])[order],
                            color=line.get_color(), alpha=0.3)
        ax.plot(xs, q[i][order], "k--", lw=1, label="q-model mean")
        ax.set_title(f"z = {z}")
        ax.set_xlabel("x - x0")
    axes[0].set_ylabel("G(x, z)")
    axes[0].legend(fontsize=7)
    fig.suptitle("Hexagonal L = 10, F = 10 (p + w): pressure against gravity loading; 4 chains x 100000 sweeps",
                 fontsize=10)
    save_figure(fig, HERE / "gravity_vs_pressure", formats=("png",), dpi=120)
    write_table(HERE / "results", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
