"""Draw the paper's panels from the runs of studies/paper/reproduce, with error bands.

Usage: .venv/bin/python studies/paper/figures.py --runs runs/paper [DIR ...] --out studies/paper/figures
       [--precision TEXT] [--bootstrap 200] [--converged]

``--runs`` takes one directory or more (the ``*.h5`` of each; a scene found twice is an error).  The
results table gives each run's stop (``target``: it met its own stopping rule, i.e. converged;
``max_sweeps``: it did not), its stopping statistic (the worst of split and rank-normalised R-hat, the
smallest bulk ESS) and its largest ``G_err`` below the top layer.

Partial runs (stopped by a signal) are left out; with ``--converged`` also
the runs that miss ``analysis.criteria``'s R-hat and ESS limits.

Derived observables get their errors from a chain-level bootstrap
(:mod:`mpiforce.analysis.bootstrap`); the definitions of peaks, ``z*`` and the
width slope are :mod:`mpiforce.analysis.profile`'s (also in
studies/paper/README.md); for ``mu = 0.3`` the width is one peak's, on the half line ``x > 0``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from mpiforce.analysis.criteria import RHAT_LIMIT, TARGET_MIN_ESS
from mpiforce.analysis.profile import crossover, crossover_curvature, crossover_line_centre, dx_slope, peaks
from mpiforce.analysis.response import broadening, clipped_half_width, clipped_width
from mpiforce.harness import RunFile as Run
from mpiforce.harness import pyplot, save_figure


def profile_panel(ax, run, depths, label_fmt="z = {z}", colors=None):
    for k, z in enumerate(depths):
        i = z - 1
        order = np.argsort(run.x[i])
        xs, g, e = run.x[i][order], run.G[i][order], run.G_err[i][order]
        line, = ax.plot(xs, g, marker="o", ms=2.5, lw=1, label=label_fmt.format(z=z, L=run.L, F=run.F),
                        color=None if colors is None else colors[k])
        ax.fill_between(xs, g - e, g + e, color=line.get_color(), alpha=0.3)
    ax.set_xlabel("x - x0")
    ax.set_ylabel("G(x, z)")


def precision_note(runs, base=""):
    """Title note: the precisions of the runs drawn in a panel, or ``base`` if given."""
    if base:
        return f"({base})"
    found = sorted({r.precision for r in runs if r is not None}, key=lambda p: [int(n) for n in p.split(" x ")])
    return f"(chains x sweeps: {'; '.join(found)})" if found else ""


def save(fig, out, name):
    save_figure(fig, out / name)


def fig1(runs, out, precision):
    """The two geometries, each with one sampled force network (line width ~ force)."""
    plt = pyplot()
    from mpiforce import hexagonal_packing, rectangular_packing
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, kind in zip(axes, ("hexagonal", "rectangular")):
        run = next((r for r in runs if r.kind == kind and r.L == 10), None) or next((r for r in runs if r.kind == kind), None)
        if run is None:
            ax.set_title(f"{kind}: no run")
            ax.axis("off")
            continue
        pk = dict(run.scene["packing"])
        P = (hexagonal_packing(run.L, pk.get("width"), lateral=pk.get("lateral", 1.0), overload=run.F)
             if kind == "hexagonal" else
             rectangular_packing(run.L, pk.get("width"), mu=pk["mu"], angle=pk.get("angle", 45.0), overload=run.F,
                                 free_variable=pk.get("free_variable", "Ta")))  # absent: written before 0.3.0
        f = P.forces(run.final_t[0])
        dz = P.packing.layer_spacing
        X, Y = P.x, -np.arange(P.layers)[:, None] * dz * np.ones((1, P.width))
        scale = 3.0 / np.nanmax(np.abs(f))
        for i in range(P.layers):
            for j in range(P.width):
                x0, y0 = X[i, j], Y[i, j]
                if kind == "hexagonal":
                    h, a, b = f[i, j]
                    segs = [((x0, x0 + 1), (y0, y0), h), ((x0, x0 - 0.5), (y0, y0 - dz), a), ((x0, x0 + 0.5), (y0, y0 - dz), b)]
                else:
                    Na, _, Nb, _ = f[i, j]
                    segs = [((x0, x0 - 0.5), (y0, y0 - dz), Na), ((x0, x0 + 0.5), (y0, y0 - dz), Nb)]
                for xs, ys, v in segs:
                    if abs(xs[1]) <= P.width / 2:
                        ax.plot(xs, ys, color="k", lw=max(0.2, scale * abs(v)), solid_capstyle="round")
        ax.scatter(X, Y, s=18 if kind == "hexagonal" else 5, facecolor="white", edgecolor="tab:blue", zorder=3)
        j0 = (P.width - 1) // 2
        ax.scatter([X[0, j0]], [Y[0, j0]], s=80, color="tab:red", zorder=4, label=f"overload F = {run.F:g}")
        ax.set_title(f"{kind}, L = {P.layers}" + (f", mu = {pk['mu']}" if kind == "rectangular" else ""))
        ax.set_aspect("equal")
        ax.axis("off")
        ax.legend(loc="lower center", fontsize=8)
    fig.suptitle("Fig. 1: geometries, one sampled force network each (line width ~ normal force)"
                 + (f"\n({precision})" if precision else ""), fontsize=10)
    save(fig, out, "fig1_geometries")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", nargs="+", default=["runs/paper"])
    ap.add_argument("--out", default="studies/paper/figures")
    ap.add_argument("--precision", default="")
    ap.add_argument("--bootstrap", type=int, default=200)
    ap.add_argument("--converged", action="store_true",
                    help=f"draw only runs whose worst split R-hat of W <= {RHAT_LIMIT} and smallest batch-means ESS "
                         f">= {TARGET_MIN_ESS} (RunFile.rhat, .min_ess; not the run's own stopping rule, which "
                         "also takes rank-normalised R-hat and bulk ESS)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    paths = sorted((p for d in args.runs for p in Path(d).glob("*.h5")), key=lambda p: p.name)
    twice = sorted({p.name for p in paths if sum(q.name == p.name for q in paths) > 1})
    if twice:
        sys.exit(f"figures.py: {', '.join(twice)} found in more than one of --runs: keep one")
    for p in paths:
        r = Run(p)
        if r.result.stop_reason == "signal":
            print(f"figures.py: leaving out {p.name}: a partial run (stopped by a signal; resume it)", file=sys.stderr)
        elif args.converged and not (r.rhat <= RHAT_LIMIT and r.min_ess >= TARGET_MIN_ESS):
            print(f"figures.py: leaving out {p.name}: not converged (R-hat {r.rhat:.3f}, min ESS {r.min_ess:.0f})",
                  file=sys.stderr)
        else:
            runs.append(r)
    by_name = {r.path.stem: r for r in runs}
    rng = np.random.default_rng(2006)
    plt = pyplot()
    fig1(runs, out, args.precision or precision_note(runs)[1:-1])

    # Fig. 2a: hexagonal, F = 10, four depths, three sizes.
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6), sharey=True)
    for ax, z in zip(axes, (2, 5, 10, 15)):
        for L in (10, 20, 30):
            r = by_name.get(f"fig2a-hex-L{L}-F10")
            if r is not None and z <= r.L:
                profile_panel(ax, r, [z], label_fmt="L = {L}")
        ax.set_title(f"z = {z}")
        ax.legend(fontsize=7)
    note = precision_note([by_name.get(f"fig2a-hex-L{L}-F10") for L in (10, 20, 30)], args.precision)
    fig.suptitle(f"Fig. 2a: hexagonal, F = 10 {note}", fontsize=10)
    save(fig, out, "fig2a")

    # Fig. 2b: hexagonal, z = 15, four overloads.
    fig, ax = plt.subplots(figsize=(6, 4))
    for F in ("1", "3", "10", "30"):
        r = by_name.get(f"fig2b-hex-L20-F{F}") or (by_name.get("fig2a-hex-L20-F10") if F == "10" else None)
        if r is not None:
            profile_panel(ax, r, [15], label_fmt="F = {F:g}")
    ax.legend(fontsize=8)
    note = precision_note([r for r in runs if r.path.stem.startswith("fig2")], args.precision)
    ax.set_title(f"Fig. 2b: hexagonal L = 20, z = 15\n{note}", fontsize=9)
    save(fig, out, "fig2b")

    # Fig. 3: rectangular F = 3, L = 20, several depths, four mu.
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6), sharey=True)
    for ax, mu in zip(axes, ("0.1", "0.3", "0.5", "0.7")):
        r = by_name.get(f"fig3-rect-L20-F3-mu{mu}")
        if r is not None:
            profile_panel(ax, r, [3, 6, 10, 15, 20])
        ax.set_title(f"mu = {mu}")
        ax.legend(fontsize=7)
    note = precision_note([r for r in runs if r.path.stem.startswith("fig3")], args.precision)
    fig.suptitle(f"Fig. 3: rectangular, F = 3, L = 20 {note}", fontsize=10)
    save(fig, out, "fig3")

    # Fig. 4: rectangular, several F at z = 10 and 20, for each mu.
    fig, axes = plt.subplots(2, 4, figsize=(15, 6.5), sharey="row")
    for col, mu in enumerate(("0.1", "0.3", "0.5", "0.7")):
        for row, z in enumerate((10, 20)):
            ax = axes[row, col]
            for F in ("0.5", "3", "10", "30"):
                r = by_name.get(f"fig4-rect-L20-F{F}-mu{mu}") or (by_name.get(f"fig3-rect-L20-F3-mu{mu}") if F == "3" else None)
                if r is not None:
                    profile_panel(ax, r, [z], label_fmt="F = {F:g}")
            ax.set_title(f"mu = {mu}, z = {z}", fontsize=9)
            ax.legend(fontsize=6)
    note = precision_note([r for r in runs if r.path.stem.startswith(("fig3", "fig4"))], args.precision)
    fig.suptitle(f"Fig. 4: rectangular, L = 20 {note}", fontsize=10)
    save(fig, out, "fig4")

    # Fig. 5 and the results table.
    rows = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in runs:
        mu = r.scene["packing"].get("mu")
        half = mu == 0.3
        zs = np.arange(1, r.L + 1)
        if r.path.stem in ("fig3-rect-L20-F3-mu0.3", "fig3-rect-L20-F3-mu0.7"):
            # The clipped width (no clamping; batch-jackknife band; for mu = 0.3 on x > 0 only, one peak's width,
            # as the paper took it) and, thin, docs/model.md's dx.
            width = (lambda G: clipped_half_width(G, r.x)) if half else (lambda G: clipped_width(G, r.x))
            dx, dx_err = r.jackknife(width)
            line, = ax.plot(zs, dx, marker="o", ms=3,
                            label=f"mu = {mu}: clipped width" + (" (x > 0 only)" if half else ""))
            ax.fill_between(zs, dx - dx_err, dx + dx_err, color=line.get_color(), alpha=0.3)
            ax.plot(zs, broadening(np.nan_to_num(r.G), r.x, half_line=half), ls="--", lw=0.8, color=line.get_color(),
                    label=f"mu = {mu}: dx" + (" (x > 0 only)" if half else "") + ", clamped at 0")
        zstar, zstar_err = r.bootstrap(lambda G: crossover(G, r.x, r.G_err), args.bootstrap, rng)
        zline, zline_err = r.bootstrap(lambda G: crossover_line_centre(G, r.x), args.bootstrap, rng)
        zcurv, zcurv_err = r.bootstrap(lambda G: crossover_curvature(G, r.x), args.bootstrap, rng)
        slope, slope_err = r.bootstrap(lambda G: dx_slope(G, r.x, half), args.bootstrap, rng)
        (pos, height, double) = peaks(r.G, r.x)
        _, pk_err = r.bootstrap(lambda G: np.concatenate(peaks(G, r.x)[:2]), args.bootstrap, rng)
        rows.append(dict(scene=r.path.stem, precision=r.precision, kind=r.kind, L=r.L, F=r.F, mu=mu if mu is not None else "",
                         z_star=zstar, z_star_err=zstar_err, z_star_line=zline, z_star_line_err=zline_err,
                         z_star_curv=zcurv, z_star_curv_err=zcurv_err, dx_slope=slope, dx_slope_err=slope_err,
                         half_line=half, worst_rhat=r.rhat, min_ess=r.min_ess,
                         stop=r.result.stop_reason, stopping=r.convergence, max_G_err=float(np.nanmax(r.G_err[1:])),
                         peak_x=";".join(f"{v:g}" for v in pos),
                         peak_height=";".join(f"{v:.4f}+-{e:.4f}" for v, e in zip(height, pk_err[r.L:]))))
    ax.set_xlabel("z")
    ax.set_ylabel("dx(z)")
    ax.legend(fontsize=8)
    note = precision_note([r for r in runs if r.path.stem.startswith("fig3")], args.precision)
    ax.set_title(f"Fig. 5: broadening, rectangular F = 3\n{note}", fontsize=9)
    save(fig, out, "fig5")
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [f"Results. Errors: chain-level bootstrap ({args.bootstrap} resamples).", "",
             "z*: 3 sigma (depends on precision); z*_line, z*_curv: mpiforce.analysis.profile (do not).", "",
             "Stop: `target` = the run met its own stopping rule (converged); stopping statistic: worst of split and",
             "rank-normalised R-hat / smallest bulk ESS (the rule's); split R-hat of W and batch-means ESS: `RunFile.rhat`,",
             "`.min_ess`.", "",
             "| scene | chains x sweeps | z* | z*_line | z*_curv | width slope (clipped, z > L/2) | stop | "
             "R-hat / bulk ESS (stopping) | max G_err (z >= 2) | split R-hat of W | batch-means ESS |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]

    def depth(key, digits):
        v, e = row[key], row[key + "_err"]
        return "not reached" if not np.isfinite(v) else f"{v:.{digits}f} +- {e:.{max(1, digits)}f}"
    for row in rows:
        zs = f"{depth('z_star', 0)} | {depth('z_star_line', 1)} | {depth('z_star_curv', 1)}"
        slope = (f"{row['dx_slope']:.3f} +- {row['dx_slope_err']:.3f}" if np.isfinite(row["dx_slope"])
                 else "n/a (no width at z > L/2)")
        lines.append(f"| {row['scene']} | {row['precision']} | {zs} | {slope}"
                     f"{' (x>0)' if row['half_line'] else ''} | {row['stop']} | {row['stopping']} | "
                     f"{row['max_G_err']:.4f} | {row['worst_rhat']:.3f} | {row['min_ess']:.0f} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
