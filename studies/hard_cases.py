"""The hard-case matrix of docs/model.md at larger sizes than the tests (a measurement).

Usage: .venv/bin/python studies/hard_cases.py [--steps 1e8]

For each case, 4 chains of coordinate hit-and-run (and of hit-and-run where
cheap): the worst relative constraint violation of any checked point, the
worst relative slack drift at a recomputation, the sum-rule error, the
mirror asymmetry of G in sigma, and the distance to the known answer in
sigma where there is one; for L = 40 and 60 the peak RSS.  A single chain of
``--steps`` coordinate steps checks long-run drift.  Writes
studies/results/hard_cases.md.
"""

import argparse
import math
import resource
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis import exact_summary, lattice_line_response, response, summarize_chains
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.harness import write_table


def lattice_lines(P):
    return lattice_line_response(P.x)


def case(label, P, sweeps, method="coordinate-hit-and-run", known=None):
    rows = np.arange(P.layers * P.width)
    t0 = time.process_time()
    out = run_chains(P, ChainSettings(method, sweeps, sweeps // 10, 5), range(4), 0, rows)
    cpu = time.process_time() - t0
    s = summarize_chains(out)
    ref = exact_summary(P.exact_baseline().ravel())
    G, E = response(s, ref, P.load.overload)
    G, E = G.reshape(P.layers, P.width), E.reshape(P.layers, P.width)
    asym = 0.0
    for i in range(P.layers):
        for j in range(P.width):
            k = int(np.argmin(np.abs(P.x[i] + P.x[i, j]) % P.width))
            e = math.hypot(E[i, j], E[i, k])
            if e > 0:
                asym = max(asym, abs(G[i, j] - G[i, k]) / e)
    known_sigma = "n/a"
    if known is not None:
        err = np.where(E > 0, E, np.inf)
        known_sigma = f"{np.max(np.abs(G - known) / err):.1f}"
    rhat = float(np.nanmax(s.rhat))
    return (f"| {label} | {method} | {sweeps} | {max(c.max_violation for c in out):.1e} | "
            f"{max(c.max_drift for c in out):.1e} | {np.abs(G.sum(axis=1) - 1).max():.1e} | {asym:.1f} | "
            f"{known_sigma} | {rhat:.3f} | {cpu:.0f} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=float, default=1e8)
    ap.add_argument("--sweeps", type=int, default=50000, help="sweeps per chain of the L = 10 cases")
    args = ap.parse_args()
    lines = ["| case | sampler | sweeps/chain | worst violation | worst drift | sum-rule error | max mirror asymmetry (sigma) "
             "| distance to known answer (sigma) | worst R-hat | CPU s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for mu in (1e-6, 1e-3, 0.95, 0.99):
        P = rectangular_packing(10, mu=mu, overload=3.0)
        lines.append(case(f"rect L=10 mu={mu}", P, args.sweeps, known=lattice_lines(P) if mu <= 1e-3 else None))
        print(lines[-1], flush=True)
    for F in (100.0, 1000.0, -0.9, -0.999):
        P = hexagonal_packing(10, overload=F)
        lines.append(case(f"hex L=10 F={F}", P, args.sweeps))
        print(lines[-1], flush=True)
    for k in (0.01, 100.0):
        lines.append(case(f"hex L=10 lateral={k}", hexagonal_packing(10, lateral=k, overload=10.0), args.sweeps))
        print(lines[-1], flush=True)
    for L in (40, 60):
        for build, F in ((hexagonal_packing, 10.0), (rectangular_packing, 3.0)):
            P = build(L, overload=F)
            lines.append(case(f"{P.packing.kind} L={L}", P, 200))
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            lines.append(f"| (peak RSS so far: {rss:.0f} MB; A has {P.A.nnz} nonzeros, {P.A.nnz / P.A.shape[0] / P.A.shape[1]:.2%} of m x d) "
                         "| | | | | | | | | |")
            print(lines[-2], lines[-1], flush=True)
    P = hexagonal_packing(4, overload=1000.0)
    sweeps = int(args.steps // P.dim)
    t0 = time.process_time()
    c = run_chains(P, ChainSettings("coordinate-hit-and-run", sweeps, 0, 9, refresh_every=1000), [0], 0,
                   np.arange(P.width, 2 * P.width))[0]
    lines.append(f"| one chain of {c.steps:.2e} steps, hex L=4 F=1000 | coordinate-hit-and-run | {sweeps} | "
                 f"{c.max_violation:.1e} | {c.max_drift:.1e} | | | | | {time.process_time() - t0:.0f} |")
    print(lines[-1])
    write_table(Path(__file__).parent / "results" / "hard_cases", lines)


if __name__ == "__main__":
    main()
