"""The stored traces as an arviz InferenceData (netCDF), for every arviz plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..store import ENSEMBLES, OutputLock, check_space, check_writable, describe, read_result, written_new


def to_inference_data(run):
    """InferenceData of a run: the traces and the response per draw, with named spatial dims, and the run's estimates.

    - ``posterior``: ``W_loaded`` (and ``W_reference`` when the baseline was
      sampled) and ``G``, dims ``(chain, draw, z, j)``.  ``G`` of a draw is
      ``(W_loaded - W_reference) / F`` with the reference's draw of the same
      chain and index (independent chains: the pairs are draws of the
      difference), or the exact reference where the baseline is exact.
      ``j`` is the grain's index in its layer and the coordinate ``x(z, j)``
      its position (``x`` differs between layers, which are shifted by half
      a spacing).  Only real draws (the trace's NaN padding is cut); layers
      whose ``W`` is the same in every draw of every exported ensemble (the
      loaded top layer, say) are left out, and the attribute
      ``constant_layers`` lists them.
    - The draws are the run's stored trace: every ``thin_sweeps``-th
      recorded sweep.  With ``thin_sweeps = 1`` (``sampler.trace_draws`` at
      least ``sampler.sweeps``) they are every recorded draw, and
      ``az.summary``'s ``mcse_mean`` estimates the run's ``mcse_W``.
      Otherwise it is the error of the mean of the thinned draws only,
      larger than ``mcse_W`` (which uses every sweep) by about
      ``sqrt(ess_W / ess_bulk_W)`` where the thinning exceeds ``tau``; the
      attribute ``mcse_note`` says so with the run's own ratio, and the
      run's ``mcse_W`` and ``G_err`` are in ``constant_data``.
    - ``constant_data``: over every depth, dims ``(z, j)``: ``G``, ``G_err``,
      ``x`` and each ensemble's ``mean_W`` and ``mcse_W`` (the reference's
      exact where the baseline is).
    - Attributes: the scene (TOML), version, baseline, stop reason,
      thinning, warnings; each variable and coordinate has ``units`` and
      ``description`` (those of the run file,
      :func:`~mpiforce.store.describe`).

    Parameters
    ----------
    run : RunResult
    """
    import arviz as az
    forces = _force_traces(run)
    traces, varying = _traces_by_layer(run, allow_constant=bool(forces))
    depths = np.asarray(run.z)[run.recorded]
    posterior = {f"W_{name}": t[:, :, varying] for name, t in traces.items() if varying.any()}
    if varying.any():
        posterior["G"] = _G_draws(run, traces)[:, :, varying]
    posterior.update(forces)  # a network's every force
    constant = _constant_data(run)
    idata = az.from_dict(posterior=posterior, constant_data=constant,
                         coords={"z": depths[varying], "j": np.arange(run.x.shape[1])},
                         dims={**{k: ["force"] if k.startswith("f_") else ["z", "j"] for k in posterior},
                               **{k: ["z_all", "j"] for k in constant}})
    if varying.any():
        idata.posterior = idata.posterior.assign_coords(x=(("z", "j"), run.x[run.recorded][varying]))
    if forces:
        idata.posterior = idata.posterior.assign_coords(force_label=(("force",), list(run.network.force)))
    idata.constant_data = idata.constant_data.rename({"z_all": "z"}).assign_coords(z=np.asarray(run.z))
    units = describe("trace", ENSEMBLES[0])[0]
    thin = _thin(run)
    for name in posterior:
        if name == "G":
            idata.posterior[name].attrs.update(units=describe("G")[0], description=(
                "the response of one draw, (W_loaded - W_reference) / F, the reference's draw of the same chain "
                "and index, or the exact reference mean where the baseline is exact"))
        elif name.startswith("f_"):
            idata.posterior[name].attrs.update(units=units, description=(
                f"draws of every force of the network (see the coordinate force_label), {name[2:]} ensemble"))
        else:
            idata.posterior[name].attrs.update(units=units, description=(
                f"draws of W, the vertical force on grain (z, j) from above ({name[2:]} ensemble), every "
                f"{thin}-th recorded sweep"))
    for name in constant:
        units, description, _ = describe(*_CONSTANT_SOURCES[name])
        idata.constant_data[name].attrs.update(units=units, description=description)
    coordinates = {"z": ("layer", describe("z")[1]), "j": describe("j")[:2], "x": describe("x")[:2],
                   "chain": ("1", "global chain index"),
                   "draw": ("1", f"stored draw; draw d is recorded sweep (d + 1) * {thin} - 1 after burn-in")}
    for group in (idata.posterior, idata.constant_data):
        for name, (units, description) in coordinates.items():
            if name in group.coords:
                group[name].attrs.update(units=units, description=description)
    attrs = _run_attributes(run)
    attrs["constant_layers"] = [int(z) for z in depths[~varying]]
    attrs["mcse_note"] = mcse_note(run)
    for group in (idata.posterior, idata.constant_data):
        group.attrs.update(attrs)
    return idata


def _thin(run) -> int:
    return int(run.loaded.chains.trace_thin[0]) if run.loaded.chains is not None else 1


def _G_draws(run, traces) -> np.ndarray:
    """``(W_loaded - W_reference) / F`` per draw, ``(chain, draw, recorded depth, j)``."""
    import tomllib
    overload = float(tomllib.loads(str(run.scene))["load"]["overload"])
    loaded_name, reference_name = ENSEMBLES
    loaded = traces[loaded_name]
    if reference_name in traces:
        reference = traces[reference_name]
        n = min(loaded.shape[1], reference.shape[1])
        if reference.shape[0] != loaded.shape[0]:
            raise SceneError("export-arviz: the two ensembles have different numbers of chains")
        return (loaded[:, :n] - reference[:, :n]) / overload
    exact = run.reference.mean_W[run.recorded]
    return (loaded - exact[None, None]) / overload


def mcse_note(run) -> str:
    """What ``az.summary``'s ``mcse_mean`` of the exported draws is, against the run's ``mcse_W`` (an attribute)."""
    thin = _thin(run)
    if thin == 1:
        return ("every recorded sweep is a draw (thin_sweeps = 1): az.summary's mcse_mean estimates the run's "
                "mcse_W (batch means) with another estimator of the same quantity")
    loaded = run.loaded
    ratio = np.sqrt(loaded.ess_W / loaded.ess_bulk_W) if loaded.ess_bulk_W is not None else np.full(1, np.nan)
    ratio = ratio[np.isfinite(ratio)]
    said = f"{np.median(ratio):.2f}" if ratio.size else "n/a"
    return (f"the draws are every {thin}-th recorded sweep (the run keeps at most sampler.trace_draws a chain): "
            "az.summary's mcse_mean is the error of the mean of these draws only, not of the run's mean over every "
            f"sweep; it is larger than the run's mcse_W by about sqrt(ess_W / ess_bulk_W), here {said} (median over "
            "the loaded ensemble's grains). Use constant_data's mcse_W and G_err for the run's errors, or run with "
            "sampler.trace_draws >= sampler.sweeps to export every draw")


# constant_data variable -> the run's field it copies, (field, ensemble), for the store's units and descriptions
_CONSTANT_SOURCES = {"G": ("G", None), "G_err": ("G_err", None), "x": ("x", None),
                     **{f"{key}_{name}": (key, name) for name in ENSEMBLES for key in ("mean_W", "mcse_W")}}


def _force_traces(run) -> dict:
    """A network run's stored draws of every force, ``{"f_<ensemble>": (chain, draw, force)}``; {} for a lattice."""
    if run.network is None:
        return {}
    n = run.x.shape[0] * run.x.shape[1]
    out = {}
    for name, ens in run.ensembles.items():
        if ens.chains is None:
            continue
        draws = int(np.min(ens.chains.trace_draws))
        past = np.asarray(ens.chains.recorded_grains) >= n
        if draws >= 1 and past.any():
            out[f"f_{name}"] = ens.chains.trace[:, :draws][:, :, past]
    return out


