"""The hexagonal packing in bases without one shared closing variable per layer, side by side.

Usage: .venv/bin/python studies/hexagonal_basis.py [--layers 10] [--sweeps 40000] [--chains 4]
       [--bases closing pairs ring mixed] [--overload 10] [--seed 1] [--tag _x]

Periodic sides, one lateral sum per layer (the package's default).  A basis
is a set of directions in the contacts ``h`` of each layer that keep the
layer's sum; the script builds each from the package's own ``t`` (whatever
it is), through the map ``t -> h[i, j < M-1]`` (rows of ``D``), as ``t = B u``:
the same polytope in other coordinates (``A' = A B``, ``C' = C B``, ``b``
and ``w0`` unchanged, the same slacks, a constant Jacobian: the same uniform
measure).  Coordinate moves in ``u`` differ:

- ``closing`` (the package's basis up to 0.2.0): column ``(i, j)``,
  ``j = 0 .. M-2``, moves ``h[i, j]`` up and the layer's last contact
  ``h[i, M-1] = S_i - sum_{j < M-1} h[i, j]``, which closes the sum, down:
  every step of the layer moves the closing contact, so every chord is cut
  by its slack and by the cone of forces below it;
- ``pairs``: column ``(i, j)`` moves ``h[i, j]`` up and ``h[i, j+1]`` down
  (for ``j = M-2`` that is the closing one's move): a step changes two
  neighbouring contacts only and keeps the layer's sum; the coordinates
  ``u[i, j] = sum_{k <= j} h[i, k]`` are the cut sums of the layer.  From
  ``closing`` a triangular change (``A' = A T^-1``, ``T = B^-1``);
- ``ring``: the ``M`` neighbour pairs of the periodic layer, the ``pairs``
  and the one across the seam (``h[i, M-1]`` up, ``h[i, 0]`` down), a frame
  of ``M`` directions for ``M - 1`` dimensions: every contact is treated
  alike, none closes the sum.  A coordinate step along a fixed direction
  keeps the uniform measure whatever the others are; ``u`` wanders along
  ``B``'s null space (the sum of the ring's pairs), which moves no force.

The first basis listed is the reference of the check.  Each basis runs ``--chains`` chains (seed 1, interior start ``u0`` with ``B u0
= t0``, q = 0.95, no slow directions, systematic scan) one after another,
all bases in one process.  Reported: nonzeros of ``A'`` (the cost of a sweep
is about 2.2 ns per nonzero), CPU ms per sweep (process time of the recorded
sweeps; noisy on a loaded machine), tau of the slowest ``W`` (Sokal's window
on the pooled traces), the worst grain's ``var_W x tau`` per sweep and its
``var_W x tau x CPU ms per sweep`` (lower is better; efficiency is its
inverse), the same with the CPU replaced by the nonzeros (a quiet machine's
cost), and a check that every basis samples the package's ensemble: the
grains' mean ``W`` against the first basis', ``z = difference / combined
standard error`` (errors from each grain's tau), rms and largest ``|z|``.
Writes ``studies/results/speed_hexagonal_basis_L{L}.md``.
"""

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mpiforce import hexagonal_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.analysis.convergence import autocorrelation_times
from mpiforce.chains import ChainSettings
from mpiforce.harness import run_chains_timed


BASES = ("closing", "pairs", "ring", "mixed")


def h_free(P):
    """The map ``t -> h[i, j], j < M - 1`` of every layer, shape (d, d): the package's free ``h`` as rows of ``D``."""
    L, M, per = P.layers, P.width, len(P.packing.force_names)
    i, j = np.meshgrid(np.arange(L), np.arange(M - 1), indexing="ij")
    return sp.csc_array(P.D[((i * M + j) * per).ravel()])


