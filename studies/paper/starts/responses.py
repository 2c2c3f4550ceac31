"""The response ``G`` of single natural starting points, beside the converged ensemble (issue 26, part 1).

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 nice -n 10 .venv/bin/python studies/paper/starts/responses.py \\
        [--runs runs/starts] [--e1 /path/to/e1-hex-L30-F10-k1.h5]

Scenes: hexagonal L = 10, 20, 30 with F = 1, 3, 10, 30 (k = 1, periodic,
one lateral sum per layer: the paper scenes' convention), rectangular
L = 20, F = 3, mu = 0.1, 0.3, 0.5, 0.7.  Starts: ``points.STARTS``.
Writes ``starts/responses.{csv,md}`` and ``starts/responses.png``.
Converged references: ``<runs>/ref-hex-L{10,20}-F*-global.h5`` (target
runs of the scenes in this folder), the E1 baseline for L = 30, F = 10 when
given, and for the rectangular scenes the committed converged numbers
(``figures/current/results.csv``: each depth's peak ``|x|`` and height).
Start points are cached in ``<runs>/points/``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from points import STARTS, analytic_centre, build, max_min_slack, point_response, single_peak_depth, start_point  # noqa: E402

from mpiforce.analysis.profile import centre, crossover_line_centre, lattice_line, line_centre_gap, peaks  # noqa: E402

HEX = [(L, F) for L in (10, 20, 30) for F in (1, 3, 10, 30)]
RECT = [0.1, 0.3, 0.5, 0.7]
GAP_DEPTHS = (5, 10, 15, 20, 30)
PEAK_DEPTHS = (5, 10, 15, 20)
TOL = 0.001  # z_single_tol: rises of G below this are not seen (a paper-scale error bar)


def scene(kind, L, F, mu=None) -> str:
    return f"hex-L{L}-F{F:g}" if kind == "hexagonal" else f"rect-L{L}-F{F:g}-mu{mu:g}"


def features(G, x, G_err=None) -> dict:
    """Crossover depths and line-minus-centre gaps of one profile."""
    gap = line_centre_gap(G, x)
    L = G.shape[0]
    out = {"z_line": crossover_line_centre(G, x), "z_single": single_peak_depth(G, x, G_err),
           "z_single_tol": single_peak_depth(G, x, tol=TOL) if G_err is None else np.nan}
    for z in GAP_DEPTHS:
        out[f"gap{z}"] = float(gap[z - 1]) if z <= L else np.nan
    pos, height, _ = peaks(G, x)
    for z in PEAK_DEPTHS:
        out[f"peak_x{z}"] = float(pos[z - 1]) if L >= z else np.nan
    return out


def converged(kind, L, F, mu, runs: Path, e1):
    """``(G, G_err, x, label)`` of the converged reference, or None."""
    from mpiforce.harness import RunFile
    path = None
    if kind == "hexagonal":
        p = runs / f"ref-hex-L{L}-F{F:g}-global.h5"
        if p.exists():
            path = p
        elif L == 30 and F == 10 and e1 is not None and Path(e1).exists():
            path = Path(e1)
    if path is None:
        return None
    r = RunFile(path)
    return r.G, r.G_err, r.x, f"{path.name} ({r.precision}, R-hat {r.rhat:.3f})"


def committed_rect(mu):
    """Converged peak ``|x|`` and height per depth (``figures/current/results.csv``), or None."""
    path = HERE.parent / "figures" / "current" / "results.csv"
    with open(path) as fh:
        for row in csv.DictReader(fh):
            if row["scene"] == f"fig3-rect-L20-F3-mu{mu:g}":
                xs = [float(v) for v in row["peak_x"].split(";")]
                hs = [float(v.split("+-")[0]) for v in row["peak_height"].split(";")]
                return np.array(xs), np.array(hs), row["precision"]
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs/starts")
    ap.add_argument("--e1", default="/work/wt/science/runs/conventions/e1-hex-L30-F10-k1.h5")
    ap.add_argument("--no-figure", action="store_true")
    a = ap.parse_args(argv)
    runs = Path(a.runs)
    rows, profiles = [], {}
    todo = [("hexagonal", L, F, None) for L, F in HEX] + [("rectangular", 20, 3, mu) for mu in RECT]
    for kind, L, F, mu in todo:
        P = build(kind, L, float(F), mu)
        name = scene(kind, L, F, mu)
        margin, _ = max_min_slack(P)
        for start in STARTS:
            t = start_point(P, start, cache=runs / "points")
            G = point_response(P, t)
            s = P.slack(t)
            row = {"scene": name, "start": start, "min_slack": float(s.min()), "max_min_slack": margin,
                   "sum_log_slack": float(np.log(s[s > 0]).sum()), **features(G, P.x)}
            rows.append(row)
            profiles[(name, start)] = (G, P.x)
            print(name, start, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()
                                if k not in ("scene", "start")}, flush=True)
        ref = converged(kind, L, F, mu, runs, a.e1)
        if ref is not None:
            G, G_err, x, label = ref
            rows.append({"scene": name, "start": "converged", "reference": label, **features(G, x, G_err)})
            profiles[(name, "converged")] = (G, x, G_err)
    for mu in RECT:
        c = committed_rect(mu)
        if c is not None:
            xs, hs, precision = c
            rows.append({"scene": scene("rectangular", 20, 3, mu), "start": "converged",
                         "reference": f"fig3-rect-L20-F3-mu{mu:g} ({precision}; figures/current/results.csv: peaks only)",
                         **{f"peak_x{z}": xs[z - 1] for z in PEAK_DEPTHS}})
    keys = ["scene", "start", "z_line", "z_single", "z_single_tol"] + [f"gap{z}" for z in GAP_DEPTHS] + \
        [f"peak_x{z}" for z in PEAK_DEPTHS] + ["min_slack", "max_min_slack", "sum_log_slack", "reference"]
    with open(HERE / "responses.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    np.savez_compressed(runs / "responses-profiles.npz",
                        **{f"{n}|{s}": np.stack(v[:2] if len(v) == 2 else v) for (n, s), v in profiles.items()})
    write_md(rows)
    print("wrote", HERE / "responses.csv", HERE / "responses.md")


def write_md(rows):
    def f(v, spec=".3f"):
        return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)
    lines = ["# The response of single starting points, beside the converged ensemble (generated by `responses.py`)", "",
             "`z_line`: first depth where G at the centre reaches G on the lattice line (interpolated; "
             "`mpiforce.analysis.profile`); `z_single`: the paper's criterion, first depth below which every profile "
             "has its maximum at the centre and does not rise outward (exact for a point; within 3 errors for a run); "
             f"`z_single_tol`: the same ignoring rises below {TOL} in G. '-': not reached within the packing. "
             "`gapZ`: G on the line minus G at the centre at depth Z; `peak |x|`: where the mirror-averaged profile "
             "is largest (the lattice line is at (z - 1)/2). Converged: hexagonal from the target runs named in the "
             "last column (one global lateral sum; the starts are of the paper scenes' one sum per layer: G differs "
             "by <= 0.004), rectangular from the committed converged runs (peaks only: no run files are left).", "",
             "| scene | start | z_line | z_single | z_single_tol | gap5 | gap10 | gap15 | gap20 | gap30 | peak \\|x\\| at z = 5, 10, 15, 20 | "
             "smallest slack (largest possible) | converged run |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        px = ", ".join(f(r.get(f"peak_x{z}"), "g") for z in PEAK_DEPTHS)
        slack = f"{f(r.get('min_slack'))} ({f(r.get('max_min_slack'))})" if "min_slack" in r else "-"
        lines.append(f"| {r['scene']} | {r['start']} | {f(r.get('z_line'), '.1f')} | {f(r.get('z_single'), '.0f')} | "
                     f"{f(r.get('z_single_tol'), '.0f')} | "
                     + " | ".join(f(r.get(f"gap{z}")) for z in GAP_DEPTHS)
                     + f" | {px} | {slack} | {r.get('reference', '-')} |")
    (HERE / "responses.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
