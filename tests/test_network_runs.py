"""Network scenes through the command line and the run unchanged: every sampler, the output's network datasets,
checkpoints and resume, the target stop, the report and the exports (docs/networks.md)."""

import h5py
import numpy as np
import pytest

from conftest import scene_text
from mpiforce import load_scene, read_result, run_scene
from mpiforce.analysis.network import force_distribution, grain_stress
from mpiforce.cli import main
from mpiforce.harness.networks import pile_network, rectangular_network
from mpiforce.store import write_network_file

SAMPLER = {"chains": 2, "sweeps": 400, "burn_in": 50, "seed": 7, "trace_draws": 40}


@pytest.fixture
def network_scene(tmp_path):
    """``network_scene(arrays, mu, sampler=..., load=...) -> (scene path, output path)``."""
    def make(arrays=None, mu=0.5, sampler=None, load=None, name="net"):
        write_network_file(tmp_path / f"{name}.npz", rectangular_network(2, 3) if arrays is None else arrays)
        out = tmp_path / f"{name}.h5"
        path = tmp_path / f"{name}.toml"
        path.write_text(scene_text(name, packing={"kind": "network", "file": f"{name}.npz", "mu": mu},
                                   load={"overload": 2.0, "grain": 1, **(load or {})},
                                   sampler={**SAMPLER, **(sampler or {})}, output={"path": str(out)}))
        return path, out
    return make


@pytest.mark.parametrize("method", ["coordinate-hit-and-run", "hit-and-run", "ball-walk"])
def test_every_sampler_writes_the_network_layout(comm, network_scene, method):
    scene, out = network_scene(sampler={"method": method})
    assert main(["run", str(scene)], comm=comm) == 0
    r = read_result(out)
    n, K = 6, 12
    assert r.G.shape == r.x.shape == (1, n) and r.loaded.mean_W.shape == (1, n)
    assert r.baseline == "sampled" and r.method == method
    for ens in (r.loaded, r.reference):
        assert ens.mean_f.shape == ens.mcse_f.shape == (2 * K,)
        assert (ens.mean_f[:K] > 0).all() and (ens.mcse_f >= 0).all()
    assert r.network.position.shape == (n, 2) and len(r.network.force) == 2 * K
    assert r.network.force[0].startswith("N c0") and r.network.force[K].startswith("T c0")
    # Balance in the mean: the loaded grain (top, x = 0) passes its load 1 + F down its two lower contacts.
    np.testing.assert_allclose(r.loaded.mean_W[0, :3], [1.0, 3.0, 1.0])
    np.testing.assert_allclose(r.G[0, :3], [0.0, 1.0, 0.0], atol=1e-12)
    with h5py.File(out) as f:
        for name in ("geometry/position", "geometry/normal", "ensembles/loaded/mean_f", "ensembles/reference/mcse_f",
                     "ensembles/loaded/P_f", "ensembles/reference/stress"):
            ds = f[name]
            assert ds.attrs["units"] and len(ds.attrs["description"]) > 20
            assert all(len(d) == 1 and d.label for d in ds.dims), name
    if method == "coordinate-hit-and-run":
        import xarray as xr
        tree = xr.open_datatree(out, engine="h5netcdf", phony_dims="sort")
        assert not [d for node in tree.subtree for v in node.ds.variables.values() for d in v.dims
                    if d.startswith("phony_dim")]
        assert tree["ensembles/loaded"]["mean_f"].dims == ("force",)


def test_a_frictionless_network_runs_and_its_forces_balance(comm, network_scene):
    scene, out = network_scene(pile_network([5], gravity=0.3), mu=0.0, load={"grain": 2})
    assert main(["run", str(scene), "--set", "sampler.sweeps=2000"], comm=comm) == 0
    r = read_result(out)
    assert r.loaded.mean_f.shape == (4 + 10,)  # normal forces only: 4 contacts, 10 pegs
    sigma = grain_stress(r)
    np.testing.assert_allclose(sigma[:, 0, 1], sigma[:, 1, 0], atol=1e-12)  # central forces: symmetric
    assert (sigma[:, 1, 1] > 0).all()  # every grain carries its load: compression positive
    # The pegs' vertical forces add up to the total load in every draw, hence in the mean.
    pegs = r.loaded.mean_f[4:]
    np.testing.assert_allclose(pegs.sum() * np.sqrt(3) / 2, 5 * (1.0 + 0.3) + 2.0, rtol=1e-9)  # p, w, F


