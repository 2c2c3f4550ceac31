"""Rao-Blackwellised and every-step means of W, against the end-of-sweep mean (a dead end).

Usage: .venv/bin/python studies/rao_blackwell.py [--layers 10] [--sweeps 100000] [--chains 4]

The chains record ``W`` once per sweep, at the sweep's end.  Two estimators
of the same mean use more of what a sweep computes, at almost no cost:

- ``every step``: the mean of ``W`` over the states before each of the
  sweep's ``d`` steps (a coordinate's value is its old one up to its step,
  its new one after: a weighted mean of the two per coordinate);
- ``Rao-Blackwellised`` (Gelfand and Smith 1990; Casella and Robert 1996):
  in each of those states, the moved coordinate replaced by its conditional
  mean given the others, the chord's midpoint (the measure on the chord is
  uniform).  Each term has the ensemble mean at stationarity, whatever
  the move (a reflection or a uniform point).

Their asymptotic variances (batch means, 50 batches per chain, per sweep)
are compared with the end-of-sweep one's, grain by grain, on the same
chains: rectangular, F = 3, mu = 0.5, the chains' default ``q``, a
systematic scan, no slow directions.  Writes
``studies/results/rao_blackwell_rectangular_L{L}.md``.
"""

import argparse
from pathlib import Path

import numpy as np
from numba import njit

from mpiforce import rectangular_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainSettings, make_sampler
from mpiforce.harness import markdown_table, write_table
from mpiforce.kernels.linalg import chord_step


@njit(nogil=True)
def sweeps_with_means(t, slack, indptr, split, indices, data, neg_inv, uniforms, q, end, every, rb):
    """Systematic-scan sweeps (the package's moves); per sweep, row ``s`` of each output gets that estimator's ``t``."""
    d, u = t.shape[0], 0
    for sw in range(end.shape[0]):
        for k in range(d):
            lo, hi = -np.inf, np.inf
            for p in range(indptr[k], split[k]):
                lo = max(lo, slack[indices[p]] * neg_inv[p])
            for p in range(split[k], indptr[k + 1]):
                hi = min(hi, slack[indices[p]] * neg_inv[p])
            old = t[k]
            if hi > lo:
                lam = chord_step(lo, hi, uniforms[u], q)
                t[k] += lam
                for p in range(indptr[k], indptr[k + 1]):
                    slack[indices[p]] += lam * data[p]
            u += 1
            new, mid = t[k], old + 0.5 * (lo + hi)
            every[sw, k] = ((k + 1) * old + (d - 1 - k) * new) / d  # old in states 0..k, new in k+1..d-1
            rb[sw, k] = (k * old + (d - 1 - k) * new + mid) / d     # state k's t_k replaced by the midpoint
            end[sw, k] = new


def asymptotic_variance(X, batches=50):
    n = X.shape[0] // batches * batches
    return X[:n].reshape(batches, -1, X.shape[1]).mean(axis=1).var(axis=0, ddof=1) * (n // batches)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--sweeps", type=int, default=100000)
    ap.add_argument("--chains", type=int, default=4)
    args = ap.parse_args()
    P = rectangular_packing(args.layers, overload=3.0, mu=0.5)
    rows = np.arange(P.width, P.layers * P.width)
    rows = rows[varies(P, rows)]
    C, w0 = P.C.tocsr()[rows], P.w0[rows]
    s = make_sampler("coordinate-hit-and-run", P)
    q = ChainSettings("coordinate-hit-and-run", 1, 0, 0).options["overrelaxation"]
    block, names = 5000, ("end of sweep", "every step", "Rao-Blackwellised")
    rng = np.random.default_rng(2006)
    var = {n: [] for n in names}
    for _ in range(args.chains):
        t, slack = P.t0.copy(), P.slack(P.t0)
        out = [np.zeros((block, P.dim)) for _ in names]
        series = {n: [] for n in names}
        for b in range(1 + args.sweeps // block):  # the first block is burn-in
            sweeps_with_means(t, slack, s.indptr, s.split, s.c_indices, s.c_data, s.neg_inv,
                              rng.random(block * P.dim), q, *out)
            if b:
                for n, X in zip(names, out):
                    series[n].append((C @ X.T).T + w0)
        for n in names:
            var[n].append(asymptotic_variance(np.concatenate(series[n])))
    V = {n: np.mean(v, axis=0) for n, v in var.items()}
    base = V["end of sweep"]
    table = [[n, f"{V[n].max():.4g}", f"{base.max() / V[n].max():.3f}", f"{np.median(base / V[n]):.3f}",
              f"{np.percentile(base / V[n], 90):.3f}"] for n in names]
    lines = [f"# Rao-Blackwellised and every-step means of W, rectangular L = {args.layers} (a dead end)", "",
             f"{args.chains} chains x {args.sweeps} sweeps (after {block} of burn-in), F = 3, mu = 0.5, q = {q}, "
             f"systematic scan, no slow directions; {len(rows)} non-constant W at z >= 2. Asymptotic variance "
             "per sweep by batch means (50 batches per chain, averaged over the chains); 'gain': the end-of-sweep "
             "variance over the estimator's (above 1 = better), worst grain, median and 90th percentile over the "
             "grains. Every estimator costs the same sweeps (the extra work is O(1) per step).", "",
             *markdown_table(["estimator", "worst asymptotic variance", "gain (worst)", "gain (median)",
                              "gain (90th pct)"], table)]
    write_table(Path(__file__).parent / "results" / f"rao_blackwell_rectangular_L{args.layers}", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
