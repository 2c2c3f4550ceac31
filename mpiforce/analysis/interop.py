"""The stored traces as an arviz InferenceData (netCDF), for every arviz plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..store.hdf5 import read_run


def to_inference_data(run: dict):
    """InferenceData with one posterior variable per sampled ensemble.

    ``W_loaded`` (and ``W_reference`` when the baseline was sampled) have
    dims ``(chain, draw, grain)``; coordinates ``grain_z`` and ``grain_x``
    give each recorded grain's depth and position.
    """
    import arviz as az
    posterior, coords = {}, None
    x = run["/geometry/x"]
    M = x.shape[1]
    for name in ("loaded", "reference"):
        key = f"/chains/{name}/trace"
        if key not in run:
            continue
        draws = int(np.min(run[f"/chains/{name}/trace_draws"]))
        if draws < 1:
            raise SceneError("export-arviz: the run stored no trace draws yet")
        posterior[f"W_{name}"] = run[key][:, :draws]
        grains = run[f"/chains/{name}/recorded_grains"]
        coords = {"grain": grains}
    if not posterior:
        raise SceneError("export-arviz: the run has no stored traces (nothing was sampled)")
    idata = az.from_dict(posterior=posterior, coords=coords, dims={k: ["grain"] for k in posterior})
    idata.posterior = idata.posterior.assign_coords(
        grain_z=("grain", coords["grain"] // M + 1), grain_x=("grain", x.ravel()[coords["grain"]]))
    thin = int(run["/chains/loaded/trace_thin"][0]) if "/chains/loaded/trace_thin" in run else 1
    idata.posterior.attrs.update(thin_sweeps=thin, mpiforce_scene=str(run["attrs"]["scene"]))
    return idata


def export_arviz(run_path, out_path) -> Path:
    """Write the run's traces as an arviz netCDF file; returns its path."""
    idata = to_inference_data(read_run(run_path))
    out_path = Path(out_path)
    tmp = out_path.with_name(out_path.name + ".partial")
    idata.to_netcdf(str(tmp))
    tmp.replace(out_path)
    return out_path
