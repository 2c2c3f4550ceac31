"""Calibration of the error bars with many replicas (the larger version of tests/test_calibration.py).

Usage: .venv/bin/python studies/calibration.py [--replicas 200] [--sweeps 3000]

R independent replicas of a hexagonal L = 3, M = 3, F = 4 scene; the exact
G comes from the exact centroid of its polytope (qhull cone decomposition).
Prints the z-score mean, standard deviation and one-sigma coverage, for our
batch-means G_err and for the naive iid error that ignores autocorrelation.
"""

import argparse
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing
from mpiforce.analysis import exact_summary, response, summarize_chains
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.harness import exact_centroid, write_table


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--replicas", type=int, default=200)
    ap.add_argument("--sweeps", type=int, default=3000)
    args = ap.parse_args()
    P = hexagonal_packing(3, 3, overload=4.0)
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    rows = np.arange(3, 9)
    G_exact = ((P.C @ c + P.w0)[rows] - 1.0) / 4.0
    ref = exact_summary(np.ones(len(rows)))
    z, zn = [], []
    for r in range(args.replicas):
        ch = run_chains(P, ChainSettings("coordinate-hit-and-run", args.sweeps, 200, 50000 + r), range(4), 0, rows)
        s = summarize_chains(ch)
        G, E = response(s, ref, 4.0)
        z.append((G - G_exact) / E)
        zn.append((G - G_exact) / (np.sqrt(s.var / s.draws) / 4.0))
    lines = [f"{args.replicas} replicas x 6 observables, 4 chains x {args.sweeps} sweeps each", "",
             "| error bar | z mean | z sd | coverage of 1 sigma |", "|---|---|---|---|"]
    for name, zz in (("batch means (mpiforce G_err)", np.array(z)), ("naive iid", np.array(zn))):
        f = zz.ravel()
        lines.append(f"| {name} | {f.mean():.3f} | {f.std():.3f} | {np.mean(np.abs(f) < 1):.3f} |")
    print("\n".join(lines))
    write_table(Path(__file__).parent / "results" / "calibration", lines)


if __name__ == "__main__":
    main()
