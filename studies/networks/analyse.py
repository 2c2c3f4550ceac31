#!/usr/bin/env python3
"""Tables and figures of converged network runs (studies/networks/README.md).

    PYTHONPATH=. .venv/bin/python studies/networks/analyse.py RUN.h5 [RUN.h5 ...] -o studies/results/networks

For every run file: ``<stem>_<name>.md`` and ``.json`` (the verdict over every recorded ``W`` and force, the
response ``G`` with its errors and the sum rule on the floor, the mean forces, ``P(f / <f>)`` with its errors
and the tail against the exponential, the stress in horizontal slabs with batch-means errors), and
``<stem>_<name>_stress.png``; for all runs together ``<stem>_Pf.png`` (``P(f / <f>)`` on log-linear axes).

Errors: ``mcse_f`` and ``G_err`` are the run's batch-means MCSE; a slab's mean stress is a linear function of
the forces, so its MCSE is the batch-means estimator of the same per-batch means mapped
(mpiforce.analysis.network.stress_map); ``P(f)`` errors are the spread between chains over sqrt(chains).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mpiforce import read_result
from mpiforce.analysis.network import stress_map
from mpiforce.analysis.rankstats import ess_bulk, rhat_rank
from mpiforce.harness import markdown_table, pyplot, save_figure, write_table

SLABS = 5


def _rows(run, ensemble):
    ens = run.ensembles[ensemble]
    rec = np.asarray(ens.chains.recorded_grains)
    return ens, rec


def trace_verdict(run):
    """Worst rank R-hat and smallest bulk ESS over every recorded row (every W and force) of both ensembles."""
    worst, least, where_r, where = 1.0, np.inf, "", ""
    n = run.x.shape[1]
    labels = list(run.network.force)
    for name, ens in run.ensembles.items():
        if ens.chains is None:
            continue
        draws = int(np.min(ens.chains.trace_draws))
        tr = np.asarray(ens.chains.trace)[:, :draws]
        rec = np.asarray(ens.chains.recorded_grains)
        for k in range(tr.shape[2]):
            x = tr[:, :, k]
            if np.ptp(x) == 0:
                continue
            r, e = rhat_rank(x), ess_bulk(x)
            what = f"{name} W of grain {rec[k]}" if rec[k] < n else f"{name} {labels[rec[k] - n]}"
            if r > worst:
                worst, where_r = r, what
            if e < least:
                least, where = e, what
    return worst, least, f"R-hat at {where_r}, ESS at {where}"


def linear_mcse(run, ensemble, M):
    """Mean and batch-means MCSE of ``M @ f`` (``M`` of shape (q, n_f)), from the file's chain tables."""
    ens, rec = _rows(run, ensemble)
    n = run.x.shape[1]
    n_f = len(run.network.force)
    cols = np.array([int(np.flatnonzero(rec == n + q)[0]) for q in range(n_f)])
    sigma2, N, C = 0.0, 0.0, 0
    for cnt, mean in zip(np.asarray(ens.chains.batch_count), np.asarray(ens.chains.batch_mean)):
        keep = cnt > 0
        cnt, mean = cnt[keep].astype(float), mean[keep][:, cols]
        y = (M @ mean.T).T
        ybar = (cnt[:, None] * y).sum(axis=0) / cnt.sum()
        sigma2 = sigma2 + (cnt[:, None] * (y - ybar) ** 2).sum(axis=0) / (len(cnt) - 1)
        N += cnt.sum()
        C += 1
    return M @ np.asarray(ens.mean_f), np.sqrt(sigma2 / C / N)


def slab_stress(run, ensemble):
    """Mean ``sxx``, ``syy`` over the grains of each of SLABS horizontal slabs (area-weighted), with MCSE."""
    net = run.network
    n = len(net.position)
    S = stress_map(net, len(net.force)).toarray().reshape(n, 3, -1)
    y = net.position[:, 1]
    edges = np.quantile(y, np.linspace(0, 1, SLABS + 1))
    area = np.pi * np.asarray(net.radius) ** 2
    out = []
    for s in range(SLABS):
        inside = (y >= edges[s]) & ((y < edges[s + 1]) if s < SLABS - 1 else (y <= edges[s + 1]))
        w = area[inside] / area[inside].sum()
        M = np.stack([(w[:, None] * S[inside, k]).sum(axis=0) for k in (0, 1)])
        mean, err = linear_mcse(run, ensemble, M)
        out.append(dict(y_low=float(edges[s]), y_high=float(edges[s + 1]), grains=int(inside.sum()),
                        sxx=float(mean[0]), sxx_err=float(err[0]), syy=float(mean[1]), syy_err=float(err[1])))
    return out


