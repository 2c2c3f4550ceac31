"""Issue 15's boundary experiments: which convention gives the paper's hexagonal crossover?

Usage: .venv/bin/python studies/paper/boundaries/analyse.py [--runs runs/boundaries] [--bootstrap 200] [--out DIR]
       [--delta-sweeps 20000] [--no-delta]

Reads the runs of the scenes beside this script (``run_boundaries`` runs them
with ``mpiforce run --resume``; see README.md) and reports, per run, its
precision and convergence and three crossover depths with chain-bootstrap
errors (definitions: :mod:`mpiforce.analysis.profile`):

- ``z*`` (3 sigma): the first depth below which no depth has a second peak
  3 standard errors above the centre (moves with precision);
- ``z*_line``: the depth where G at the centre reaches G on the lattice
  line (interpolated; does not move with precision);
- ``z*_curv``: the depth where the curvature of G at the centre turns
  negative (a central peak; interpolated).

It then compares the conventions: (a) depth L = 20, 30, 40, 60; (b) the
global lateral sum against one per layer at L = 20, 30; (c) the width M =
41, 81, 161 at L = 20 (G at the same x and z, in sigma); (d) walls at L =
20, with delta(z) on the lattice line and G at z = 15.  Unless
``--no-delta``, ``delta`` (the horizontal-force fluctuation), ``<h>(x, z)``
and ``z_x`` come from ``--delta-sweeps`` in-process chains per scene
(:mod:`mpiforce.harness.fluctuations`; ``--delta-only`` restricts them to
some scenes).  Writes ``results.md``, ``profiles.png`` and ``h_delta.png``
beside this script.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mpiforce import load_scene
from mpiforce.analysis.profile import crossover, crossover_curvature, crossover_line_centre, mirror
from mpiforce.harness import RunFile, pyplot, save_figure, write_table
from mpiforce.harness.fluctuations import measure

HERE = Path(__file__).resolve().parent


def fmt(v, e, digits=3):
    return "not reached" if not np.isfinite(v) else f"{v:.{digits}g} +- {e:.2g}"


def converged(r) -> str:
    res = r.result
    worst = max(np.nanmax(res.loaded.rhat_W), np.nanmax(res.loaded.rhat_rank_W))
    return f"{worst:.3f} / {np.nanmin(res.loaded.ess_bulk_W):.0f}"


def compare(a, b, z):
    """Largest |G_a - G_b| at depth ``z`` over common x, and the largest |diff| / sigma."""
    i = z - 1
    xa, xb = np.round(a.x[i], 6), np.round(b.x[i], 6)
    common = np.intersect1d(xa[np.isfinite(xa)], xb[np.isfinite(xb)])
    ia = [int(np.flatnonzero(xa == v)[0]) for v in common]
    ib = [int(np.flatnonzero(xb == v)[0]) for v in common]
    d = a.G[i][ia] - b.G[i][ib]
    s = np.hypot(a.G_err[i][ia], b.G_err[i][ib])
    return float(np.max(np.abs(d))), float(np.max(np.abs(d) / s))


def fig_h_delta(runs, fluctuations, out=HERE):
    """``<h>(x)`` at three depths and ``delta(z)`` on the lattice line, for every run with fluctuations measured."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(18, 4))
    for name, f in fluctuations.items():
        P = f.polytope
        for ax, i in zip(axes[:3], (0, P.layers // 2 - 1, P.layers - 1)):
            if f.mean_h is not None:
                order = np.argsort(P.x[i])
                ax.plot(P.x[i][order], f.mean_h[i][order], marker="o", ms=2, lw=0.8, label=name)
                ax.set_title(f"<h>(x), z = {i + 1}")
        axes[3].errorbar(np.arange(1, P.layers + 1), f.value[1], yerr=f.err[1], marker="o", ms=2, label=name)
    axes[3].set_title("delta on the lattice line")
    axes[3].set_xlabel("z")
    for ax in axes[:3]:
        ax.set_xlabel("x - x0")
    for ax in axes:
        ax.legend(fontsize=6)
    fig.suptitle("Mean horizontal contact force and the horizontal-force fluctuation delta", fontsize=10)
    save_figure(fig, out / "h_delta")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", default="runs/boundaries")
    ap.add_argument("--bootstrap", type=int, default=200)
    ap.add_argument("--delta-sweeps", type=int, default=20000)
    ap.add_argument("--no-delta", action="store_true")
    ap.add_argument("--delta-only", nargs="*", default=None, help="measure delta only for these scenes")
    ap.add_argument("--out", default=str(HERE), help="where results.md and the figures go (default: beside this script)")
    args = ap.parse_args()
    out = Path(args.out)
    rng = np.random.default_rng(2006)
    runs = {p.stem: RunFile(p) for p in sorted(Path(args.runs).glob("*.h5"))}
    lines = [f"# Boundary experiments (runs in {args.runs}; errors: chain bootstrap, {args.bootstrap} resamples)", "",
             "| run | L | M | boundary | stop | chains x sweeps | worst R-hat / min bulk ESS | max G_err (z >= 2) "
             "| z* (3 sigma) | z*_line | z*_curv | z_x (delta: std) |", "|" + "---|" * 12]
    table = {}
    for name, r in runs.items():
        pk = r.scene["packing"]
        boundary = "walls" if pk.get("sides") == "walls" else f"periodic, {pk.get('lateral_sum', 'layer')} sum"
        z3, e3 = r.bootstrap(lambda G: crossover(G, r.x, r.G_err), args.bootstrap, rng)
        zl, el = r.bootstrap(lambda G: crossover_line_centre(G, r.x), args.bootstrap, rng)
        zc, ec = r.bootstrap(lambda G: crossover_curvature(G, r.x), args.bootstrap, rng)
        zx = ezx = np.nan
        if not args.no_delta and (args.delta_only is None or name in args.delta_only):
            scene = HERE / f"{name}.toml"
            f = measure(load_scene(scene), 4, args.delta_sweeps, args.bootstrap, rng)
            zx, ezx = f.crossings["std"]
            table.setdefault("delta", {})[name] = f
        table[name] = dict(z3=(z3, e3), zl=(zl, el), zc=(zc, ec), zx=(zx, ezx))
        lines.append(f"| {name} | {r.L} | {r.M} | {boundary} | {r.result.stop_reason} | "
                     f"{r.precision} | {converged(r)} | {np.nanmax(r.G_err[1:]):.4f} "
                     f"| {fmt(z3, e3)} | {fmt(zl, el)} | {fmt(zc, ec)} | {fmt(zx, ezx)} |")
        print(lines[-1], flush=True)
    lines += ["", "## Pairs: (a) depth, (b) one global lateral sum against one per layer, (c) the width, (d) walls", "",
              "| pair | depth | max abs(G_a - G_b) | max abs(diff) / sigma |", "|---|---|---|---|"]
    pairs = [("b-hex-L30-F10-layer", "b-hex-L20-F10-layer"), ("a-hex-L40-F10", "b-hex-L30-F10-layer"),
             ("a-hex-L60-F10", "a-hex-L40-F10"), ("b-hex-L20-F10-global", "b-hex-L20-F10-layer"), ("b-hex-L30-F10-global", "b-hex-L30-F10-layer"),
             ("c-hex-L20-M81-F10", "b-hex-L20-F10-layer"), ("c-hex-L20-M161-F10", "b-hex-L20-F10-layer"),
             ("d-hex-L20-F10-walls", "b-hex-L20-F10-layer")]
    for a, b in pairs:
        if a in runs and b in runs:
            for z in (5, 10, 15, 20, 30, 40):
                if z <= min(runs[a].L, runs[b].L):
                    d, s = compare(runs[a], runs[b], z)
                    lines.append(f"| {a} vs {b} | {z} | {d:.4f} | {s:.1f} |")
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    drawn = [{} for _ in axes]  # depth -> the L of the runs drawn at it, per panel
    for name, r in runs.items():
        for ax, seen, z in zip(axes, drawn, (5, 15, min(r.L, 30))):
            if z <= r.L:
                keys, gm = mirror(r.G, r.x, z - 1)
                ax.plot(keys, gm, marker="o", ms=2.5, label=f"{name} (z = {z})")
                seen.setdefault(z, set()).add(r.L)
    for ax, seen in zip(axes, drawn):  # titled by the depths actually drawn (the last panel: z = min(L, 30))
        ax.set_title("; ".join(f"z = {z} (L = {', '.join(str(L) for L in sorted(Ls))})"
                               for z, Ls in sorted(seen.items())), fontsize=8)
    for ax in axes:
        ax.set_xlabel("|x| (grain spacings)")
        ax.set_ylabel("G, mirror average")
        ax.legend(fontsize=6)
    fig.suptitle("Hexagonal F = 10, k = 1: profiles under each convention", fontsize=10)
    save_figure(fig, out / "profiles")
    if "delta" in table:
        fig_h_delta(runs, table["delta"], out)
        lines += ["", "## delta(z) and <h>", "",
                  "delta: the standard deviation of the horizontal-force fluctuation variable (`delta.py`'s), "
                  "on the lattice line and at the centre; <h>: the mean horizontal contact force, "
                  "its range over the layer at z = 1, L/2 and L (`h_delta.png`).", "",
                  "| run | delta line, z = 2 / L/2 / L | delta centre, z = 2 / L/2 / L | <h> range z = 1 | z = L/2 | z = L |",
                  "|---|---|---|---|---|---|"]
        for name, f in table["delta"].items():
            L = f.polytope.layers
            at = [1, L // 2 - 1, L - 1]
            hr = ["-" if f.mean_h is None else
                  f"{np.nanmin(f.mean_h[i]):.3f}-{np.nanmax(f.mean_h[i]):.3f}" for i in (0, L // 2 - 1, L - 1)]
            lines.append(f"| {name} | {' / '.join(f'{f.value[1][i]:.3f}' for i in at)} | "
                         f"{' / '.join(f'{f.value[3][i]:.3f}' for i in at)} | {' | '.join(hr)} |")
    write_table(out / "results", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