def directions(P, name):
    """The basis' directions in the free ``h`` of every layer, shape (d, d'); the seam columns (``ring``) flagged.

    ``mixed``: the ``closing`` directions, then the ``pairs`` ones (flagged like the seam: ``u0`` puts ``t0``
    on the ``closing`` ones), a frame of ``2 d`` directions: one systematic sweep makes a step of each.
    """
    if name == "mixed":
        closing, _ = directions(P, "closing")
        pairs, _ = directions(P, "pairs")
        return sp.csc_array(sp.hstack([closing, pairs])), np.r_[np.zeros(closing.shape[1], bool),
                                                                 np.ones(pairs.shape[1], bool)]
    L, M = P.layers, P.width
    n = M - 1
    rows, cols, vals, seam = [], [], [], []
    for i in range(L):
        base = i * n
        for j in range(n):
            # closing: h[j] + 1 (h[M-1], closing the sum, - 1); pairs: h[j] + 1, h[j+1] - 1 (for j = M-2, h[M-1])
            rows.append(base + j), cols.append(len(seam)), vals.append(1.0)
            if name != "closing" and j + 1 < n:
                rows.append(base + j + 1), cols.append(len(seam)), vals.append(-1.0)
            seam.append(False)
        if name == "ring":  # the seam pair: h[M-1] + 1, h[0] - 1
            rows.append(base), cols.append(len(seam)), vals.append(-1.0)
            seam.append(True)
        elif name not in BASES:
            raise ValueError(name)
    return sp.csc_array((vals, (rows, cols)), shape=(L * n, len(seam))), np.array(seam)


def rebased(P, name, frame=None):
    """The same polytope in the coordinates ``u`` of ``t = B u``, and ``B``.

    ``frame``: ``(dirs, seam)`` in the free ``h`` (as :func:`directions` returns them) instead of ``name``'s.
    """
    assert P.packing.lateral_sum == "layer" and not P.packing.walls and not P.packing.flat
    H = h_free(P)
    dirs, seam = frame if frame is not None else directions(P, name)
    B = sp.csc_array(spla.spsolve(H, dirs.toarray()))  # t-directions: H B = the h-directions
    B.data[np.abs(B.data) < 1e-12] = 0.0
    B.eliminate_zeros()
    u0 = np.zeros(B.shape[1])
    u0[~seam] = spla.spsolve(sp.csc_array(B[:, ~seam]), P.t0)
    np.testing.assert_allclose(B @ u0, P.t0, rtol=1e-10, atol=1e-10)
    A = sp.csc_array(P.A @ B)
    A.data[np.abs(A.data) < 1e-13 * np.abs(A.data).max()] = 0.0
    A.eliminate_zeros()
    C = sp.csr_array(P.C @ B)
    C.data[np.abs(C.data) < 1e-13 * max(np.abs(C.data).max(), 1e-300)] = 0.0
    C.eliminate_zeros()
    return dataclasses.replace(P, A=A, C=C, D=sp.csr_array(P.D @ B), t0=u0, lifted=None), B


def packages_basis(P):
    """Which of :data:`BASES` the package's own ``t`` is (its ``h`` directions, compared), or ``"other"``."""
    H = h_free(P).toarray()
    for name in BASES[:2]:
        dirs, _ = directions(P, name)
        if np.allclose(H, dirs.toarray()):
            return name
    return "other"


