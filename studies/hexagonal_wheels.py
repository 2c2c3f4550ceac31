"""The package's wheel moves (``sampler.wheels``) against the bases alone, side by side.

Usage: .venv/bin/python studies/hexagonal_wheels.py [--layers 20] [--sweeps 30000] [--wheels 6]

Hexagonal, periodic sides, one lateral sum per layer, F = 10: ``closing``
(``packing.basis = "closing"``), ``pairs`` (the default basis) and ``pairs``
with ``sampler.wheels = --wheels``, through the package's own chains
(:class:`~mpiforce.chains.ChainRunner`), interleaved chain by chain in one
process: 4 chains each, from ``t0`` (so that every variant starts alike),
burn-in a tenth of ``--sweeps``, seed 1, the default q = 0.95.  Reported:
CPU ms per recorded sweep, tau of the slowest ``W`` (Sokal's window on the
pooled traces, about 10-20% error), the worst grain's ``var_W x tau`` and
``var_W x tau x CPU ms per sweep`` (lower is better).  Writes
``studies/results/speed_hexagonal_wheels_L{L}.md``.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing
from mpiforce.analysis.convergence import autocorrelation_times
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainSettings
from mpiforce.chains.chain import ChainRunner


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=20)
    ap.add_argument("--sweeps", type=int, default=30000)
    ap.add_argument("--wheels", type=int, default=6)
    args = ap.parse_args()
    L, sweeps = args.layers, args.sweeps
    variants = [("closing", 0), ("pairs", 0), ("pairs", args.wheels)]
    P = {b: hexagonal_packing(L, overload=10.0, basis=b) for b in ("closing", "pairs")}
    rows = np.arange(P["pairs"].width, L * P["pairs"].width)
    rows = rows[varies(P["pairs"], rows)]
    runners = []
    for basis, wheels in variants:
        settings = ChainSettings("coordinate-hit-and-run", sweeps, sweeps // 10, 1, trace_draws=4096,
                                 start="interior", wheels=wheels)
        runner = ChainRunner(P[basis], settings, 0, rows)
        runner.warm_up()
        runners.append((runner, settings))
    chains = [[] for _ in variants]
    cpu = np.zeros(len(variants))
    for c in range(4):
        for v, (runner, settings) in enumerate(runners):
            chain = runner.new_chain(c)
            runner.advance(chain, until=settings.burn_in)
            t0 = time.process_time()
            runner.advance(chain)
            cpu[v] += time.process_time() - t0
            assert chain.max_violation < 1e-9
            chains[v].append(chain)
    lines = [f"Command: `nice -n 10 .venv/bin/python studies/hexagonal_wheels.py --layers {L} --sweeps {sweeps} "
             f"--wheels {args.wheels}`", "",
             f"Hexagonal L = {L}, F = 10, periodic sides, layer sums; 4 chains x {sweeps} sweeps after {sweeps // 10} "
             "per variant from t0 (seed 1, q = 0.95), the package's chains, interleaved chain by chain in one "
             "process. tau: Sokal's window on the pooled traces (about 10-20% error). Measured "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", "",
             "| packing.basis, sampler.wheels | CPU ms per sweep | tau slowest W (sweeps) | worst var_W x tau "
             "| worst var_W x tau x CPU ms per sweep |", "|---|---|---|---|---|"]
    for v, (basis, wheels) in enumerate(variants):
        traces = np.array([c.trace.used() for c in chains[v]])
        taus, _ = autocorrelation_times(traces, chains[v][0].trace.thin)
        var = traces.reshape(-1, traces.shape[2]).var(axis=0)
        ms = 1e3 * cpu[v] / (4 * sweeps)
        lines.append(f"| {basis}, {wheels} | {ms:.4f} | {np.nanmax(taus):.0f} | {np.nanmax(var * taus):.3g} "
                     f"| {np.nanmax(var * taus) * ms:.3g} |")
        print(lines[-1], flush=True)
    out = Path(__file__).parent / "results" / f"speed_hexagonal_wheels_L{L}.md"
    out.write_text(f"# The package's wheel moves, hexagonal L = {L}\n\n" + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
