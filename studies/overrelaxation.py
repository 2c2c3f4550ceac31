"""Overrelaxation, scan order and slow directions: tau and var x tau of the slowest W, with the package.

Usage: .venv/bin/python studies/overrelaxation.py --packing rectangular --layers 10
       [--q 0 0.5 0.9 0.95 0.98] [--scan systematic random] [--slow 0 8] [--sweeps 200000] [--burn 10000]

For each combination, 4 chains from the interior point (burn-in ``--burn``,
the pilot of the slow directions is its second half), then ``--sweeps``
recorded sweeps of every non-constant W at z >= 2.  Reports the integrated
autocorrelation time of the slowest W (Sokal's window on the pooled traces),
the worst grain's variance x tau (the asymptotic variance of its mean per
sweep), CPU seconds per sweep, and the efficiency ``1 / (var x tau x CPU s
per sweep)`` of the worst grain against the first row.  Runs shorter than
50 tau give no tau (the row says why).  Writes
``studies/results/overrelaxation_{packing}_L{L}.md``.
"""

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.convergence import autocorrelation_times
from mpiforce.analysis.diagnostics import summarize_chains, varies
from mpiforce.chains import ChainSettings
from mpiforce.harness import run_chains_timed, write_table


def measure(P, rows, q, scan, slow, sweeps, burn, seed=1):
    settings = ChainSettings("coordinate-hit-and-run", sweeps, burn, seed, trace_draws=8192, scan=scan,
                             overrelaxation=q, slow_directions=slow)
    chains, cpu = run_chains_timed(P, settings, rows, 4)
    s = summarize_chains(chains)
    draws = min(c.trace.n_draws for c in chains)
    tau, status = autocorrelation_times(np.stack([c.trace.values[:draws] for c in chains]), chains[0].trace.thin)
    var_tau = s.var * tau
    ok = np.isfinite(var_tau)
    worst = int(np.nanargmax(np.where(ok, var_tau, np.nan))) if ok.any() else None
    slowest = int(np.nanargmax(tau)) if np.isfinite(tau).any() else None
    per_sweep = cpu / sum(c.done for c in chains)
    return dict(q=q, scan=scan, slow=slow, sweeps=sweeps, cpu_per_sweep=per_sweep, thin=chains[0].trace.thin,
                tau_max=None if slowest is None else float(tau[slowest]),
                slowest_z=None if slowest is None else int(rows[slowest] // P.width + 1),
                run_in_tau=None if slowest is None else sweeps / float(tau[slowest]),
                worst_var_tau=None if worst is None else float(var_tau[worst]),
                worst_z=None if worst is None else int(rows[worst] // P.width + 1),
                statuses=sorted(set(status)),
                efficiency=None if worst is None else 1.0 / (float(var_tau[worst]) * per_sweep))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--packing", choices=["hexagonal", "rectangular"], default="rectangular")
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--q", type=float, nargs="+", default=[0.0, 0.5, 0.9, 0.95, 0.98])
    ap.add_argument("--scan", nargs="+", default=["systematic"])
    ap.add_argument("--slow", type=int, nargs="+", default=[0])
    ap.add_argument("--sweeps", type=int, default=200000)
    ap.add_argument("--burn", type=int, default=10000)
    args = ap.parse_args()
    L = args.layers
    P, label = ((hexagonal_packing(L, overload=10.0), f"hexagonal L={L} F=10") if args.packing == "hexagonal"
                else (rectangular_packing(L, overload=3.0, mu=0.5), f"rectangular L={L} F=3 mu=0.5"))
    rows = np.arange(P.width, P.layers * P.width)
    rows = rows[varies(P, rows)]
    results = []
    for q, scan, slow in itertools.product(args.q, args.scan, args.slow):
        results.append(measure(P, rows, q, scan, slow, args.sweeps, args.burn))
        print(json.dumps(results[-1]), flush=True)
    base = results[0]["efficiency"]
    lines = [f"Scene: {label}; 4 chains x {args.sweeps} recorded sweeps after {args.burn} of burn-in, one core; "
             f"W of the {len(rows)} non-constant grains at z >= 2.", "",
             "| q | scan | slow directions | tau of slowest W (sweeps; z) | run / tau | worst var x tau (z) "
             "| us per sweep | efficiency of the worst grain vs row 1 |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        tau = (f"{r['tau_max']:.0f} (z = {r['slowest_z']})" if r["tau_max"] is not None
               else "not resolved: " + ", ".join(r["statuses"]))
        run = f"{r['run_in_tau']:.0f}" if r["run_in_tau"] else "n/a"
        vt = f"{r['worst_var_tau']:.3g} ({r['worst_z']})" if r["worst_var_tau"] is not None else "n/a"
        eff = f"{r['efficiency'] / base:.2f}" if r["efficiency"] and base else "n/a"
        lines.append(f"| {r['q']} | {r['scan']} | {r['slow']} | {tau} | {run} | {vt} | {r['cpu_per_sweep'] * 1e6:.1f} "
                     f"| {eff} |")
    lines += ["", "tau from thinned traces (thinning in the JSON): for overrelaxed chains, whose autocorrelation "
              "oscillates at short lags, a trace thinned to more than about tau/10 overstates tau. Sokal's "
              "error on tau is about 10-20% for runs of 100-500 tau."]
    write_table(Path(__file__).parent / "results" / f"overrelaxation_{args.packing}_L{L}", lines, results)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