def run(P, rows, sweeps, chains, seed=1, trace_draws=4096, overrelaxation=0.95, scan="systematic"):
    """Traces (chain, draw, grain), their thinning and CPU ms per recorded sweep of ``chains`` chains from ``t0``."""
    settings = ChainSettings("coordinate-hit-and-run", sweeps, sweeps // 10, seed, trace_draws=trace_draws,
                             start="interior", overrelaxation=overrelaxation, scan=scan)
    out, cpu = run_chains_timed(P, settings, rows, chains, recorded_only=True)
    assert max(c.max_violation for c in out) < 1e-9
    return np.array([c.trace.used().copy() for c in out]), out[-1].trace.thin, 1e3 * cpu / (chains * sweeps)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--overload", type=float, default=10.0)
    ap.add_argument("--sweeps", type=int, default=40000)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--bases", nargs="+", default=list(BASES), choices=BASES)
    ap.add_argument("--tag", default="", help="appended to the output's name (speed_hexagonal_basis_L{L}{tag}.md)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trace-draws", type=int, default=4096)
    args = ap.parse_args()
    L = args.layers
    P0 = hexagonal_packing(L, overload=args.overload)
    rows = np.arange(P0.width, P0.layers * P0.width)
    rows = rows[varies(P0, rows)]
    lines = [f"Command: `nice -n 10 .venv/bin/python studies/hexagonal_basis.py --layers {L} --overload "
             f"{args.overload:g} --sweeps {args.sweeps} --chains {args.chains} --bases {' '.join(args.bases)}"
             + (f" --seed {args.seed}" if args.seed != 1 else "")
             + (f" --trace-draws {args.trace_draws}" if args.trace_draws != 4096 else "") + (f" --tag {args.tag}" if args.tag else "") + "`", "",
             f"Hexagonal L = {L} (M = {P0.width}), F = {args.overload:g}, periodic sides, one lateral sum per layer "
             f"(d = {P0.dim}); {args.chains} chains x {args.sweeps} sweeps after {args.sweeps // 10} of burn-in per "
             f"basis (seed {args.seed}, interior start, q = 0.95, no slow directions, systematic scan), all in one process; "
             "CPU = process time of the recorded sweeps. tau: Sokal's window on the pooled traces (about 10-20% "
             "error at these lengths). Cost columns: lower is better (efficiency is the inverse). z: every grain's "
             f"mean W against the first basis's, in combined standard errors. The package's own basis: "
             f"{packages_basis(P0)}.", "",
             "| basis | d' | nnz(A') | CPU ms per sweep | tau slowest W (sweeps) | at (z, x) "
             "| worst var_W x tau | worst var_W x tau x CPU ms per sweep | at (z, x) | worst var_W x tau x nnz / 1e6 "
             f"| rms z, max abs z vs {args.bases[0]} |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    x = P0.x.ravel()
    ref = None
    for name in args.bases:
        P, B = rebased(P0, name)
        assert np.all(P.slack(P.t0) > 0)
        np.testing.assert_allclose(P.slack(P.t0), P0.slack(P0.t0), atol=1e-9)
        traces, thin, per_sweep = run(P, rows, args.sweeps, args.chains, args.seed, args.trace_draws)
        taus, _ = autocorrelation_times(traces, thin)
        flat = traces.reshape(-1, traces.shape[2])
        var = flat.var(axis=0)
        mean = flat.mean(axis=0)
        tau_eff = np.where(np.isfinite(taus), np.maximum(taus, thin), thin)  # below the thinning: its thinning
        err2 = var * tau_eff / (args.chains * args.sweeps)
        vt = var * taus
        cost = vt * per_sweep
        s, w = int(np.nanargmax(taus)), int(np.nanargmax(cost))
        where = (lambda k: f"{rows[k] // P0.width + 1}, {x[rows[k]]:+g}")
        if ref is None:
            ref = (mean, err2)
            check = "(reference)"
        else:
            with np.errstate(invalid="ignore", divide="ignore"):
                z = (mean - ref[0]) / np.sqrt(err2 + ref[1])
            z = z[np.isfinite(z)]
            check = f"{np.sqrt(np.mean(z ** 2)):.2f}, {np.max(np.abs(z)):.2f} of {z.size}"
        lines.append(f"| {name} | {B.shape[1]} | {P.A.nnz} | {per_sweep:.4f} | {taus[s]:.0f} | {where(s)} "
                     f"| {np.nanmax(vt):.3g} | {cost[w]:.3g} | {where(w)} | {np.nanmax(vt) * P.A.nnz / 1e6:.3g} "
                     f"| {check} |")
        print(lines[-1], flush=True)
    out = Path(__file__).parent / "results" / f"speed_hexagonal_basis_L{L}{args.tag}.md"
    out.write_text(f"# Bases of the hexagonal packing, L = {L}\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