def _traces_by_layer(run, allow_constant: bool = False) -> tuple[dict, np.ndarray]:
    """Each sampled ensemble's real trace draws as ``(chain, draw, recorded depth, j)``, and which depths vary."""
    M = run.x.shape[1]
    depths = np.asarray(run.z)[run.recorded]
    traces = {}
    for name, ens in run.ensembles.items():
        if ens.chains is None:
            continue
        draws = int(np.min(ens.chains.trace_draws))
        if draws < 1:
            raise SceneError("export-arviz: the run stored no trace draws yet")
        grains = np.asarray(ens.chains.recorded_grains)
        on_grid = grains < len(run.z) * M  # a network also records its forces, past the grid
        if not np.array_equal(grains[on_grid], ((depths - 1)[:, None] * M + np.arange(M)).ravel()):
            raise SceneError("export-arviz: the run's recorded grains are not whole layers")
        trace = ens.chains.trace[:, :draws][:, :, on_grid]
        traces[name] = trace.reshape(trace.shape[0], draws, len(depths), M)
    if not traces:
        raise SceneError("export-arviz: the run has no stored traces (nothing was sampled)")
    varying = np.zeros(len(depths), bool)
    for t in traces.values():
        varying |= np.ptp(t, axis=(0, 1)).max(axis=1) > 0
    if not varying.any() and not allow_constant:
        raise SceneError("export-arviz: every recorded layer is constant; there is nothing to diagnose")
    return traces, varying


def _constant_data(run) -> dict:
    """``G``, ``G_err``, ``x`` and both ensembles' ``mean_W`` and ``mcse_W``, each (L, M)."""
    out = {"G": run.G, "G_err": run.G_err, "x": run.x}
    for name, ens in run.ensembles.items():
        out[f"mean_W_{name}"] = ens.mean_W
        out[f"mcse_W_{name}"] = ens.mcse_W
    return out


def _run_attributes(run) -> dict:
    """What says which run the export came from (netCDF attributes: strings and numbers)."""
    thin = int(run.loaded.chains.trace_thin[0]) if run.loaded.chains is not None else 1
    return {"mpiforce_scene": str(run.scene), "mpiforce_version": str(run.version), "baseline": str(run.baseline),
            "stop_reason": str(run.stop_reason), "method": str(run.method), "thin_sweeps": thin,
            "warnings": "\n".join(run.warnings), "x_units": describe("x")[0]}


def export_arviz(run_path, out_path, force: bool = False) -> Path:
    """Write the run's traces as an arviz netCDF file; returns its path.

    An existing ``out_path`` is replaced only with ``force``; the run file
    itself never.  The file is written to a temporary name unique to the
    process and renamed, under ``OUT.lock``.
    """
    out_path = check_writable(out_path, force=force, inputs=[run_path])
    idata = to_inference_data(read_result(run_path))
    # HDF5 under h5netcdf can crash on a full disk, so the room is checked first (uncompressed size).
    check_space(out_path, sum(idata[group].nbytes for group in idata.groups()) + 2 ** 18)
    with OutputLock(out_path):
        check_writable(out_path, force=force, inputs=[run_path])  # again, under the lock
        with written_new(out_path, force) as tmp:
            idata.to_netcdf(str(tmp))
    return out_path
