"""The deepest-interior-point LP of a network's polytope: HiGHS's dual simplex against its interior point.

Usage: .venv/bin/python studies/network_lp.py [--scene scenes/networks/bidisperse300.toml] [--mu 0.5] [--reps 3]

The network model (``mpiforce/model/network_balance.py``, ``deepest_point``) starts its chains at the maximiser
of the smallest slack, ``max s`` subject to ``A t + b >= s``, solved with ``scipy.optimize.linprog``.
This times that LP, in the same formulation, with ``method="highs-ds"`` (what the model uses) and
``"highs-ipm"``, ``--reps`` times each, interleaved, in CPU seconds of this process (so that other jobs on
the machine change the numbers less than wall time would), and writes the median and the range to
studies/results/network_lp.md with the command.
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from mpiforce import load_scene
from mpiforce.harness import markdown_table, write_table

ROOT = Path(__file__).resolve().parent.parent


def solve(A, b, method):
    m, d = A.shape
    cost = np.zeros(d + 1)
    cost[-1] = -1.0
    lhs = sp.hstack([-sp.csr_array(A), sp.csr_array(np.ones((m, 1)))], format="csr")
    t0 = time.process_time()
    res = linprog(cost, A_ub=lhs, b_ub=b, bounds=[(None, None)] * d + [(None, float(np.abs(b).max()))],
                  method=method)
    return time.process_time() - t0, res


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "networks" / "bidisperse300.toml"))
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "studies" / "results" / "network_lp"))
    args = ap.parse_args()
    P = load_scene(args.scene, [f"packing.mu={args.mu}"]).polytope()
    A, b = P.A, P.b
    times: dict[str, list[float]] = {"highs-ds": [], "highs-ipm": []}
    margins: dict[str, float] = {}
    for _ in range(args.reps):
        for method in times:
            seconds, res = solve(A, b, method)
            assert res.status == 0, (method, res.message)
            times[method].append(seconds)
            margins[method] = float(-res.fun)
            print(method, f"{seconds:.2f} s", flush=True)
    rows = [[m, f"{statistics.median(v):.2f}", f"{min(v):.2f} .. {max(v):.2f}", f"{margins[m]:.6g}"]
            for m, v in times.items()]
    ratio = statistics.median(times["highs-ipm"]) / statistics.median(times["highs-ds"])
    lines = ["# The deepest-point LP of a network polytope: dual simplex against interior point", "",
             f"Scene `{Path(args.scene).name}` with `packing.mu = {args.mu}`: `A` is {A.shape[0]} x {A.shape[1]} "
             f"with {A.nnz} nonzeros. CPU seconds per solve, {args.reps} solves each, interleaved.", "",
             *markdown_table(["method", "median CPU s", "range", "margin found"], rows), "",
             f"Interior point / dual simplex (medians): {ratio:.2f}."]
    print(write_table(args.out, lines, {"times": times, "margins": margins, "shape": list(A.shape),
                                        "nnz": int(A.nnz)}))


if __name__ == "__main__":
    main()
