"""Do a basis' chains agree with each other on a hard case?  Mirror symmetry and the spread between chains.

Usage: .venv/bin/python studies/hexagonal_basis_hard.py [--layers 4] [--overload -0.999] [--sweeps 200000]
       [--bases closing pairs mixed] [--seed 3] [--overrelaxation 0.95] [--scan systematic]

For each basis of :mod:`hexagonal_basis` (the same polytope in other
coordinates) or variant of :mod:`hexagonal_top` (a basis with extra moves), 4 chains from ``t0`` (interior start, q = ``--overrelaxation``, ``--scan``, no slow
directions, burn-in a tenth of ``--sweeps``), every grain's ``W`` recorded.
Printed per basis: the rms and worst mirror-symmetry z of the mean ``W``
(``W(x) - W(-x)`` over its batch-means error; the ensemble is mirror
symmetric), the largest ratio over the grains of the spread between the 4
chains' means (its standard error) to the batch-means error of the pooled
mean (about 1 for chains that sample the same distribution; far above 1 for
chains that sit in different places), and the mean ``W`` of the two grains
below the loaded one.
"""

import argparse

import numpy as np

import hexagonal_basis as hb
import hexagonal_top as ht
from mpiforce import hexagonal_packing
from mpiforce.analysis.diagnostics import varies


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=4)
    ap.add_argument("--overload", type=float, default=-0.999)
    ap.add_argument("--sweeps", type=int, default=200000)
    ap.add_argument("--bases", nargs="+", default=["closing", "pairs", "mixed"],
                    help="bases of hexagonal_basis, or variants of hexagonal_top (pairs+wheels, closing+top3x1, ...)")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--overrelaxation", type=float, default=0.95)
    ap.add_argument("--scan", default="systematic", choices=["systematic", "random"])
    args = ap.parse_args()
    P0 = hexagonal_packing(args.layers, overload=args.overload)
    M = P0.width
    rows = np.arange(P0.layers * M)
    rows = rows[varies(P0, rows)]
    x = P0.x.ravel()
    j0 = (M - 1) // 2
    below = [list(rows).index(M + j0 - 1), list(rows).index(M + j0)]
    print("| basis | CPU ms per sweep | mirror z: rms, worst (at z, x) | largest between-chain / batch error "
          "| mean W below the loaded grain (x = -0.5, +0.5) |\n|---|---|---|---|---|")
    for name in args.bases:
        P, _ = hb.rebased(P0, name) if name in hb.BASES else ht.variant(P0, name)[:2]
        traces, _, per = hb.run(P, rows, args.sweeps, 4, args.seed, 32768, args.overrelaxation, args.scan)
        nch, n, g = traces.shape
        batches = traces[:, : n - n % 32].reshape(nch, 32, -1, g).mean(axis=2)
        chain_means = traces.mean(axis=1)
        mean = chain_means.mean(axis=0)
        err = np.sqrt((batches.var(axis=1, ddof=1) / 32).sum(axis=0)) / nch
        between = chain_means.std(axis=0, ddof=1) / np.sqrt(nch)
        zs = []
        for k, r in enumerate(rows):
            i = r // M
            partner = np.flatnonzero(rows == i * M + int(np.argmin(np.abs(x[i * M:(i + 1) * M] + x[r]))))
            if len(partner) and partner[0] > k:
                zs.append(((mean[k] - mean[partner[0]]) / np.hypot(err[k], err[partner[0]]), i + 1, x[r]))
        z = np.array([v[0] for v in zs])
        worst = max(zs, key=lambda v: abs(v[0]))
        print(f"| {name} | {per:.4f} | {np.sqrt(np.mean(z ** 2)):.2f}, {worst[0]:+.1f} ({worst[1]}, {worst[2]:+g}) "
              f"| {np.max(between / np.maximum(err, 1e-300)):.1f} | {mean[below[0]]:.4f}, {mean[below[1]]:.4f} |",
              flush=True)


if __name__ == "__main__":
    main()
