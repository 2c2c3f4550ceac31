"""The network kind (docs/networks.md): exact means on small networks, the rectangular lattice as a network,
the refusals of bad networks, and the scene keys.

Statistical checks are ``K_SIGMA`` times the run's own batch-means MCSE, each with a negative control
(a wrong model) that must fail.
"""

import math

import numpy as np
import pytest

from mpiforce import ParameterError, SceneError, rectangular_packing
from mpiforce.analysis import summarize_chains
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.harness import exact_centroid
from mpiforce.harness.networks import pile_network, rectangular_network
from mpiforce.model import Network, NetworkLoad, network_packing

K_SIGMA = 4.0
# name -> (network arrays, mu, F, loaded grain); every d <= 6
SMALL = {
    "pile3-frictionless": (pile_network([3]), 0.0, 1.5, 0),
    "pile5-gravity": (pile_network([5], gravity=0.3), 0.0, 2.0, 1),
    "pile2-frictional-radii": (pile_network([2], gravity=0.5, radii=[0.5, 0.3]), 0.4, 1.0, 0),
    "rect-L1-M3": (rectangular_network(1, 3), 0.5, 2.0, 1),
    "rect-L2-M3": (rectangular_network(2, 3), 0.5, 2.0, 1),
}


def sample(P, seed, sweeps=20000, chains=4):
    """Sampled means and MCSEs of every recorded row (every ``W``, then every force), as the run records them."""
    rows = P.packing.recorded_rows()
    res = run_chains(P, ChainSettings("coordinate-hit-and-run", sweeps, 500, seed), range(chains), 0, rows)
    return summarize_chains(res)


def exact_rows(P):
    """Exact ``[W; f]`` from the centroid, by exact cone decomposition."""
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    return np.concatenate([P.W(c).ravel(), P.forces(c)])


@pytest.fixture(scope="module", params=list(SMALL))
def small(request):
    net, mu, F, grain = SMALL[request.param]
    P = network_packing(net, mu=mu).polytope(NetworkLoad(F, grain))
    assert 1 <= P.dim <= 6
    return request.param, P, exact_rows(P)


def test_small_networks_mean_forces_match_the_exact_centroid(small):
    name, P, exact = small
    s = sample(P, seed=3)
    varying = s.mcse > 0
    z = (s.mean[varying] - exact[varying]) / s.mcse[varying]
    assert z.size >= P.dim
    assert np.max(np.abs(z)) < K_SIGMA, f"{name}: worst |z| = {np.max(np.abs(z)):.2f}"
    # The constant rows (top grains' W, forces fixed by balance) are exact.
    np.testing.assert_allclose(s.mean[~varying], exact[~varying], rtol=1e-9, atol=1e-9)


def test_negative_control_a_wrong_network_is_caught(small):
    """The same sampler against the exact answer of a network whose external load is 10% larger."""
    name, P, exact = small
    net, mu, F, grain = SMALL[name]
    wrong = dict(net, external=1.1 * net["external"])
    s = sample(network_packing(wrong, mu=mu).polytope(NetworkLoad(F, grain)), seed=3)
    varying = s.mcse > 0
    assert np.max(np.abs((s.mean[varying] - exact[varying]) / s.mcse[varying])) > K_SIGMA


