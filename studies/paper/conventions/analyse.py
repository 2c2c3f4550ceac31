"""Issue 20's convention experiments: which convention gives the paper's hexagonal crossover (Fig. 2)?

Usage: .venv/bin/python studies/paper/conventions/analyse.py [--runs DIR [DIR ...]] [--bootstrap 200]
       [--scenes DIR] [--out DIR]

Reads the run of every scene beside this script (``NAME.toml`` -> ``NAME.h5`` in the first ``--runs``
directory that holds it; default ``runs/conventions``; ``mpiforce run SCENE --resume`` makes them) and
writes ``results.md`` and profile figures beside it (or in ``--out``):

- one row per scene: its precision and convergence (chains x sweeps, stop reason, worst R-hat, smallest
  bulk ESS, largest G_err below the top layer), and, with chain-bootstrap errors (8 chains or more;
  fewer is flagged),
  - ``z*_line``: the first depth where G at the centre reaches G on the lattice line (interpolated),
  - ``z*_peak``: the paper's criterion, the first depth below which every profile is single-peaked
    (maximum at the centre, non-increasing outward, within 3 standard errors; :mod:`mpiforce.analysis.profile`),
  - hump minus centre (largest mirror-averaged G off the centre, minus the centre's) and line minus
    centre (on the lattice line) at z = 10, 20, 30;
- E2 (flat floor against pegs): G on the lattice line at z = 10 for L = 10, 20, 30 on both floors, and
  the L = 10 minus L = 20 difference with its error (the issue's 0.08 on pegs), at z = 3, 5, 8, 10 too,
  and for the width controls ``e2-hex-L10-M41-*`` (L = 10 at L = 20's width);
- E3 (rectangular mu = 0.5, F = 3): hump minus centre and line minus centre at z = 5 ... 30, and where the
  hump is, for L = 20 at 45 degrees (``e3-rect-L20-F3-mu0.5-angle45``, the reference), L = 20 at 40 degrees
  and L = 30 at 45 degrees, with the differences from the reference (is the contrast the floor's? does the
  angle merge the humps?); figure ``profiles_e3``;
- figures: ``profiles_e1`` and ``profiles_e2`` (mirror-averaged G at z = 10, 20, 30) and ``line_e2``
  (G on the lattice line and at the centre against z).

A scene without a finished run is listed as not run.  The pegs baseline of E2 at L = 30 is E1's
``e1-hex-L30-F10-k1``.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np

from mpiforce.analysis.profile import (centre, crossover_line_centre, crossover_single_peak, hump_centre_gap,
                                       hump_position, lattice_line, line_centre_gap, mirror, mirror_error)
from mpiforce.harness import RunFile, pyplot, save_figure, write_table

HERE = Path(__file__).resolve().parent
DEPTHS = (10, 20, 30)
LINE_DEPTHS = (3, 5, 8, 10)  # E2: where G on the lattice line is compared across L
MIN_CHAINS = 8
E3_DEPTHS = (5, 10, 15, 20, 25, 30)
E3_REFERENCE = "e3-rect-L20-F3-mu0.5-angle45"
E3_OTHERS = ("e3-rect-L20-F3-mu0.5-angle40", "e3-rect-L30-F3-mu0.5")


def fmt(v, e, digits=3):
    if not np.isfinite(v):
        return "not reached"
    return f"{v:.{digits}g} +- {e:.2g}" if np.isfinite(e) else f"{v:.{digits}g}"


def fmt_gap(v, e):
    return "-" if not np.isfinite(v) else f"{v:+.4f} +- {e:.4f}"


def convention(scene: dict) -> str:
    """Short description of a scene's convention: floor, sides and sum, k, F (rectangular: mu, angle, F)."""
    pk, ld = scene["packing"], scene["load"]
    if pk["kind"] == "rectangular":
        return f"rectangular, mu = {pk.get('mu', 0.5):.4g}, angle = {pk.get('angle', 45.0):.4g}, F = {ld['overload']:.4g}"
    sides = "walls" if pk.get("sides") == "walls" else f"periodic/{pk.get('lateral_sum', 'layer')}"
    return f"{pk.get('floor', 'pegs')}, {sides}, k = {pk.get('lateral', 1.0):.4g}, F = {ld['overload']:.4g}"