def floor_sum_rule(run):
    """``sum over floor supports of (<N>_F - <N>_0) nu_y / F``: 1 (the floor takes the whole overload in every draw
    of the loaded ensemble; the sum has no sampling error, only rounding)."""
    net = run.network
    c, s = len(net.contacts), len(net.supports)
    nu_y = np.asarray(net.normal)[c:c + s, 1]
    dN = run.loaded.mean_f[c:c + s] - run.reference.mean_f[c:c + s]
    return float((dN * nu_y).sum() / float(_overload(run)))


def _overload(run):
    import tomllib
    return tomllib.loads(str(run.scene))["load"]["overload"]


def analyse(path, out, stem):
    run = read_result(path)
    net = run.network
    name = Path(path).stem
    import tomllib
    scene = tomllib.loads(str(run.scene))
    n, c, s = len(net.position), len(net.contacts), len(net.supports)
    mu = scene["packing"]["mu"]
    loaded = run.loaded
    sweeps = int(np.min(loaded.chains.sweeps_done)) - int(scene["sampler"]["burn_in"])
    d = np.asarray(loaded.chains.final_t).shape[-1]
    worst_rhat, least_ess, where = trace_verdict(run)
    G, G_err = run.G[0], run.G_err[0]
    grain = int(scene["load"]["grain"])
    order = np.argsort(-np.where(np.arange(n) == grain, -1.0, np.abs(G)))[:8]
    floor = floor_sum_rule(run)
    N, N_err = loaded.mean_f[:c], loaded.mcse_f[:c]
    lines = [f"# {scene['name']}: {n} grains, {c} contacts, {s} floor supports, mu = {mu}", "",
             f"Run file: `{path}` (not committed). Stop reason: `{run.stop_reason}` after {sweeps} recorded sweeps a "
             f"chain ({scene['sampler']['chains']} chains per ensemble, burn-in {scene['sampler']['burn_in']}); "
             f"d = {d}; sampling wall time {run.wall_seconds:.0f} s in {run.segments} segment(s) on one rank of the "
             f"shared machine, {run.steps:.3g} steps ({run.steps / max(run.wall_seconds, 1e-9):.3g} steps/s).", "",
             "## Verdict", "",
             f"- Over every recorded W and force of both ensembles, from the stored thinned traces: worst rank R-hat "
             f"**{worst_rhat:.4f}**, smallest bulk ESS **{least_ess:.0f}** ({where}).",
             f"- Worst `G_err` over the grains: **{np.nanmax(G_err):.3g}** (median {np.nanmedian(G_err):.3g}); "
             f"`F = {_overload(run)}` on grain {grain}.",
             "- The run's own warnings: " + ("; ".join(run.warnings) if run.warnings else "none"), "",
             "## Response G", "",
             f"- Sum rule: the floor supports take `{floor:.10f}` of the overload (1 in every draw).",
             "- The loaded grain and the grains of largest |G|:", ""]
    lines += markdown_table(["grain", "x", "y", "G", "G_err"],
                            [[g, f"{net.position[g, 0]:.2f}", f"{net.position[g, 1]:.2f}", f"{G[g]:.3f}",
                              f"{G_err[g]:.3f}"] for g in [grain, *order]])
    rel = N_err / N
    lines += ["", "## Mean forces", "",
              f"- Mean normal force over the contacts, loaded ensemble: {N.mean():.4g} (the file's unit); largest "
              f"<N> {N.max():.4g} +- {N_err[np.argmax(N)]:.2g}; relative MCSE of <N>: median {np.median(rel):.2g}, "
              f"worst {rel.max():.2g}.", ""]
    if mu > 0:
        K = len(net.contacts) + len(net.supports)
        T = loaded.mean_f[K:K + c]
        lines += [f"- Tangential forces: mean |<T>| / <N> over the contacts {np.mean(np.abs(T) / N):.3g} "
                  f"(Coulomb bound {mu}).", ""]
    f_bin = np.asarray(net.f_bin)
    lines += ["## P(f / <f>) (normal forces between grains)", ""]
    rows = []
    for k in range(0, len(f_bin), 3):
        rows.append([f"{f_bin[k]:.2f}"] + [f"{e.P_f[k]:.3g} +- {e.P_f_err[k]:.1g}" for e in (loaded, run.reference)]
                    + [f"{np.exp(-f_bin[k]):.3g}"])
    lines += markdown_table(["f / <f>", "P loaded", "P reference", "exp(-f/<f>)"], rows)
    tail = [(f, loaded.P_f[np.argmin(np.abs(f_bin - f))] / np.exp(-f)) for f in (2.0, 3.0, 4.0)]
    lines += ["", "- P / exp(-f/<f>) in the loaded ensemble: " + ", ".join(f"{r:.3g} at {f:g}" for f, r in tail), ""]
    lines += ["## Stress in horizontal slabs (loaded ensemble; area-weighted mean of the grains' stress)", ""]
    slabs = slab_stress(run, "loaded")
    lines += markdown_table(["y from", "y to", "grains", "sxx", "syy", "sxx / syy"],
                            [[f"{b['y_low']:.2f}", f"{b['y_high']:.2f}", b["grains"],
                              f"{b['sxx']:.4g} +- {b['sxx_err']:.2g}", f"{b['syy']:.4g} +- {b['syy_err']:.2g}",
                              f"{b['sxx'] / b['syy']:.3f}"] for b in slabs])
    sm = loaded.stress_mcse if loaded.stress_mcse is not None else None
    if sm is not None:
        lines += ["", f"- Per grain (`/ensembles/loaded/stress`, `stress_mcse`): median relative MCSE of syy "
                  f"{np.median(sm[:, 1] / np.abs(loaded.stress[:, 1])):.2g}."]
    data = dict(name=scene["name"], n=n, contacts=c, supports=s, mu=mu, d=int(d), sweeps=sweeps,
                stop_reason=run.stop_reason, wall_seconds=run.wall_seconds, steps=int(run.steps),
                worst_rank_rhat=worst_rhat, min_bulk_ess=least_ess, worst_G_err=float(np.nanmax(G_err)),
                floor_sum=floor, f_bin=f_bin.tolist(), P_f_loaded=loaded.P_f.tolist(),
                P_f_err_loaded=loaded.P_f_err.tolist(), P_f_reference=run.reference.P_f.tolist(),
                P_f_err_reference=run.reference.P_f_err.tolist(), G=G.tolist(), G_err=G_err.tolist(), slabs=slabs)
    write_table(out / f"{stem}_{name}", lines, data)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    yc = [0.5 * (b["y_low"] + b["y_high"]) for b in slabs]
    for key, label in (("syy", "sigma_yy"), ("sxx", "sigma_xx")):
        ax.errorbar([b[key] for b in slabs], yc, xerr=[b[key + "_err"] for b in slabs], marker="o", capsize=3,
                    label=label)
    ax.set_xlabel("mean coarse-grained stress (force / length)")
    ax.set_ylabel("height y of the slab")
    ax.set_title(f"{scene['name']}: stress in {SLABS} slabs (loaded)", fontsize=10)
    ax.legend()
    save_figure(fig, out / f"{stem}_{name}_stress", formats=("png",))
    return scene["name"], mu, run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("-o", "--out", default="studies/results")
    ap.add_argument("--stem", default="networks")
    args = ap.parse_args(argv)
    out = Path(args.out)
    done = [analyse(p, out, args.stem) for p in args.runs]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for name, mu, run in done:
        f, p, e = np.asarray(run.network.f_bin), run.loaded.P_f, run.loaded.P_f_err
        ok = p > 0
        ax.errorbar(f[ok], p[ok], yerr=np.nan_to_num(e[ok]), marker="o", ms=3, capsize=2, ls="none",
                    label=f"{name} (mu = {mu})")
    x = np.linspace(0, 5, 100)
    ax.plot(x, np.exp(-x), "--", color="0.5", label="exp(-f / <f>)")
    ax.set_yscale("log")
    ax.set_xlabel("f / <f> (normal forces between grains)")
    ax.set_ylabel("P(f / <f>)")
    ax.set_title("force distribution, loaded ensemble; errors: spread between chains", fontsize=10)
    ax.legend(fontsize=8)
    save_figure(fig, out / f"{args.stem}_Pf", formats=("png",))


if __name__ == "__main__":
    main()
