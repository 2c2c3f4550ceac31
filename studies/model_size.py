"""The model's size before it is built, against the built model (a measurement).

Usage: .venv/bin/python studies/model_size.py [--layers 3 5 10 20 40] [--memory-layers 20 40]

1. Nonzeros of ``A``: each packing's estimate (``packing.size().nnz_A``, which the memory check
   uses) against the built polytope's, for the hexagonal packing with periodic sides and one lateral
   sum per layer, with one global sum, between walls, and for the rectangular packing (widths 2L + 1).
2. Memory: in a fresh process per case, the peak RSS (``VmHWM``) of building one polytope and taking
   two sweeps of coordinate hit-and-run on it, less the resident size before (the interpreter with
   numpy, scipy, h5py, mpiforce and the compiled kernels, as a run has them), per nonzero of ``A``; and
   the peak before, the runtime's own.

Writes studies/results/model_size.md (with the command) and model_size.json.  Peak RSS is read to
the kB by the kernel; its spread between repetitions is a few MB (the allocator), so bytes per
nonzero are good to about 5% at the sizes measured.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

from mpiforce import HexagonalPacking, Load, RectangularPacking
from mpiforce.harness import markdown_table, write_table

VARIANTS = {
    "hexagonal, periodic, layer sums": lambda L: HexagonalPacking(L),
    "hexagonal, periodic, one global sum": lambda L: HexagonalPacking(L, lateral_sum="global"),
    "hexagonal, walls": lambda L: HexagonalPacking(L, sides="walls"),
    "rectangular": lambda L: RectangularPacking(L),
}

PROBE = """
import json, sys
import numpy as np
import h5py, scipy.sparse  # noqa: F401  (what a run has loaded; a run no longer imports arviz)
import mpiforce.run  # noqa: F401
from mpiforce import HexagonalPacking, Load, RectangularPacking
from mpiforce.chains import make_sampler

def status(key):
    return int(next(l.split()[1] for l in open("/proc/self/status") if l.startswith(key))) * 1024

kind, L = sys.argv[1], int(sys.argv[2])
make = HexagonalPacking if kind == "hexagonal" else RectangularPacking
tiny = make(2).polytope(Load(overload=1.0))  # compile (or load) the kernels first
s = make_sampler("coordinate-hit-and-run", tiny)
s.step(s.init(tiny.t0, np.random.default_rng(0)), 2)
before = status("VmRSS")
runtime_peak = status("VmHWM")
packing = make(L)
P = packing.polytope(Load(overload=1.0))
s = make_sampler("coordinate-hit-and-run", P)
s.step(s.init(P.t0, np.random.default_rng(0)), 2)
print(json.dumps({"before": before, "runtime_peak": runtime_peak, "peak": status("VmHWM"),
                  "nnz_A": int(P.A.nnz), "estimate": int(packing.size().nnz_A)}))
"""


def estimates(layers):
    rows, data = [], []
    for name, make in VARIANTS.items():
        for L in layers:
            packing = make(L)
            est = packing.size().nnz_A
            true = packing.polytope(Load(overload=1.0)).A.nnz
            M = packing.width
            rows.append([name, L, M, true, est, f"{est / true:.2f}", f"{true / (L * L * M):.2f}"])
            data.append({"variant": name, "L": L, "M": M, "nnz_A": int(true), "estimate": int(est)})
            print(rows[-1], flush=True)
    return rows, data


def memory(layers):
    rows, data = [], []
    for kind in ("hexagonal", "rectangular"):
        for L in layers:
            proc = subprocess.run([sys.executable, "-c", PROBE, kind, str(L)], capture_output=True, text=True,
                                  check=True)
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            held = r["peak"] - r["before"]
            rows.append([kind, L, r["nnz_A"], r["estimate"], f"{held / 2 ** 20:.0f}", f"{held / r['nnz_A']:.0f}",
                         f"{held / r['estimate']:.0f}", f"{r['runtime_peak'] / 2 ** 20:.0f}"])
            data.append({"kind": kind, "L": L, **r})
            print(rows[-1], flush=True)
    return rows, data


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layers", type=int, nargs="+", default=[3, 5, 10, 20, 40])
    ap.add_argument("--memory-layers", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "model_size"))
    args = ap.parse_args()
    est_rows, est_data = estimates(args.layers)
    mem_rows, mem_data = memory(args.memory_layers)
    lines = ["# The model's size: estimates against the built polytope", "",
             "## Nonzeros of A (the memory check's estimate, `packing.size().nnz_A`)", "",
             *markdown_table(["packing", "L", "M", "nnz(A) built", "estimate", "estimate / built",
                              "built / (L^2 M)"], est_rows), "",
             "## Memory of one polytope built and sampled (peak RSS, a fresh process per case)", "",
             "`held`: peak RSS while building and taking 2 sweeps, less the resident size before; "
             "`runtime`: the peak before (interpreter, numpy, scipy, h5py, mpiforce, compiled kernels).", "",
             *markdown_table(["packing", "L", "nnz(A) built", "estimate", "held (MB)", "bytes / built nonzero",
                              "bytes / estimated nonzero", "runtime (MB)"], mem_rows)]
    print(write_table(args.out, lines, {"estimates": est_data, "memory": mem_data}))


if __name__ == "__main__":
    main()
