"""Do ``delta.py``'s chains agree with the main run?  ``G`` on the lattice line and at the centre, depth by depth.

Usage: .venv/bin/python studies/paper/delta_agreement.py DELTA.csv RUN.h5 [--out TABLE.md]

``delta.py`` records ``W`` on chains of its own (other random streams); its
``G = (W - background) / F`` should agree with the run's ``G`` within their
errors.  The background is the packing's exact one (periodic sides).  The
run's error of a mirror average is taken as the mean of the two grains'
``G_err`` (an upper bound: the average of two grains is no less precise than
either).  A z-score is ``(G_delta - G_run) / hypot(err_delta, err_run)``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from mpiforce import Load
from mpiforce.analysis.profile import centre, lattice_line
from mpiforce.harness import RunFile


def compare(rows, run):
    """Rows ``(z, where, G_run, err_run, G_delta, err_delta, z-score)`` for every depth ``z >= 3``."""
    background = run.packing.exact_baseline(Load(**run.scene["load"]))
    if background is None:
        raise SystemExit("delta_agreement: the run's packing has no exact baseline (walls); not supported")
    out = []
    for row in rows:
        z = int(row["z"])
        if z < 3:
            continue   # G is exact above (one path, or two symmetric ones)
        for where, pick, key in (("centre", centre, "W_centre"), ("line", lattice_line, "W_line")):
            bg = pick(background, run.x, z)
            g, e = pick(run.G, run.x, z), pick(run.G_err, run.x, z)
            gd, ed = (float(row[key]) - bg) / run.F, float(row[key + "_err"]) / run.F
            out.append((z, where, g, e, gd, ed, (gd - g) / np.hypot(e, ed)))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("delta_csv")
    ap.add_argument("run")
    ap.add_argument("--out")
    args = ap.parse_args()
    run = RunFile(args.run)
    rows = [r for r in csv.DictReader(open(args.delta_csv)) if r["scene"] == Path(args.run).stem]
    if not rows:
        raise SystemExit(f"delta_agreement: no rows of {Path(args.run).stem} in {args.delta_csv}")
    table = compare(rows, run)
    zs = np.array([t[-1] for t in table])
    lines = [f"# delta.py's chains against the run {Path(args.run).name} ({run.precision}, worst R-hat "
             f"{run.rhat:.3f}, min ESS {run.min_ess:.0f})", "",
             f"{len(zs)} comparisons (z >= 3, line and centre): rms z-score {np.sqrt(np.mean(zs ** 2)):.2f}, "
             f"largest |z| {np.abs(zs).max():.2f}.", "",
             "| z | where | G (run) | G (delta.py) | z-score |", "|---|---|---|---|---|"]
    lines += [f"| {z} | {w} | {g:.4f} +- {e:.4f} | {gd:.4f} +- {ed:.4f} | {s:+.2f} |" for z, w, g, e, gd, ed, s in table]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
