"""Implied timescales of the tICA directions a chain's pilot gives, against the pilot's length.

Usage: .venv/bin/python studies/pilot_timescales.py [--burn-in 2000 8000 20000 80000]

Rectangular L = 10, F = 3, mu = 0.5, q = 0.95 (the package default), one chain (seed 1000, chain 0, dispersed
start) run to the end of each burn-in; its pilot (the second half of burn-in) and the package's lag
(``burn_in // 400`` sweeps) give the 8 largest generalized eigenvalues ``lambda`` of the symmetrised lagged
covariance against C(0), as :func:`mpiforce.chains.directions.slow_directions` computes them, and each
direction's implied timescale ``-lag / ln(lambda)`` in sweeps (infinite where ``lambda >= 1``).
Prints one line per burn-in (quoted in studies/results/speed_slow_directions.md).
"""

import argparse

import numpy as np
import scipy.linalg as sla

from mpiforce import rectangular_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainRunner, ChainSettings


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--burn-in", type=int, nargs="+", default=[2000, 8000, 20000, 80000])
    args = ap.parse_args()
    P = rectangular_packing(10, overload=3.0, mu=0.5)
    rows = np.arange(P.width, P.layers * P.width)
    rows = rows[varies(P, rows)]
    for burn in args.burn_in:
        runner = ChainRunner(P, ChainSettings("coordinate-hit-and-run", 1, burn, 1000, slow_directions=8), 0, rows)
        chain = runner.new_chain(0)
        runner.advance(chain, until=burn - 1)
        pilot, thin = chain.pilot.used(), chain.pilot.thin
        n, d = pilot.shape
        lag = max(1, round((burn // 400) / thin))
        X = pilot - pilot.mean(axis=0)
        C0 = X.T @ X / n
        Cl = X[:-lag].T @ X[lag:] / (n - lag)
        Cl = (Cl + Cl.T) / 2
        lam = sla.eigh(Cl, C0 + 1e-10 * np.trace(C0) / d * np.eye(d), subset_by_index=[d - 8, d - 1],
                       eigvals_only=True)[::-1]
        its = np.where((lam > 0) & (lam < 1), -lag * thin / np.log(np.clip(lam, 1e-300, 1 - 1e-16)), np.inf)
        print(f"burn-in {burn}: pilot {n * thin} sweeps (thin {thin}), lag {lag * thin}; eigenvalues "
              f"{np.round(lam, 3).tolist()}; implied timescales {np.round(its).tolist()}; "
              f"pilot / timescale {np.round(n * thin / its, 1).tolist()}")


if __name__ == "__main__":
    main()
