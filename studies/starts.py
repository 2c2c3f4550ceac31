"""How far apart the dispersed starts are, and what they cost.

Usage: .venv/bin/python studies/starts.py [--layers 10] [--starts 12] [--sweeps 200000]

For rectangular (F = 3, mu = 0.5) and hexagonal (F = 10) packings of ``--layers``
layers: one long chain (interior start, package defaults without slow
directions, ``--sweeps`` after 10% burn-in) gives each non-constant ``W``'s
ensemble mean and standard deviation and tau.  Then ``--starts`` dispersed
starts (chains 0.. of seed 1, ensemble 0) are drawn with
:func:`mpiforce.chains.start_point`, and each start's ``W`` is put in units
of the ensemble's: ``z = (W_start - <W>) / sd(W)``.  Reported: the spread of
``z`` between the starts (1 would be as wide as the ensemble; above 1,
over-dispersed) at every grain and at the five slowest ones, the interior
point's own ``z``, the smallest slack of the starts relative to ``t0``'s, and
the CPU seconds of a start (one linear programme).
Writes ``studies/results/speed_starts.md``.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.analysis.convergence import autocorrelation_times
from mpiforce.chains import ChainRunner, ChainSettings, chain_seed, start_point


def observables(P):
    rows = np.arange(P.width, P.layers * P.width)
    return rows[varies(P, rows)]


def measure(P, n_starts, sweeps):
    rows = observables(P)
    settings = ChainSettings("coordinate-hit-and-run", sweeps, sweeps // 10, 7, trace_draws=8192, start="interior")
    runner = ChainRunner(P, settings, 0, rows)
    chain = runner.new_chain(0)
    runner.advance(chain)
    trace = chain.trace.used()
    mean, sd = trace.mean(axis=0), trace.std(axis=0)
    taus, _ = autocorrelation_times(trace[None], chain.trace.thin)
    slow = np.argsort(np.where(np.isfinite(taus), taus, -1))[-5:]
    C, w0 = P.C[rows], P.w0[rows]
    cpu, Z, margins = [], [], []
    for c in range(n_starts):
        t0 = time.process_time()
        t = start_point(P, "dispersed", chain_seed(1, 0, c).spawn(1)[0])
        cpu.append(time.process_time() - t0)
        Z.append((C @ t + w0 - mean) / sd)
        margins.append(P.slack(t).min() / P.slack(P.t0).min())
    Z = np.array(Z)
    spread = Z.std(axis=0, ddof=1)
    z_t0 = (C @ P.t0 + w0 - mean) / sd
    return dict(d=P.dim, spread_median=float(np.median(spread)), spread_min=float(spread.min()),
                spread_slow=spread[slow], taus_slow=taus[slow], z_t0_slow=z_t0[slow],
                rms_median=float(np.median(np.sqrt((Z ** 2).mean(axis=0)))),
                margin_min=float(min(margins)), cpu=float(np.median(cpu)), tau_max=float(np.nanmax(taus)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--starts", type=int, default=12)
    ap.add_argument("--sweeps", type=int, default=200000)
    ap.add_argument("--cost-layers", type=int, nargs="*", default=[20, 30])
    args = ap.parse_args()
    L = args.layers
    scenes = {f"rectangular L={L} F=3 mu=0.5": rectangular_packing(L, overload=3.0, mu=0.5),
              f"hexagonal L={L} F=10": hexagonal_packing(L, overload=10.0)}
    lines = [f"Command: `nice -n 10 .venv/bin/python studies/starts.py --layers {L} --starts {args.starts} "
             f"--sweeps {args.sweeps}`; {args.starts} dispersed starts (seed 1, chains 0..{args.starts - 1}); "
             f"ensemble moments from one chain of {args.sweeps} sweeps (interior start, q = 0.95, no slow "
             "directions); z = (W_start - <W>) / sd(W).", "",
             "| scene | d | between-start sd of z, median grain (min) | rms z, median grain "
             "| between-start sd of z at the 5 slowest W (their tau, sweeps) | z of t0 at those W "
             "| smallest start slack / t0's | CPU s per start |", "|" + "---|" * 8]
    for name, P in scenes.items():
        r = measure(P, args.starts, args.sweeps)
        print(name, r, flush=True)
        lines.append(f"| {name} | {r['d']} | {r['spread_median']:.2f} ({r['spread_min']:.2f}) | {r['rms_median']:.2f} "
                     f"| {', '.join(f'{s:.2f} ({t:.0f})' for s, t in zip(r['spread_slow'], r['taus_slow']))} "
                     f"| {', '.join(f'{z:+.2f}' for z in r['z_t0_slow'])} | {r['margin_min']:.2f} | {r['cpu']:.3f} |")
    lines += ["", "CPU seconds of one dispersed start (one linear programme, HiGHS interior point with crossover), "
              "median of 3:", "", "| scene | d | m | CPU s |", "|---|---|---|---|"]
    for Lc in args.cost_layers:
        for name, P in ((f"rectangular L={Lc}", rectangular_packing(Lc, overload=3.0, mu=0.5)),
                        (f"hexagonal L={Lc}", hexagonal_packing(Lc, overload=10.0))):
            cpu = []
            for c in range(3):
                t0 = time.process_time()
                start_point(P, "dispersed", chain_seed(1, 0, c).spawn(1)[0])
                cpu.append(time.process_time() - t0)
            lines.append(f"| {name} | {P.dim} | {P.n_constraints} | {np.median(cpu):.2f} |")
            print(lines[-1], flush=True)
    lines += ["", "Largest R-hat (arviz rank-normalised split R-hat, over the non-constant W) of 4 chains (seed 5), "
              "rectangular L = 5, F = 3, mu = 0.5, q = 0.95, no slow directions:", "",
              "| sweeps (burn-in) | dispersed starts | common start t0 |", "|---|---|---|"]
    from mpiforce.analysis.convergence import trace_diagnostics
    from mpiforce.chains import run_chains
    P = rectangular_packing(5, overload=3.0, mu=0.5)
    rows = observables(P)
    for sweeps, burn in ((20, 0), (50, 0), (200, 0), (20000, 1000)):
        got = []
        for start in ("dispersed", "interior"):
            settings = ChainSettings("coordinate-hit-and-run", sweeps, burn, 5, trace_draws=256, start=start)
            chains = run_chains(P, settings, range(4), 0, rows)
            got.append(float(np.nanmax(trace_diagnostics(chains, len(rows)).rhat)))
        lines.append(f"| {sweeps} ({burn}) | {got[0]:.3f} | {got[1]:.3f} |")
    out = Path(__file__).parent / "results" / "speed_starts.md"
    out.write_text("# Dispersed starts: spread and cost\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
