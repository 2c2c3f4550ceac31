"""The worst rank R-hat over many observables of perfectly mixed chains: the criterion's noise floor.

Usage: .venv/bin/python studies/rhat_noise_floor.py [--chains 4] [--replicas 3]

The runs call a scene converged when the *worst* R-hat over every grain is at
most 1.01.  R-hat is estimated from the chains' thinned traces (rank-normalised
split R-hat, Vehtari et al. 2021, as :func:`mpiforce.analysis.convergence.rank_diagnostics`
computes it: ``mpiforce.analysis.rankstats.rhat_rank``), so even chains of independent draws from the target give values
above 1, and the worst of thousands of them lies well above the median.  Here
``--chains`` chains of ``n`` independent standard normal draws each (an
effective sample size of ``n`` per chain) for ``n_obs`` independent
observables; reported: the worst R-hat, the mean over ``--replicas`` repeats
(and their spread).  A run whose worst R-hat sits at this floor is not shown
unconverged by it; only a longer trace (more effective draws per chain)
lowers the floor.  Writes ``studies/results/rhat_noise_floor.md``.
"""

import argparse
from pathlib import Path

import numpy as np

from mpiforce.analysis import rankstats
from mpiforce.harness import markdown_table, write_table

DRAWS = (128, 292, 512, 1024, 2048)
OBSERVABLES = (100, 1000, 2500)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--replicas", type=int, default=2)
    args = ap.parse_args()
    rng = np.random.default_rng(2006)
    rows = []
    for n in DRAWS:
        row = [str(n)]
        for n_obs in OBSERVABLES:
            worst = [max(rankstats.rhat_rank(x[:, :, k]) for k in range(n_obs))
                     for x in (rng.standard_normal((args.chains, n, n_obs)) for _ in range(args.replicas))]
            row.append(f"{np.mean(worst):.4f} ({min(worst):.4f}-{max(worst):.4f})")
        rows.append(row)
        print(row, flush=True)
    lines = ["# The worst rank R-hat of perfectly mixed chains: the noise floor of 'R-hat <= 1.01 for every grain'", "",
             f"{args.chains} chains of n independent standard normal draws (effective sample size n per chain) for "
             "each of n_obs independent observables; the worst rank-normalised split R-hat over the observables "
             f"(mpiforce.analysis.rankstats.rhat_rank, arviz's rhat), mean (range) over {args.replicas} repeats.", "",
             *markdown_table(["draws per chain (ESS per chain)"] + [f"n_obs = {k}" for k in OBSERVABLES], rows)]
    write_table(Path(__file__).parent / "results" / "rhat_noise_floor", lines)


if __name__ == "__main__":
    main()
