"""tau, ESS and cost of each sampler on the standard scenes (a measurement, not a test).

Usage: .venv/bin/python studies/tau_standard_scenes.py [--budget 60] [--layers 20]

For each packing (hexagonal L, F = 10; rectangular L, F = 3, mu = 0.5) and
each method, 4 chains run from the interior point for about ``--budget``
CPU seconds each in all (after a burn-in of a tenth of the sweeps).  Reports
the slowest observable's integrated autocorrelation time in sweeps (or why
it cannot be given), the smallest batch-means ESS and arviz bulk ESS, and
ESS per CPU second.  Writes studies/results/tau_standard_scenes.{md,json}.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.chains import ChainRunner, ChainSettings
from mpiforce.harness import chain_seconds_per_sweep, mixing_summary, run_chains_timed, sweeps_for, write_table

METHODS = ("coordinate-hit-and-run", "hit-and-run", "ball-walk")


def measure(P, method, budget, chains=4, seed=1):
    rows = np.arange(P.width, P.layers * P.width)  # depth 2 and below
    per_sweep = chain_seconds_per_sweep(ChainRunner(P, ChainSettings(method, 10 ** 9, 0, 0), 0, rows[:1]))
    sweeps = sweeps_for(budget / chains / 1.1, per_sweep, minimum=40)
    settings = ChainSettings(method, sweeps, sweeps // 10, seed, trace_draws=512)
    out, cpu = run_chains_timed(P, settings, rows, chains)
    return dict(method=method, **mixing_summary(out, rows, cpu, P.width))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=60.0, help="CPU seconds per method and packing")
    ap.add_argument("--layers", type=int, default=20)
    args = ap.parse_args()
    L = args.layers
    results = []
    for name, P in ((f"hexagonal L={L} F=10", hexagonal_packing(L, overload=10.0)),
                    (f"rectangular L={L} F=3 mu=0.5", rectangular_packing(L, overload=3.0, mu=0.5))):
        for method in METHODS:
            r = measure(P, method, args.budget)
            r["scene"] = name
            results.append(r)
            print(json.dumps(r), flush=True)
    head = ("| scene | method | sweeps/chain | CPU s | steps/s | slowest W (z) | tau (sweeps) | min ESS (batch) "
            "| min bulk ESS | worst R-hat | ESS per CPU s |\n|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head] + [
        f"| {r['scene']} | {r['method']} | {r['sweeps_per_chain']} | {r['cpu_seconds']:.0f} | {r['steps_per_second']:.3g} "
        f"| {r['slowest_z']} | {r['tau_sweeps'] if r['tau_sweeps'] is not None else r['tau_status']} "
        f"| {r['min_ess_batch']:.0f} | {r['min_ess_bulk']:.0f} | {max(r['worst_rhat'], r['worst_rank_rhat']):.3f} "
        f"| {r['ess_per_cpu_second']:.3g} |" for r in results]
    write_table(Path(__file__).parent / "results" / f"tau_standard_scenes_L{L}", lines, results)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
