"""Other layouts of the coordinate step's chord, against the package's split kernel, side by side.

Usage: .venv/bin/python studies/bench_chord_layouts.py [--layers 10 20] [--rounds 10]

The package's kernel (:func:`mpiforce.kernels.coordinate.coordinate_hit_and_run_split`)
gathers each column's slacks through its row indices, positives first.  In the
rectangular packing a column's rows come in runs of consecutive rows (15 on
average at L = 10, 29 at L = 20: a grain's light cone, layer by layer), so the
slacks could be read contiguously instead.  Compared here, on the same sweeps
of the chains' default ``q`` from the same point, alternating in rounds of 50
sweeps in one process (CPU time per sweep):

- ``row runs, branch``: the column as runs of consecutive rows; each entry's
  sign picks the limit it bounds (a branch);
- ``row runs, select``: the same, branch-free (``max(lo, v if a > 0 else
  -inf)``), compiled with ``fastmath={"nnan", "ninf", "nsz"}`` so that the
  compiler may vectorise the reductions;
- ``reciprocal, one pass``: one max and one min over ``a / s`` of the whole
  column, ``lo = -1 / max``, ``hi = -1 / min`` (no sign test at all; not the
  same rounding, so its points drift from the package's by many ulps and are
  only reported, not compared bit for bit).

The two run layouts give the package's points bit for bit (the same values
reduced in another order; max and min are exact).  Writes
``studies/results/bench_chord_layouts.md``.  No test asserts on these times.
"""

import argparse
import time
from pathlib import Path

import numpy as np
from numba import njit

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.chains import ChainSettings, make_sampler
from mpiforce.harness import markdown_table, write_table
from mpiforce.kernels.coordinate import coordinate_hit_and_run_split
from mpiforce.kernels.linalg import chord_step

FAST = {"nnan", "ninf", "nsz"}


def _runs_kernel(select: bool):
    @njit(nogil=True, fastmath=FAST if select else False)
    def kernel(t, slack, r_ptr, run_row, run_p, data, neg_inv, coords, uniforms, q):
        degenerate = 0
        for s in range(coords.shape[0]):
            k = coords[s]
            lo, hi = -np.inf, np.inf
            for i in range(r_ptr[k], r_ptr[k + 1]):
                r0 = run_row[i] - run_p[i]
                for p in range(run_p[i], run_p[i + 1]):
                    v = slack[r0 + p] * neg_inv[p]
                    if select:
                        pos = data[p] > 0.0
                        lo = max(lo, v if pos else -np.inf)
                        hi = min(hi, np.inf if pos else v)
                    elif data[p] > 0.0:
                        lo = max(lo, v)
                    else:
                        hi = min(hi, v)
            if not hi > lo:
                degenerate += 1
                continue
            lam = chord_step(lo, hi, uniforms[s], q)
            t[k] += lam
            for i in range(r_ptr[k], r_ptr[k + 1]):
                r0 = run_row[i] - run_p[i]
                for p in range(run_p[i], run_p[i + 1]):
                    slack[r0 + p] += lam * data[p]
        return degenerate
    return kernel


@njit(nogil=True, fastmath=FAST)
def _reciprocal_kernel(t, slack, indptr, indices, data, coords, uniforms, q):
    degenerate = 0
    for s in range(coords.shape[0]):
        k = coords[s]
        top, bottom = -np.inf, np.inf
        for p in range(indptr[k], indptr[k + 1]):
            r = data[p] / slack[indices[p]]
            top = max(top, r)
            bottom = min(bottom, r)
        lo, hi = -1.0 / top, -1.0 / bottom
        if not hi > lo:
            degenerate += 1
            continue
        lam = chord_step(lo, hi, uniforms[s], q)
        t[k] += lam
        for p in range(indptr[k], indptr[k + 1]):
            slack[indices[p]] += lam * data[p]
    return degenerate


def row_runs(A):
    """``A`` (CSC, sorted rows) as runs of consecutive rows: per column ``r_ptr``, each run's first row and entry."""
    r_ptr, run_row, run_p = [0], [], []
    for k in range(A.shape[1]):
        a, b = A.indptr[k], A.indptr[k + 1]
        rows = A.indices[a:b]
        starts = np.r_[0, np.flatnonzero(np.diff(rows) != 1) + 1] if b > a else np.zeros(0, np.int64)
        run_row += list(rows[starts])
        run_p += list(a + starts)
        r_ptr.append(len(run_row))
    run_p.append(A.nnz)
    return np.array(r_ptr, np.int64), np.array(run_row, np.int64), np.array(run_p, np.int64)


