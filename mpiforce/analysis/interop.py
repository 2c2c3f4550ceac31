"""The stored traces as an arviz InferenceData (netCDF), for every arviz plot."""

from __future__ import annotations

from pathlib import Path

from ..errors import SceneError
from ..store import check_space, check_writable, read_result, written_new


def to_inference_data(run):
    """InferenceData with one posterior variable per sampled ensemble.

    ``W_loaded`` (and ``W_reference`` when the baseline was sampled) have
    dims ``(chain, draw, grain)``; coordinates ``grain_z`` and ``grain_x``
    give each recorded grain's depth and position.

    Parameters
    ----------
    run : RunResult
    """
    import arviz as az
    import numpy as np
    posterior, coords = {}, None
    M = run.x.shape[1]
    for name, ens in run.ensembles.items():
        if ens.chains is None:
            continue
        draws = int(np.min(ens.chains.trace_draws))
        if draws < 1:
            raise SceneError("export-arviz: the run stored no trace draws yet")
        posterior[f"W_{name}"] = ens.chains.trace[:, :draws]
        coords = {"grain": ens.chains.recorded_grains}
    if not posterior:
        raise SceneError("export-arviz: the run has no stored traces (nothing was sampled)")
    idata = az.from_dict(posterior=posterior, coords=coords, dims={k: ["grain"] for k in posterior})
    idata.posterior = idata.posterior.assign_coords(
        grain_z=("grain", coords["grain"] // M + 1), grain_x=("grain", run.x.ravel()[coords["grain"]]))
    thin = int(run.loaded.chains.trace_thin[0]) if run.loaded.chains is not None else 1
    idata.posterior.attrs.update(thin_sweeps=thin, mpiforce_scene=str(run.scene))
    return idata


def export_arviz(run_path, out_path, force: bool = False) -> Path:
    """Write the run's traces as an arviz netCDF file; returns its path.

    An existing ``out_path`` is replaced only with ``force``; the run file
    itself never.  The file is written to ``OUT.partial`` and renamed.
    """
    out_path = check_writable(out_path, force=force, inputs=[run_path])
    idata = to_inference_data(read_result(run_path))
    # HDF5 under h5netcdf can crash on a full disk, so the room is checked first (uncompressed size).
    check_space(out_path, idata.posterior.nbytes + 2 ** 18)
    with written_new(out_path, force) as tmp:
        idata.to_netcdf(str(tmp))
    return out_path
