"""One scene, end to end: build, sample both ensembles, estimate, write.

This is the layer under the command line.  It takes a validated
:class:`~mpiforce.scene.Scene` and a communicator, and uses every layer
below: model, chains, analysis and store.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from . import __version__
from .analysis.diagnostics import exact_summary, summarize_chains
from .analysis.response import response
from .chains.run import ChainSettings, ProgressLine, chains_of_rank, gather_chain_results, run_chains
from .chains.samplers import make_sampler
from .model import hexagonal_packing, rectangular_packing
from .store.hdf5 import check_writable, write_run

RHAT_LIMIT = 1.01


def build_polytope(scene, overload=None):
    """The scene's ensemble; ``overload=0`` gives its reference ensemble."""
    kw = scene.packing_kwargs()
    if overload is not None:
        kw["overload"] = overload
    builder = hexagonal_packing if scene.kind == "hexagonal" else rectangular_packing
    return builder(**kw)


def chain_settings(scene) -> ChainSettings:
    return ChainSettings(method=scene["sampler.method"], sweeps=scene["sampler.sweeps"],
                         burn_in=scene["sampler.burn_in"], seed=scene["sampler.seed"],
                         n_batches=scene["sampler.batches"],
                         refresh_every=scene["sampler.refresh_every"])


def _warm_up(polytope, method, rows):
    """Compile (or load from numba's cache) the kernels before the clock starts."""
    if polytope.exact_point:
        return
    sampler = make_sampler(method, polytope)
    state = sampler.init(polytope.t0, np.random.default_rng(0))
    sampler.step(state, 1)
    sampler.refresh(state)
    settings = ChainSettings(method, 1, 0, 0, n_batches=1, refresh_every=1)
    run_chains(polytope, settings, [0], 0, rows[:1])


def _sample(polytope, scene, ensemble, rows, comm, stream, label):
    """Summaries and bookkeeping of one ensemble over all ranks."""
    if polytope.exact_point:
        return exact_summary(polytope.C[rows] @ polytope.t0 + polytope.w0[rows]), dict(steps=0)
    settings = chain_settings(scene)
    mine = chains_of_rank(scene["sampler.chains"], comm.rank, comm.size)
    progress = ProgressLine(label, scene["sampler.chains"], stream) if comm.rank == 0 else None
    local = run_chains(polytope, settings, mine, ensemble, rows, progress)
    results = gather_chain_results(comm, local)
    info = dict(
        steps=sum(r.steps for r in results),
        max_drift=max(r.max_drift for r in results),
        max_violation=max(r.max_violation for r in results),
        degenerate=sum(r.degenerate for r in results),
        acceptance=sum(r.accepted for r in results) / max(1, sum(r.batches.count.sum() for r in results) * polytope.dim),
        radius=np.array([r.radius for r in results]),
        chains=results,
    )
    return summarize_chains(results), info