def measures(r, G):
    """Every derived number of one ``G`` (so that one bootstrap resample gives them all); shape (K,)."""
    out = [crossover_line_centre(G, r.x), crossover_single_peak(G, r.x, r.G_err)]
    hc, lc = hump_centre_gap(G, r.x), line_centre_gap(G, r.x)
    for z in DEPTHS:
        out += [hc[z - 1], lc[z - 1]] if z <= r.L else [np.nan, np.nan]
    out += [lattice_line(G, r.x, 10), centre(G, r.x, 10)] if r.L >= 10 else [np.nan, np.nan]
    out += [lattice_line(G, r.x, z) if z <= r.L else np.nan for z in LINE_DEPTHS]
    return np.array(out, dtype=float)


NAMES = (["z_line", "z_peak"] + [f"{q}{z}" for z in DEPTHS for q in ("hc", "lc")] + ["line10", "centre10"]
         + [f"line_at{z}" for z in LINE_DEPTHS])


def e3_measures(r, G):
    """Hump - centre, line - centre and the hump's |x| at :data:`E3_DEPTHS` (NaN below the floor); shape (18,)."""
    hc, lc, pos = hump_centre_gap(G, r.x), line_centre_gap(G, r.x), hump_position(G, r.x)
    return np.array([q[z - 1] if z <= r.L else np.nan for q in (hc, lc, pos) for z in E3_DEPTHS], dtype=float)


def e3_section(runs, rng, n_bootstrap) -> list[str]:
    """E3's tables: each run's contrasts by depth, and each run minus the 45-degree L = 20 reference."""
    n = len(E3_DEPTHS)
    lines = ["", "## E3: rectangular mu = 0.5, F = 3: the floor (L = 30) and the contact angle (40 degrees)", "",
             "Hump - centre (the largest mirror-averaged G off the centre minus the centre's), line - centre (on the "
             "lattice line |x| = (z - 1)/2) and the hump's |x|, by depth, with chain-bootstrap errors; a double "
             "hump is a positive hump - centre.", "",
             "| scene | quantity | " + " | ".join(f"z = {z}" for z in E3_DEPTHS) + " |",
             "|---|---|" + "---|" * n]
    got = {}
    for name in (E3_REFERENCE, *E3_OTHERS):
        r = runs.get(name)
        if r is None:
            lines.append(f"| {name} | not run |" + " |" * n)
            continue
        v, e = r.bootstrap(lambda G, r=r: e3_measures(r, G), n_bootstrap, rng)
        got[name] = (v, e)
        for k, label in enumerate(("hump - centre", "line - centre")):
            lines.append(f"| {name} | {label} | " + " | ".join(fmt_gap(v[k * n + i], e[k * n + i]) for i in range(n))
                         + " |")
        lines.append(f"| {name} | hump at abs(x) | " + " | ".join("-" if not np.isfinite(v[2 * n + i]) else
                                                               f"{v[2 * n + i]:g}" for i in range(n)) + " |")
    if E3_REFERENCE in got:
        lines += ["", f"Each run minus {E3_REFERENCE} (errors added in quadrature; the runs are independent):", "",
                  "| scene | quantity | " + " | ".join(f"z = {z}" for z in E3_DEPTHS) + " |", "|---|---|" + "---|" * n]
        (a, ea) = got[E3_REFERENCE]
        for name in E3_OTHERS:
            if name not in got:
                continue
            b, eb = got[name]
            for k, label in enumerate(("hump - centre", "line - centre")):
                cells = []
                for i in range(n):
                    j = k * n + i
                    d, s = b[j] - a[j], np.hypot(ea[j], eb[j])
                    cells.append("-" if not np.isfinite(d) else f"{d:+.4f} +- {s:.4f} ({d / s:+.1f} sigma)")
                lines.append(f"| {name} | {label} | " + " | ".join(cells) + " |")
    return lines


def find_run(name, dirs):
    for d in dirs:
        p = Path(d) / f"{name}.h5"
        if p.is_file():
            return p
    return None


