"""Two extra moves tried against the slow modes, measured by tau per CPU second.

Usage: .venv/bin/python studies/mixing_moves.py [--packing rectangular] [--layers 10] [--sweeps 40000] [--replicas 3]

Both moves keep the uniform measure, so they could be mixed into the
systematic coordinate hit-and-run (CHRR) of mpiforce at any fixed rate:

- **slow directions**: after each CHRR sweep, one hit-and-run chord along
  each of the ``K`` leading eigenvectors of the covariance of ``t``, learned
  from a pilot run and then frozen (docs/performance.md, "Before the package").  The
  image ``A v`` of a direction is dense, so a chord costs ``O(m)``.
- **focus**: after each sweep, ``E`` extra coordinate passes over the
  parameters near the overload (depth ``z <= Z``, inside the lattice-line
  cone widened by ``w``), where the slowest ``W`` sits.

For every variant, ``--replicas`` chains of ``--sweeps`` sweeps (the first
tenth dropped) give Sokal's integrated time ``tau`` of every ``W``
(median over replicas); efficiency is ``1 / (tau x CPU seconds per sweep)``
for the slowest ``W`` and for the 90th percentile.  Ratios come from this one
run.  Writes ``studies/results/mixing_moves_{packing}_L{L}.md``.
"""

import argparse
import time
from pathlib import Path

import numpy as np
from numba import njit

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.convergence import integrated_time
from mpiforce.chains import make_sampler
from mpiforce.harness import write_table
from mpiforce.kernels import chord, coordinate_hit_and_run_split


@njit(cache=True)
def direction_chords(t, slack, V, AV, uniforms):
    """One hit-and-run chord along each row of ``V`` (``AV`` holds ``A v``)."""
    for k in range(V.shape[0]):
        lo, hi = chord(slack, AV[k])
        if not hi > lo:
            continue
        lam = lo + uniforms[k] * (hi - lo)
        for i in range(t.shape[0]):
            t[i] += lam * V[k, i]
        for r in range(slack.shape[0]):
            slack[r] += lam * AV[k, r]


def chain(P, s, order, n, seed, V=None, AV=None):
    """``n`` sweeps (each: CHRR over ``order``, then the direction chords); returns (t trace, CPU s)."""
    rng = np.random.default_rng(seed)
    st = s.init(P.t0, rng)
    T = np.empty((n, P.dim))
    t0 = time.process_time()
    g = s.move(st)
    for i in range(n):
        coordinate_hit_and_run_split(st.t, st.slack, g.indptr, g.split, g.indices, g.data, g.neg_inv,
                                     order, rng.random(len(order)))
        if V is not None:
            direction_chords(st.t, st.slack, V, AV, rng.random(len(V)))
        T[i] = st.t
        if i % 200 == 199:
            s.refresh(st)
    return T, time.process_time() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--packing", choices=["hexagonal", "rectangular"], default="rectangular")
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--sweeps", type=int, default=40000)
    ap.add_argument("--replicas", type=int, default=3)
    args = ap.parse_args()
    L, n = args.layers, args.sweeps
    M = 2 * L + 1
    if args.packing == "rectangular":
        P, label = rectangular_packing(L, M, mu=0.5, overload=3.0), f"rectangular L={L} F=3 mu=0.5"
        px, pz = P.x.ravel(), np.repeat(np.arange(1, L + 1), M)  # Ta of each grain
    else:
        P, label = hexagonal_packing(L, M, overload=10.0), f"hexagonal L={L} F=10"
        # h[i, j] (j < M-1) is the contact of (i, j) with (i, j+1), at x + 1/2.
        px, pz = (P.x[:, :M - 1] + 0.5).ravel(), np.repeat(np.arange(1, L + 1), M - 1)
    s = make_sampler("coordinate-hit-and-run", P)
    C = P.C.toarray()
    sweep = np.arange(P.dim)
    chain(P, s, sweep, 5, 0)

    t0 = time.process_time()
    pilot, _ = chain(P, s, sweep, n // 2, 99)
    evals, evecs = np.linalg.eigh(np.cov(pilot[n // 10:].T))
    pilot_cpu = time.process_time() - t0
    order = np.argsort(evals)[::-1]
    variants = {"CHRR (systematic)": dict(order=sweep)}
    for K in (8, 32):
        V = (evecs[:, order[:K]] * np.sqrt(evals[order[:K]])).T.copy()
        variants[f"+ {K} slow directions"] = dict(order=sweep, V=V, AV=np.ascontiguousarray((P.A @ V.T).T))
    for Z, w, E in ((L // 2, 2, 2), (L, 2, 2), (max(1, L // 4), 3, 8)):
        region = np.flatnonzero((pz <= Z) & (np.abs(px) <= (pz - 1) / 2 + w))
        variants[f"+ focus {E}x on z<={Z}, w={w} ({len(region)} params)"] = dict(
            order=np.concatenate([sweep] + [region] * E))

    rows = []
    for name, kw in variants.items():
        taus, cpu = [], 0.0
        for rep in range(args.replicas):
            T, c = chain(P, s, kw["order"], n, 10 + rep, kw.get("V"), kw.get("AV"))
            cpu += c
            W = T[n // 10:] @ C.T + P.w0
            live = W.std(axis=0) > 1e-9 * (1 + np.abs(W.mean(axis=0)))
            taus.append([integrated_time(W[:, j], min_length=1).tau for j in np.flatnonzero(live)])
        tau = np.median(np.array(taus), axis=0)
        per_sweep = cpu / (args.replicas * n)
        rows.append((name, per_sweep, tau.max(), np.quantile(tau, 0.9), np.median(tau)))
        print(name, rows[-1][1:], flush=True)
    base = rows[0]
    lines = [f"Scene: {label}. {args.replicas} chains x {n} sweeps per variant, one core, one run; "
             f"pilot for the slow directions: {n // 2} sweeps ({pilot_cpu:.0f} CPU s, not counted below).",
             "", "| variant | CPU us per sweep | tau of slowest W (sweeps) | tau 90th pct | median tau "
             "| efficiency vs CHRR (slowest W) | (90th pct) |", "|---|---|---|---|---|---|---|"]
    for name, per, tmax, t90, tmed in rows:
        lines.append(f"| {name} | {per * 1e6:.1f} | {tmax:.0f} | {t90:.0f} | {tmed:.0f} "
                     f"| {base[1] * base[2] / (per * tmax):.2f} | {base[1] * base[3] / (per * t90):.2f} |")
    lines += ["", "tau from runs of 40 to 700 tau carries roughly 10-30% noise; the efficiency "
              "ratios under 1 in the table mean the extra move costs more than it buys."]
    write_table(Path(__file__).parent / "results" / f"mixing_moves_{args.packing}_L{L}", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
