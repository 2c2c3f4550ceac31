"""Beyond the paper: how the crossover depends on the lateral stress ``k``.

Usage: .venv/bin/python studies/paper/beyond/lateral.py [--sweeps 100000] [--chains 4]
       [--delta-sweeps 20000|run] [--bootstrap 200] [--rerun] [--checkpoints DIR [--chain-ids FIRST-LAST]]

The question.  The paper says the overload leaves the lattice lines where
``W ~ delta``, the size of the horizontal-force fluctuations, and that
``delta`` is set by the positivity of the forces.  In docs/model.md's hexagonal
packing the mean horizontal force of every layer is fixed by the lateral
stress ratio ``k`` (``sum_j h = M k p / sqrt(3)``), a parameter the paper
does not vary (its packing had side walls).  Since ``h >= 0``, ``k`` bounds how
far the ``h`` of a layer can spread, so ``delta`` should grow with ``k`` and
the crossover depth ``z*`` should fall.  Does it, and does ``z*`` follow the
depth ``z_x`` where ``F G`` on the lattice line falls below ``delta``?

The scenes are hexagonal ``L = 20``, ``F = 10`` with ``k`` in {0.5, 1, 2, 4,
8}: ``studies/paper/beyond/lateral-*.toml`` and, for ``k = 1``, the paper's
``fig2a-hex-L20-F10``.  At ``k = 4``, where the crossover lies inside
``L = 20``, the overloads ``F`` in {1, 3, 10, 30} test the paper's claims
that ``z*`` grows with ``F`` and that the response is linear at small ``F``.  Each runs through ``mpiforce run`` (4 chains x
``--sweeps``, a LOWER precision than the scene files' 8 x 200000), into
``runs/paper/beyond/``; an existing run of the same precision, or one extended from it with
``mpiforce run ... --resume --set sampler.sweeps=MORE`` (the same chains and burn-in, more sweeps), is
reused unless ``--rerun``.
``z*``, the peak at ``z = 15`` and the ``dx`` slope come from those runs with
the definitions and chain bootstrap of ``studies/paper/figures.py``;
``delta`` and ``z_x`` from ``studies/paper/delta.py`` (its own chains,
on random streams independent of the runs').  ``--delta-sweeps run`` gives each
scene's delta chains as many sweeps as its run's chains did.  ``--checkpoints DIR``
saves the delta chains as they run and resumes them; with ``--chain-ids 0-1``
a process runs only those delta chains of every scene, so that two
processes share them (as ``delta.py``); the last to finish, or the same
command again without ``--chain-ids``, writes the tables.

Writes ``studies/paper/beyond/lateral.{md,png,pdf}``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mpiforce import load_scene
from mpiforce.analysis.profile import crossover, dx_slope, mirror
from mpiforce.harness import RunFile as Run
from mpiforce.harness import pyplot, save_figure, write_table
from mpiforce.harness.fluctuations import ChainsPending, measure

HERE = Path(__file__).resolve().parent
PAPER = HERE.parent
ROOT = PAPER.parent.parent


def scenes():
    """``[(k, F, path)]`` sorted by ``F``, then ``k``."""
    found = [(1.0, 10.0, PAPER / "fig2a-hex-L20-F10.toml")]
    for path in HERE.glob("lateral-*.toml"):
        plan = load_scene(path)
        found.append((plan.packing.lateral, plan.load.overload, path))
    return sorted(found, key=lambda s: (s[1], s[0]))


def same_precision(out, path, sweeps, chains):
    """True if ``out`` exists and is a run of the scene at ``path`` with these chains and burn-in and at
    least these sweeps (a run extended with ``--resume`` counts)."""
    if not out.exists():
        return False
    run = Run(out)
    if run.recorded_sweeps < sweeps:  # the sweeps its chains did, not the scene's: a killed run is not reused
        return False
    want = load_scene(path, [f"sampler.sweeps={sweeps}", f"sampler.burn_in={sweeps // 10}",
                             f"sampler.chains={chains}"]).scene
    wanted = {part: {k: v for k, v in want.section(part).items() if v is not None}
              for part in ("packing", "load", "sampler")}
    sampler = dict(run.scene.get("sampler", {}), sweeps=sweeps)
    # A run file's scene leaves out the options it predates (packing.floor, say): compare those it records.
    return sampler == wanted["sampler"] and all(
        wanted[part].get(k) == v for part in ("packing", "load") for k, v in run.scene.get(part, {}).items())


def run(path, out, sweeps, chains):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = [sys.executable, "-m", "mpiforce", "run", str(path), "-o", str(out), "--force",
           "--set", f"sampler.sweeps={sweeps}", "--set", f"sampler.burn_in={sweeps // 10}",
           "--set", f"sampler.chains={chains}"]
    subprocess.run(cmd, check=True, env=env, cwd=ROOT)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sweeps", type=int, default=100000)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--delta-sweeps", default="20000", help="sweeps of the delta chains, or 'run': the run's own")
    ap.add_argument("--bootstrap", type=int, default=200)
    ap.add_argument("--rerun", action="store_true")
    ap.add_argument("--checkpoints", help="directory: save the delta chains as they run, resume from it")
    ap.add_argument("--chain-ids", help="FIRST-LAST: run only these delta chains (needs --checkpoints)")
    args = ap.parse_args()
    if args.delta_sweeps != "run" and not args.delta_sweeps.isdigit():
        ap.error(f"--delta-sweeps {args.delta_sweeps!r}: a number of sweeps, or 'run'")
    mine = None
    if args.chain_ids is not None:
        first, _, last = args.chain_ids.partition("-")
        if args.checkpoints is None or not (first.isdigit() and last.isdigit()) \
                or not 0 <= int(first) <= int(last) < args.chains:
            ap.error(f"--chain-ids {args.chain_ids!r}: FIRST-LAST within 0-{args.chains - 1}, with --checkpoints")
        mine = range(int(first), int(last) + 1)
        if args.rerun:
            ap.error("--chain-ids shares the delta chains only: make or redo the runs first, without it")
    pending = []
    rng = np.random.default_rng(2006)
    runs_dir = ROOT / "runs" / "paper" / "beyond"
    runs_dir.mkdir(parents=True, exist_ok=True)
    table, profiles_at_15 = [], []
    t_start = time.time()
    for k, F, path in scenes():
        out = runs_dir / f"{path.stem}.h5"
        if args.rerun or not same_precision(out, path, args.sweeps, args.chains):
            if mine is not None:  # two sharing processes must not both make (and overwrite) a run
                sys.exit(f"lateral.py: {out} is missing or not of this precision; make the runs first, without "
                         "--chain-ids")
            run(path, out, args.sweeps, args.chains)
        r = Run(out)
        zstar, zstar_err = r.bootstrap(lambda G: crossover(G, r.x, r.G_err), args.bootstrap, rng)
        slope, slope_err = r.bootstrap(lambda G: dx_slope(G, r.x), args.bootstrap, rng)
        keys, gm = mirror(r.G, r.x, 14)
        centre, centre_err = r.bootstrap(lambda G: mirror(G, r.x, 14)[1][0], args.bootstrap, rng)
        line = int(np.argmin(np.abs(keys - 7.0)))
        at_line, at_line_err = r.bootstrap(lambda G: mirror(G, r.x, 14)[1][line], args.bootstrap, rng)
        delta_sweeps = r.recorded_sweeps if args.delta_sweeps == "run" else int(args.delta_sweeps)
        try:
            m = measure(load_scene(path), args.chains, delta_sweeps, args.bootstrap, rng, mine=mine,
                        checkpoints=None if args.checkpoints is None else Path(args.checkpoints) / path.stem)
        except ChainsPending as exc:
            pending.append(f"{path.stem}: {exc}")
            continue
        value, err, zx, zx_err = m.value, m.err, m.z_x, m.z_x_err
        table.append(dict(k=k, F=F, zstar=zstar, zstar_err=zstar_err, slope=slope, slope_err=slope_err,
                          centre=centre, centre_err=centre_err, line=at_line, line_err=at_line_err,
                          delta15=value[1, 14], delta15_err=err[1, 14], zx=zx, zx_err=zx_err,
                          rhat=r.rhat, min_ess=r.min_ess, precision=r.precision,
                          delta_rhat=m.convergence[0], delta_ess=m.convergence[1], delta_sweeps=delta_sweeps))
        profiles_at_15.append((k, F, keys, gm))
        print(f"k = {k:g}, F = {F:g}: z* = {zstar:.3g}, z_x = {zx:.3g}, R-hat {r.rhat:.3f}", flush=True)
    if pending:
        print("lateral.py: this process's delta chains are done; not yet the others:\n  " + "\n  ".join(pending)
              + "\nrun the same command again when they are", file=sys.stderr)
        return
    delta_text = (f"delta from {args.chains} chains x each run's own sweeps" if args.delta_sweeps == "run"
                  else f"delta from {args.chains} x {args.delta_sweeps}")
    lines = [f"# z* against the lateral stress k and the overload F (hexagonal L = 20; {args.chains} chains x "
             f"at least {args.sweeps} sweeps per run; {delta_text})",
             "", "| k | F | z* | G(0, 15) | G(7, 15), lattice line | width slope (clipped, z > L/2) "
             "| delta(15) on the line | z_x | chains x sweeps | worst R-hat | min ESS "
             "| delta chains: sweeps, R-hat / ESS |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def fmt(v, e, digits=3):
        return "not reached" if not np.isfinite(v) else f"{v:.{digits}g} +- {e:.2g}"
    for row in table:
        lines.append(f"| {row['k']:g} | {row['F']:g} | {fmt(row['zstar'], row['zstar_err'])} | {fmt(row['centre'], row['centre_err'])}"
                     f" | {fmt(row['line'], row['line_err'])} | {fmt(row['slope'], row['slope_err'])}"
                     f" | {fmt(row['delta15'], row['delta15_err'])} | {fmt(row['zx'], row['zx_err'])}"
                     f" | {row['precision']} | {row['rhat']:.3f} | {row['min_ess']:.0f}"
                     f" | {row['delta_sweeps']}, {row['delta_rhat']:.3f} / {row['delta_ess']:.0f} |")
    lines += ["", f"Wall time of this script: {time.time() - t_start:.0f} s."]
    write_table(HERE / "lateral", lines)
    print("\n".join(lines))
    plt = pyplot()
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(16, 4))
    for k, F, keys, gm in profiles_at_15:
        if F == 10.0:
            a1.plot(keys, gm, marker="o", ms=3, label=f"k = {k:g}")
    a1.set_xlabel("|x|")
    a1.set_ylabel("G(|x|, z = 15), mirror average")
    a1.set_title("F = 10, z = 15", fontsize=9)
    a1.legend(fontsize=8)
    for ax, pick, var, name in ((a2, lambda r: r["F"] == 10.0, "k", "lateral stress ratio k (F = 10)"),
                                (a3, lambda r: r["k"] == 4.0, "F", "overload F / p (k = 4)")):
        rows = [r for r in table if pick(r)]
        xs = np.array([r[var] for r in rows])
        for key, label in (("zstar", "z* (single-peaked below)"), ("zx", "z_x (F G on the line < delta)")):
            v = np.array([r[key] for r in rows])
            e = np.array([r[key + "_err"] for r in rows])
            ax.errorbar(xs, np.where(np.isfinite(v), v, 20.5), yerr=np.nan_to_num(e), marker="o", capsize=3,
                        label=label)
        ax.axhline(20.5, color="k", ls=":", lw=0.8)
        ax.text(xs[0], 20.7, "not reached (L = 20)", fontsize=7)
        ax.set_xscale("log")
        ax.set_xticks(xs, [f"{v:g}" for v in xs])
        ax.minorticks_off()
        ax.set_xlabel(name)
        ax.set_ylabel("depth")
        ax.legend(fontsize=8)
    fig.suptitle(f"Hexagonal L = 20: crossover against k and F (lower precision: {args.chains} x "
                 f"{args.sweeps} sweeps)", fontsize=10)
    save_figure(fig, HERE / "lateral")


if __name__ == "__main__":
    main()
