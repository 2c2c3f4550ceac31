"""Walled and globally summed hexagonal scenes end to end: scene keys, run, report, export, analysis.

Statistical checks are within ``K_SIGMA`` of the run's own errors, each beside a
negative control that must fail (docs/model.md, "Boundaries").
"""


import numpy as np
import pytest

from mpiforce import hexagonal_packing, load_scene, read_result
from mpiforce.analysis import broadening, summarize_chains
from mpiforce.analysis.profile import peaks
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.cli import main
from mpiforce.harness import exact_centroid

K_SIGMA = 4.0
WALLED = {"kind": "hexagonal", "layers": 5, "sides": "walls"}


@pytest.fixture(scope="module")
def walled_run(tmp_path_factory):
    """A small walled scene, run once: 4 chains of 16000 sweeps (about 4 s)."""
    from mpi4py import MPI
    from conftest import scene_text
    tmp = tmp_path_factory.mktemp("walled")
    scene = tmp / "w.toml"
    scene.write_text(scene_text("w", packing=WALLED, load={"overload": 3.0},
                                sampler=dict(chains=4, sweeps=16000, burn_in=1600, seed=5, trace_draws=64),
                                output={"path": str(tmp / "w.h5")}))
    assert main(["run", str(scene)], comm=MPI.COMM_SELF) == 0
    return scene, tmp / "w.h5"


@pytest.mark.parametrize("extra,match", [
    ({"sides": "walls", "lateral_sum": "layer"}, "packing.lateral_sum applies to periodic sides only"),
    ({"sides": "box"}, "packing.sides must be one of"),
    ({"lateral_sum": "column"}, "packing.lateral_sum must be one of"),
    ({"sides": "walls", "lateral": 0.5}, "packing.lateral = 0.5 is too small for the walls"),
])
def test_bad_boundary_keys_are_one_line_exit_2(tmp_path, write_scene, capsys, extra, match):
    from mpi4py import MPI
    scene = write_scene(packing=extra, output={"path": str(tmp_path / "o.h5")})
    assert main(["run", str(scene)], comm=MPI.COMM_SELF) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    assert not list(tmp_path.glob("o.h5*")), "a refused scene left files behind"


def test_boundary_keys_belong_to_the_hexagonal_packing(write_scene):
    from mpiforce import SceneError
    with pytest.raises(SceneError, match="packing.sides does not apply to a rectangular"):
        load_scene(write_scene(packing={"kind": "rectangular", "sides": "walls"}))
    plan = load_scene(write_scene())
    assert plan.scene["packing.sides"] == "periodic" and plan.scene["packing.lateral_sum"] == "layer"
    assert plan.sampler.baseline == "exact-symmetry"
    # The defaults leave the run's identity as it was before the keys existed (old checkpoints resume).
    assert "packing.sides" not in plan.identity()["scene"]
    walled = load_scene(write_scene(packing={"sides": "walls"}))
    assert walled.sampler.baseline == "sampled" and walled.scene["packing.lateral_sum"] is None
    assert "lateral_sum" not in walled.scene.to_toml()
    assert walled.identity()["scene"]["packing.sides"] == "walls"
    glob = load_scene(write_scene(packing={"lateral_sum": "global"}))
    assert glob.sampler.baseline == "exact-symmetry" and glob.identity() != plan.identity()
    again = load_scene(write_scene("again.toml", packing={"sides": "walls"}, name=walled.name))
    assert again.scene.values == walled.scene.values


def test_walled_run_sums_to_one_and_leaves_empty_slots_nan(walled_run):
    _, out = walled_run
    r = read_result(out)
    assert r.baseline == "sampled" and r.reference.sampled
    empty = np.zeros(r.G.shape, bool)
    empty[1::2, -1] = True
    for a in (r.x, r.G, r.G_err, r.loaded.mean_W, r.reference.mean_W):
        assert np.isnan(a[empty]).all() and np.isfinite(a[~empty]).all()
    assert np.isnan(r.loaded.ess_W[empty]).all() and np.isnan(r.loaded.rhat_W[empty]).all()
    # Every network obeys the sum rule, so sum_j G = 1 up to rounding, far inside the errors.
    np.testing.assert_allclose(np.nansum(r.G, axis=1), 1.0, atol=1e-12)
    assert np.nanmax(r.G_err[1:]) > 1e-4


