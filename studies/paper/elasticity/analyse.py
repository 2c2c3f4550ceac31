"""Issue 15, items 6 and 7: is the mean response elastic, and is it linear in the overload?

Usage: .venv/bin/python studies/paper/elasticity/analyse.py [--runs runs/elasticity] [--extra RUN.h5 ...]

Reads the runs of the scenes beside this script (run each with ``mpiforce run
SCENE --resume``; they are target runs) and any ``--extra`` run files (the
paper's frictional L = 20 runs, the boundary runs), and reports, per run:

- **Flamant's collapse** (:mod:`mpiforce.analysis.elasticity`): ``s G``
  against ``u = x / s`` (``s = (z - 1) h``, ``h`` the packing's layer spacing) beside Flamant's ``2 / (pi (1 +
  u^2)^2)``, as the root-mean-square deviation over the grains relative to
  Flamant's peak ``2 / pi``, and in units of the errors;
- **the width's exponent** ``alpha`` of ``dx ~ s^alpha`` (clipped width, fit
  from ``z*_line`` down to ``L`` where there is a crossover, else ``z = 3 .. L``), with
  a batch-jackknife error that carries the correlations between depths;
  elastic (self-similar) ``alpha = 1``, q-model ``1/2``;

and for each pair of runs that differ only in the sign of ``F``, the
linearity test ``(G(F) - G(-F)) / sigma``: its worst value and ``chi^2`` per
grain (1 for a linear response). Writes ``flamant.md`` and ``collapse.png``
beside this script.

Note that ``alpha = 1`` alone does not tell an elastic response from two
ballistic peaks on the lattice lines (their separation grows as ``z`` too):
the collapse's shape does.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mpiforce.analysis.elasticity import collapse, collapse_residuals, flamant_scaled, linearity
from mpiforce.analysis.elasticity import profile_width_exponent
from mpiforce.analysis.profile import crossover_line_centre
from mpiforce.harness import RunFile, pyplot, save_figure, write_table

HERE = Path(__file__).resolve().parent


def describe(r) -> str:
    pk = r.scene["packing"]
    what = pk["kind"] + (f" mu = {pk['mu']}" if pk["kind"] == "rectangular" else "")
    if pk.get("sides") == "walls":
        what += ", walls"
    return f"{what}, L = {r.L}, F = {r.F:+g}"


def converged(r) -> str:
    res = r.result
    worst = max(np.nanmax(res.loaded.rhat_W), np.nanmax(res.loaded.rhat_rank_W))
    return f"{worst:.3f} / {np.nanmin(res.loaded.ess_bulk_W):.0f}"


def fit_range(r):
    """Depths for the exponent: below the crossover ``z*_line`` (where a single central peak is left), to L;
    z = 3 .. L where there is no crossover or fewer than 4 depths lie below it."""
    z_line = crossover_line_centre(r.G, r.x)
    if np.isfinite(z_line) and r.L - int(np.ceil(z_line)) >= 3:
        return (int(np.ceil(z_line)), r.L), z_line
    return (3, r.L), z_line


def collapse_depths(L):
    return sorted({max(3, L // 4), L // 2, (3 * L) // 4, L})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", default="runs/elasticity")
    ap.add_argument("--extra", nargs="*", default=[])
    args = ap.parse_args()
    paths = sorted(Path(args.runs).glob("*.h5")) + [Path(p) for p in args.extra]
    runs = {p.stem: RunFile(p) for p in paths}
    lines = [f"# Elasticity and linearity (runs in {args.runs}" + (f" and {len(args.extra)} more" if args.extra else "")
             + "; errors: batch jackknife over each run's batches)", "",
             "## Flamant's collapse and the width's exponent", "",
             "| run | what | chains x sweeps | worst R-hat / min bulk ESS | max G_err (z >= 2) | depths | "
             "rms(sG - Flamant) / (2/pi) | rms in sigma | fit z | alpha |", "|" + "---|" * 10]
    plt = pyplot()
    n = max(len(runs), 1)
    cols = min(n, 4)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    for ax in axes.ravel()[len(runs):]:
        ax.axis("off")
    for ax, (name, r) in zip(axes.ravel(), runs.items()):
        depths = collapse_depths(r.L)
        h = r.packing.layer_spacing
        coll = collapse(r.G, r.x, depths, r.G_err, spacing=h)
        dev = np.concatenate([sg - flamant_scaled(u) for u, sg, _ in coll])
        rel = float(np.sqrt(np.nanmean(dev ** 2)) / (2 / np.pi))
        in_sigma = float(np.sqrt(np.mean(collapse_residuals(r.G, r.G_err, r.x, depths, spacing=h) ** 2)))
        z_range, _ = fit_range(r)
        alpha, alpha_err = r.jackknife(lambda G: profile_width_exponent(G, r.x, z_range))
        lines.append(f"| {name} | {describe(r)} | {r.precision} | {converged(r)} | "
                     f"{np.nanmax(r.G_err[1:]):.4f} | {', '.join(map(str, depths))} | {rel:.3f} | {in_sigma:.1f} | "
                     f"{z_range[0]}-{z_range[1]} | {alpha:.3f} +- {alpha_err:.3f} |")
        print(lines[-1], flush=True)
        u_max = 0.0
        for z, (u, sg, err) in zip(depths, coll):
            line, = ax.plot(u, sg, marker="o", ms=2, lw=0.8, label=f"z = {z}")
            ax.fill_between(u, sg - err, sg + err, color=line.get_color(), alpha=0.25)
            u_max = max(u_max, float(np.nanmax(np.abs(u))))
        uu = np.linspace(-u_max, u_max, 300)
        ax.plot(uu, flamant_scaled(uu), "k--", lw=1, label="Flamant")
        ax.set_xlim(-4, 4)
        ax.set_title(describe(r), fontsize=8)
        ax.set_xlabel("u = x / s,  s = (z - 1) h")
        ax.legend(fontsize=6)
    for row in axes:
        row[0].set_ylabel("s G")
    fig.suptitle("Collapse against Flamant's half-plane solution (bands: G_err)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, HERE / "collapse")

    lines += ["", "## Linearity: G(F) against G(-F)", "",
              "| pair | worst abs(diff) / sigma | chi^2 per grain | max abs(G(F) - G(-F)) | max sigma | grains |",
              "|---|---|---|---|---|---|"]
    for name, r in runs.items():
        if "F+" not in name:
            continue
        other = runs.get(name.replace("F+", "F-"))
        if other is None:
            continue
        zmap, worst, chi2 = linearity(r.G[1:], r.G_err[1:], other.G[1:], other.G_err[1:])
        diff = np.abs(r.G[1:] - other.G[1:])
        sigma = np.hypot(r.G_err[1:], other.G_err[1:])
        lines.append(f"| {name} vs {other.path.stem} | {worst:.2f} | {chi2:.2f} | {np.nanmax(diff):.4f} | "
                     f"{np.nanmax(sigma):.4f} | {int(np.isfinite(zmap).sum())} |")
        print(lines[-1], flush=True)
    write_table(HERE / "flamant", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
