"""A chain's CPU per sweep under the package at two commits, side by side, in alternating processes.

Usage: .venv/bin/python studies/bench_kernel_inlining.py --before REF [--rounds 6] [--seconds 2]

Written for one change: the kernels that the sweep driver calls
(:func:`~mpiforce.kernels.coordinate.coordinate_hit_and_run_split`, the
fixed-direction chords, the recorder, the random-direction moves) are
compiled with ``inline="always"``, so that numba inlines them into the
driver :func:`~mpiforce.kernels.run_sweeps` in its own IR.  Before, LLVM
inlined them, and the driver *as loaded from numba's cache* ran the
coordinate steps some 10% slower than the same source compiled afresh in
the process, or than the kernel called on its own.  Every process of a
user loads the cached driver, so that is the speed that counts.

The package at ``REF`` (extracted with ``git archive``) and the working tree
each run in their own processes, alternating ``--rounds`` times per scene,
after one process each that fills numba's cache: a default chain
(coordinate hit-and-run, the chains' default ``q`` and slow directions,
recording every non-constant ``W`` at z >= 2) after 2000 sweeps of burn-in,
timed over the same number of sweeps (about ``--seconds`` of CPU), and the bare coordinate kernel on the
same number of steps (a floor on the cost).  Reported: the median CPU ms per
sweep and the median over the rounds of the before/after ratio of
neighbouring processes.  The two are bit for bit the same chain (their
final points are compared).  Writes
``studies/results/bench_kernel_inlining.md``.  No test asserts on these times.
"""

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = {"rectangular L = 10": ("rectangular", 10), "rectangular L = 20": ("rectangular", 20),
          "hexagonal L = 10": ("hexagonal", 10), "hexagonal L = 20": ("hexagonal", 20)}


def worker(kind: str, L: int, sweeps: int) -> dict:
    """One measurement of ``sweeps`` recorded sweeps in this process, with whichever ``mpiforce`` is first on the path."""
    from mpiforce import hexagonal_packing, rectangular_packing
    from mpiforce.analysis.diagnostics import varies
    from mpiforce.chains import ChainRunner, ChainSettings
    from mpiforce.kernels.coordinate import coordinate_hit_and_run_split
    P = rectangular_packing(L, overload=3.0, mu=0.5) if kind == "rectangular" else hexagonal_packing(L, overload=10.0)
    rows = np.arange(P.width, P.layers * P.width)
    rows = rows[varies(P, rows)]
    runner = ChainRunner(P, ChainSettings("coordinate-hit-and-run", sweeps, 2000, 1, trace_draws=1024), 0, rows)
    runner.warm_up()
    chain = runner.new_chain(0)
    runner.advance(chain, until=2000)
    t0 = time.process_time()
    runner.advance(chain)
    per_sweep = (time.process_time() - t0) / sweeps
    s, state = runner.sampler, chain.state
    coords = np.tile(np.arange(P.dim, dtype=np.int64), sweeps)
    u = np.random.default_rng(0).random(len(coords))
    t, slack = state.t.copy(), state.slack.copy()  # (a copy: the chain's own point is compared below)
    t0 = time.process_time()
    coordinate_hit_and_run_split(t, slack, s.indptr, s.split, s.c_indices, s.c_data, s.neg_inv, coords, u,
                                 s.overrelaxation)
    bare = (time.process_time() - t0) / sweeps
    return dict(per_sweep=per_sweep, bare=bare, t=chain.state.t.tolist())


def run_worker(path: Path, kind: str, L: int, sweeps: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(path)}
    out = subprocess.run([sys.executable, __file__, "--worker", kind, str(L), str(sweeps)], env=env,
                         capture_output=True, text=True, check=True, cwd=path)
    return json.loads(out.stdout.strip().splitlines()[-1])


def extract(ref: str, into: Path) -> Path:
    blob = subprocess.run(["git", "archive", ref, "mpiforce"], cwd=ROOT, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(into, filter="data")
    return into


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", help="git ref of the package before the change")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        kind, L, sweeps = args.worker
        print(json.dumps(worker(kind, int(L), int(sweeps))))
        return
    if not args.before:
        ap.error("--before REF is needed")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"before": extract(args.before, Path(tmp)), "after": ROOT}
        for label in args.scenes:
            kind, L = SCENES[label]
            for path in paths.values():  # fill numba's cache: every measured process loads the cached kernels
                first = run_worker(path, kind, L, 200)
            sweeps = max(200, int(args.seconds / first["per_sweep"]))
            got = {name: [] for name in paths}
            for _ in range(args.rounds):
                for name, path in paths.items():
                    got[name].append(run_worker(path, kind, L, sweeps))
            ms = {n: 1e3 * np.median([g["per_sweep"] for g in v]) for n, v in got.items()}
            bare = 1e3 * np.median([g["bare"] for v in got.values() for g in v])
            ratio = np.median([b["per_sweep"] / a["per_sweep"] for b, a in zip(got["before"], got["after"])])
            same = all(b["t"] == a["t"] for b, a in zip(got["before"], got["after"]))
            rows.append([label, f"{ms['before']:.4f}", f"{ms['after']:.4f}", f"{ratio:.3f}", f"{bare:.4f}",
                         f"{ms['before'] / bare:.2f}", f"{ms['after'] / bare:.2f}", "yes" if same else "NO"])
            print(rows[-1], flush=True)
    from mpiforce.harness import markdown_table, write_table
    lines = ["# Kernels inlined into the sweep driver (numba inline='always'): a chain's CPU per sweep", "",
             f"The package at {args.before} ('before') and the working tree ('after'), each in its own processes, "
             f"alternating {args.rounds} times per scene after one process each that fills numba's cache. A default "
             "chain (coordinate hit-and-run, the chains' default q and slow directions, every non-constant W at "
             f"z >= 2 recorded) after 2000 sweeps of burn-in, about {args.seconds} CPU s per process; 'bare': the "
             "coordinate kernel alone on the same number of steps (no chords, no recording, no blocks: a floor). "
             "CPU ms per sweep: medians; 'before / after': the median over the rounds of neighbouring processes' "
             "ratio (above 1: the change is faster). 'bit for bit': every process's chain ended at the same point.", "",
             *markdown_table(["scene", "before", "after", "before / after", "bare kernel", "before / bare",
                              "after / bare", "bit for bit"], rows)]
    write_table(ROOT / "studies" / "results" / "bench_kernel_inlining", lines)


if __name__ == "__main__":
    main()
