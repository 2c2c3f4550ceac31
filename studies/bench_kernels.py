"""Steps per second of each kernel, and the sparsity of A, at several sizes.

Usage: .venv/bin/python studies/bench_kernels.py [--layers 10 20 40] [--seconds 2]

Every kernel runs on the same machine in the same process, from the
interior point after a short warm-up, for about ``--seconds`` each.  The
output is a markdown table (stdout and studies/results/bench_kernels.md)
and the same numbers as JSON.  No test asserts on these times.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.chains import make_sampler
from mpiforce.harness import write_table
from mpiforce.kernels import ball_walk, coordinate_hit_and_run, coordinate_hit_and_run_split, hit_and_run


def split_geometry(P):
    """The column-split ``A`` the chains' coordinate moves use."""
    sampler = make_sampler("coordinate-hit-and-run", P)
    return sampler.move(sampler.init(P.t0, np.random.default_rng(0)))


def rate(fn, seconds):
    """Calls ``fn() -> steps`` until ``seconds`` pass; returns steps per second."""
    fn()  # compile / warm caches
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        steps += fn()
    return steps / (time.perf_counter() - start)


def bench(P, seconds, rng):
    A = P.A
    parts = (A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data.astype(float))
    d, m = P.dim, P.n_constraints
    t = P.t0.copy()
    slack = P.slack(t)
    out = {}
    n_coord = 50 * d
    coords = rng.integers(0, d, n_coord)
    u = rng.random(n_coord)

    def coord():
        coordinate_hit_and_run(t, slack, *parts, coords, u)
        return n_coord
    out["coordinate-hit-and-run (plain)"] = rate(coord, seconds)
    g = split_geometry(P)

    def coord_split():
        coordinate_hit_and_run_split(t, slack, g.indptr, g.split, g.indices, g.data, g.neg_inv, coords, u)
        return n_coord
    out["coordinate-hit-and-run"] = rate(coord_split, seconds)
    n_dir = max(4, min(400, 2_000_000 // max(A.nnz, 1)))
    directions = rng.standard_normal((n_dir, d))
    u2 = rng.random(n_dir)
    work = np.zeros(m)

    def har():
        hit_and_run(t, slack, *parts, directions, u2, work)
        return n_dir
    out["hit-and-run"] = rate(har, seconds)
    delta = 0.01 * float(np.min(slack)) / np.sqrt(d)

    def bw():
        ball_walk(t, slack, *parts, directions, u2, delta, work)
        return n_dir
    out["ball-walk"] = rate(bw, seconds)
    return out


def cost_by_layer(P, seconds, rng):
    """ns per coordinate step for the columns of each layer, against their mean nonzeros."""
    g = split_geometry(P)
    t = P.t0.copy()
    slack = P.slack(t)
    per_layer = P.dim // P.layers
    out = []
    for i in range(0, P.layers, max(1, P.layers // 8)):
        cols = np.arange(i * per_layer, (i + 1) * per_layer)
        coords = rng.choice(cols, 20000)
        u = rng.random(20000)

        def fn():
            coordinate_hit_and_run_split(t, slack, g.indptr, g.split, g.indices, g.data, g.neg_inv, coords, u)
            return len(coords)
        r = rate(fn, seconds / 4)
        out.append((i, float(np.diff(P.A.indptr)[cols].mean()), 1e9 / r))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows, records = [], []
    for L in args.layers:
        for name, P in (("hexagonal F=10", hexagonal_packing(L, overload=10.0)),
                        ("rectangular F=3 mu=0.5", rectangular_packing(L, overload=3.0, mu=0.5))):
            r = bench(P, args.seconds, rng)
            nnz = np.diff(P.A.indptr).mean()
            rec = dict(packing=name, L=L, d=P.dim, m=P.n_constraints, nnz_per_column=nnz, steps_per_second=r)
            records.append(rec)
            rows.append(f"| {name} | {L} | {P.dim} | {P.n_constraints} | {nnz:.1f} | "
                        + " | ".join(f"{r[k]:.3g}" for k in ("coordinate-hit-and-run (plain)", "coordinate-hit-and-run",
                                                              "hit-and-run", "ball-walk"))
                        + f" | {1e9 / r['coordinate-hit-and-run'] / nnz:.2f} |")
    head = ("| packing | L | d | m | nnz/col | CHRR steps/s (plain kernel) | CHRR steps/s (split kernel, used) "
            "| HAR steps/s | ball-walk steps/s | CHRR ns per nonzero |\n|---|---|---|---|---|---|---|---|---|---|")
    table = head + "\n" + "\n".join(rows)
    Ls = np.array([r["L"] for r in records if r["packing"].startswith("hex")], float)
    sps = np.array([r["steps_per_second"]["coordinate-hit-and-run"] for r in records if r["packing"].startswith("hex")])
    if len(Ls) > 1:
        table += f"\n\nHexagonal CHRR steps/s ~ L^{np.polyfit(np.log(Ls), np.log(sps), 1)[0]:.2f} (fit over L = {Ls.astype(int).tolist()})"
    Lr = np.array([r["L"] for r in records if r["packing"].startswith("rect")], float)
    spr = np.array([r["steps_per_second"]["coordinate-hit-and-run"] for r in records if r["packing"].startswith("rect")])
    if len(Lr) > 1:
        table += f"; rectangular ~ L^{np.polyfit(np.log(Lr), np.log(spr), 1)[0]:.2f}"
    P = rectangular_packing(max(args.layers), overload=3.0, mu=0.5)
    layer_rows = cost_by_layer(P, args.seconds, rng)
    slope, icpt = np.polyfit([r[1] for r in layer_rows], [r[2] for r in layer_rows], 1)
    table += (f"\n\nCost by layer, rectangular L = {P.layers} (m = {P.n_constraints}): a step's time against its "
              f"column's nonzeros, {slope:.2f} ns per nonzero + {icpt:.0f} ns\n\n| layer | mean nonzeros | ns per step |\n|---|---|---|\n"
              + "\n".join(f"| {i} | {n:.0f} | {ns:.0f} |" for i, n, ns in layer_rows))
    print(table)
    write_table(Path(__file__).parent / "results" / "bench_kernels", [table], records)


if __name__ == "__main__":
    main()
