"""Speed against error: mpiforce's samplers beside hopsy and a plain dense baseline.

Usage: .venv/bin/python studies/speed_vs_error.py [--packing hexagonal] [--layers 10] [--replicas 6] [--seconds 20]

Every method runs ``--replicas`` independent chains from the interior point,
one after another in this process, each for about ``--seconds`` CPU seconds
after a burn-in of a tenth of that.  At geometric checkpoints each chain's
running mean of ``W`` over the deepest layer is kept, with the CPU time
spent.  The error at a checkpoint is the spread of those means over the
replicas (RMS over the layer's grains, divided by ``F``: the error of
``G``).  Efficiency is ``1 / (variance x CPU seconds)`` at the last
checkpoint, and ratios are taken within this one run.

Methods:
- ``mpiforce CHRR`` (random scan), ``mpiforce CHRR systematic``, ``mpiforce HAR``,
  ``mpiforce ball walk``: the numba kernels.
- ``hopsy CHRR``: hopsy's UniformCoordinateHitAndRunProposal on the polytope
  of ``mpiforce export`` (benchmark only; hopsy is not a dependency).
- ``dense HAR``: the paper's method done plainly: random-direction
  hit-and-run with a dense numpy matrix-vector product per step.

Writes studies/results/speed_vs_error_{packing}_L{L}.{md,json,png}.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.diagnostics import summarize_chains
from mpiforce.chains import ChainRunner, ChainSettings
from mpiforce.harness import (chain_seconds_per_sweep, geometric_checkpoints, pyplot, run_replica, save_figure,
                              seconds_per_sweep, sweeps_for, write_table)

checkpoints = geometric_checkpoints


def mpiforce_runner(P, method, scan="random"):
    rows = np.arange((P.layers - 1) * P.width, P.layers * P.width)

    def run(seed, seconds):
        per_sweep = chain_seconds_per_sweep(ChainRunner(P, ChainSettings(method, 10**9, 0, 0, scan=scan), 0, rows))
        total = sweeps_for(seconds, per_sweep)
        settings = ChainSettings(method, total, total // 10, seed, n_batches=64, scan=scan)
        rep = run_replica(P, settings, rows, 0, checkpoints(total))
        summary = summarize_chains([rep.chain])
        return rep.checkpoints, dict(own_ess=summary.ess, var_W=summary.var, ess_by="batch means (mpiforce)")
    return run


def hopsy_runner(P):
    import hopsy
    A = -P.A.toarray()
    rows = np.arange((P.layers - 1) * P.width, P.layers * P.width)
    C = P.C[rows].toarray()
    w0 = P.w0[rows]

    def run(seed, seconds):
        problem = hopsy.Problem(A, P.b)
        mc = hopsy.MarkovChain(problem, proposal=hopsy.UniformCoordinateHitAndRunProposal, starting_point=P.t0)
        rng = hopsy.RandomNumberGenerator(int(seed))
        per_sweep = seconds_per_sweep(lambda n: hopsy.sample(mc, rng, n_samples=n, thinning=P.dim))
        total = sweeps_for(seconds, per_sweep)
        t0 = time.process_time()
        hopsy.sample(mc, rng, n_samples=max(1, total // 10), thinning=P.dim)
        out, done, acc, trace = [], 0, np.zeros(len(rows)), []
        for k in checkpoints(total):
            _, states = hopsy.sample(mc, rng, n_samples=k - done, thinning=P.dim)
            W = states[0] @ C.T + w0
            trace.append(W)
            acc += W.sum(axis=0)
            done = k
            out.append((time.process_time() - t0, k, acc / k))
        trace = np.concatenate(trace)
        return out, dict(own_ess=np.asarray(hopsy.ess(trace[None])).ravel(), var_W=trace.var(axis=0, ddof=1),
                         ess_by="hopsy.ess (bulk)")
    return run


def dense_runner(P):
    A = P.A.toarray()
    rows = np.arange((P.layers - 1) * P.width, P.layers * P.width)
    C = P.C[rows].toarray()
    w0 = P.w0[rows]
    d = P.dim

    def sweeps(t, rng, n, acc=None, trace=None):
        for _ in range(n):
            for _ in range(d):
                u = rng.standard_normal(d)
                Au = A @ u
                s = A @ t + P.b
                with np.errstate(divide="ignore"):
                    r = -s / Au
                lo = np.max(r[Au > 0])
                hi = np.min(r[Au < 0])
                t = t + (lo + rng.random() * (hi - lo)) * u
            if acc is not None:
                W = C @ t + w0
                acc += W
                trace.append(W)
        return t

    def run(seed, seconds):
        rng = np.random.default_rng(seed)
        t = P.t0.copy()
        per_sweep = seconds_per_sweep(lambda n: sweeps(t.copy(), rng, n))
        total = sweeps_for(seconds, per_sweep)
        t0 = time.process_time()
        t = sweeps(t, rng, max(1, total // 10))
        out, done, acc, trace = [], 0, np.zeros(len(rows)), []
        for k in checkpoints(total):
            t = sweeps(t, rng, k - done, acc, trace)
            done = k
            out.append((time.process_time() - t0, k, acc / k))
        trace = np.array(trace)
        import arviz as az
        return out, dict(own_ess=np.array([az.ess(trace[None, :, j]) for j in range(trace.shape[1])]),
                         var_W=trace.var(axis=0, ddof=1), ess_by="arviz bulk ESS")
    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--replicas", type=int, default=6)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--packing", choices=["hexagonal", "rectangular"], default="hexagonal")
    ap.add_argument("--skip", nargs="*", default=[])
    args = ap.parse_args()
    L = args.layers
    if args.packing == "hexagonal":
        P, F, label = hexagonal_packing(L, overload=10.0), 10.0, f"hexagonal L={L} F=10"
    else:
        P, F, label = rectangular_packing(L, overload=3.0, mu=0.5), 3.0, f"rectangular L={L} F=3 mu=0.5"
    methods = {"mpiforce CHRR": lambda: mpiforce_runner(P, "coordinate-hit-and-run"),
               "mpiforce CHRR systematic": lambda: mpiforce_runner(P, "coordinate-hit-and-run", "systematic"),
               "mpiforce HAR": lambda: mpiforce_runner(P, "hit-and-run"),
               "mpiforce ball walk": lambda: mpiforce_runner(P, "ball-walk"),
               "hopsy CHRR": lambda: hopsy_runner(P),
               "dense HAR": lambda: dense_runner(P)}
    results = {}
    for name, make in methods.items():
        if name in args.skip:
            continue
        run = make()
        runs = [run(1000 + r, args.seconds) for r in range(args.replicas)]
        # Replicas time their own sweeps, so short runs can end with fewer distinct
        # checkpoints: align them on the last ones.
        n_ck = min(len(r[0]) for r in runs)
        reps = [r[0][-n_ck:] for r in runs]
        curve = []
        for k in range(len(reps[0])):
            est = np.array([rep[k][2] for rep in reps])
            cpu = float(np.mean([rep[k][0] for rep in reps]))
            var = est.var(axis=0, ddof=1)
            curve.append(dict(cpu_seconds=cpu, sweeps=int(reps[0][k][1]),
                              G_error=float(np.sqrt(var.mean())) / F,
                              efficiency=float(1.0 / (np.median(var) * cpu)) if cpu > 0 else None))
        # Each method's own ESS against the ESS the replica spread implies.
        final = np.array([rep[-1][2] for rep in reps])
        live = final.var(axis=0, ddof=1) > 0
        var_W = np.mean([r[1]["var_W"] for r in runs], axis=0)
        own = np.median(np.median([r[1]["own_ess"] for r in runs], axis=0)[live])
        implied = float(np.median(var_W[live] / final.var(axis=0, ddof=1)[live]))
        cpu = curve[-1]["cpu_seconds"]
        curve[-1].update(own_ess=float(own), own_ess_per_s=float(own / cpu), ess_by=runs[0][1]["ess_by"],
                         replica_ess=implied, replica_ess_per_s=implied / cpu,
                         steps_per_s=curve[-1]["sweeps"] * P.dim / cpu)
        results[name] = curve
        print(name, json.dumps(curve[-1]), flush=True)
    base = {k: results[k][-1]["efficiency"] for k in results}
    lines = [f"Scene: {label}; {args.replicas} replicas of about {args.seconds:.0f} CPU s each, one core, one run.",
             "", "| method | sweeps per replica | steps/s | CPU s | G error (replica spread) | efficiency 1/(var x s) "
             "| vs hopsy | vs dense HAR | own ESS/s | replica ESS/s | own ESS by |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, curve in results.items():
        last = curve[-1]
        vh = last["efficiency"] / base["hopsy CHRR"] if "hopsy CHRR" in base else float("nan")
        vd = last["efficiency"] / base["dense HAR"] if "dense HAR" in base else float("nan")
        lines.append(f"| {name} | {last['sweeps']} | {last['steps_per_s']:.3g} | {last['cpu_seconds']:.1f} "
                     f"| {last['G_error']:.3g} | {last['efficiency']:.3g} | {vh:.3g} | {vd:.3g} "
                     f"| {last['own_ess_per_s']:.3g} | {last['replica_ess_per_s']:.3g} | {last['ess_by']} |")
    lines += ["", "ESS columns: median over the deepest layer's grains of the ESS of one replica's W "
              "(own: the method's own estimator; replica: within-chain variance of W over the replica "
              "variance of its mean), per CPU second. steps/s: recorded steps over CPU seconds that include the "
              "burn-in of a tenth, so about 9% below the kernel's rate, for every method alike."]
    stem = Path(__file__).parent / "results" / f"speed_vs_error_{args.packing}_L{L}"
    write_table(stem, lines, results)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for name, curve in results.items():
        ax.loglog([c["cpu_seconds"] for c in curve], [c["G_error"] for c in curve], marker="o", label=name)
    ax.set_xlabel("CPU seconds per replica")
    ax.set_ylabel("G error at z = L (replica spread, RMS over x)")
    ax.set_title(label)
    ax.legend()
    save_figure(fig, stem, formats=("png",), dpi=120)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