def profile_figure(runs, names, stem, title):
    plt = pyplot()
    fig, axes = plt.subplots(1, len(DEPTHS), figsize=(16, 4.2))
    for ax, z in zip(axes, DEPTHS):
        for name in names:
            r = runs.get(name)
            if r is None or z > r.L:
                continue
            keys, gm = mirror(r.G, r.x, z - 1)
            err = mirror_error(r.G_err, r.x, z - 1)
            ax.errorbar(keys, gm, yerr=err, marker="o", ms=2.5, lw=1, capsize=0, label=f"{name} (L = {r.L})")
        ax.axvline((z - 1) / 2, color="0.7", lw=0.8, ls=":")
        ax.set_title(f"z = {z} (dotted: the lattice line)")
        ax.set_xlabel("|x| (grain spacings)")
        ax.set_ylabel("G, mirror average")
        ax.set_xlim(-0.5, 22)
        ax.legend(fontsize=6)
    fig.suptitle(title, fontsize=10)
    save_figure(fig, stem)


def line_figure(runs, names, stem):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name in names:
        r = runs.get(name)
        if r is None:
            continue
        z = np.arange(3, r.L + 1)
        line = [lattice_line(r.G, r.x, k) for k in z]
        mid = [centre(r.G, r.x, k) for k in z]
        p = ax.plot(z, line, marker="o", ms=2.5, lw=1, label=f"{name}: lattice line")
        ax.plot(z, mid, marker="s", ms=2.5, lw=1, ls="--", color=p[0].get_color(), label=f"{name}: centre")
    ax.set_xlabel("z")
    ax.set_ylabel("G (mirror average)")
    ax.set_yscale("log")
    ax.legend(fontsize=6, ncol=2)
    ax.set_title("E2, F = 10, k = 1: G on the lattice line (solid) and at the centre (dashed)", fontsize=10)
    save_figure(fig, stem)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", default=["runs/conventions"], help="directories of run files, in order")
    ap.add_argument("--bootstrap", type=int, default=200, help="chain-bootstrap resamples")
    ap.add_argument("--scenes", default=str(HERE), help="directory of the scenes (default: beside this script)")
    ap.add_argument("--out", default=str(HERE), help="where results.md and the figures go")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(2020)
    out = Path(args.out)
    scenes = {p.stem: tomllib.loads(p.read_text()) for p in sorted(Path(args.scenes).glob("*.toml"))}
    runs, values = {}, {}
    lines = [f"# Convention experiments of issue 20 (runs from {', '.join(args.runs)})", "",
             f"Errors: chain bootstrap, {args.bootstrap} resamples (a row with fewer than {MIN_CHAINS} chains is "
             "flagged). z*_line: first depth where G at the centre reaches G on the lattice line (interpolated). "
             "z*_peak: first depth below which every profile is single-peaked (maximum at the centre, "
             "non-increasing outward, within 3 standard errors; the paper's criterion). hump - centre: largest "
             "mirror-averaged G off the centre minus the centre's; line - centre: on the lattice line "
             "(definitions: `mpiforce/analysis/profile.py`).", "",
             "| scene | convention | chains x sweeps | stop | worst R-hat | min bulk ESS | max G_err (z >= 2) "
             "| z*_line | z*_peak | " + " | ".join(f"hump - centre z = {z} | line - centre z = {z}" for z in DEPTHS)
             + " |", "|" + "---|" * (9 + 2 * len(DEPTHS))]
    for name, scene in scenes.items():
        path = find_run(name, args.runs)
        if path is None:
            lines.append(f"| {name} | {convention(scene)} | not run | | | | | | | " + " | " * (2 * len(DEPTHS) - 1)
                         + " |")
            continue
        r = runs[name] = RunFile(path)
        res = r.result
        worst = max(np.nanmax(res.loaded.rhat_W), np.nanmax(res.loaded.rhat_rank_W))
        chains = len(res.loaded.chains.batch_count)
        v, e = r.bootstrap(lambda G: measures(r, G), args.bootstrap, rng)
        values[name] = dict(zip(NAMES, zip(v, e)))
        flag = "" if chains >= MIN_CHAINS else f" ({chains} chains: bootstrap unreliable)"
        cells = [fmt(v[0], e[0]), fmt(v[1], e[1])]
        cells += [fmt_gap(v[k], e[k]) for k in range(2, 2 + 2 * len(DEPTHS))]
        lines.append(f"| {name} | {convention(r.scene)} | {r.precision}{flag} | {res.stop_reason} | {worst:.4f} | "
                     f"{np.nanmin(res.loaded.ess_bulk_W):.0f} | {np.nanmax(r.G_err[1:]):.4f} | " + " | ".join(cells)
                     + " |")
        print(lines[-1], flush=True)
    e2 = [("e2-hex-L10-F10-pegs", "e2-hex-L20-F10-pegs", "e1-hex-L30-F10-k1"),
          ("e2-hex-L10-F10-flat", "e2-hex-L20-F10-flat", "e2-hex-L30-F10-flat")]
    lines += ["", "## E2: the floor, at z = 10 on the lattice line", "",
              "G on the lattice line (|x| = 4.5) and at the centre at z = 10, with chain-bootstrap errors; "
              "the last column is L = 10 minus L = 20 (the size dependence the paper says is absent).", "",
              "| floor | L = 10 line / centre | L = 20 line / centre | L = 30 line / centre | line, L10 - L20 |",
              "|---|---|---|---|---|"]
    for floor, names in zip(("pegs", "flat"), e2):
        cells = []
        for n in names:
            if n in values:
                (lv, le), (cv, ce) = values[n]["line10"], values[n]["centre10"]
                cells.append(f"{lv:.4f} +- {le:.4f} / {cv:.4f} +- {ce:.4f}")
            else:
                cells.append("not run")
        if names[0] in values and names[1] in values:
            (a, ea), (b, eb) = values[names[0]]["line10"], values[names[1]]["line10"]
            cells.append(f"{a - b:+.4f} +- {np.hypot(ea, eb):.4f}")
        else:
            cells.append("-")
        lines.append(f"| {floor} | " + " | ".join(cells) + " |")
    lines += ["", "The same difference, G on the lattice line at L = 10 minus L = 20, at other depths (is it the "
              "floor's, or the whole packing's?):", "",
              "| floor | L = 10 run | " + " | ".join(f"z = {z}" for z in LINE_DEPTHS) + " |",
              "|---|---|" + "---|" * len(LINE_DEPTHS)]
    for floor, names in zip(("pegs", "flat"), e2):
        # M = 2L + 1 = 21, and the width control at M = 41 (L = 20's width): the depth's effect, or the width's?
        for small, label in ((names[0], "M = 21"), (names[0].replace("-L10-", "-L10-M41-"), "M = 41")):
            if small in values and names[1] in values:
                cells = []
                for z in LINE_DEPTHS:
                    (a, ea), (b, eb) = values[small][f"line_at{z}"], values[names[1]][f"line_at{z}"]
                    cells.append(f"{a - b:+.4f} +- {np.hypot(ea, eb):.4f}")
                lines.append(f"| {floor} | {label} | " + " | ".join(cells) + " |")
    lines += e3_section(runs, rng, args.bootstrap)
    lines += ["", "Figures: `profiles_e1.png` (E1), `profiles_e2.png` and `line_e2.png` (E2), `profiles_e3.png` (E3), "
              "beside this table."]
    e1_names = [n for n in scenes if n.startswith("e1-")]
    profile_figure(runs, e1_names, out / "profiles_e1", "E1, hexagonal L = 30: F, k and walls")
    e2_names = [n for n in scenes if n.startswith("e2-")] + ["e1-hex-L30-F10-k1"]
    profile_figure(runs, e2_names, out / "profiles_e2", "E2, hexagonal F = 10, k = 1: flat floor against pegs")
    line_figure(runs, e2_names, out / "line_e2")
    profile_figure(runs, [E3_REFERENCE, *E3_OTHERS], out / "profiles_e3",
                   "E3, rectangular mu = 0.5, F = 3: L = 20 at 45 and 40 degrees, L = 30 at 45 degrees")
    write_table(out / "results", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