def run_scene(scene, comm, out_path=None, force=False, stream=sys.stderr) -> dict:
    """Run a scene on all ranks of ``comm`` and write its output file from rank 0.

    Parameters
    ----------
    scene : Scene
    comm : communicator
        ``mpi4py.MPI.COMM_WORLD`` under mpirun, or ``COMM_SELF``.
    out_path : str, optional
        Overrides ``output.path``.
    force : bool
        Replace an existing output file.
    stream : file
        Where rank 0 prints progress lines.

    Returns
    -------
    dict
        The datasets and attributes written, on every rank.
    """
    out_path = out_path or scene["output.path"]
    if comm.rank == 0:
        check_writable(out_path, force)
    L, M = scene["packing.layers"], scene["packing.width"]
    F = float(scene["load.overload"])
    p, w = float(scene["load.pressure"]), float(scene["load.gravity"])
    depths = scene.recorded_depths()
    rows = np.concatenate([(z - 1) * M + np.arange(M) for z in depths])
    method = scene["sampler.method"]

    loaded_poly = build_polytope(scene)
    sampled_reference = scene["sampler.baseline"] == "sampled"
    ref_poly = build_polytope(scene, overload=0.0) if sampled_reference else None
    _warm_up(loaded_poly, method, rows)

    comm.barrier()
    start = time.perf_counter()
    loaded, loaded_info = _sample(loaded_poly, scene, 0, rows, comm, stream, "loaded")
    if sampled_reference:
        reference, ref_info = _sample(ref_poly, scene, 1, rows, comm, stream, "reference")
    else:
        reference = exact_summary(np.repeat(p + (np.asarray(depths) - 1) * w, M))
        ref_info = dict(steps=0)
    wall = comm.allreduce(time.perf_counter() - start, op=_max_op())

    G, G_err = response(loaded, reference, F)
    warnings = _warnings(scene, loaded, reference, loaded_poly)

    def grid(values, fill=np.nan):
        out = np.full(L * M, fill)
        out[rows] = values
        return out.reshape(L, M)

    datasets = {
        "/geometry/x": loaded_poly.x,
        "/geometry/z": np.arange(1, L + 1),
        "/geometry/recorded": np.isin(np.arange(1, L + 1), depths),
        "/response/G": grid(G),
        "/response/G_err": grid(G_err),
    }
    group_attrs = {}
    for name, summary, info in (("loaded", loaded, loaded_info), ("reference", reference, ref_info)):
        g = f"/ensembles/{name}"
        datasets[f"{g}/mean_W"] = grid(summary.mean)
        datasets[f"{g}/mcse_W"] = grid(summary.mcse)
        datasets[f"{g}/ess_W"] = grid(summary.ess)
        datasets[f"{g}/rhat_W"] = grid(summary.rhat)
        datasets[f"{g}/var_W"] = grid(summary.var)
        attrs_g = {"sampled": not summary.exact, "draws": summary.draws}
        if "chains" in info:
            chains = info["chains"]
            datasets[f"/chains/{name}/batch_count"] = np.array([r.batches.count for r in chains])
            datasets[f"/chains/{name}/batch_mean"] = np.array([r.batches.mean for r in chains])
            datasets[f"/chains/{name}/batch_m2"] = np.array([r.batches.m2 for r in chains])
            datasets[f"/chains/{name}/final_t"] = np.array([r.t for r in chains])
            datasets[f"/chains/{name}/recorded_grains"] = rows
            attrs_g.update(max_slack_drift=info["max_drift"], max_violation=info["max_violation"],
                           degenerate_chords=info["degenerate"], acceptance=info["acceptance"])
            if method == "ball-walk":
                datasets[f"/chains/{name}/radius"] = info["radius"]
        group_attrs[g] = attrs_g

    attrs = {
        "scene": scene.to_toml(),
        "version": __version__,
        "ranks": comm.size,
        "wall_seconds": wall,
        "steps": int(loaded_info["steps"] + ref_info["steps"]),
        "baseline": "sampled" if sampled_reference else "exact-symmetry",
        "writer": "gather",
        "estimator": "exact" if loaded_poly.exact_point else "point",
        "stop_reason": "sweeps",
        "warnings": warnings,
        "method": method,
    }
    if comm.rank == 0:
        write_run(out_path, datasets, attrs, group_attrs)
    comm.barrier()
    return {"datasets": datasets, "attrs": attrs, "path": str(out_path)}


def _max_op():
    try:
        from mpi4py import MPI
        return MPI.MAX
    except ImportError:  # pragma: no cover - mpi4py is a dependency
        return max


def _warnings(scene, loaded, reference, polytope) -> list[str]:
    out = []
    if polytope.exact_point:
        out.append("mu = 0: the ensemble is a single point; it was computed exactly, nothing sampled")
    for name, s in (("loaded", loaded), ("reference", reference)):
        if s.exact:
            continue
        finite = s.rhat[np.isfinite(s.rhat)]
        if finite.size and finite.max() > RHAT_LIMIT:
            out.append(f"{name}: worst R-hat {finite.max():.3f} > {RHAT_LIMIT}: not converged, "
                       "error bars are not to be trusted")
        ess = s.ess[np.isfinite(s.ess)]
        if ess.size and ess.min() < 100:
            out.append(f"{name}: smallest ESS {ess.min():.0f} < 100: MCSE is itself uncertain")
    return out
