"""The split coordinate kernel, as it was against as it is, side by side.

Usage: .venv/bin/python studies/bench_chord_reduction.py [--layers 10 20] [--rounds 10]

The package's split coordinate kernel
(:func:`mpiforce.kernels.coordinate.coordinate_hit_and_run_split`) used to
end each step with a call of the inlined helper ``_move``; it now writes that
move out in its own loop (the same operations in the same order).  Here
the former source (rebuilt from the current one by putting the call back), the current one, and
the current one compiled with ``fastmath={"nnan"}`` (which lets the
compiler vectorise the chord's max/min reductions) run the same sweeps of
the chains' default ``q`` from the same point, alternating in rounds of 50
sweeps in one process, so that a load on the machine falls on all alike (CPU
time per sweep).  The points after every round are compared bit for bit
first.  Writes ``studies/results/bench_chord_reduction.md``.  No test asserts
on these times.
"""

import argparse
import inspect
import textwrap
import time
from pathlib import Path

import numpy as np
from numba import njit

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.chains import ChainSettings, make_sampler
from mpiforce.harness import markdown_table, write_table
from mpiforce.kernels import coordinate
from mpiforce.kernels.coordinate import coordinate_hit_and_run_split


MARK, END = "        # _move, written out", "    return degenerate"


def former_kernel():
    """The kernel before this change, rebuilt from today's source: its step ends in a call of ``_move``."""
    src = textwrap.dedent(inspect.getsource(coordinate.coordinate_hit_and_run_split.py_func))
    if MARK not in src or END not in src:
        raise SystemExit("coordinate_hit_and_run_split no longer has the written-out move this benchmark undoes")
    call = "        degenerate += _move(t, slack, indptr, indices, data, k, lo, hi, uniforms[s], q)\n"
    src = src[:src.index(MARK)] + call + src[src.index(END):]
    src = src[src.index("def "):]  # without the decorator
    namespace = dict(vars(coordinate))
    exec(src, namespace)
    return njit(nogil=True)(namespace["coordinate_hit_and_run_split"])


KERNELS = {"former (_move)": former_kernel(), "current": coordinate_hit_and_run_split,
           "current, nnan": njit(nogil=True, fastmath={"nnan"})(coordinate_hit_and_run_split.py_func)}


def compare(P, rounds: int, sweeps: int = 50) -> dict:
    q = ChainSettings("coordinate-hit-and-run", 1, 0, 0).options["overrelaxation"]
    s = make_sampler("coordinate-hit-and-run", P)
    rng = np.random.default_rng(1)
    coords, u = np.tile(np.arange(P.dim), sweeps), rng.random(sweeps * P.dim)
    points = {name: (P.t0.copy(), P.slack(P.t0)) for name in KERNELS}
    cpu = dict.fromkeys(KERNELS, 0.0)
    for rnd in range(rounds + 1):
        for name, kernel in KERNELS.items():
            t, slack = points[name]
            t0 = time.process_time()
            kernel(t, slack, s.indptr, s.split, s.c_indices, s.c_data, s.neg_inv, coords, u, q)
            if rnd:  # round 0 compiles
                cpu[name] += time.process_time() - t0
        first = points["current"]
        for name, (t, slack) in points.items():
            if not (np.array_equal(t, first[0]) and np.array_equal(slack, first[1])):
                raise SystemExit(f"{name} took other steps than the current kernel in round {rnd}")
    return {k: 1e6 * v / (rounds * sweeps) for k, v in cpu.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, nargs="+", default=[10, 20])
    ap.add_argument("--rounds", type=int, default=10)
    args = ap.parse_args()
    rows = []
    for L in args.layers:
        for label, P in (("rectangular F=3 mu=0.5", rectangular_packing(L, overload=3.0, mu=0.5)),
                         ("hexagonal F=10 (cut sums)", hexagonal_packing(L, overload=10.0))):
            per = compare(P, args.rounds)
            base = per["former (_move)"]
            rows.append([label, L, P.dim] + [f"{v:.1f} ({base / v:.2f}x)" for v in per.values()])
            print(rows[-1], flush=True)
    table = markdown_table(["packing", "L", "d"] + [f"{k}: us/sweep (speed-up)" for k in KERNELS], rows)
    lines = ["# The split coordinate kernel: the step's move written out", "",
             "All three kernels took the same steps, bit for bit, in every round (checked). CPU time per sweep of "
             "the coordinate kernel alone (no recording, no sparse chords), alternating rounds of 50 sweeps in one "
             "process, with two other jobs (issue 20's delta.py runs) on the machine's two cores: absolute "
             "times are slower than on idle cores; the ratios are the result.", "", *table]
    write_table(Path(__file__).parent / "results" / "bench_chord_reduction", lines)


if __name__ == "__main__":
    main()
