"""Slow directions against the burn-in they are learned from: side by side, in one run.

Usage: .venv/bin/python studies/burn_in.py --layers 10 --replicas 10 --sweeps 20000 \
           --variants none:0:2000 default:8:2000 long:8:20000 [--tag x]

A variant is ``label:K:burn_in[:lag]``: ``K`` slow directions (0: none),
learned from the second half of ``burn_in`` sweeps with lag ``lag`` sweeps
(default: the package's).  Every replica is 2 chains (seed ``1000 + r``,
chains 0 and 1, the package's dispersed starts) of ``--sweeps`` recorded
sweeps; replicas of all variants are interleaved (replica r of every
variant, then r + 1), so that the machine's load falls on all alike.  Scene:
rectangular, F = 3, mu = 0.5 (``--packing hexagonal``: F = 10).

Reported per variant:

- CPU s (process time) of the burn-in and per recorded sweep of a chain;
- the directions each chain learned (the package may learn fewer than K);
- tau of the slowest W (Sokal's window on all the variant's chains' traces);
- the worst grain's ``var x CPU s``: ``var`` the spread over replicas of the
  replica's mean (both chains), CPU the replica's recording CPU (and, in
  the next column, its CPU with burn-in), lower is better; with R
  replicas each variance is uncertain by a factor of about
  ``1 + sqrt(2 / (R - 1))``;
- the trace-based ``var_W x tau x CPU s per sweep`` of the slowest W,
  less noisy where tau is resolved.

Writes ``studies/results/speed_burn_in_{packing}_L{L}[_{tag}].md``.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.analysis.convergence import autocorrelation_times
from mpiforce.chains import ChainRunner, ChainSettings
from mpiforce.harness import running_mean


def observables(P):
    rows = np.arange(P.width, P.layers * P.width)
    return rows[varies(P, rows)]


def parse(spec):
    parts = spec.split(":")
    return dict(label=parts[0], K=int(parts[1]), burn_in=int(parts[2]),
                lag=int(parts[3]) if len(parts) > 3 else None)


def run_replica(P, rows, v, sweeps, seed, trace_draws):
    settings = ChainSettings("coordinate-hit-and-run", sweeps, v["burn_in"], seed, trace_draws=trace_draws,
                             slow_directions=v["K"], slow_lag=v["lag"])
    runner = ChainRunner(P, settings, 0, rows)
    runner.warm_up()
    out = dict(burn=0.0, rec=0.0, means=[], traces=[], thin=None, K=[])
    for c in (0, 1):
        chain = runner.new_chain(c)
        t0 = time.process_time()
        runner.advance(chain, until=v["burn_in"])
        t1 = time.process_time()
        runner.advance(chain)
        t2 = time.process_time()
        out["burn"] += t1 - t0
        out["rec"] += t2 - t1
        out["means"].append(running_mean(chain))
        out["traces"].append(chain.trace.used().copy())
        out["thin"] = chain.trace.thin
        out["K"].append(len(chain.state.directions))
    out["mean"] = np.mean(out["means"], axis=0)
    return out


def summarise(reps, sweeps):
    est = np.array([r["mean"] for r in reps])
    var = est.var(axis=0, ddof=1)
    rec = float(np.mean([r["rec"] for r in reps]))
    burn = float(np.mean([r["burn"] for r in reps]))
    worst = int(np.argmax(var))
    traces = np.concatenate([np.array(r["traces"]) for r in reps])
    taus, status = autocorrelation_times(traces, reps[0]["thin"])
    slowest = int(np.nanargmax(taus)) if np.isfinite(taus).any() else None
    per_sweep = rec / (2 * sweeps)
    var_W = traces.reshape(-1, traces.shape[2]).var(axis=0)
    return dict(burn=burn, per_sweep=per_sweep, K=sorted(set(k for r in reps for k in r["K"])),
                worst=worst, var_cpu=float(var[worst] * rec), var_cpu_all=float(var[worst] * (rec + burn)),
                p90=float(np.quantile(var * rec, 0.9)),
                tau=None if slowest is None else float(taus[slowest]), slowest=slowest,
                trace_cost=None if slowest is None else float(var_W[slowest] * taus[slowest] * per_sweep),
                status=sorted(set(status)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--packing", choices=["rectangular", "hexagonal"], default="rectangular")
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--replicas", type=int, default=10)
    ap.add_argument("--sweeps", type=int, default=20000)
    ap.add_argument("--trace-draws", type=int, default=2048)
    ap.add_argument("--variants", nargs="+", default=["none:0:2000", "default:8:2000", "long:8:20000"])
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    L = args.layers
    P = rectangular_packing(L, overload=3.0, mu=0.5) if args.packing == "rectangular" \
        else hexagonal_packing(L, overload=10.0)
    label = f"{args.packing} L={L} " + ("F=3 mu=0.5" if args.packing == "rectangular" else "F=10")
    rows = observables(P)
    variants = [parse(s) for s in args.variants]
    reps = {v["label"]: [] for v in variants}
    for r in range(args.replicas):
        for v in variants:
            reps[v["label"]].append(run_replica(P, rows, v, args.sweeps, 1000 + r, args.trace_draws))
        print(f"replica {r} done", flush=True)
    noise = 1 + np.sqrt(2 / (args.replicas - 1))
    tag = f" --tag {args.tag}" if args.tag else ""
    lines = [f"Command: `.venv/bin/python studies/burn_in.py --packing {args.packing} --layers {L} "
             f"--replicas {args.replicas} --sweeps {args.sweeps} --variants {' '.join(args.variants)}{tag}`", "",
             f"Scene: {label}; {args.replicas} replicas x 2 chains x {args.sweeps} recorded sweeps, q = 0.95, "
             "dispersed starts, variants interleaved replica by replica in one process (CPU = process time). "
             f"Each replica variance is uncertain by a factor of about {noise:.2f}.", "",
             "| variant | K asked | K learned | burn-in | lag | burn-in CPU s (2 chains) | CPU ms per sweep "
             "| tau slowest W (sweeps) | worst grain (z, j) | worst var x CPU s (recording) | same, with burn-in "
             "| 90th pct var x CPU s | slowest-W var x tau x CPU s per sweep |", "|" + "---|" * 13]
    results = {}
    for v in variants:
        s = summarise(reps[v["label"]], args.sweeps)
        results[v["label"]] = s
        z, j = rows[s["worst"]] // P.width + 1, rows[s["worst"]] % P.width - P.width // 2
        tau = f"{s['tau']:.0f}" if s["tau"] else "n/a (" + ", ".join(s["status"]) + ")"
        tc = f"{s['trace_cost']:.3g}" if s["trace_cost"] else "n/a"
        lag = v["lag"] if v["lag"] is not None else f"{v['burn_in'] // 400} (default)"
        lines.append(f"| {v['label']} | {v['K']} | {', '.join(map(str, s['K']))} | {v['burn_in']} | {lag} "
                     f"| {s['burn']:.2f} | {1e3 * s['per_sweep']:.4f} | {tau} | ({z}, {j:+d}) | {s['var_cpu']:.3g} "
                     f"| {s['var_cpu_all']:.3g} | {s['p90']:.3g} | {tc} |")
        print(lines[-1], flush=True)
    stem = Path(__file__).parent / "results" / (f"speed_burn_in_{args.packing}_L{L}" + (f"_{args.tag}" if args.tag else ""))
    stem.with_suffix(".md").write_text(f"# Slow directions against burn-in, {label}\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
