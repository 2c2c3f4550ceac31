"""What a dispersed start costs beside the sampling, by packing size.

Usage: .venv/bin/python studies/start_cost.py [--rectangular 10 20 30 40] [--hexagonal 20 40] [--walls 20]
       [--methods package highs-ipm highs-ds] [--sweeps 20] [--time-limit 300]

For each scene (rectangular F = 3, mu = 0.5, the package's free variable;
hexagonal F = 10, periodic sides), with the package's own polytope: the CPU
seconds (process time) of chain 0's start (seed 1, ensemble 0) by each
method, and of one sweep of one chain (``--sweeps`` sweeps after the kernels
are compiled, interior start, the package's coordinate moves without slow
directions, divided by ``--sweeps``).  ``package`` is
:func:`mpiforce.chains.start_point` as the package does it (in the polytope's
lifted form where it has one); ``highs-ipm`` and ``highs-ds`` solve the same
programme in ``t`` (``max g . t``, ``A t + b >= 0``) by HiGHS' interior point
or dual simplex, to compare (``package`` before the lifted form was this
``highs-ipm``).  A programme that
exceeds ``--time-limit`` CPU s is stopped and reported as such.  Prints one
Markdown row a scene; the rows go into ``studies/results/start_cost.md`` by hand.
"""

import argparse
import time

import numpy as np
from scipy.optimize import linprog

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainRunner, ChainSettings, chain_seed, start_point


def lp_seconds(P, method, time_limit):
    g = np.random.Generator(np.random.PCG64(chain_seed(1, 0, 0).spawn(1)[0])).standard_normal(P.dim)
    t0 = time.process_time()
    if method == "package":
        start_point(P, "dispersed", chain_seed(1, 0, 0).spawn(1)[0])
        return time.process_time() - t0, "ok"
    res = linprog(-g, A_ub=-P.A, b_ub=P.b, bounds=[(None, None)] * P.dim, method=method,
                  options={"time_limit": float(time_limit)})
    return time.process_time() - t0, "ok" if res.status == 0 else f"status {res.status}"


def sweep_seconds(P, sweeps):
    rows = np.arange(P.width, P.layers * P.width)
    rows = rows[varies(P, rows)]
    settings = ChainSettings("coordinate-hit-and-run", sweeps, 0, 1, start="interior", trace_draws=8)
    runner = ChainRunner(P, settings, 0, rows)
    runner.warm_up()
    chain = runner.new_chain(0)
    t0 = time.process_time()
    runner.advance(chain)
    return (time.process_time() - t0) / sweeps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rectangular", type=int, nargs="*", default=[10, 20, 30, 40])
    ap.add_argument("--hexagonal", type=int, nargs="*", default=[20, 40])
    ap.add_argument("--walls", type=int, nargs="*", default=[], help="hexagonal between walls (no lifted form)")
    ap.add_argument("--methods", nargs="*", default=["package"])
    ap.add_argument("--sweeps", type=int, default=20)
    ap.add_argument("--time-limit", type=float, default=300.0)
    args = ap.parse_args()
    scenes = [(f"rectangular L={L}", lambda L=L: rectangular_packing(L, overload=3.0, mu=0.5))
              for L in args.rectangular]
    scenes += [(f"hexagonal L={L}", lambda L=L: hexagonal_packing(L, overload=10.0)) for L in args.hexagonal]
    scenes += [(f"hexagonal walls L={L}", lambda L=L: hexagonal_packing(L, overload=10.0, sides="walls"))
               for L in args.walls]
    print("| scene | d | m | nnz(A) | build CPU s | " + " | ".join(f"{m} CPU s" for m in args.methods)
          + " | CPU ms per sweep | start / sweep |", flush=True)
    print("|" + "---|" * (7 + len(args.methods)), flush=True)
    for name, build in scenes:
        c = time.process_time()
        P = build()
        built = time.process_time() - c
        cells, first = [], None
        for m in args.methods:
            s, status = lp_seconds(P, m, args.time_limit)
            first = s if first is None else first
            cells.append(f"{s:.2f}" + ("" if status == "ok" else f" ({status})"))
        per = sweep_seconds(P, args.sweeps)
        print(f"| {name} | {P.dim} | {P.A.shape[0]} | {P.A.nnz:,} | {built:.1f} | " + " | ".join(cells)
              + f" | {1e3 * per:.2f} | {first / per:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
