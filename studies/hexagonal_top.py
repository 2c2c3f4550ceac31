"""Moves for the top of the hexagonal packing: a scan that visits the top layers more often, side by side.

Usage: .venv/bin/python studies/hexagonal_top.py [--layers 10] [--sweeps 40000] [--chains 4]
       [--variants closing pairs pairs+top3x1 ...] [--overload 10] [--seed 1] [--tag _x]

The slowest ``W`` of the hexagonal packing (periodic sides, one lateral sum
per layer, F = 10) sits at depth z = 3, under the overload: its load is
passed down by the contacts of the top two layers.  A variant is a basis of
:mod:`hexagonal_basis` (``closing``: the package's default; ``pairs``: the
neighbour pairs, or cut sums), optionally followed by a weighted scan:

- ``BASE+topKxR``: one systematic sweep visits every coordinate once, then
  the coordinates of the top ``K`` layers ``R`` more times (in the same
  order).  Every step is a hit-and-run chord (overrelaxed with probability
  q) along a fixed direction, so every step, and any fixed sequence of
  them, leaves the uniform measure invariant.  Built as a frame whose extra
  columns repeat the top layers' directions (``A' = A B`` with repeated
  columns): the kernel's systematic scan then makes exactly those steps, at
  exactly their cost (the nonzeros of the repeated columns);
- ``BASE+wheels`` (``BASE+wheelsK``): one systematic sweep makes a step
  along every basis direction, then along every wheel move (of the corners
  in the top ``K`` layers): the self-stress of one loop of the contact
  network, which changes six contacts of three consecutive layers and no
  force outside them (18 forces; :func:`wheels`), so its chord is cut by 18
  rows only, not by a cone down the packing (a local self-stress, or
  "wheel", move);
- ``BASE+slowK``: the package's slow directions (``K`` tICA directions
  learned in burn-in, one chord along each after every recorded sweep) in
  that basis.

All variants run in one process, interleaved chain by chain (chain 0 of
every variant, then chain 1, ...), each chain from ``t0`` (q = 0.95, burn-in a
tenth of ``--sweeps``, interior start so the chains of every variant start
alike; seed ``--seed``).  Reported per variant: nonzeros of ``A'`` (the cost
of a sweep on a quiet machine, about 2.2 ns each), CPU ms per sweep (process
time of the recorded sweeps; noisy on a shared machine), tau of the slowest
``W`` (Sokal's window on the pooled traces, about 10-20% error at these
lengths), the worst grain's ``var_W x tau`` per sweep and its ``var_W x tau
x CPU ms per sweep`` and ``x nnz`` (lower is better; efficiency is the
inverse), and the grains' mean ``W`` against the first variant's (rms and
largest z).  Writes ``studies/results/speed_hexagonal_top_L{L}{tag}.md``.
"""

import argparse
import re
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

import hexagonal_basis as hb
from mpiforce import hexagonal_packing
from mpiforce.analysis.convergence import autocorrelation_times
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainSettings
from mpiforce.chains.chain import ChainRunner

PART = re.compile(r"^(?:top(\d+)x(\d+)|wheels(\d*)|slow(\d+))$")
# A wheel: the self-stress of one loop, (layer, column, sign) offsets in the contacts h from its corner (i0, j0).
WHEEL = ((0, 1, -1), (0, 2, 1), (1, 0, 1), (1, 2, -1), (2, 0, -1), (2, 1, 1))


def wheels(P, depth=None):
    """The wheel moves in the free ``h`` of every layer, shape (d, number of wheels): corners in the top ``depth``
    layers (all ``L - 2`` by default), every column.

    A wheel at corner ``(i0, j0)`` changes six contacts of layers ``i0 .. i0 + 2`` (``WHEEL``), each layer's sum
    unchanged, and every grain's balance with them: the forces of the three layers change (18 of them), no
    other force does.  (Found as the null space of the map from three layers' ``h`` to the forces below.)
    """
    L, M = P.layers, P.width
    n = M - 1
    rows, cols, vals = [], [], []
    for i0 in range(min(L - 2, depth or L)):
        for j0 in range(M):
            c = i0 * M + j0
            for di, dj, sign in WHEEL:
                j = (j0 + dj) % M
                if j < n:  # h[i, M-1] is not free: it follows from the layer's sum
                    rows.append((i0 + di) * n + j), cols.append(c), vals.append(float(sign))
    used = sorted(set(cols))
    index = {c: k for k, c in enumerate(used)}
    return sp.csc_array((vals, (rows, [index[c] for c in cols])), shape=(L * n, len(used)))


