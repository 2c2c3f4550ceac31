"""Other free variables for the rectangular packing: triangular reparametrisations, side by side.

Usage: .venv/bin/python studies/free_variables.py [--layers 10] [--sweeps 40000] [--chains 4]
       [--choices Ta Tb Na Nb Ta-Tb]

The package's free variable of grain g is its ``Ta``.  Any other of its
forces that depends on its own ``Ta`` (``Tb = -tau_up - Ta``, ``Na``,
``Nb``, ``(Ta - Tb)/2 = Ta + tau_up/2``; not ``(Ta + Tb)/2 = -tau_up/2``,
which does not) is an affine function ``t'_g = T_g t + c_g`` of ``Ta_g`` and
of the grains above, so ``t' = T t + c`` with ``T`` (the matching rows of
``D``) triangular and invertible: the same polytope in other coordinates,
``A' = A T^-1``, ``b' = b - A T^-1 c``, the same uniform measure (constant
Jacobian) and the same slacks, so ``W`` is read from the slacks as before.
Coordinate moves in ``t'`` differ: a step changes one grain's chosen force,
and the grains below follow through ``T^-1``.

Each choice runs ``--chains`` chains (seed 1, interior start, q = 0.95, no
slow directions) one after another, all choices in one process.  Reported:
nonzeros of ``A'`` (the cost of a step), CPU ms per sweep, tau of the
slowest W (Sokal), and the worst grain's ``var_W x tau x CPU ms per sweep``
(lower is better).  Writes ``studies/results/speed_free_variables_L{L}.md``.
"""

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mpiforce import rectangular_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.analysis.convergence import autocorrelation_times
from mpiforce.chains import ChainSettings
from mpiforce.harness import run_chains_timed

FORCES = {"Na": [(0, 1.0)], "Ta": [(1, 1.0)], "Nb": [(2, 1.0)], "Tb": [(3, 1.0)], "Ta-Tb": [(1, 0.5), (3, -0.5)]}


def reparametrised(P, choice):
    d = P.dim
    rows = np.arange(d)  # grain g's forces are rows 4 g .. 4 g + 3 of D (Na, Ta, Nb, Tb)
    T = sp.csr_array((d, d))
    c = np.zeros(d)
    for q, w in FORCES[choice]:
        T = T + w * P.D[4 * rows + q]
        c = c + w * P.d0[4 * rows + q]
    T = sp.csc_array(T)
    Tinv = sp.csc_array(spla.inv(T))
    Tinv.data[np.abs(Tinv.data) < 1e-14 * np.abs(Tinv.data).max()] = 0.0
    Tinv.eliminate_zeros()
    A = sp.csc_array(P.A @ Tinv)
    A.data[np.abs(A.data) < 1e-13 * np.abs(A.data).max()] = 0.0
    A.eliminate_zeros()
    shift = Tinv @ c
    C = sp.csr_array(P.C @ Tinv)
    return dataclasses.replace(P, A=A, b=P.b - P.A @ shift, C=C, w0=P.w0 - P.C @ shift, t0=T @ P.t0 + c, lifted=None)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--sweeps", type=int, default=40000)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--choices", nargs="+", default=["Ta", "Tb", "Na", "Nb", "Ta-Tb"])
    args = ap.parse_args()
    L = args.layers
    P0 = rectangular_packing(L, overload=3.0, mu=0.5, free_variable="Ta")  # the choices are built from Ta's system
    rows = np.arange(P0.width, P0.layers * P0.width)
    rows = rows[varies(P0, rows)]
    lines = [f"Command: `nice -n 10 .venv/bin/python studies/free_variables.py --layers {L} --sweeps {args.sweeps} "
             f"--chains {args.chains} --choices {' '.join(args.choices)}`", "",
             f"Rectangular L = {L}, F = 3, mu = 0.5; {args.chains} chains x {args.sweeps} sweeps after "
             f"{args.sweeps // 10} of burn-in per choice (seed 1, interior start, q = 0.95, no slow directions), "
             "all in one process; CPU = process time of the recorded sweeps. tau: Sokal's window on the pooled "
             "traces (about 10-20% error at these lengths).", "",
             "| free variable | nnz(A') | CPU ms per sweep | tau slowest W (sweeps) | slowest at (z) "
             "| worst var_W x tau x CPU ms per sweep | at (z) |", "|---|---|---|---|---|---|---|"]
    for choice in args.choices:
        P = P0 if choice == "Ta" else reparametrised(P0, choice)
        assert np.all(P.slack(P.t0) > 0)
        np.testing.assert_allclose(P.slack(P.t0), P0.slack(P0.t0), atol=1e-9)
        settings = ChainSettings("coordinate-hit-and-run", args.sweeps, args.sweeps // 10, 1, trace_draws=4096,
                                 start="interior")
        chains, cpu = run_chains_timed(P, settings, rows, args.chains, recorded_only=True)
        assert max(c.max_violation for c in chains) < 1e-9
        traces, thin = np.array([c.trace.used().copy() for c in chains]), chains[-1].trace.thin
        taus, _ = autocorrelation_times(traces, thin)
        per_sweep = 1e3 * cpu / (args.chains * args.sweeps)
        var = traces.reshape(-1, traces.shape[2]).var(axis=0)
        cost = var * taus * per_sweep
        s, w = int(np.nanargmax(taus)), int(np.nanargmax(cost))
        lines.append(f"| {choice} | {P.A.nnz} | {per_sweep:.4f} | {taus[s]:.0f} | {rows[s] // P0.width + 1} "
                     f"| {cost[w]:.3g} | {rows[w] // P0.width + 1} |")
        print(lines[-1], flush=True)
    out = Path(__file__).parent / "results" / f"speed_free_variables_L{L}.md"
    out.write_text(f"# Free variables of the rectangular packing, L = {L}\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