def test_stopped_and_resumed_network_run_is_bit_identical(tmp_path, comm, network_scene):
    from test_checkpoint import StopAfter
    scene, out = network_scene(sampler={"checkpoint_every": 50})
    plan = load_scene(scene)
    ref = tmp_path / "ref.h5"
    run_scene(plan, comm, out_path=ref)
    assert run_scene(plan, comm, out_path=out, should_stop=StopAfter(3)).status == "stopped"
    assert run_scene(plan, comm, out_path=out, resume=True).status == "complete"
    a, b = read_result(ref), read_result(out)
    for name in ("loaded", "reference"):
        np.testing.assert_array_equal(a.ensembles[name].mean_f, b.ensembles[name].mean_f)
    np.testing.assert_array_equal(a.G, b.G)


def test_a_checkpoint_of_another_network_file_is_refused(tmp_path, comm, network_scene):
    from test_checkpoint import StopAfter
    from mpiforce import SceneError
    scene, out = network_scene()
    run_scene(load_scene(scene), comm, out_path=out, should_stop=StopAfter(2))
    changed = rectangular_network(2, 3)
    changed["external"] = 1.5 * changed["external"]
    write_network_file(tmp_path / "net.npz", changed)  # same name, other contents
    with pytest.raises(SceneError, match="network_sha256"):
        run_scene(load_scene(scene), comm, out_path=out, resume=True)


@pytest.mark.slow
def test_target_stop_judges_the_grains_W(comm, network_scene):
    scene, out = network_scene(rectangular_network(3, 3), sampler={
        "target_G_err": 0.05, "sweeps": 2000, "max_sweeps": 40000, "chains": 4, "trace_draws": 1000,
        "burn_in": 2000, "overrelaxation": 0.95, "slow_directions": 4})
    assert main(["run", str(scene)], comm=comm) == 0
    r = read_result(out)
    assert r.stop_reason == "target" and 0 < np.nanmax(r.G_err) <= 0.05
    scene, out = network_scene(sampler={"target_G_err": 1e-6, "sweeps": 200, "max_sweeps": 400}, name="hard")
    assert main(["run", str(scene)], comm=comm) == 0
    assert read_result(out).stop_reason == "max_sweeps"


@pytest.mark.report
@pytest.mark.slow
def test_report_and_exports_of_a_network_run(tmp_path, comm, network_scene, capsys):
    scene, out = network_scene()
    assert main(["run", str(scene)], comm=comm) == 0
    assert main(["report", str(out), "-o", str(tmp_path / "rep")], comm=comm) == 0
    for name in ("network_forces.png", "network_G.png", "force_distribution.png", "stress_map.png", "report.html"):
        assert (tmp_path / "rep" / name).stat().st_size > 1000, name
    assert main(["export-arviz", str(out), "-o", str(tmp_path / "a.nc")], comm=comm) == 0
    import arviz as az
    idata = az.from_netcdf(tmp_path / "a.nc")
    assert idata.posterior["f_loaded"].sizes["force"] == 24  # every W of this network is fixed by balance
    assert main(["export", str(scene), "-o", str(tmp_path / "p.npz")], comm=comm) == 0
    with np.load(tmp_path / "p.npz") as z:
        assert z["A"].shape == (24, 6) and z["D"].shape == (24, 6)
    r = read_result(out)
    edges, p, err = force_distribution(r)
    assert np.isclose((p * np.diff(edges)).sum(), 1.0, atol=0.02) and (err >= 0).all()
    # The file's P_f and stress are the analysis' own, from the same traces and mean forces.
    np.testing.assert_allclose(r.loaded.P_f, p)
    np.testing.assert_allclose(r.loaded.P_f_err, err)
    np.testing.assert_allclose(r.network.f_bin, 0.5 * (edges[1:] + edges[:-1]))
    s = grain_stress(r, "reference")
    np.testing.assert_allclose(r.reference.stress, np.column_stack([s[:, 0, 0], s[:, 1, 1], s[:, 0, 1]]), atol=1e-12)


@pytest.mark.e2e
def test_the_generator_writes_a_network_with_an_ensemble(tmp_path):
    """scripts/generate_packing.py: a small FIRE packing under gravity, frictionless and frictional."""
    import subprocess
    import sys
    from pathlib import Path
    from mpiforce.model import Network, NetworkLoad, network_packing
    from mpiforce.store import read_network_file
    script = Path(__file__).resolve().parents[1] / "scripts" / "generate_packing.py"
    out = subprocess.run([sys.executable, str(script), "-n", "40", "--gravity", "0.02", "-o", str(tmp_path / "p.npz")],
                         capture_output=True, text=True, check=True).stdout
    grain = int(out.split("top-centre grain ")[1].split()[0])
    net = Network.from_arrays(read_network_file(tmp_path / "p.npz"))
    assert abs(net.external[:, 0].sum()) < 1e-15  # the walls' fixed forces cancel
    for mu in (0.0, 0.5):
        P = network_packing(net, mu=mu).polytope(NetworkLoad(0.01, grain))
        assert P.dim > 0 and P.max_violation(P.t0) < 0
