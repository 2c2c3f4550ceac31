#!/usr/bin/env python3
"""mpiforce and hopsy side by side on one exported network polytope (studies/results/network_hopsy.md).

hopsy is not a dependency of mpiforce: install it in a separate environment for this benchmark only
(``python -m venv /tmp/hvenv && /tmp/hvenv/bin/pip install hopsy``).  Three steps::

    # the polytope, as every user gets it (W = C t + w0 over the grains, A t + b >= 0)
    mpiforce export scenes/networks/bidisperse300.toml -o /tmp/b300.npz
    # hopsy's uniform coordinate hit-and-run on it (numpy and hopsy only)
    /tmp/hvenv/bin/python studies/networks/hopsy_compare.py hopsy /tmp/b300.npz -o /tmp/hopsy.npz --sweeps 4000
    # mpiforce's kernel on the same arrays (plain: q = 0; and its default overrelaxation q = 0.95), then the table
    python studies/networks/hopsy_compare.py mpiforce /tmp/b300.npz --scene scenes/networks/bidisperse300.toml \
        -o /tmp/mpiforce.npz --sweeps 4000
    python studies/networks/hopsy_compare.py table /tmp/hopsy.npz /tmp/mpiforce.npz -o studies/results/network_hopsy

One chain each, one sweep = ``d`` coordinate steps, one draw of every grain's ``W`` kept per sweep.  Time is
the process's CPU time (``time.process_time``) around the sampling only, so the shared machine's load does
not count.  ESS: the bulk ESS (rank-normalised, split chain; mpiforce.analysis.rankstats) of every ``W`` that
varies; tau = draws / ESS in sweeps.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def _load(path):
    with np.load(path) as z:
        return {k: z[k] for k in ("A", "b", "C", "w0", "t0")}


def run_hopsy(export, out, sweeps, burn_in, seed):
    import hopsy
    P = _load(export)
    A, b, C, w0, t0 = P["A"], P["b"], P["C"], P["w0"], P["t0"]
    d = A.shape[1]
    problem = hopsy.Problem(-A, b)  # hopsy: A x <= b; mpiforce: A t + b >= 0
    chain = hopsy.MarkovChain(problem, proposal=hopsy.UniformCoordinateHitAndRunProposal, starting_point=t0)
    rng = hopsy.RandomNumberGenerator(seed=seed)
    hopsy.sample(chain, rng, n_samples=burn_in, thinning=d)
    start = time.process_time()
    _, samples = hopsy.sample(chain, rng, n_samples=sweeps, thinning=d)
    cpu = time.process_time() - start
    t = np.asarray(samples)[0]  # (sweeps, d)
    np.savez(out, W=t @ C.T + w0, cpu=cpu, steps=sweeps * d, d=d, m=A.shape[0], label=f"hopsy {hopsy.__version__ if hasattr(hopsy, '__version__') else ''} UniformCoordinateHitAndRun".strip())


def run_mpiforce(export, out, sweeps, burn_in, seed, scene):
    from mpiforce.chains import ChainSettings, run_chains
    from mpiforce.run import load_scene
    E = _load(export)
    poly = load_scene(scene).polytope()  # the scene's polytope: the same arrays as the export (checked)
    for name, mat in (("A", poly.A), ("C", poly.C)):
        assert np.allclose(mat.toarray(), E[name], rtol=0, atol=1e-12), f"{name} differs from the export"
    n = E["C"].shape[0]
    rows = np.arange(n)
    results = {}
    for q in (0.0, 0.95):
        settings = ChainSettings("coordinate-hit-and-run", sweeps, burn_in, seed, trace_draws=2 * sweeps,
                                 overrelaxation=q)
        run_chains(poly, ChainSettings("coordinate-hit-and-run", 2, 0, seed), [0], 0, rows)  # compile
        start = time.process_time()
        res = run_chains(poly, settings, [0], 0, rows)[0]
        cpu = time.process_time() - start
        results[q] = (res.trace.used(), cpu)
    np.savez(out, W=results[0.0][0], cpu=results[0.0][1], W_q=results[0.95][0], cpu_q=results[0.95][1],
             steps=sweeps * poly.dim, d=poly.dim, m=poly.A.shape[0], sweeps=sweeps)


def table(hopsy_file, mpiforce_file, out):
    from mpiforce.analysis.rankstats import ess_bulk
    from mpiforce.harness import markdown_table, write_table
    rows, data = [], {}
    with np.load(hopsy_file) as h, np.load(mpiforce_file) as m:
        d, mm = int(m["d"]), int(m["m"])
        runs = [(str(h["label"]), h["W"], float(h["cpu"])),
                ("mpiforce coordinate hit-and-run, q = 0", m["W"], float(m["cpu"])),
                ("mpiforce coordinate hit-and-run, q = 0.95 (default)", m["W_q"], float(m["cpu_q"]))]
    for label, W, cpu in runs:
        S = W.shape[0]
        varying = np.ptp(W, axis=0) > 1e-9 * np.abs(W).max()
        ess = np.array([ess_bulk(W[None, :, k]) for k in np.flatnonzero(varying)])
        tau = S / ess
        rows.append([label, S, f"{S * d / cpu:.3g}", f"{S / cpu:.3g}", f"{np.median(tau):.3g}",
                     f"{np.max(tau):.3g}", f"{np.median(ess) / cpu:.3g}", f"{np.min(ess) / cpu:.3g}"])
        data[label] = dict(sweeps=S, cpu=cpu, median_tau=float(np.median(tau)), max_tau=float(np.max(tau)))
    lines = [f"# mpiforce and hopsy on one network polytope (d = {d}, m = {mm})", "",
             "One chain each; CPU time of the sampling alone; tau = draws / bulk ESS in sweeps, over every grain's W "
             "that varies (one draw per sweep). See the script's docstring for the commands.", ""]
    lines += markdown_table(["sampler", "sweeps", "steps / CPU s", "sweeps / CPU s", "median tau", "worst tau",
                             "median ESS / CPU s", "worst ESS / CPU s"], rows)
    write_table(out, lines, data)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("hopsy", "mpiforce", "table"))
    ap.add_argument("files", nargs="+")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--sweeps", type=int, default=4000)
    ap.add_argument("--burn-in", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--scene", help="mpiforce: the scene the export came from")
    args = ap.parse_args(argv)
    if args.what == "table":
        table(*args.files, args.out)
    else:
        if args.what == "hopsy":
            run_hopsy(args.files[0], args.out, args.sweeps, args.burn_in, args.seed)
        else:
            run_mpiforce(args.files[0], args.out, args.sweeps, args.burn_in, args.seed, args.scene)
    return 0


if __name__ == "__main__":
    sys.exit(main())