def compare(P, rounds: int, sweeps: int = 50) -> dict:
    q = ChainSettings("coordinate-hit-and-run", 1, 0, 0).options["overrelaxation"]
    s = make_sampler("coordinate-hit-and-run", P)
    A = P.A.tocsc()
    A.sort_indices()
    indptr, indices, data = A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data.copy()
    r_ptr, run_row, run_p = row_runs(A)
    neg_inv = -1.0 / data
    coords, u = np.tile(np.arange(P.dim), sweeps), np.random.default_rng(1).random(sweeps * P.dim)
    branch, select = _runs_kernel(False), _runs_kernel(True)
    kernels = {
        "split (the package's)": lambda t, sl: coordinate_hit_and_run_split(
            t, sl, s.indptr, s.split, s.c_indices, s.c_data, s.neg_inv, coords, u, q),
        "row runs, branch": lambda t, sl: branch(t, sl, r_ptr, run_row, run_p, data, neg_inv, coords, u, q),
        "row runs, select (fastmath)": lambda t, sl: select(t, sl, r_ptr, run_row, run_p, data, neg_inv, coords,
                                                            u, q),
        "reciprocal, one pass (fastmath)": lambda t, sl: _reciprocal_kernel(t, sl, indptr, indices, data, coords,
                                                                            u, q),
    }
    points = {name: (P.t0.copy(), P.slack(P.t0)) for name in kernels}
    cpu = {name: 0.0 for name in kernels}
    for name, run in kernels.items():  # compile, outside the clock
        run(P.t0.copy(), P.slack(P.t0))
    same, drift = True, 0.0
    for _ in range(rounds):
        for name, run in kernels.items():
            t, sl = points[name]
            t0 = time.process_time()
            run(t, sl)
            cpu[name] += time.process_time() - t0
        ref = points["split (the package's)"][0]
        same &= all(np.array_equal(points[n][0], ref) for n in kernels if n.startswith("row runs"))
        drift = max(drift, float(np.abs(points["reciprocal, one pass (fastmath)"][0] - ref).max()))
    runs = np.diff(r_ptr)
    return dict(cpu={n: c / (rounds * sweeps) for n, c in cpu.items()}, same=same, drift=drift,
                run_length=float(A.nnz / max(1, runs.sum())), nnz=float(A.nnz / P.dim))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, nargs="+", default=[10, 20])
    ap.add_argument("--rounds", type=int, default=10)
    args = ap.parse_args()
    rows = []
    for L in args.layers:
        for label, P in ((f"rectangular L = {L}", rectangular_packing(L, overload=3.0, mu=0.5)),
                         (f"hexagonal L = {L}", hexagonal_packing(L, overload=10.0))):
            r = compare(P, args.rounds)
            base = r["cpu"]["split (the package's)"]
            rows.append([label, f"{r['nnz']:.0f}", f"{r['run_length']:.1f}"]
                        + [f"{1e3 * c:.4f} ({base / c:.2f}x)" for c in r["cpu"].values()]
                        + ["yes" if r["same"] else "NO", f"{r['drift']:.2g}"])
            print(rows[-1], flush=True)
    names = list(r["cpu"])
    lines = [
        "# The coordinate step's chord in other layouts, against the split kernel (a dead end)", "",
        "CPU ms per sweep (and the split kernel's time over each, above 1 = faster), the chains' default q, the "
        f"same sweeps from the same point, alternating in {args.rounds} rounds of 50 sweeps in one process. "
        "'bit for bit': the row-run kernels' points equal the split kernel's after every round. 'drift': the "
        "largest difference of the reciprocal kernel's point from the split kernel's.", "",
        *markdown_table(["scene", "nnz per column", "row run length"] + names + ["bit for bit", "drift"], rows)]
    write_table(Path(__file__).parent / "results" / "bench_chord_layouts", lines)


if __name__ == "__main__":
    main()
