"""A measured dead end: waves along a rectangular layer as extra moves, beside the package's default.

Usage: .venv/bin/python studies/rectangular_layer_modes.py [--layers 10] [--sweeps 20000] [--burn-in 2000]
       [--modes 0 1 2 4] [--seed 2006]

The hexagonal default chords every layer's longest waves of its contacts
(``sampler.layer_modes``, :func:`mpiforce.model.hexagonal_periodic.mode_moves`).
This asks whether the same pays in the rectangular packing (F = 3, mu = 0.5,
the default free variable and its 8 slow directions): mode ``m`` of layer
``i`` adds ``cos`` or ``sin(2 pi m j / M)`` to every grain's free variable of
that layer.  The package has no such move for this packing; the study gives
the packing one in this process only (``_waves``) and runs the package's
own chains, 4 per variant, interleaved chain by chain, from the dispersed
starts.  Reported as in ``studies/hexagonal_wheels.py``; writes
``studies/results/speed_rectangular_layer_modes_L{L}.md``.
"""

import argparse
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mpiforce import rectangular_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainSettings
from mpiforce.harness import run_interleaved, slowest_w
from mpiforce.model.rectangular import RectangularPacking


def _waves(self, wheels: int, modes: int) -> sp.csc_array:
    """Every layer's ``modes`` longest waves of the free variables, shape (d, 2 L K)."""
    L, M = self.layers, self.width
    K = min(modes, (M - 1) // 2)
    phase = 2 * np.pi * np.outer(np.arange(1, K + 1), np.arange(M)) / M
    waves = np.concatenate([np.cos(phase), np.sin(phase)])
    V = np.zeros((L, 2 * K, L, M))
    V[np.arange(L), :, np.arange(L), :] = waves
    return sp.csc_array(V.reshape(L * 2 * K, L * M).T)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--sweeps", type=int, default=20000)
    ap.add_argument("--burn-in", type=int, default=2000)
    ap.add_argument("--modes", type=int, nargs="+", default=[0, 1, 2, 4])
    ap.add_argument("--seed", type=int, default=2006)
    args = ap.parse_args()
    RectangularPacking.sparse_moves = _waves  # this process only: the package has no such move here
    L, sweeps = args.layers, args.sweeps
    P = rectangular_packing(L, overload=3.0, mu=0.5)
    rows = np.arange(P.width, L * P.width)
    rows = rows[varies(P, rows)]
    chains, cpu = run_interleaved([(P, ChainSettings("coordinate-hit-and-run", sweeps, args.burn_in, args.seed,
                                                     trace_draws=4096, slow_directions=8, layer_modes=K))
                                   for K in args.modes], rows)
    lines = [f"Command: `.venv/bin/python studies/rectangular_layer_modes.py --layers {L} --sweeps {sweeps} "
             f"--burn-in {args.burn_in} --modes {' '.join(map(str, args.modes))} --seed {args.seed}`", "",
             f"Rectangular L = {L}, F = 3, mu = 0.5, the default free variable and 8 slow directions; 4 chains x "
             f"{sweeps} sweeps after {args.burn_in} per variant from dispersed starts, interleaved chain by chain "
             f"in one process. tau: Sokal's window on the pooled traces (about 10-20% error). Measured "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", "",
             "| layer modes | CPU ms per sweep | tau slowest W (sweeps) | worst var_W x tau x CPU ms per sweep "
             "| worst R-hat | smallest bulk ESS |", "|---|---|---|---|---|---|"]
    for v, K in enumerate(args.modes):
        r = slowest_w(chains[v], cpu[v], sweeps)
        lines.append(f"| {K} | {r['ms']:.4f} | {r['tau']:.0f} | {r['var_tau'] * r['ms']:.3g} | {r['rhat']:.3f} "
                     f"| {r['ess']:.0f} |")
        print(lines[-1], flush=True)
    out = Path(__file__).parent / "results" / f"speed_rectangular_layer_modes_L{L}.md"
    out.write_text(f"# Layer waves as moves in the rectangular packing, L = {L} (a dead end)\n\n"
                   + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
