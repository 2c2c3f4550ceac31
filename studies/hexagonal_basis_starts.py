"""Does R-hat see the slow mode of a nearly empty loaded grain in each hexagonal basis, from each start?

Usage: .venv/bin/python studies/hexagonal_basis_starts.py [--overload -0.999] [--seeds 3 4 5]

The hard case of ``tests/test_hard_cases.py`` (hexagonal L = 4, periodic,
layer sums; 4 chains x 20,000 sweeps after 2,000 of burn-in, the package's
default sampler, every grain's ``W`` recorded): for ``packing.basis`` =
``closing`` and ``pairs``, from dispersed starts (the default) and from the
common start ``t0``, the largest R-hat, the worst mirror-symmetry z of ``G``
(``G(x) - G(-x)`` over its error; the ensemble is mirror symmetric) and
whether the test's check (R-hat <= 1.05, symmetry within 4 sigma, ...) passes.
Prints a Markdown table.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import test_hard_cases as th  # noqa: E402  (the test's own sampling and check)

from mpiforce import hexagonal_packing  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--overload", type=float, default=-0.999)
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    args = ap.parse_args()
    print("| basis | start | seed | largest R-hat | worst mirror z of G | the test's check |\n|---|---|---|---|---|---|")
    for basis in ("closing", "pairs"):
        P = hexagonal_packing(4, overload=args.overload, basis=basis)
        for start in ("dispersed", "interior"):
            for seed in args.seeds:
                out, s, G, G_err = th.sample(P, start=start, seed=seed)
                try:
                    th.check_common(P, out, s, G, G_err)
                    ok = "passes"
                except AssertionError:
                    ok = "fails"
                z = []
                for i in range(P.layers):
                    x = P.x[i]
                    for j in range(P.width):
                        k = int(np.argmin(np.abs(x + x[j]) % P.width))
                        err = np.hypot(G_err[i, j], G_err[i, k])
                        if err > 0 and k > j:
                            z.append((G[i, j] - G[i, k]) / err)
                print(f"| {basis} | {start} | {seed} | {np.nanmax(s.rhat):.3f} | {max(z, key=abs):+.1f} | {ok} |",
                      flush=True)


if __name__ == "__main__":
    main()
