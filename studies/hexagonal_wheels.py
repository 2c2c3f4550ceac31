"""The package's wheel moves (``sampler.wheels``) against the bases alone, side by side.

Usage: .venv/bin/python studies/hexagonal_wheels.py [--layers 20] [--sweeps 30000]
       [--variants closing:0 pairs:0 pairs:20 pairs:20:4] [--overload 10] [--lateral 1] [--seed 1]
       [--start interior] [--burn-in SWEEPS] [--tag TAG]

Hexagonal, periodic sides, one lateral sum per layer, F = ``--overload``:
each variant ``basis:wheels[:modes]`` is ``packing.basis`` with ``sampler.wheels``
(in ``pairs`` a positive ``wheels`` brings the seam pair moves too) and
``sampler.layer_modes`` (default 0), through
the package's own chains (:class:`~mpiforce.chains.ChainRunner`), interleaved
chain by chain in one process: 4 chains each, from ``t0`` (so that every
variant starts alike) or from the package's dispersed starts (``--start
dispersed``), burn-in a tenth of ``--sweeps`` (or ``--burn-in``), the default
q = 0.95.  Reported: CPU ms per recorded sweep, tau of the slowest ``W``
(Sokal's window on the pooled traces, about 10-20% error), the worst grain's
``var_W x tau`` and ``var_W x tau x CPU ms per sweep`` (lower is better), and
the worst rank-normalised R-hat and smallest bulk ESS of the 4 chains (the
stopping rule's statistics).  Writes
``studies/results/speed_hexagonal_wheels_L{L}{_tag}.md``.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainSettings
from mpiforce.harness import run_interleaved, slowest_w


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=20)
    ap.add_argument("--sweeps", type=int, default=30000)
    ap.add_argument("--variants", nargs="+", default=["closing:0", "pairs:0", "pairs:20"])
    ap.add_argument("--overload", type=float, default=10.0)
    ap.add_argument("--lateral", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--start", default="interior", choices=("interior", "dispersed"))
    ap.add_argument("--burn-in", type=int, default=None)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    L, sweeps, F, k = args.layers, args.sweeps, args.overload, args.lateral
    variants = [(v.split(":")[0], int(v.split(":")[1]), int((v.split(":") + ["0"])[2])) for v in args.variants]
    burn_in = sweeps // 10 if args.burn_in is None else args.burn_in
    P = {b: hexagonal_packing(L, overload=F, lateral=k, basis=b) for b in ("closing", "pairs")}
    rows = np.arange(P["pairs"].width, L * P["pairs"].width)
    rows = rows[varies(P["pairs"], rows)]
    variants_settings = [(P[basis], ChainSettings("coordinate-hit-and-run", sweeps, burn_in, args.seed,
                                                  trace_draws=4096, start=args.start, wheels=wheels,
                                                  layer_modes=modes))
                         for basis, wheels, modes in variants]
    chains, cpu = run_interleaved(variants_settings, rows)
    for runs in chains:
        assert all(chain.max_violation < 1e-9 for chain in runs)
    tag = f"_{args.tag}" if args.tag else ""
    lines = [f"Command: `.venv/bin/python studies/hexagonal_wheels.py --layers {L} --sweeps {sweeps} "
             f"--variants {' '.join(args.variants)} --overload {F:g} --lateral {k:g} --seed {args.seed} "
             f"--start {args.start} --burn-in {burn_in}" + (f" --tag {args.tag}" if args.tag else "") + "`", "",
             f"Hexagonal L = {L}, F = {F:g}, k = {k:g}, periodic sides, layer sums; 4 chains x {sweeps} sweeps after "
             f"{burn_in} per variant from {'t0' if args.start == 'interior' else 'dispersed starts'} "
             f"(seed {args.seed}, q = 0.95), the package's chains, interleaved chain by chain in one "
             "process. tau: Sokal's window on the pooled traces (about 10-20% error). Measured "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", "",
             "| packing.basis, sampler.wheels, sampler.layer_modes | CPU ms per sweep | tau slowest W (sweeps) | worst var_W x tau "
             "| worst var_W x tau x CPU ms per sweep | worst R-hat | smallest bulk ESS |",
             "|---|---|---|---|---|---|---|"]
    for v, (basis, wheels, modes) in enumerate(variants):
        r = slowest_w(chains[v], cpu[v], sweeps)
        lines.append(f"| {basis}, {wheels}, {modes} | {r['ms']:.4f} | {r['tau']:.0f} | {r['var_tau']:.3g} "
                     f"| {r['var_tau'] * r['ms']:.3g} | {r['rhat']:.3f} | {r['ess']:.0f} |")
        print(lines[-1], flush=True)
    out = Path(__file__).parent / "results" / f"speed_hexagonal_wheels_L{L}{tag}.md"
    out.write_text(f"# The package's wheel moves, hexagonal L = {L}\n\n" + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