@pytest.mark.parametrize("L,M", [(1, 3), (2, 3)])
def test_rectangular_lattice_as_a_network_is_the_same_polytope(L, M):
    """Exact: the network's forces at its centroid are the rectangular kind's forces at its own."""
    P = network_packing(rectangular_network(L, M), mu=0.5).polytope(NetworkLoad(2.0, (M - 1) // 2))
    R = rectangular_packing(L, M, mu=0.5, overload=2.0)
    assert P.dim == R.dim == L * M
    f = P.forces(exact_centroid(P.A.toarray(), P.b, P.t0)[0])
    fr = R.forces(exact_centroid(R.A.toarray(), R.b, R.t0)[0])
    K = P.packing.n_contacts
    # network order: lower contacts a, b grain by grain above the floor, then the floor's pegs a, b
    N = np.concatenate([fr[:L - 1, :, [0, 2]].ravel(), fr[L - 1][:, [0, 2]].ravel()])
    T = np.concatenate([fr[:L - 1, :, [1, 3]].ravel(), fr[L - 1][:, [1, 3]].ravel()])
    np.testing.assert_allclose(f[:K], N, atol=1e-9)
    np.testing.assert_allclose(f[K:], T, atol=1e-9)


def _G_network(L, M, mu, seed, sweeps):
    F = 2.0
    pk = network_packing(rectangular_network(L, M), mu=mu)
    loaded, ref = (sample(pk.polytope(NetworkLoad(f, (M - 1) // 2)), seed + e, sweeps) for e, f in enumerate((F, 0.0)))
    n = L * M
    return (loaded.mean[:n] - ref.mean[:n]) / F, np.hypot(loaded.mcse[:n], ref.mcse[:n]) / F


def _G_rectangular(L, M, mu, seed, sweeps):
    F = 2.0
    R = rectangular_packing(L, M, mu=mu, overload=F)
    res = run_chains(R, ChainSettings("coordinate-hit-and-run", sweeps, 500, seed), range(4), 0, np.arange(L * M))
    s = summarize_chains(res)
    return (s.mean - 1.0) / F, s.mcse / F  # exact baseline <W> = p = 1


def test_rectangular_lattice_as_a_network_gives_the_rectangular_G():
    """Sampled both ways at L = 3, M = 5 (the network's reference sampled, the lattice's exact)."""
    G, err = _G_network(3, 5, 0.5, 21, 15000)
    Gr, err_r = _G_rectangular(3, 5, 0.5, 31, 15000)
    varying = (err > 0) & (err_r > 0)
    assert varying.sum() == 5  # the third layer; the second is fixed by balance
    z = (G - Gr)[varying] / np.hypot(err, err_r)[varying]
    assert np.max(np.abs(z)) < K_SIGMA, z
    np.testing.assert_allclose(G[~varying], Gr[~varying], atol=1e-9)
    # Negative control: the lattice at another mu gives another G.
    Gw, err_w = _G_rectangular(3, 5, 0.2, 31, 15000)
    assert np.max(np.abs((G - Gw)[varying] / np.hypot(err, err_w)[varying])) > K_SIGMA


# -- refusals: one clear line each -------------------------------------------------------------------------

def _one_line(exc):
    text = str(exc.value)
    assert "\n" not in text and len(text) < 400
    return text


def _net(**changes):
    return {**pile_network([3]), **changes}


@pytest.mark.parametrize("changes,match", [
    (dict(contacts=np.array([[0, 1], [1, 1]])), "contact of a grain with itself"),
    (dict(contacts=np.array([[0, 1], [1, 7]])), "out of range"),
    (dict(supports=np.array([2, 2, 3, 3, 4, 4])), "out of range"),
    (dict(contacts=np.array([[0, -1]])), "out of range"),
    (dict(position=np.array([[0, 0], [1, np.nan], [2, 0]])), "must be finite"),
    (dict(external=np.array([[0, -1], [0, np.inf], [0, -1]])), "must be finite"),
    (dict(radius=np.array([0.5, 0.0, 0.5])), "must be > 0"),
    (dict(contacts=np.array([[0, 1], [1, 0]])), "listed twice"),
    (dict(support_normal=np.zeros((6, 2))), "support needs a direction"),
    (dict(position=np.zeros((3, 3))), "shape"),
    (dict(contacts=np.array([[0.5, 1]])), "integer"),
])
def test_bad_arrays_are_refused(changes, match):
    with pytest.raises(ParameterError) as exc:
        Network.from_arrays(_net(**changes))
    assert match in _one_line(exc)


def test_a_missing_array_is_refused():
    arrays = _net()
    del arrays["external"]
    with pytest.raises(ParameterError) as exc:
        Network.from_arrays(arrays)
    assert "no array 'external'" in _one_line(exc)


def test_unbalanceable_external_forces_are_refused():
    """A grain without any contact, pushed sideways."""
    arrays = _net(position=np.vstack([pile_network([3])["position"], [[9.0, 9.0]]]),
                  radius=np.full(4, 0.5), external=np.vstack([pile_network([3])["external"], [[1.0, 0.0]]]))
    with pytest.raises(ParameterError) as exc:
        network_packing(arrays).polytope(NetworkLoad(1.0, 0))
    assert "cannot be balanced" in _one_line(exc) and "grain 3" in str(exc.value)


def test_an_unbounded_ensemble_is_refused():
    """A grain between two opposite walls: their forces can grow together without limit."""
    arrays = dict(position=np.zeros((1, 2)), radius=np.ones(1), contacts=np.zeros((0, 2), int),
                  supports=np.array([0, 0, 0]), support_normal=np.array([[1.0, 0], [-1.0, 0], [0, 1.0]]),
                  external=np.array([[0.0, -1.0]]))
    with pytest.raises(ParameterError) as exc:
        network_packing(arrays)
    assert "unbounded" in _one_line(exc)
    # The same grain on the floor alone is bounded (a single point).
    ok = dict(arrays, supports=np.array([0]), support_normal=np.array([[0, 1.0]]))
    assert network_packing(ok).polytope(NetworkLoad(1.0, 0)).is_single_point


def test_an_empty_ensemble_is_refused():
    """The loaded grain pulled up harder than the pressure holds it down: some N would be negative."""
    pk = network_packing(pile_network([3]))
    pk.polytope(NetworkLoad(-0.5, 0))  # a small pull is fine
    with pytest.raises(ParameterError) as exc:
        pk.polytope(NetworkLoad(-1.5, 0))
    assert "empty" in _one_line(exc)


def test_a_loaded_grain_out_of_range_is_refused():
    with pytest.raises(ParameterError) as exc:
        network_packing(pile_network([3])).polytope(NetworkLoad(1.0, 3))
    assert "out of range" in _one_line(exc)


def test_too_large_for_memory_is_refused(monkeypatch):
    import os
    real = os.sysconf
    monkeypatch.setattr(os, "sysconf", lambda name: 0 if name == "SC_AVPHYS_PAGES" else real(name))
    with pytest.raises(ParameterError) as exc:
        network_packing(pile_network([3]))
    assert "would need about" in _one_line(exc)


# -- files and scenes ---------------------------------------------------------------------------------------

def _scene(tmp_path, network_name="net.npz", **load):
    from conftest import scene_text
    path = tmp_path / "net.toml"
    path.write_text(scene_text("net", packing={"kind": "network", "file": network_name, "mu": 0.0},
                               load={"overload": 1.0, "grain": 0, **load},
                               sampler={"chains": 2, "sweeps": 300, "burn_in": 50, "seed": 4},
                               output={"path": str(tmp_path / "net.h5")}))
    return path


@pytest.mark.parametrize("suffix", [".npz", ".h5"])
def test_npz_and_h5_files_give_the_same_network(tmp_path, suffix):
    from mpiforce.run import load_scene
    from mpiforce.store import write_network_file
    write_network_file(tmp_path / f"net{suffix}", pile_network([5], gravity=0.3))
    plan = load_scene(_scene(tmp_path, f"net{suffix}"))  # found beside the scene
    assert plan.packing.width == 5 and plan.packing.network.digest() == Network.from_arrays(
        pile_network([5], gravity=0.3)).digest()
    assert plan.identity()["network_sha256"] == plan.packing.network.digest()


def test_csv_contact_list_gives_the_same_network(tmp_path):
    from mpiforce.store import read_network_file
    arrays = pile_network([3], gravity=0.2)
    lines = ["kind,i,j,nx,ny", "# a pile of three"]
    lines += [f"grain,{g},,{float(x)!r},{float(y)!r}" for g, (x, y) in enumerate(arrays["position"])]
    lines += [f"radius,{g},,{float(r)!r}," for g, r in enumerate(arrays["radius"])]
    lines += [f"external,{g},,{float(fx)!r},{float(fy)!r}" for g, (fx, fy) in enumerate(arrays["external"])]
    lines += [f"contact,{i},{j},," for i, j in arrays["contacts"]]
    lines += [f"support,{g},,{float(nx)!r},{float(ny)!r}" for g, (nx, ny) in
              zip(arrays["supports"], arrays["support_normal"], strict=True)]
    (tmp_path / "net.csv").write_text("\n".join(lines) + "\n")
    assert Network.from_arrays(read_network_file(tmp_path / "net.csv")).digest() == \
        Network.from_arrays(arrays).digest()


@pytest.mark.parametrize("packing,load,match", [
    ({"layers": 3}, {}, "packing.layers does not apply to a network packing"),
    ({"width": 5}, {}, "packing.width does not apply"),
    ({"lateral": 1.0}, {}, "packing.lateral does not apply"),
    ({}, {"pressure": 1.0}, "load.pressure does not apply"),
    ({}, {"grain": 5}, "load.grain = 5 is out of range"),
    ({}, {"grain": -1}, "load.grain must be a grain index"),
])
def test_scene_keys_of_a_network(tmp_path, packing, load, match):
    from conftest import scene_text
    from mpiforce.run import load_scene
    from mpiforce.store import write_network_file
    write_network_file(tmp_path / "net.npz", pile_network([3]))
    path = tmp_path / "s.toml"
    path.write_text(scene_text("s", packing={"kind": "network", "file": "net.npz", "mu": 0.0, **packing},
                               load={"overload": 1.0, "grain": 0, **load}))
    with pytest.raises(SceneError) as exc:
        plan = load_scene(path)
        plan.polytope()
    assert match in _one_line(exc)


def test_a_network_scene_needs_file_mu_and_grain(tmp_path):
    from conftest import scene_text
    from mpiforce.scene import read_scene
    for packing, load, missing in (({"mu": 0.0}, {"grain": 0}, "packing.file"), ({"file": "x.npz"}, {"grain": 0},
                                   "packing.mu"), ({"file": "x.npz", "mu": 0.0}, {}, "load.grain")):
        path = tmp_path / "s.toml"
        path.write_text(scene_text("s", packing={"kind": "network", **packing}, load={"overload": 1.0, **load}))
        with pytest.raises(SceneError, match=f"missing required key '{missing}'"):
            read_scene(path)
    # a lattice scene is unchanged: no file, no grain
    path.write_text(scene_text("s", packing={"kind": "hexagonal", "layers": 2}, load={"overload": 1.0}))
    assert "packing.file" not in read_scene(path).values and "load.grain" not in read_scene(path).values
    path.write_text(scene_text("s", packing={"kind": "hexagonal", "layers": 2}, load={"overload": 1.0, "grain": 0}))
    with pytest.raises(SceneError, match="load.grain does not apply to a hexagonal packing"):
        read_scene(path)


def test_a_missing_network_file_is_one_line(tmp_path):
    from mpiforce.run import load_scene
    with pytest.raises(SceneError) as exc:
        load_scene(_scene(tmp_path, "nope.npz"))
    assert "nope.npz" in _one_line(exc)


def test_w_of_a_grain_is_the_load_from_above_plus_its_own():
    """Every grain's W at any point: the rectangular lattice's W (no gravity), by the W_from_slack map too."""
    P = network_packing(rectangular_network(3, 5), mu=0.5).polytope(NetworkLoad(2.0, 2))
    R = rectangular_packing(3, 5, mu=0.5, overload=2.0)
    assert math.isclose(P.W(P.t0)[0, 2], 3.0)
    E, e0 = P.W_from_slack
    np.testing.assert_allclose((E @ P.slack(P.t0) + e0)[:15], P.W(P.t0).ravel(), atol=1e-12)
    np.testing.assert_allclose((E @ P.slack(P.t0) + e0)[15:], P.forces(P.t0), atol=1e-12)
    # the sum rule: sum over a layer of W = M p + F
    W = P.W(P.t0).reshape(3, 5)
    np.testing.assert_allclose(W.sum(axis=1), 5 + 2.0)
    assert R.W(R.t0).sum(axis=1) == pytest.approx(W.sum(axis=1))
