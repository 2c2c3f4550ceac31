"""The paper's last claim: the crossover happens where ``W ~ delta``.

Usage: .venv/bin/python analysis/paper/delta.py SCENE.toml [SCENE.toml ...]
       [--chains 4] [--sweeps 20000] [--bootstrap 200] [--out analysis/paper/figures] [--name delta]

``delta`` is "the typical size of fluctuations in the horizontal forces on
the grains" (Ostojic and Panja 2006, discussion).  The paper parametrises
them by ``N4 - N3`` (frictionless) and ``T4`` (frictional); in MODEL.md's
names that is, per grain ``(i, j)``:

- hexagonal: ``dh[i, j] = h[i, j] - h[i, j-1]``, the net horizontal force the
  two side contacts put on the grain;
- rectangular: ``Ta[i, j]``, the tangential force of its lower-left contact.

We define ``delta[i, j]`` as the standard deviation of that variable in the
loaded ensemble, and compare it with the mean vertical load ``W[i, j]``, on
the lattice lines ``x = +-(z - 1)/2`` (where the peaks travel; mirror
average) and at the centre.  Since ``W`` always includes the background
load ``p + i w``, the comparison that can cross over is the overload's share
``excess = W - (p + i w) = F G`` on the lattice line against ``delta`` there;
``z_x`` is the first depth ``z >= 2`` where ``excess / delta < 1`` (NaN if it
never falls below 1).  Both come from the same chains: this script
runs the scene's sampler in-process through :func:`mpiforce.chains.run.run_chains`
on the scene's polytope, recording ``W`` and the fluctuation variable of
every grain (an analysis-only observable; runs of ``mpiforce run`` record
``W`` only).  Their random streams (spawn key ``(2, chain)``) are independent
of the chains of ``mpiforce run`` on the same scene.  The reference ensemble
is not needed.

Errors: chain-level bootstrap (200 resamples) of the per-chain Welford sums.

Writes ``{out}/{name}.md`` (a table per scene), ``{name}.csv`` and
``{name}.png``/``.pdf`` (``excess / delta`` on the lattice line against ``z``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mpiforce.chains.accumulate import merge_many
from mpiforce.chains.run import run_chains
from mpiforce.job import build_polytope, chain_settings
from mpiforce.scene import load_scene


def fluctuation_rows(P):
    """``(D_fl, d0_fl)``: the fluctuation variable of every grain, shape (L*M, d) and (L*M,)."""
    n = P.layers * P.width
    per = len(P.force_names)
    if P.force_names[0] == "h":
        h = P.D[np.arange(n) * per]
        h0 = P.d0[np.arange(n) * per]
        left = (np.arange(n).reshape(P.layers, P.width) - 1) % P.width + \
            np.arange(P.layers)[:, None] * P.width
        left = left.ravel()
        return sp.csr_array(h - h[left]), h0 - h0[left]
    ta = P.force_names.index("Ta")
    return sp.csr_array(P.D[np.arange(n) * per + ta]), P.d0[np.arange(n) * per + ta]


# Random streams of these chains: spawn key (ANALYSIS_STREAM, chain), apart from the
# loaded (0) and reference (1) chains of ``mpiforce run`` on the same scene and seed.
ANALYSIS_STREAM = 2


def run_scene_chains(scene, chains, sweeps):
    """Per-chain ``(n, mean, m2)`` of ``[W, fluctuation]`` for every grain, and the polytope."""
    P = build_polytope(scene)
    D_fl, d0_fl = fluctuation_rows(P)
    both = dataclasses.replace(P, C=sp.csr_array(sp.vstack([P.C, D_fl])),
                               w0=np.concatenate([P.w0, d0_fl]))
    settings = dataclasses.replace(chain_settings(scene), sweeps=sweeps, burn_in=max(1, sweeps // 10))
    done = run_chains(both, settings, range(chains), ANALYSIS_STREAM, np.arange(2 * P.layers * P.width))
    return P, [merge_many(*chain.batches.used()) for chain in done]


def lattice_line(values, x, z):
    """Mirror average of ``values[i]`` over the grains at ``x = +-(z-1)/2``."""
    i = z - 1
    pick = np.isclose(np.abs(x[i]), (z - 1) / 2)
    return float(values[i][pick].mean())


def centre(values, x, z):
    """Mean of ``values[i]`` over the grain(s) nearest ``x = 0``."""
    ax = np.abs(x[z - 1])
    return float(values[z - 1][ax == ax.min()].mean())


def profiles(P, stats, background):
    """Rows ``W line, delta line, W centre, delta centre, excess/delta line``, shape (5, L).

    ``W`` is the mean over the pooled chains; ``delta`` the square root of the
    mean within-chain variance (so that disagreement between unconverged
    chains does not count as fluctuation).
    """
    n, mean, _ = merge_many(np.array([s[0] for s in stats]), np.array([s[1] for s in stats]),
                            np.array([s[2] for s in stats]))
    within = np.mean([s[2] / max(s[0] - 1, 1) for s in stats], axis=0)
    k = P.layers * P.width
    W = mean[:k].reshape(P.layers, P.width)
    delta = np.sqrt(within[k:]).reshape(P.layers, P.width)
    zs = range(1, P.layers + 1)
    line = np.array([lattice_line(W, P.x, z) for z in zs])
    dline = np.array([lattice_line(delta, P.x, z) for z in zs])
    return np.array([line, dline, [centre(W, P.x, z) for z in zs], [centre(delta, P.x, z) for z in zs],
                     (line - background) / dline])


def measure(scene, chains, sweeps, n_boot, rng):
    """Run the chains of ``scene`` and bootstrap its profiles.

    Returns
    -------
    P : ForcePolytope
    value, err : ndarray, shape (5, L)
        :func:`profiles` and its bootstrap standard deviation.
    zx, zx_err : float
        :func:`crossing` of ``excess / delta`` and its bootstrap spread (NaN
        with fewer than two finite resamples).
    never : float
        Fraction of resamples in which ``excess / delta`` never falls below 1.
    """
    P, stats = run_scene_chains(scene, chains, sweeps)
    background = scene["load.pressure"] + np.arange(P.layers) * scene["load.gravity"]
    value = profiles(P, stats, background)
    boot = np.array([profiles(P, [stats[j] for j in rng.integers(0, len(stats), len(stats))], background)
                     for _ in range(n_boot)])
    zx_boot = np.array([crossing(b[4]) for b in boot])
    finite = np.isfinite(zx_boot)
    zx_err = float(np.std(zx_boot[finite])) if finite.sum() > 1 else float("nan")
    return P, value, boot.std(axis=0), crossing(value[4]), zx_err, float(np.mean(~finite))


def crossing(ratio):
    """First depth ``z >= 2`` with ``ratio < 1`` (NaN if none)."""
    below = np.nonzero(ratio[1:] < 1.0)[0]
    return float(below[0] + 2) if len(below) else np.nan


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--sweeps", type=int, default=20000)
    ap.add_argument("--bootstrap", type=int, default=200)
    ap.add_argument("--out", default=str(Path(__file__).parent / "figures"))
    ap.add_argument("--name", default="delta")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(2006)
    lines = [f"# W against delta ({args.chains} chains x {args.sweeps} sweeps per scene, "
             f"errors: chain bootstrap, {args.bootstrap} resamples)", "",
             "delta = standard deviation of the horizontal-force fluctuation variable (dh for hexagonal, "
             "Ta for rectangular) in the loaded ensemble. 'line': mirror average on the lattice lines "
             "x = +-(z-1)/2; 'centre': the grain(s) nearest x = 0.", ""]
    rows = []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    cpu = 0.0
    for path in args.scenes:
        scene = load_scene(path)
        t0 = time.process_time()
        P, value, err, zx, zx_err, never = measure(scene, args.chains, args.sweeps, args.bootstrap, rng)
        cpu += time.process_time() - t0
        name = Path(path).stem
        zx_text = "never below 1" if np.isnan(zx) else f"{zx:.0f} +- {zx_err:.1f}"
        lines += [f"## {name}", "", f"z_x (first z >= 2 with excess/delta < 1 on the line): {zx_text}"
                  f" (bootstrap: never in {never:.0%} of resamples)", "",
                  "| z | W line | delta line | excess/delta line | W centre | delta centre |",
                  "|---|---|---|---|---|---|"]
        for i in range(P.layers):
            lines.append(f"| {i + 1} | {value[0, i]:.3f} +- {err[0, i]:.3f} | {value[1, i]:.3f} +- {err[1, i]:.3f}"
                         f" | {value[4, i]:.2f} +- {err[4, i]:.2f} | {value[2, i]:.3f} +- {err[2, i]:.3f}"
                         f" | {value[3, i]:.3f} +- {err[3, i]:.3f} |")
            rows.append(dict(scene=name, z=i + 1, W_line=value[0, i], W_line_err=err[0, i],
                             delta_line=value[1, i], delta_line_err=err[1, i], excess_over_delta=value[4, i],
                             excess_over_delta_err=err[4, i], W_centre=value[2, i], W_centre_err=err[2, i],
                             delta_centre=value[3, i], delta_centre_err=err[3, i], z_x=zx, z_x_err=zx_err))
        lines.append("")
        zs = np.arange(2, P.layers + 1)
        ax.errorbar(zs, value[4, 1:], yerr=err[4, 1:], marker="o", ms=3, capsize=2, label=name)
        print(f"{name}: done ({time.process_time() - t0:.0f} CPU s)", flush=True)
    lines.append(f"Sampling: {cpu:.0f} CPU s in all, one core.")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("z")
    ax.set_ylabel("(W - p - i w) / delta on the lattice line")
    ax.set_title(f"W against delta ({args.chains} x {args.sweeps} sweeps)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / f"{args.name}.png", dpi=130)
    fig.savefig(out / f"{args.name}.pdf")
    with open(out / f"{args.name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (out / f"{args.name}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
