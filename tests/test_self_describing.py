"""Files that describe themselves: units, descriptions and named dimensions in the HDF5 file; the arviz
export with named spatial dims, the response and the reference ensemble."""

import h5py
import numpy as np
import pytest

from conftest import scene_text
from helpers import finished_run

from mpiforce import read_result

SAMPLER = dict(chains=2, sweeps=600, burn_in=50, seed=5, trace_draws=40)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Run files: sampled baseline (all depths), exact baseline with depths 2 and 4 only."""
    tmp = tmp_path_factory.mktemp("selfdesc")
    scenes = {"sampled": dict(sampler={**SAMPLER, "baseline": "sampled"}),
              "subset": dict(sampler={**SAMPLER, "layers": [2, 4]})}
    out = {}
    for name, sections in scenes.items():
        out[name] = finished_run(tmp, scene_text(name, packing={"kind": "hexagonal", "layers": 4},
                                                 load={"overload": 5.0}, **sections), f"{name}.h5")
    return out


def datasets(f):
    names = []
    f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
    return names


@pytest.mark.parametrize("which", ["sampled", "subset"])
def test_every_dataset_has_units_a_description_and_named_scaled_dims(runs, which):
    with h5py.File(runs[which]) as f:
        names = datasets(f)
        assert "chains/loaded/trace" in names and "geometry/x_order" in names
        for name in names:
            ds = f[name]
            assert ds.attrs["units"] and len(ds.attrs["description"]) > 20, name
            if not ds.is_scale:
                assert all(len(d) == 1 and d.label for d in ds.dims), name
        assert [d.label for d in f["response/G"].dims] == ["z", "j"]
        assert [d.label for d in f["chains/loaded/trace"].dims] == ["chain", "draw", "grain"]
        assert f["response/G"].attrs["units"] == "1" and f["ensembles/loaded/mean_W"].attrs["units"] == "force"
        assert f["ensembles/loaded/tau_W"].attrs["units"] == "sweeps"


def phony_dims(tree) -> list:
    """Axes to which h5netcdf had to invent a name (no dimension scale)."""
    return [(node.path, name, dim) for node in tree.subtree for name, var in node.ds.variables.items()
            for dim in var.dims if dim.startswith("phony_dim")]


def test_xarray_opens_the_file_with_named_axes(runs):
    import xarray as xr
    tree = xr.open_datatree(runs["sampled"], engine="h5netcdf", phony_dims="sort")
    assert phony_dims(tree) == []
    G = tree["response"]["G"]
    assert G.dims == ("z", "j") and G["z"].values.tolist() == [1, 2, 3, 4] and G.attrs["units"] == "1"
    assert tree["chains/loaded"]["trace"].dims == ("chain", "draw", "grain")
    assert tree["ensembles/reference"]["mean_W"].dims == ("z", "j")
    np.testing.assert_array_equal(G.values, read_result(runs["sampled"]).G)


def test_a_file_without_dimension_scales_gets_invented_axis_names(tmp_path):
    """Negative control for the check above."""
    import xarray as xr
    path = tmp_path / "plain.h5"
    with h5py.File(path, "w") as f:
        f["response/G"] = np.zeros((4, 9))
    assert len(phony_dims(xr.open_datatree(path, engine="h5netcdf", phony_dims="sort"))) == 2


def test_x_order_sorts_every_layer_for_plotting(runs):
    r = read_result(runs["sampled"])
    with h5py.File(runs["sampled"]) as f:
        order = f["geometry/x_order"][()]
    np.testing.assert_array_equal(order, r.x_order)
    xs = np.take_along_axis(r.x, order, axis=1)
    assert np.all(np.diff(xs, axis=1) > 0)
    assert np.any(np.diff(r.x, axis=1) < 0)  # negative control: lattice order jumps back at the seam


def test_trace_draws_say_where_the_padding_starts(runs):
    with h5py.File(runs["sampled"]) as f:
        trace, draws = f["chains/loaded/trace"][()], f["chains/loaded/trace_draws"][()]
        assert "NaN padding" in f["chains/loaded/trace"].attrs["description"]
    for c, n in enumerate(draws):
        assert 0 < n < trace.shape[1]  # a run of 600 sweeps fills 40 rows only partly after thinning
        assert np.all(np.isfinite(trace[c, :n])) and np.all(np.isnan(trace[c, n:]))


def test_arviz_export_has_spatial_dims_no_constant_layer_and_the_reference(runs, tmp_path):
    import arviz as az

    from mpiforce.analysis.arviz_export import export_arviz
    r = read_result(runs["sampled"])
    idata = az.from_netcdf(export_arviz(runs["sampled"], tmp_path / "t.nc"))
    post = idata.posterior
    assert post["W_loaded"].dims == ("chain", "draw", "z", "j") and "W_reference" in post
    assert post["z"].values.tolist() == [2, 3, 4] and post.attrs["constant_layers"] == [1]
    np.testing.assert_array_equal(post["x"].values, r.x[1:])
    assert post["W_loaded"].attrs["units"] == "force" and "[packing]" in post.attrs["mpiforce_scene"]
    summary = az.summary(idata, var_names=["W_loaded"], kind="diagnostics")
    assert len(summary) == 3 * 9 and np.all(np.isfinite(summary["r_hat"]))
    # arviz on the export agrees with the file's own rank R-hat (same draws, same layout).
    rhat = az.rhat(idata)["W_loaded"].values
    np.testing.assert_allclose(rhat, r.loaded.rhat_rank_W[1:], rtol=1e-12)
    const = idata.constant_data
    np.testing.assert_array_equal(const["G"].values, r.G)
    np.testing.assert_array_equal(const["mean_W_reference"].values, r.reference.mean_W)
    assert const["G_err"].attrs["units"] == "1" and const["z"].values.tolist() == [1, 2, 3, 4]


def test_arviz_export_of_recorded_depths_and_an_exact_reference(runs):
    from mpiforce.analysis.arviz_export import to_inference_data
    r = read_result(runs["subset"])
    idata = to_inference_data(r)
    assert "W_reference" not in idata.posterior  # exact baseline: no traces, its exact means are in constant_data
    assert idata.posterior["z"].values.tolist() == [2, 4] and idata.posterior.attrs["constant_layers"] == []
    np.testing.assert_array_equal(idata.constant_data["mcse_W_reference"].values[[1, 3]], 0.0)
    np.testing.assert_array_equal(idata.posterior["x"].values, r.x[[1, 3]])
