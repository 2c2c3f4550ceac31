"""The grains' mean coarse-grained stress and its MCSE (mpiforce.analysis.network, docs/networks.md).

Exact stresses come from the exact centroid of small networks (d <= 6); the sampled stress must lie within
``K_SIGMA`` of its own batch-means MCSE, and a wrong network (external load 10% larger) must not.
"""

import numpy as np
import pytest

from mpiforce.analysis import summarize_chains
from mpiforce.analysis.network import grain_stress_mcse, stress, stress_map, stress_mcse
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.harness import exact_centroid
from mpiforce.harness.networks import pile_network, rectangular_network
from mpiforce.model import NetworkLoad, network_packing
from mpiforce.store import NetworkGeometry

K_SIGMA = 4.0
CASES = {
    "pile5-gravity": (pile_network([5], gravity=0.3), 0.0, 2.0, 1),
    "rect-L2-M3-frictional": (rectangular_network(2, 3), 0.5, 2.0, 1),
}


def _geometry(pk):
    net = pk.network
    return NetworkGeometry(position=net.position, radius=net.radius, external=net.external, contacts=net.contacts,
                           supports=net.supports, support_normal=net.support_normal, normal=net.normals(),
                           force=pk.force_labels())


def _sampled_stress(P, seed):
    rows = P.packing.recorded_rows()
    res = run_chains(P, ChainSettings("coordinate-hit-and-run", 20000, 500, seed), range(4), 0, rows)
    n = P.packing.width
    mean_f = summarize_chains(res).mean[n:]
    geo = _geometry(P.packing)
    sigma = stress(geo, mean_f)
    mean = np.column_stack([sigma[:, 0, 0], sigma[:, 1, 1], 0.5 * (sigma[:, 0, 1] + sigma[:, 1, 0])])
    return mean, stress_mcse(geo, [r.batches.used()[:2] for r in res], np.arange(n, len(rows)))


def _exact_stress(P):
    f = P.forces(exact_centroid(P.A.toarray(), P.b, P.t0)[0])
    return (stress_map(_geometry(P.packing), len(f)) @ f).reshape(-1, 3)


@pytest.mark.parametrize("name", list(CASES))
def test_stress_map_is_the_stress(name):
    net, mu, F, grain = CASES[name]
    P = network_packing(net, mu=mu).polytope(NetworkLoad(F, grain))
    f = P.forces(P.t0)
    geo = _geometry(P.packing)
    s = stress(geo, f)
    np.testing.assert_allclose((stress_map(geo, len(f)) @ f).reshape(-1, 3),
                               np.column_stack([s[:, 0, 0], s[:, 1, 1], 0.5 * (s[:, 0, 1] + s[:, 1, 0])]), atol=1e-12)


@pytest.mark.parametrize("name", list(CASES))
def test_sampled_stress_is_exact_within_its_mcse(name):
    net, mu, F, grain = CASES[name]
    P = network_packing(net, mu=mu).polytope(NetworkLoad(F, grain))
    exact = _exact_stress(P)
    mean, mcse = _sampled_stress(P, seed=5)
    varying = mcse > 1e-12
    assert varying.sum() >= 3
    z = (mean - exact)[varying] / mcse[varying]
    assert np.max(np.abs(z)) < K_SIGMA, f"{name}: worst |z| {np.max(np.abs(z)):.2f}"
    np.testing.assert_allclose(mean[~varying], exact[~varying], atol=1e-9)
    # Negative control: a network whose external load is 10% larger, against the right exact answer.
    wrong = network_packing(dict(net, external=1.1 * net["external"]), mu=mu).polytope(NetworkLoad(F, grain))
    mean_w, mcse_w = _sampled_stress(wrong, seed=5)
    assert np.max(np.abs((mean_w - exact)[varying] / mcse_w[varying])) > K_SIGMA


def test_the_run_file_stores_the_stress_mcse(comm, tmp_path):
    from conftest import scene_text

    from mpiforce import read_result
    from mpiforce.cli import main
    from mpiforce.store import write_network_file
    write_network_file(tmp_path / "net.npz", rectangular_network(2, 3))
    scene = tmp_path / "net.toml"
    scene.write_text(scene_text("net", packing={"kind": "network", "file": "net.npz", "mu": 0.5},
                                load={"overload": 2.0, "grain": 1},
                                sampler={"chains": 2, "sweeps": 400, "burn_in": 50, "seed": 7},
                                output={"path": str(tmp_path / "net.h5")}))
    assert main(["run", str(scene)], comm=comm) == 0
    r = read_result(tmp_path / "net.h5")
    for name in ("loaded", "reference"):
        ens = r.ensembles[name]
        assert ens.stress_mcse.shape == ens.stress.shape == (6, 3)
        assert (ens.stress_mcse[:, 1] > 0).any()
        np.testing.assert_allclose(grain_stress_mcse(r, name), ens.stress_mcse, rtol=1e-10)


# -- the CSV contact list: one line per malformed input ------------------------------------------------------

GOOD_CSV = ["kind,i,j,nx,ny", "grain,0,,0.0,0.0", "grain,1,,1.0,0.0", "radius,0,,0.5,", "radius,1,,0.5,",
            "external,1,,0.0,-1.0", "contact,0,1,,", "support,0,,1.0,0.0", "support,1,,0.0,1.0"]


@pytest.mark.parametrize("change,match", [
    (("grain,1,,2.0,0.0",), ":10: a second grain row for grain 1"),
    (("radius,1,,0.6,",), ":10: a second radius row for grain 1"),
    (("external,1,,0.0,-2.0",), ":10: a second external row for grain 1"),
    (("contact,0,,,",), ":10: this contact row needs j"),
    (("support,,,0.0,1.0",), ":10: this support row needs i"),
    (("external,0,,1.0,",), ":10: this external row needs nx, ny"),
    (("wall,0,,1.0,0.0",), ":10: unknown kind 'wall'"),
    (("contact,0,1",), ":10: expected 5 fields"),
    (("contact,0,x,,",), ":10: i, j must be integers"),
    (("grain,3,,5.0,0.0", "radius,3,,0.5,"), "number the grains 0..n-1"),
    (("radius,7,,0.5,",), "names grain 7, which has no grain row"),
    (("grain,2,,5.0,0.0",), "grain 2 has no radius row"),
    (("grain,2,,,",), ":10: this grain row needs nx, ny"),
    (("periodic_x,,,4.0,", "periodic_x,,,5.0,"), ":11: a second periodic_x row"),
])
def test_malformed_csv_rows_are_refused_with_their_line(tmp_path, change, match):
    from mpiforce import SceneError
    from mpiforce.store import read_network_file
    path = tmp_path / "net.csv"
    path.write_text("\n".join(GOOD_CSV + list(change)) + "\n")
    with pytest.raises(SceneError) as exc:
        read_network_file(path)
    text = str(exc.value)
    assert match in text and "\n" not in text


def test_a_wellformed_csv_is_a_network(tmp_path):
    from mpiforce.model import Network
    from mpiforce.store import read_network_file
    path = tmp_path / "net.csv"
    path.write_text("\n".join(GOOD_CSV + ["periodic_x,,,4.0,"]) + "\n")
    net = Network.from_arrays(read_network_file(path))
    assert net.n_grains == 2 and net.periodic_x == 4.0 and net.external[1, 1] == -1.0