def variant(P0, name):
    """``(polytope, B, slow directions)`` of a variant's name (module docstring; parts may be combined,
    ``pairs+top3x1+wheels6``, in the order given)."""
    base, *parts = name.split("+")
    if base not in ("closing", "pairs"):
        raise SystemExit(f"unknown variant {name!r}: BASE[+topKxR][+wheels[K]][+slowK], BASE closing or pairs")
    dirs, seam = hb.directions(P0, base)
    n_base, slow = dirs.shape[1], 0
    for part in parts:
        m = PART.match(part)
        if not m:
            raise SystemExit(f"unknown part {part!r} of {name!r}: topKxR, wheels, wheelsK or slowK")
        if m.group(1):
            top = int(m.group(1)) * (P0.width - 1)  # the columns of the top K layers (layer 0 first)
            extra = sp.csc_array(sp.hstack([dirs[:, :min(top, n_base)]] * int(m.group(2))))
        elif m.group(3) is not None:
            extra = wheels(P0, int(m.group(3)) if m.group(3) else None)
        else:
            slow = int(m.group(4))
            continue
        dirs = sp.csc_array(sp.hstack([dirs, extra]))
        seam = np.r_[seam, np.ones(extra.shape[1], bool)]  # u0 on the basis' own columns, the extra ones at 0
    P, B = hb.rebased(P0, base, frame=(dirs, seam))
    return P, B, slow


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--overload", type=float, default=10.0)
    ap.add_argument("--sweeps", type=int, default=40000)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--variants", nargs="+", default=["closing", "pairs", "pairs+top3x1"])
    ap.add_argument("--tag", default="")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trace-draws", type=int, default=4096)
    args = ap.parse_args()
    L = args.layers
    P0 = hexagonal_packing(L, overload=args.overload)
    rows = np.arange(P0.width, P0.layers * P0.width)
    rows = rows[varies(P0, rows)]
    runners, polys = [], []
    for name in args.variants:
        P, B, K = variant(P0, name)
        assert np.all(P.slack(P.t0) > 0)
        opts = {"slow_directions": K} if K else {}
        settings = ChainSettings("coordinate-hit-and-run", args.sweeps, args.sweeps // 10, args.seed,
                                 trace_draws=args.trace_draws, start="interior", overrelaxation=0.95, **opts)
        runner = ChainRunner(P, settings, 0, rows)
        runner.warm_up()
        runners.append(runner), polys.append((P, B, settings))
    chains = [[] for _ in args.variants]
    cpu = np.zeros(len(args.variants))
    for c in range(args.chains):  # interleaved: chain c of every variant, then chain c + 1
        for v, runner in enumerate(runners):
            chain = runner.new_chain(c)
            runner.advance(chain, until=polys[v][2].burn_in)
            t0 = time.process_time()
            runner.advance(chain)
            cpu[v] += time.process_time() - t0
            assert chain.max_violation < 1e-9
            chains[v].append(chain)
    lines = [f"Command: `nice -n 10 .venv/bin/python studies/hexagonal_top.py --layers {L} --overload "
             f"{args.overload:g} --sweeps {args.sweeps} --chains {args.chains} --variants {' '.join(args.variants)}"
             + (f" --seed {args.seed}" if args.seed != 1 else "") + (f" --tag {args.tag}" if args.tag else "") + "`",
             "", f"Hexagonal L = {L} (M = {P0.width}), F = {args.overload:g}, periodic sides, one lateral sum per "
             f"layer (d = {P0.dim}); {args.chains} chains x {args.sweeps} sweeps after {args.sweeps // 10} of burn-in "
             f"per variant (seed {args.seed}, interior start, q = 0.95, systematic scan), interleaved chain by chain in "
             "one process; CPU = process time of the recorded sweeps. tau: Sokal's window on the pooled traces "
             "(about 10-20% error at these lengths). Cost columns: lower is better. z: every grain's mean W against "
             f"the first variant's, in combined standard errors. Measured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
             "", "| variant | steps per sweep | nnz(A') | CPU ms per sweep | tau slowest W (sweeps) | at (z, x) "
             "| worst var_W x tau | worst var_W x tau x CPU ms per sweep | at (z, x) | worst var_W x tau x nnz / 1e6 "
             f"| rms z, max abs z vs {args.variants[0]} |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    x = P0.x.ravel()
    ref = None
    for v, name in enumerate(args.variants):
        P, B, settings = polys[v]
        out = chains[v]
        traces = np.array([c.trace.used().copy() for c in out])
        thin = out[-1].trace.thin
        per_sweep = 1e3 * cpu[v] / (args.chains * args.sweeps)
        taus, _ = autocorrelation_times(traces, thin)
        flat = traces.reshape(-1, traces.shape[2])
        var, mean = flat.var(axis=0), flat.mean(axis=0)
        tau_eff = np.where(np.isfinite(taus), np.maximum(taus, thin), thin)
        err2 = var * tau_eff / (args.chains * args.sweeps)
        vt = var * taus
        cost = vt * per_sweep
        s, w = int(np.nanargmax(taus)), int(np.nanargmax(cost))
        where = (lambda k: f"{rows[k] // P0.width + 1}, {x[rows[k]]:+g}")
        learned = [c.state.directions.shape[0] for c in out]  # slow directions each chain kept
        nnz = P.A.nnz + int(np.mean(learned)) * P.A.shape[0]  # a slow-direction chord touches every row
        if ref is None:
            ref, check = (mean, err2), "(reference)"
        else:
            with np.errstate(invalid="ignore", divide="ignore"):
                z = (mean - ref[0]) / np.sqrt(err2 + ref[1])
            z = z[np.isfinite(z)]
            check = f"{np.sqrt(np.mean(z ** 2)):.2f}, {np.max(np.abs(z)):.2f} of {z.size}"
        lines.append(f"| {name} | {B.shape[1]} | {nnz} | {per_sweep:.4f} | {taus[s]:.0f} | {where(s)} "
                     f"| {np.nanmax(vt):.3g} | {cost[w]:.3g} | {where(w)} | {np.nanmax(vt) * nnz / 1e6:.3g} | {check} |"
                     + (f" slow directions kept per chain: {learned}" if settings.n_directions else ""))
        print(lines[-1], flush=True)
    out = Path(__file__).parent / "results" / f"speed_hexagonal_top_L{L}{args.tag}.md"
    out.write_text(f"# Moves for the top of the hexagonal packing, L = {L}\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
