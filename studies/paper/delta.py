"""The paper's last claim: the crossover happens where ``W ~ delta``.

Usage: .venv/bin/python studies/paper/delta.py SCENE.toml [SCENE.toml ...]
       [--chains 4] [--sweeps 20000] [--bootstrap 200] [--out studies/paper/figures] [--name delta]
       [--checkpoints DIR [--chain-ids FIRST-LAST]]

``--checkpoints DIR`` saves every chain as it runs (every 5 minutes) and
resumes it from there when the same command runs again, bit for bit.  With
``--chain-ids 0-3`` a process runs only those chains, so that two processes
(one a core) share a scene's chains in one ``DIR``; the one that finishes
last, or the same command run again without ``--chain-ids``, writes the tables.

``delta`` is "the typical size of fluctuations in the horizontal forces on
the grains" (Ostojic and Panja 2006, discussion); its definition, ``z_x``
and the chains that measure them are :mod:`mpiforce.harness.fluctuations`'s
(the variables: :func:`mpiforce.model.horizontal_fluctuation`).

Writes ``{out}/{name}.md`` (a table per scene), ``{name}.csv`` and
``{name}.png``/``.pdf`` (``excess / delta`` on the lattice line against ``z``).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

from mpiforce import load_scene
from mpiforce.harness import pyplot, save_figure, write_table
from mpiforce.harness.fluctuations import DELTA_READINGS, ChainsPending, measure


class Progress:
    """A line on stderr at most once a minute: the scene, the chain, its sweeps done (burn-in included)."""

    def __init__(self, name: str, chains: int, every: float = 60.0):
        self.name, self.chains, self.every, self.last = name, chains, every, time.monotonic()

    def __call__(self, chain: int, done: int, total: int):
        now = time.monotonic()
        if now - self.last >= self.every or done == total:
            self.last = now
            print(f"delta.py: {self.name}: chain {chain % self.chains + 1} of {self.chains}, "
                  f"{done}/{total} sweeps", file=sys.stderr, flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--sweeps", type=int, default=20000)
    ap.add_argument("--bootstrap", type=int, default=200)
    ap.add_argument("--out", default=str(Path(__file__).parent / "figures"))
    ap.add_argument("--name", default="delta")
    ap.add_argument("--checkpoints", help="directory: save every chain as it runs, resume from it")
    ap.add_argument("--chain-ids", help="FIRST-LAST: run only these chains (needs --checkpoints)")
    ap.add_argument("--trace-draws", type=int, help="the thinned trace's length, whence R-hat and ESS (default: "
                    "the scene's sampler.trace_draws)")
    args = ap.parse_args()
    mine = None
    if args.chain_ids is not None:
        if args.checkpoints is None:
            ap.error("--chain-ids needs --checkpoints (the other chains are read from there)")
        try:
            first, last = (int(v) for v in args.chain_ids.split("-"))
        except ValueError:
            ap.error(f"--chain-ids {args.chain_ids!r}: expected FIRST-LAST, e.g. 0-3")
        if not 0 <= first <= last < args.chains:
            ap.error(f"--chain-ids {args.chain_ids}: chains are 0-{args.chains - 1}")
        mine = range(first, last + 1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(2006)
    lines = [f"# W against delta ({args.chains} chains x {args.sweeps} sweeps per scene, "
             f"errors: chain bootstrap, {args.bootstrap} resamples)", "",
             "delta = standard deviation of the horizontal-force fluctuation variable (dh for hexagonal, "
             "Ta for rectangular) in the loaded ensemble. 'line': mirror average on the lattice lines "
             "x = +-(z-1)/2; 'centre': the grain(s) nearest x = 0.", ""]
    rows = []
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    cpu, pending = 0.0, []
    for path in args.scenes:
        t0 = time.process_time()
        checkpoints = None if args.checkpoints is None else Path(args.checkpoints) / Path(path).stem
        try:
            m = measure(load_scene(path), args.chains, args.sweeps, args.bootstrap, rng,
                        progress=Progress(Path(path).stem, args.chains), checkpoints=checkpoints, mine=mine,
                        trace_draws=args.trace_draws)
        except ChainsPending as exc:
            pending.append(f"{Path(path).stem}: {exc}")
            continue
        P, value, err, zx, zx_err = m.polytope, m.value, m.err, m.z_x, m.z_x_err
        cpu += time.process_time() - t0
        name = Path(path).stem
        zx_text = "never below 1" if np.isnan(zx) else f"{zx:.0f} +- {zx_err:.1f}"
        interpolated = "; ".join(
            f"delta read as the {reading} ({DELTA_READINGS[reading]:.2f} x the standard deviation): "
            + ("not reached" if np.isnan(z) else f"{z:.2f} +- {e:.2f}") for reading, (z, e) in m.crossings.items())
        rhat, ess = m.convergence
        lines += [f"## {name}", "", f"Chains: worst R-hat {rhat:.3f}, smallest bulk ESS {ess:.0f} (W and the "
                  "fluctuation of every grain; converged: R-hat <= 1.01 and ESS >= 400)", "",
                  f"z_x (first z >= 2 with excess/delta < 1 on the line): {zx_text}"
                  f" (bootstrap: never in {m.never:.0%} of resamples)", "",
                  f"z_x interpolated (first crossing of the threshold, between depths): {interpolated}", "",
                  "| z | W line | delta line | excess/delta line | W centre | delta centre |",
                  "|---|---|---|---|---|---|"]
        for i in range(P.layers):
            lines.append(f"| {i + 1} | {value[0, i]:.3f} +- {err[0, i]:.3f} | {value[1, i]:.3f} +- {err[1, i]:.3f}"
                         f" | {value[4, i]:.2f} +- {err[4, i]:.2f} | {value[2, i]:.3f} +- {err[2, i]:.3f}"
                         f" | {value[3, i]:.3f} +- {err[3, i]:.3f} |")
            rows.append(dict(scene=name, z=i + 1, W_line=value[0, i], W_line_err=err[0, i],
                             delta_line=value[1, i], delta_line_err=err[1, i], excess_over_delta=value[4, i],
                             excess_over_delta_err=err[4, i], W_centre=value[2, i], W_centre_err=err[2, i],
                             delta_centre=value[3, i], delta_centre_err=err[3, i], z_x=zx, z_x_err=zx_err,
                             z_x_std=m.crossings["std"][0], z_x_std_err=m.crossings["std"][1],
                             z_x_range=m.crossings["range"][0], z_x_range_err=m.crossings["range"][1],
                             worst_rhat=rhat, min_bulk_ess=ess))
        lines.append("")
        zs = np.arange(2, P.layers + 1)
        ax.errorbar(zs, value[4, 1:], yerr=err[4, 1:], marker="o", ms=3, capsize=2, label=name)
        print(f"{name}: done ({time.process_time() - t0:.0f} CPU s)", flush=True)
    if pending:
        print("delta.py: this process's chains are done; not yet the others:\n  " + "\n  ".join(pending)
              + "\nrun the same command again when they are", file=sys.stderr)
        return
    lines.append(f"Sampling: {cpu:.0f} CPU s in all, one core, in this process (with --checkpoints: since the "
                 "last resume, and not the other processes' chains).")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("z")
    ax.set_ylabel("(W - p - i w) / delta on the lattice line")
    ax.set_title(f"W against delta ({args.chains} x {args.sweeps} sweeps)", fontsize=9)
    ax.legend(fontsize=7)
    save_figure(fig, out / args.name)
    with open(out / f"{args.name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    write_table(out / args.name, lines)


if __name__ == "__main__":
    main()
