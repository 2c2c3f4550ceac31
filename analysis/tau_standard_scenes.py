"""tau, ESS and cost of each sampler on the standard scenes (a measurement, not a test).

Usage: .venv/bin/python analysis/tau_standard_scenes.py [--budget 60] [--layers 20]

For each packing (hexagonal L, F = 10; rectangular L, F = 3, mu = 0.5) and
each method, 4 chains run from the interior point for about ``--budget``
CPU seconds each in all (after a burn-in of a tenth of the sweeps).  Reports
the slowest observable's integrated autocorrelation time in sweeps (or why
it cannot be given), the smallest batch-means ESS and arviz bulk ESS, and
ESS per CPU second.  Writes analysis/results/tau_standard_scenes.{md,json}.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis import summarize_chains
from mpiforce.analysis.convergence import autocorrelation_times, rank_diagnostics
from mpiforce.chains import ChainRunner, ChainSettings

METHODS = ("coordinate-hit-and-run", "hit-and-run", "ball-walk")


def measure(P, method, budget, chains=4, seed=1):
    rows = np.arange(P.width, P.layers * P.width)  # depth 2 and below
    probe = ChainRunner(P, ChainSettings(method, 10, 0, 0), 0, rows[:1])
    probe.advance(probe.new_chain(0))  # compile / load the cache
    c = probe.new_chain(1)
    n = 20 if method == "coordinate-hit-and-run" else 2
    t0 = time.process_time()
    probe.advance(c, until=n)
    per_sweep = (time.process_time() - t0) / n
    sweeps = max(40, int(budget / chains / per_sweep / 1.1))
    settings = ChainSettings(method, sweeps, sweeps // 10, seed, trace_draws=512)
    runner = ChainRunner(P, settings, 0, rows)
    t0 = time.process_time()
    out = []
    for k in range(chains):
        ch = runner.new_chain(k)
        runner.advance(ch)
        out.append(ch)
    cpu = time.process_time() - t0
    s = summarize_chains(out)
    draws = min(ch.trace.n_draws for ch in out)
    traces = np.stack([ch.trace.values[:draws] for ch in out])
    d = rank_diagnostics(traces)
    taus, status = autocorrelation_times(traces, out[0].trace.thin)
    k = int(np.nanargmin(s.ess))
    return dict(method=method, sweeps_per_chain=sweeps, cpu_seconds=cpu, steps_per_second=sum(ch.steps for ch in out) / cpu,
                slowest_grain=int(rows[k]), slowest_z=int(rows[k] // P.width + 1),
                tau_sweeps=None if not np.isfinite(taus[k]) else float(taus[k]), tau_status=status[k],
                min_ess_batch=float(np.nanmin(s.ess)), min_ess_bulk=float(np.nanmin(d["ess_bulk"])),
                worst_rhat=float(np.nanmax(s.rhat)), worst_rank_rhat=float(np.nanmax(d["rhat"])),
                ess_per_cpu_second=float(np.nanmin(s.ess)) / cpu, thin=out[0].trace.thin)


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
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / f"tau_standard_scenes_L{L}.md").write_text("\n".join(lines) + "\n")
    (out / f"tau_standard_scenes_L{L}.json").write_text(json.dumps(results, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