def test_walled_run_is_mirror_symmetric_within_errors(walled_run):
    _, out = walled_run
    r = read_result(out)
    z = []
    shifted = []
    for i in range(1, r.G.shape[0]):
        n = int(np.isfinite(r.x[i]).sum())
        g, e = r.G[i, :n], r.G_err[i, :n]
        z.append((g - g[::-1]) / np.hypot(e, e[::-1]))
        # Negative control: against the mirror image moved by one grain, the profile is not symmetric.
        shifted.append((g[1:] - g[::-1][:-1]) / np.hypot(e[1:], e[::-1][:-1]))
    assert np.nanmax(np.abs(np.concatenate(z))) < K_SIGMA
    assert np.nanmax(np.abs(np.concatenate(shifted))) > K_SIGMA


@pytest.mark.report
@pytest.mark.slow
def test_walled_run_reports_exports_and_analyses(walled_run, tmp_path, capsys):
    from mpi4py import MPI
    scene, out = walled_run
    assert main(["report", str(out), "-o", str(tmp_path / "rep")], comm=MPI.COMM_SELF) == 0
    text = capsys.readouterr().out
    assert text.count("1.00000") >= 5 and "nan" not in text.lower().replace("n/a", "")
    from mpiforce.analysis.report import widths
    dx, dx_err = widths(read_result(out))
    assert (dx_err[1:] > 0).all()
    for z in range(2, 6):  # the dx column: the clipped width and its jackknife error
        assert f"{dx[z - 1]:.3f} +- {dx_err[z - 1]:.3f}" in text
    assert main(["export", str(scene), "-o", str(tmp_path / "p.npz")], comm=MPI.COMM_SELF) == 0
    d = np.load(tmp_path / "p.npz")
    assert np.min(d["A"] @ d["t0"] + d["b"]) > 0
    assert d["D"].shape[0] == 5 * 11 * 4 and np.isnan(d["d0"]).sum() == d["D"].shape[0] - d["A"].shape[0]
    r = read_result(out)
    dx = broadening(np.nan_to_num(r.G), r.x)
    assert np.isfinite(dx).all() and dx[0] == 0 and (np.diff(dx) > 0).all()
    pos, height, _ = peaks(r.G, r.x, r.G_err)
    assert np.isfinite(pos).all() and pos[1] == 0.5 and np.isfinite(height).all()


EXACT_CASES = {
    "walls-L2-M5": lambda lateral=1.0: hexagonal_packing(2, 5, overload=3.0, sides="walls", lateral=lateral),
    "walls-L4-M3": lambda lateral=1.0: hexagonal_packing(4, 3, overload=0.5, sides="walls", lateral=lateral),
    "global-L2-M3": lambda lateral=1.0: hexagonal_packing(2, 3, overload=2.0, lateral_sum="global", lateral=lateral),
}


def _force_z_scores(P, exact, seed=11):
    """Sampled means of every existing contact force against ``exact``, in units of their MCSE."""
    rows = np.flatnonzero(np.isfinite(P.d0))
    Q = P.with_observables(P.D[rows], P.d0[rows])
    s = summarize_chains(run_chains(Q, ChainSettings("coordinate-hit-and-run", 20000, 500, seed), range(4), 0,
                                    np.arange(rows.size)))
    varying = s.mcse > 0
    return (s.mean[varying] - exact[rows][varying]) / s.mcse[varying]


@pytest.mark.parametrize("name", list(EXACT_CASES))
def test_sampled_forces_match_the_exact_centroid(name):
    P = EXACT_CASES[name]()
    assert P.dim <= 6
    c, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    z = _force_z_scores(P, P.D @ c + P.d0)
    assert z.size > 5 and np.max(np.abs(z)) < K_SIGMA, f"{name}: worst |z| = {np.max(np.abs(z)):.2f}"
    # Negative control: the exact answer of a slightly other box (walls or sum 5% stronger) is caught.
    Q = EXACT_CASES[name](lateral=1.05)
    c, _ = exact_centroid(Q.A.toarray(), Q.b, Q.t0)
    z = _force_z_scores(P, Q.D @ c + Q.d0)
    assert np.max(np.abs(z)) > K_SIGMA, f"{name}: the 5% stronger box passed"


def test_batch_jackknife_of_G_is_the_runs_G_err(walled_run):
    """On a real run (sampled reference too) the jackknife of G itself gives back the batch-means G_err.

    The run's G_err is the batch means raised, where a grain's trace resolves its correlation, to what its
    bulk ESS implies (``with_trace_floor``); the jackknife, built from the batches, follows the batch means,
    so it matches G_err on the typical grain and never exceeds it by much.
    """
    from mpiforce.analysis.bootstrap import BatchJackknife
    _, out = walled_run
    r = read_result(out)
    G, err = BatchJackknife.from_run(r, 3.0).estimate(lambda g: g)
    np.testing.assert_array_equal(G, r.G)
    ratio = err[1:] / r.G_err[1:]
    assert 0.8 < np.nanmedian(ratio) < 1.25 and np.nanmax(ratio) < 1.5
