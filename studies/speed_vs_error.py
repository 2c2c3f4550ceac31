"""Speed against error: mpiforce's samplers beside hopsy and a plain dense baseline, per grain.

Usage: .venv/bin/python studies/speed_vs_error.py --packing rectangular --layers 10
       [--replicas 8] [--seconds 20] [--burn-in SWEEPS] [--slice 0.25]
       [--methods plain overrelaxed hopsy] [--tag before]

Every method runs ``--replicas`` independent chains (replicas), mpiforce's
from their own dispersed starts (the package's default ``start``), hopsy's
and the dense one's from the interior point, each for about ``--seconds``
CPU seconds after a burn-in of a tenth of that (or of ``--burn-in``
sweeps, the same for every method).

**The methods are interleaved** in this one process: every replica of every
method is a chain kept alive between turns, and the turns go round robin
(replica 1 of each method in turn, then replica 2 of each, ..., then again),
each turn about ``--slice`` CPU seconds of that chain's sweeps.  A turn
continues its chain where the last one stopped (mpiforce's chains stop at
a block boundary, hopsy's Markov chain object and the dense chain carry
their own state), so a replica's chain, seed and statistics are those of
the same replica run alone; only the timing is shared out.  Each method is
charged its own process CPU time inside its own turns, so a change of the
machine's load falls on every method alike instead of on whichever ran
then.  The observables are every non-constant ``W`` at depth 2 and below.  At
geometric checkpoints each replica's running means are kept with the CPU
time spent.

- **Efficiency** of a grain: ``1 / (var x CPU s)``, ``var`` the spread of its
  mean over the replicas at the last checkpoint.  The *worst grain* is the
  one with the largest ``var x CPU s``; with a few replicas that maximum is
  noisy (each variance from R replicas is uncertain by about
  ``sqrt(2 / (R - 1))``), so the 90th percentile is given beside it.
- **tau of the slowest W** (sweeps; Sokal's window on the replicas' pooled
  traces, mpiforce and hopsy alike), or why it cannot be given (runs shorter
  than 50 tau), and the **trace-based efficiency** of the slowest grain,
  ``1 / (var_W x tau x CPU s per sweep)``, which is less noisy than the
  replica spread where tau is resolved.
- steps/s, and each method's own ESS/s beside the replica-implied ESS/s (median grain).

Methods: ``plain`` (mpiforce systematic CHRR, no overrelaxation: the
package before overrelaxation), ``overrelaxed`` (the package's default
``q``, no slow directions: the hexagonal default), ``slow`` (``q`` and 8
slow directions learned from each replica's burn-in: the rectangular default), ``random`` (random scan, plain), ``hopsy`` (hopsy's
UniformCoordinateHitAndRunProposal on the polytope of ``mpiforce export``;
benchmark only), ``dense`` (dense numpy hit-and-run), ``har``, ``ballwalk``.
The coordinate methods take the packing's default ``sampler.wheels`` (every wheel, since the rectangular
wheels; tables written before ran without them).
Rectangular only: ``slow_no_wheels`` is ``slow`` without wheels (0.3.0's rectangular default);
``overrelaxed_Ta``, ``slow_Ta``, ``hopsy_Ta`` run the same
methods in the former coordinates (``packing.free_variable = "Ta"``; the
default is the half-difference ``(Ta - Tb)/2``).  Ratios are taken within this one interleaved run.  Writes
``studies/results/speed_vs_error_{packing}_L{L}[_{tag}].{md,json,png}``.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.convergence import autocorrelation_times, rank_diagnostics
from mpiforce.analysis.diagnostics import estimate_ensemble, varies
from mpiforce.chains import ChainRunner, ChainSettings
from mpiforce.harness import (chain_seconds_per_sweep, geometric_checkpoints, pyplot, running_mean, save_figure,
                              seconds_per_sweep, sweeps_for, write_table)

TRACE_DRAWS = 8192
SLICE: list = [0.25]  # CPU seconds of one turn of one replica (--slice)


def observables(P):
    """Flat indices of every W at depth >= 2 that is not constant."""
    rows = np.arange(P.width, P.layers * P.width)
    return rows[varies(P, rows)]


BURN_IN: list = [None]  # sweeps of burn-in, or None for a tenth of the run (--burn-in)


def burn_in(total: int) -> int:
    """The burn-in of a replica of ``total`` recorded sweeps."""
    return max(1, total // 10) if BURN_IN[0] is None else BURN_IN[0]


def interleave(replicas):
    """Run the replica generators round robin, one turn each in the given order, until all are done.

    Every ``replicas[i]`` is a generator that does one turn of its chain per
    ``next`` and returns its result; returns the results in the same order.
    """
    live = dict(enumerate(replicas))
    out = [None] * len(replicas)
    while live:
        for i, gen in list(live.items()):
            try:
                next(gen)
            except StopIteration as done:
                out[i] = done.value
                del live[i]
    return out


def counted_turns(targets, per_sweep, draw, reached):
    """The turns of a chain that advances by a count of sweeps (a generator; returns its CPU seconds).

    ``draw(n)`` runs ``n`` more sweeps.  ``targets`` are ``(sweeps, checkpoint)``
    pairs in order, ``checkpoint`` None for the end of the burn-in; when the
    chain is there, ``reached(checkpoint, cpu)`` is called.  A turn is
    ``--slice`` CPU seconds' worth of sweeps at ``per_sweep``, cut at the
    targets as one uninterrupted run would be; the CPU time charged is the
    time inside the turns.
    """
    per_turn, done, cpu, i = max(1, int(SLICE[0] / per_sweep)), 0, 0.0, 0
    while i < len(targets):
        t0, budget = time.process_time(), per_turn
        while i < len(targets) and budget > 0:
            n = min(budget, targets[i][0] - done)
            if n > 0:
                draw(n)
                done, budget = done + n, budget - n
            if done == targets[i][0]:
                reached(targets[i][1], cpu + time.process_time() - t0)
                i += 1
        cpu += time.process_time() - t0
        if i < len(targets):
            yield
    return cpu


def mpiforce_runner(P, method, scan="systematic", overrelaxation=0.0, slow_directions=0, wheels=None):
    """``wheels``: ``sampler.wheels`` (None: the packing's default)."""
    rows = observables(P)

    def run(seed, seconds):
        kw = dict(scan=scan, overrelaxation=overrelaxation, slow_directions=slow_directions, wheels=wheels) \
            if method == "coordinate-hit-and-run" else {}
        per_sweep = chain_seconds_per_sweep(ChainRunner(P, ChainSettings(method, 10**9, 0, 0, **kw), 0, rows[:1]))
        total = sweeps_for(seconds, per_sweep)
        settings = ChainSettings(method, total, burn_in(total), seed, n_batches=64, trace_draws=TRACE_DRAWS, **kw)
        runner = ChainRunner(P, settings, 0, rows)  # as harness.run_replica, a turn at a time
        runner.warm_up()
        chain = runner.new_chain(0)
        checkpoints, cpu, i = [], 0.0, 0
        targets = [(settings.burn_in, None)] + [(settings.burn_in + k, k) for k in geometric_checkpoints(total)]
        yield
        while i < len(targets):
            t0 = time.process_time()
            deadline = t0 + SLICE[0]
            while i < len(targets):  # a turn stops at a block boundary: the chain goes on bit for bit
                if not runner.advance(chain, until=targets[i][0], should_stop=lambda: time.process_time() > deadline):
                    break
                if targets[i][1] is not None:
                    checkpoints.append((cpu + time.process_time() - t0, targets[i][1], running_mean(chain)))
                i += 1
            cpu += time.process_time() - t0
            if i < len(targets):
                yield
        summary, _, _ = estimate_ensemble([chain], P, rows)
        trace = chain.trace
        return checkpoints, dict(own_ess=summary.ess, var_W=summary.var,
                                 ess_by="batch means with the trace floor (mpiforce's G_err)",
                                 trace=trace.values[:trace.n_draws].copy(), thin=trace.thin, dim=P.dim)
    return run


def hopsy_runner(P):
    import hopsy
    A = -P.A.toarray()
    rows = observables(P)
    C = P.C[rows].toarray()
    w0 = P.w0[rows]

    def run(seed, seconds):
        problem = hopsy.Problem(A, P.b)
        mc = hopsy.MarkovChain(problem, proposal=hopsy.UniformCoordinateHitAndRunProposal, starting_point=P.t0)
        rng = hopsy.RandomNumberGenerator(int(seed))
        per_sweep = seconds_per_sweep(lambda n: hopsy.sample(mc, rng, n_samples=n, thinning=P.dim))
        total = sweeps_for(seconds, per_sweep)
        thin = max(1, -(-total // TRACE_DRAWS))
        out, acc, trace, states = [], np.zeros(len(rows)), [], []

        def draw(n):  # hopsy's sample continues the Markov chain mc with rng
            states.append(hopsy.sample(mc, rng, n_samples=n, thinning=P.dim)[1][0])

        def reached(k, cpu):
            if k is not None:
                W = np.concatenate(states) @ C.T + w0  # the draws since the last checkpoint, in one product
                acc[:] += W.sum(axis=0)
                trace.append(W)
                out.append((cpu, k, acc / k))
            states.clear()

        b = burn_in(total)
        yield
        yield from counted_turns([(b, None)] + [(b + k, k) for k in geometric_checkpoints(total)], per_sweep,
                                 draw, reached)
        trace = np.concatenate(trace)
        return out, dict(own_ess=np.asarray(hopsy.ess(trace[None])).ravel(), var_W=trace.var(axis=0, ddof=1),
                         ess_by="hopsy.ess (bulk)", trace=trace[thin - 1::thin], thin=thin, dim=P.dim)
    return run


def dense_runner(P):
    A = P.A.toarray()
    rows = observables(P)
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
        t = [P.t0.copy()]
        per_sweep = seconds_per_sweep(lambda n: sweeps(t[0].copy(), rng, n))
        total = sweeps_for(seconds, per_sweep)
        out, acc, trace, recording = [], np.zeros(len(rows)), [], [False]

        def draw(n):
            t[0] = sweeps(t[0], rng, n, acc, trace) if recording[0] else sweeps(t[0], rng, n)

        def reached(k, cpu):
            if k is not None:
                out.append((cpu, k, acc / k))
            recording[0] = True

        b = burn_in(total)
        yield
        yield from counted_turns([(b, None)] + [(b + k, k) for k in geometric_checkpoints(total)], per_sweep,
                                 draw, reached)
        trace = np.array(trace)
        ess = rank_diagnostics(trace[None])["ess_bulk"]
        return out, dict(own_ess=ess, var_W=trace.var(axis=0, ddof=1), ess_by="arviz bulk ESS", trace=trace,
                         thin=1, dim=d)
    return run


def summarise(runs, rows, width, steps_per_sweep):
    """Per-method results from its replicas: worst, 90th percentile and median grain; tau of the slowest W."""
    n_ck = min(len(r[0]) for r in runs)  # replicas time their own sweeps: align on the last checkpoints
    reps = [r[0][-n_ck:] for r in runs]
    curve = []
    for k in range(n_ck):
        est = np.array([rep[k][2] for rep in reps])
        cpu = float(np.mean([rep[k][0] for rep in reps]))
        var = est.var(axis=0, ddof=1)
        curve.append(dict(cpu_seconds=cpu, sweeps=int(reps[0][k][1]), G_error_rms=float(np.sqrt(var.mean()))))
    last, cpu = curve[-1], curve[-1]["cpu_seconds"]
    final = np.array([rep[-1][2] for rep in reps])
    var = final.var(axis=0, ddof=1)
    live = var > 0
    var_cpu = var * cpu
    worst = int(np.argmax(np.where(live, var_cpu, -np.inf)))
    var_W = np.mean([r[1]["var_W"] for r in runs], axis=0)
    own = float(np.median(np.median([r[1]["own_ess"] for r in runs], axis=0)[live]))
    implied = float(np.median(var_W[live] / var[live]))
    draws = min(len(r[1]["trace"]) for r in runs)
    traces = np.stack([r[1]["trace"][:draws] for r in runs])
    taus, status = autocorrelation_times(traces, runs[0][1]["thin"])
    slowest = int(np.nanargmax(taus)) if np.isfinite(taus).any() else None
    per_sweep = cpu / last["sweeps"]
    last.update(
        worst_grain_z=int(rows[worst] // width + 1), worst_grain_j=int(rows[worst] % width),
        worst_efficiency=float(1 / var_cpu[worst]),
        p90_efficiency=float(1 / np.quantile(var_cpu[live], 0.9)),
        median_efficiency=float(1 / np.median(var_cpu[live])),
        tau_max=None if slowest is None else float(taus[slowest]),
        tau_status=sorted(set(status)), tau_slowest_z=None if slowest is None else int(rows[slowest] // width + 1),
        run_in_tau=None if slowest is None else last["sweeps"] / float(taus[slowest]),
        trace_efficiency=None if slowest is None else float(1 / (var_W[slowest] * taus[slowest] * per_sweep)),
        own_ess_per_s=own / cpu, ess_by=runs[0][1]["ess_by"], replica_ess_per_s=implied / cpu,
        steps_per_s=last["sweeps"] * steps_per_sweep / cpu)
    return curve


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--replicas", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--packing", choices=["hexagonal", "rectangular"], default="hexagonal")
    ap.add_argument("--methods", nargs="+", default=["plain", "overrelaxed", "hopsy"])
    ap.add_argument("--tag", default="")
    ap.add_argument("--burn-in", type=int, default=None, help="sweeps of burn-in (default: a tenth of the run)")
    ap.add_argument("--slice", type=float, default=SLICE[0], help="CPU seconds of one turn of one replica")
    args = ap.parse_args()
    BURN_IN[0] = args.burn_in
    SLICE[0] = args.slice
    L = args.layers
    if args.packing == "hexagonal":
        P, label = hexagonal_packing(L, overload=10.0), f"hexagonal L={L} F=10"
    else:
        P, label = rectangular_packing(L, overload=3.0, mu=0.5), f"rectangular L={L} F=3 mu=0.5"
    q = ChainSettings("coordinate-hit-and-run", 1, 0, 0).options["overrelaxation"]
    K = 8
    chrr = "coordinate-hit-and-run"
    factories = {"plain": ("mpiforce CHRR (q = 0)", lambda: mpiforce_runner(P, chrr)),
                 "overrelaxed": (f"mpiforce CHRR (q = {q})", lambda: mpiforce_runner(P, chrr, overrelaxation=q)),
                 "slow": (f"mpiforce CHRR (q = {q}, {K} slow directions)",
                          lambda: mpiforce_runner(P, chrr, overrelaxation=q, slow_directions=K)),
                 "random": ("mpiforce CHRR random scan (q = 0)", lambda: mpiforce_runner(P, chrr, "random")),
                 "hopsy": ("hopsy CHRR", lambda: hopsy_runner(P)),
                 "dense": ("dense HAR", lambda: dense_runner(P)),
                 "har": ("mpiforce HAR", lambda: mpiforce_runner(P, "hit-and-run")),
                 "ballwalk": ("mpiforce ball walk", lambda: mpiforce_runner(P, "ball-walk"))}
    if args.packing == "rectangular":  # the same methods in the former coordinates (packing.free_variable = "Ta")
        P_Ta = rectangular_packing(L, overload=3.0, mu=0.5, free_variable="Ta")
        factories["slow"] = (f"mpiforce CHRR (q = {q}, {K} slow directions, every wheel: the default)",
                             factories["slow"][1])
        factories.update({
            "slow_no_wheels": (f"mpiforce CHRR (q = {q}, {K} slow directions, no wheels; 0.3.0's default)",
                               lambda: mpiforce_runner(P, chrr, overrelaxation=q, slow_directions=K, wheels=0)),
            "overrelaxed_Ta": (f"mpiforce CHRR in Ta (q = {q})",
                               lambda: mpiforce_runner(P_Ta, chrr, overrelaxation=q)),
            "slow_Ta": (f"mpiforce CHRR in Ta (q = {q}, {K} slow directions; 0.2.0's default)",
                        lambda: mpiforce_runner(P_Ta, chrr, overrelaxation=q, slow_directions=K)),
            "hopsy_Ta": ("hopsy CHRR in Ta", lambda: hopsy_runner(P_Ta))})
    if args.packing == "hexagonal":  # the same methods in 0.3.0's default: the contacts basis without wheels
        P_closing = hexagonal_packing(L, overload=10.0, basis="closing")
        factories.update({
            "overrelaxed_closing": (f"mpiforce CHRR in the contacts basis (q = {q}; 0.3.0's default)",
                                    lambda: mpiforce_runner(P_closing, chrr, overrelaxation=q)),
            "hopsy_closing": ("hopsy CHRR in the contacts basis", lambda: hopsy_runner(P_closing))})
    rows = observables(P)
    runs = {key: factories[key][1]() for key in args.methods}
    # round robin: replica r of every method in turn, then replica r + 1, ..., one turn each, until all are done
    order = [(key, r) for r in range(args.replicas) for key in args.methods]
    done = dict(zip(order, interleave([runs[key](1000 + r, args.seconds) for key, r in order])))
    results = {}
    for key in args.methods:
        name = factories[key][0]
        results[name] = summarise([done[key, r] for r in range(args.replicas)], rows, P.width, P.dim)
        print(name, json.dumps(results[name][-1]), flush=True)
    base = results.get("hopsy CHRR", [None])[-1]

    def vs(last, key):
        return f"{last[key] / base[key]:.3g}" if base and last.get(key) and base.get(key) else "n/a"

    def tau(last):
        if last["tau_max"] is None:
            return "not resolved (" + ", ".join(last["tau_status"]) + ")"
        return f"{last['tau_max']:.0f} (z = {last['tau_slowest_z']}; run = {last['run_in_tau']:.0f} tau)"

    lines = [f"Scene: {label}; {args.replicas} replicas of about {args.seconds:.0f} CPU s each, one core, one run, "
             f"the methods interleaved (round robin in turns of about {args.slice:g} CPU s of one replica); "
             f"observables: the {len(rows)} non-constant W at z >= 2.", "",
             "| method | sweeps per replica | steps/s | tau of slowest W (sweeps) | worst-grain efficiency (z) "
             "| vs hopsy | 90th pct efficiency | vs hopsy | median efficiency | vs hopsy | slowest-W trace efficiency "
             "| vs hopsy | own ESS/s | replica ESS/s |", "|" + "---|" * 15]
    for name, curve in results.items():
        last = curve[-1]
        te = f"{last['trace_efficiency']:.3g}" if last["trace_efficiency"] else "n/a"
        lines.append(f"| {name} | {last['sweeps']} | {last['steps_per_s']:.3g} | {tau(last)} "
                     f"| {last['worst_efficiency']:.3g} ({last['worst_grain_z']}) | {vs(last, 'worst_efficiency')} "
                     f"| {last['p90_efficiency']:.3g} | {vs(last, 'p90_efficiency')} "
                     f"| {last['median_efficiency']:.3g} | {vs(last, 'median_efficiency')} | {te} "
                     f"| {vs(last, 'trace_efficiency')} | {last['own_ess_per_s']:.3g} | {last['replica_ess_per_s']:.3g} |")
    lines += ["", "Efficiency: 1/(var x CPU s), var the replica spread of a grain's mean (worst: the largest "
              "var x CPU s over the grains; with R replicas each var is uncertain by about sqrt(2/(R-1)), and a "
              "ratio of two methods' vars follows F(R-1, R-1): a factor of 2.2 at one sigma for R = 8, 2.0 for "
              "R = 10, 1.4 for R = 32). Trace efficiency: 1/(var_W x tau x CPU s per sweep) of the "
              "slowest W, from the pooled traces, only where tau is resolved (runs of 50 tau or more). "
              "ESS columns: median grain, per CPU second (own: the method's own estimator). "
              "steps/s: recorded steps over CPU seconds that include the burn-in ("
              + ("a tenth of the run)." if BURN_IN[0] is None else f"{BURN_IN[0]} sweeps, every method).")]
    stem = Path(__file__).parent / "results" / (f"speed_vs_error_{args.packing}_L{L}" + (f"_{args.tag}" if args.tag else ""))
    write_table(stem, lines, results)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for name, curve in results.items():
        ax.loglog([c["cpu_seconds"] for c in curve], [c["G_error_rms"] for c in curve], marker="o", label=name)
    ax.set_xlabel("CPU seconds per replica")
    ax.set_ylabel("error of <W> at z >= 2 (replica spread, RMS over grains)")
    ax.set_title(label)
    ax.legend()
    save_figure(fig, stem, formats=("png",), dpi=120)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
