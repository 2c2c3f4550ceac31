"""Do ``delta.py``'s chains agree with the main run?  ``G`` on the lattice line and at the centre, depth by depth.

Usage: .venv/bin/python studies/paper/delta_agreement.py DELTA.csv RUN.h5 [--out TABLE.md]

``delta.py`` records ``W`` on chains of its own (other random streams); its
``G = (W - background) / F`` should agree with the run's ``G`` within their
errors.  The background is the packing's exact one (periodic sides).  The
run's error of a mirror average (line, centre) is its batch jackknife
(:meth:`~mpiforce.harness.RunFile.jackknife`); ``delta.py``'s is its
4-chain bootstrap, itself noisy.  A z-score is ``(G_delta - G_run) /
hypot(err_delta, err_run)``.  The depths share their chains, so their
z-scores are correlated: a slow mode displaced in one set of chains shifts
every depth the same way.  The table gives the mean signed z-score at the
centre and on the line beside the rms, so that such a coherent offset shows.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from mpiforce import Load
from mpiforce.analysis.profile import centre, lattice_line
from mpiforce.harness import RunFile

WHERE = (("centre", centre, "W_centre"), ("line", lattice_line, "W_line"))


def compare(rows, run):
    """Rows ``(z, where, G_run, err_run, G_delta, err_delta, z-score)`` for every depth ``z >= 3``."""
    background = run.packing.exact_baseline(Load(**run.scene["load"]))
    if background is None:
        raise SystemExit("delta_agreement: the run's packing has no exact baseline (walls); not supported")
    depths = [int(r["z"]) for r in rows if int(r["z"]) >= 3]   # G is exact above (one path, or two symmetric)
    values, errors = run.jackknife(lambda G: np.array([[pick(G, run.x, z) for z in depths] for _, pick, _ in WHERE]))
    by_z = {int(r["z"]): r for r in rows}
    out = []
    for k, (where, pick, key) in enumerate(WHERE):
        for n, z in enumerate(depths):
            row = by_z[z]
            gd = (float(row[key]) - pick(background, run.x, z)) / run.F
            ed = float(row[key + "_err"]) / run.F
            g, e = values[k, n], errors[k, n]
            out.append((z, where, g, e, gd, ed, (gd - g) / np.hypot(e, ed)))
    return sorted(out, key=lambda t: (t[0], t[1]))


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
    signed = "; ".join(f"{w}: mean {np.mean([t[-1] for t in table if t[1] == w]):+.2f}, "
                       f"{sum(t[-1] > 0 for t in table if t[1] == w)} of {sum(t[1] == w for t in table)} positive"
                       for w, _, _ in WHERE)
    lines = [f"# delta.py's chains against the run {Path(args.run).name} ({run.precision}, worst split R-hat "
             f"{run.rhat:.3f}, min ESS {run.min_ess:.0f})", "",
             f"{len(zs)} comparisons (z >= 3, line and centre): rms z-score {np.sqrt(np.mean(zs ** 2)):.2f}, "
             f"largest |z| {np.abs(zs).max():.2f}; signed z-scores, {signed}.", "",
             "Errors: the run's batch jackknife of each mirror average; delta.py's chain bootstrap.", "",
             "| z | where | G (run) | G (delta.py) | z-score |", "|---|---|---|---|---|"]
    lines += [f"| {z} | {w} | {g:.4f} +- {e:.4f} | {gd:.4f} +- {ed:.4f} | {s:+.2f} |" for z, w, g, e, gd, ed, s in table]
    lines += ["", f"Made by: `.venv/bin/python studies/paper/delta_agreement.py {args.delta_csv} RUN.h5`"]
    text = "\n".join(lines) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
