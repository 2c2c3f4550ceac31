"""The command line, in process (docs/reference.md, "Commands" and "The run file")."""

import re

import h5py
import numpy as np
import pytest

from mpiforce import read_result
from mpiforce.cli import main


@pytest.fixture
def scene_file(tmp_path, write_scene):
    """``scene_file(kind, packing, method, sampler, load) -> (scene path, output path)``: a tiny scene, L = 4."""
    def make(kind="hexagonal", packing=None, method="coordinate-hit-and-run", sampler=None, load=None):
        out = tmp_path / "out.h5"
        path = write_scene("scene.toml", name="tiny", packing={"kind": kind, **(packing or {})},
                           load=load or {}, output={"path": str(out)},
                           sampler={"method": method, "chains": 2, "sweeps": 400, "burn_in": 50, "seed": 7,
                                    **(sampler or {})})
        return path, out
    return make


def run(argv, comm):
    return main(argv, comm=comm)


@pytest.mark.parametrize("kind,extra", [("hexagonal", {"lateral": 1.0}), ("rectangular", {"mu": 0.5})])
@pytest.mark.parametrize("method", ["coordinate-hit-and-run", "hit-and-run", "ball-walk"])
def test_run_writes_the_interface_layout(comm, scene_file, kind, extra, method):
    """The names of docs/reference.md, "The run file", read with h5py as an outside tool would."""
    scene, out = scene_file(kind, extra, method)
    assert run(["run", str(scene)], comm) == 0
    with h5py.File(out) as f:
        L, M = 4, 9
        for name in ["/geometry/x", "/response/G", "/response/G_err", "/ensembles/loaded/mean_W",
                     "/ensembles/reference/mean_W", "/ensembles/loaded/mcse_W", "/ensembles/loaded/ess_W",
                     "/ensembles/loaded/rhat_W", "/ensembles/reference/ess_W"]:
            assert f[name].shape == (L, M), name
        assert f["/geometry/z"][()].tolist() == [1, 2, 3, 4]
        G = f["/response/G"][()]
        np.testing.assert_allclose(G.sum(axis=1), 1.0, atol=1e-10)
        # z = 2 of the rectangular packing is exactly constant (docs/model.md balance, F split evenly).
        first_random = 1 if kind == "hexagonal" else 2
        assert np.all(f["/response/G_err"][first_random:] > 0)
        assert np.all(f["/response/G_err"][:first_random] == 0)
        assert np.all(np.isnan(f["/ensembles/loaded/rhat_W"][:first_random]))
        a = f.attrs
        for key in ["scene", "version", "ranks", "wall_seconds", "steps", "baseline", "writer", "estimator",
                    "stop_reason", "warnings"]:
            assert key in a, key
        assert a["baseline"] == "exact-symmetry" and a["writer"] == "gather" and a["stop_reason"] == "sweeps"
        assert a["steps"] == 2 * (400 + 50) * (4 * (9 - 1) if kind == "hexagonal" else 4 * 9)
        assert 'method = "%s"' % method in a["scene"] and "seed = 7" in a["scene"]
        assert np.all(f["/ensembles/reference/mcse_W"][()] == 0)
        assert np.all(np.isinf(f["/ensembles/reference/ess_W"][()]))
        assert np.all(np.isnan(f["/ensembles/reference/rhat_W"][()]))
        assert np.all(np.isnan(f["/ensembles/loaded/rhat_W"][0]))  # layer 0 is constant
        assert f["/ensembles/loaded"].attrs["max_violation"] <= 1e-12


def test_sampled_baseline_agrees_with_exact_symmetry(comm, scene_file):
    scene, out = scene_file(sampler={"baseline": "sampled"})
    assert run(["run", str(scene), "--set", "sampler.sweeps=3000"], comm) == 0
    r = read_result(out)
    assert r.baseline == "sampled"
    z = (r.reference.mean_W[1:] - 1.0) / r.reference.mcse_W[1:]
    assert np.abs(z).max() < 4.5  # 27 observables, 4 sigma each, plus slack for the max
    assert np.all(r.G_err[1:] > 0)


def test_mu_zero_is_exact_without_sampling(comm, scene_file):
    scene, out = scene_file("rectangular", {"mu": 0.0})
    assert run(["run", str(scene)], comm) == 0
    r = read_result(out)
    assert r.steps == 0 and r.estimator == "exact"
    for i in range(4):
        line = np.isclose(np.abs(r.x[i]), i / 2)
        np.testing.assert_allclose(r.G[i][line], 1.0 if i == 0 else 0.5, atol=1e-12)
        np.testing.assert_allclose(r.G[i][~line], 0.0, atol=1e-12)
    assert any("single point" in w for w in r.warnings)


def test_recorded_layers_only(comm, scene_file):
    scene, out = scene_file(sampler={"layers": [2, 4]})
    assert run(["run", str(scene)], comm) == 0
    G = read_result(out).G
    assert np.all(np.isnan(G[[0, 2]])) and np.all(np.isfinite(G[[1, 3]]))


def test_same_seed_same_result_other_seed_other_result(comm, scene_file):
    scene, out = scene_file()
    assert run(["run", str(scene)], comm) == 0
    G1 = read_result(out).G
    assert run(["run", str(scene), "--force"], comm) == 0
    np.testing.assert_array_equal(read_result(out).G, G1)
    assert run(["run", str(scene), "--force", "--set", "sampler.seed=8"], comm) == 0
    assert not np.array_equal(read_result(out).G, G1)


def test_existing_output_is_not_overwritten(comm, capsys, scene_file):
    scene, out = scene_file()
    out.write_bytes(b"precious")
    assert run(["run", str(scene)], comm) == 2
    assert out.read_bytes() == b"precious"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize("argv,match", [
    (["run", "nope.toml"], "cannot read"),
    (["run"], "required"),
    (["frobnicate"], "invalid choice"),
    (["report", "nope.h5"], "No such file or directory"),
])
def test_errors_are_one_line_exit_2(tmp_path, comm, capsys, argv, match):
    assert run(argv, comm) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]


@pytest.mark.report
@pytest.mark.slow
def test_report_renders_html_pdf_and_figures_from_a_real_run(tmp_path, comm, capsys, scene_file):
    scene, out = scene_file(sampler={"trace_draws": 64})
    assert run(["run", str(scene), "--set", "sampler.sweeps=3000"], comm) == 0
    capsys.readouterr()
    rep = tmp_path / "rep"
    assert run(["report", str(out), "-o", str(rep)], comm) == 0
    text = capsys.readouterr().out
    assert "worst rhat" in text and "sum G" in text and "bulk ess" in text
    assert (rep / "summary.txt").read_text() == text
    for name in ("G_profiles", "G_map", "G_err_map", "broadening", "convergence_maps", "traces_and_ranks",
                 "autocorrelation"):
        assert (rep / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert (rep / "report.pdf").read_bytes()[:5] == b"%PDF-"
    assert run(["report", str(out), "-o", str(tmp_path / "repq"), "--qmodel"], comm) == 0
    assert (tmp_path / "repq" / "G_profiles.png").read_bytes() != (rep / "G_profiles.png").read_bytes()
    page = (rep / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 7
    # Nothing is fetched from outside: no link outside the embedded images, whose base64 may spell "http".
    markup = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]*", "", page).replace("http-equiv", "")
    assert "http" not in markup and "src='" not in markup.replace("src=''", "")
    r = read_result(out)
    worst = np.nanmax(r.loaded.rhat_W)
    assert f"{worst:.4f}" in page and r.stop_reason in page
    # The per-layer table has a row per recorded depth.
    assert page.count("<tr><td>") == 4


@pytest.mark.report
@pytest.mark.slow
def test_report_shouts_when_not_converged(tmp_path, comm, capsys, scene_file):
    scene, out = scene_file()
    assert run(["run", str(scene), "--set", "sampler.sweeps=40", "--set", "sampler.burn_in=0"], comm) == 0
    capsys.readouterr()
    assert run(["report", str(out), "-o", str(tmp_path / "rep")], comm) == 0
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "class='warn'" in page and "not converged" in page and "class='bad'" in page
    assert "WARNING: loaded: worst R-hat" in capsys.readouterr().out


def test_export_arviz_round_trips(tmp_path, comm, scene_file):
    import arviz as az
    scene, out = scene_file(sampler={"baseline": "sampled", "trace_draws": 32})
    assert run(["run", str(scene)], comm) == 0
    nc = tmp_path / "t.nc"
    assert run(["export-arviz", str(out), "-o", str(nc)], comm) == 0
    idata = az.from_netcdf(nc)
    chains = read_result(out).loaded.chains
    trace, draws = chains.trace, int(chains.trace_draws[0])
    # (chain, draw, z, j) without the constant top layer z = 1
    np.testing.assert_array_equal(idata.posterior["W_loaded"].values,
                                  trace[:, :draws].reshape(2, draws, 4, 9)[:, :, 1:])
    assert "W_reference" in idata.posterior and idata.posterior["W_loaded"].shape[:2] == (2, draws)
    assert idata.posterior["z"].values.tolist() == [2, 3, 4] and idata.posterior.attrs["constant_layers"] == [1]


def test_report_refuses_a_foreign_hdf5(tmp_path, comm, capsys):
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = 1
    assert run(["report", str(foreign)], comm) == 2
    assert "not an mpiforce run file" in capsys.readouterr().err


@pytest.mark.parametrize("kind,extra", [("hexagonal", {}), ("rectangular", {"mu": 0.4})])
def test_export_dense_and_sparse_agree(tmp_path, comm, scene_file, kind, extra):
    import scipy.sparse as sp
    scene, _ = scene_file(kind, extra)
    assert run(["export", str(scene), "-o", str(tmp_path / "d.npz")], comm) == 0
    assert run(["export", str(scene), "-o", str(tmp_path / "s.npz"), "--sparse"], comm) == 0
    d = np.load(tmp_path / "d.npz")
    s = np.load(tmp_path / "s.npz")
    A = sp.csr_array((s["A_data"], s["A_indices"], s["A_indptr"]), shape=tuple(s["A_shape"]))
    D = sp.csr_array((s["D_data"], s["D_indices"], s["D_indptr"]), shape=tuple(s["D_shape"]))
    np.testing.assert_array_equal(A.toarray(), d["A"])
    np.testing.assert_array_equal(D.toarray(), d["D"])
    assert np.min(d["A"] @ d["t0"] + d["b"]) > 0
    W = d["C"] @ d["t0"] + d["w0"]
    np.testing.assert_allclose(W.reshape(4, 9).sum(axis=1), 9 + 5.0)
    names = 3 if kind == "hexagonal" else 4
    assert d["D"].shape[0] == 4 * 9 * names


def test_export_reference_ensemble_with_set(tmp_path, comm, scene_file):
    """docs/reference.md: --set load.overload=0 exports the reference ensemble."""
    scene, _ = scene_file()
    assert run(["export", str(scene), "-o", str(tmp_path / "r.npz"), "--set", "load.overload=0"], comm) == 0
    r = np.load(tmp_path / "r.npz")
    W = r["C"] @ r["t0"] + r["w0"]
    np.testing.assert_allclose(W, 1.0, atol=1e-12)  # no overload: every grain carries p at the interior point
    assert np.min(r["A"] @ r["t0"] + r["b"]) > 0
    # A run still needs F != 0.
    assert run(["run", str(scene), "--set", "load.overload=0"], comm) == 2


def test_gravity_baseline_sampled_agrees_with_exact(comm, scene_file):
    """With gravity and no pressure, <W>_p = i w exactly: the sampled reference agrees."""
    scene, out = scene_file(sampler={"baseline": "sampled"}, load={"overload": 2.0, "pressure": 0.0, "gravity": 0.5})
    assert run(["run", str(scene), "--set", "sampler.sweeps=3000"], comm) == 0
    r = read_result(out)
    assert "gravity = 0.5" in r.scene and "pressure = 0.0" in r.scene
    mean, mcse = r.reference.mean_W, r.reference.mcse_W
    exact = 0.5 * np.arange(4)[:, None] * np.ones((1, 9))
    varying = mcse > 0
    assert np.abs((mean - exact)[varying] / mcse[varying]).max() < 4.5
    np.testing.assert_allclose(mean[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(r.G.sum(axis=1), 1.0, atol=1e-9)


# -- the run lifecycle: the last line, --require-converged, the command that resumes, the small things ----------

def last_lines(capsys):
    return capsys.readouterr().err.strip().splitlines()


def test_every_run_ends_with_its_verdict_and_require_converged_exits_4(comm, capsys, scene_file):
    scene, out = scene_file(sampler={"sweeps": 60, "burn_in": 10})
    assert run(["run", str(scene)], comm) == 0
    last = last_lines(capsys)[-1]
    assert last.startswith("mpiforce: NOT converged: worst R-hat ") and " > 1.01" in last
    # The advice is a command: the same chains, further, with an estimate of the sweeps still needed.
    command = last.split("extend it (an estimate, from G_err ~ 1/sqrt(sweeps), the bulk ESS and tau): ", 1)[1]
    assert command.startswith(f"mpiforce run {scene} --resume --set sampler.sweeps=")
    needed = int(command.rsplit("=", 1)[1])
    assert needed > 60
    assert run(["run", str(scene), "--resume", "--require-converged"], comm) == 4  # already complete, not converged
    assert last_lines(capsys)[-1].startswith("mpiforce: NOT converged")
    import shlex
    assert run(shlex.split(command)[1:], comm) == 0  # the printed command extends the run
    assert read_result(out).loaded.chains.sweeps_done.tolist() == [10 + needed] * 2


def test_a_converged_run_says_converged_and_exits_0_with_require_converged(comm, capsys, scene_file):
    scene, out = scene_file(kind="rectangular", packing={"layers": 3, "mu": 0.3},
                            sampler={"chains": 4, "sweeps": 5000, "burn_in": 500, "seed": 3, "trace_draws": 512},
                            load={"overload": 2.0})
    assert run(["run", str(scene), "--require-converged"], comm) == 0
    assert last_lines(capsys)[-1] == "mpiforce: converged (every R-hat <= 1.01, bulk ESS >= 400)"


def test_a_refused_resume_prints_the_command_that_resumes(tmp_path, comm, capsys, scene_file):
    """Ctrl-C in a --set sampler.sweeps=... run, then --resume without it: the message gives the command; it works."""
    import shlex

    from mpiforce.cli import cmd_run, _parser
    scene, out = scene_file(sampler={"checkpoint_every": 50})
    args = _parser().parse_args(["run", str(scene), "-o", str(out), "--set", "sampler.sweeps=3000",
                                 "--set", "sampler.seed=9"])
    calls = iter(range(10 ** 6))
    assert cmd_run(args, comm, should_stop=lambda: next(calls) >= 20) == 3
    capsys.readouterr()
    assert run(["run", str(scene), "-o", str(out), "--resume"], comm) == 2
    err = last_lines(capsys)
    assert len(err) == 1
    for words in ("sampler.seed = 9 there, 7 here", "sampler.sweeps = 3000 there, 400 here",
                  "to discard it and start over: the same command with --force in place of --resume"):
        assert words in err[0], (words, err[0])
    command = err[0].split("to resume it: ", 1)[1].split("; to discard", 1)[0]
    argv = shlex.split(command)
    assert argv[:2] == ["mpiforce", "run"] and "--force" not in argv
    assert run(argv[1:], comm) == 0  # it resumes
    assert read_result(out).loaded.chains.sweeps_done.tolist() == [3050, 3050]


def test_a_refused_resume_that_also_extends_keeps_the_extension_in_its_command(tmp_path, comm, capsys, scene_file):
    """Resumed with more sampler.sweeps and another seed: the command sets back the seed only, and extends."""
    import shlex

    from mpiforce.cli import cmd_run, _parser
    scene, out = scene_file(sampler={"checkpoint_every": 50})
    args = _parser().parse_args(["run", str(scene), "-o", str(out), "--set", "sampler.seed=9"])
    calls = iter(range(10 ** 6))
    assert cmd_run(args, comm, should_stop=lambda: next(calls) >= 20) == 3
    capsys.readouterr()
    assert run(["run", str(scene), "-o", str(out), "--resume", "--set", "sampler.sweeps=800"], comm) == 2
    err = last_lines(capsys)
    assert len(err) == 1
    assert "sampler.sweeps = 400 there, 800 here" in err[0]
    assert "(with sampler.sweeps = 800, which extends it)" in err[0]
    assert "not an extension" not in err[0], err[0]
    command = err[0].split("to resume it: ", 1)[1].split(" (with sampler.sweeps", 1)[0]
    argv = shlex.split(command)
    assert "sampler.seed=9" in argv and "sampler.sweeps=400" not in argv and "sampler.sweeps=800" in argv, argv
    assert run(argv[1:], comm) == 0
    assert read_result(out).loaded.chains.sweeps_done.tolist() == [850, 850]


def test_a_finished_output_without_its_checkpoint_is_not_offered_an_extension(tmp_path, comm, capsys, scene_file):
    """Its checkpoint gone, a finished run cannot be extended: the command that keeps it sets the sweeps back too."""
    import shutil

    scene, out = scene_file()
    assert run(["run", str(scene), "-o", str(out), "--set", "sampler.seed=9"], comm) == 0
    shutil.rmtree(str(out) + ".ckpt")
    capsys.readouterr()
    assert run(["run", str(scene), "-o", str(out), "--resume", "--set", "sampler.sweeps=800"], comm) == 2
    err = last_lines(capsys)[0]
    assert "which extends it" not in err and "--set sampler.sweeps=400" in err and "sampler.seed=9" in err, err


def test_a_checkpoint_from_before_a_later_key_resumes_with_that_keys_earlier_value(tmp_path, comm, capsys, scene_file):
    """A run that did not record sampler.start (it started at t0) is refused under today's default with the
    command that resumes it: ``--set sampler.start="interior"``, not "unset" (which no scene can say)."""
    import shlex

    from mpiforce.cli import cmd_run, _parser
    scene, out = scene_file(sampler={"checkpoint_every": 50})
    args = _parser().parse_args(["run", str(scene), "-o", str(out), "--set", 'sampler.start="interior"'])
    calls = iter(range(10 ** 6))
    assert cmd_run(args, comm, should_stop=lambda: next(calls) >= 20) == 3
    capsys.readouterr()
    assert run(["run", str(scene), "-o", str(out), "--resume"], comm) == 2
    err = last_lines(capsys)[0]
    assert 'sampler.start = "interior" there, "dispersed" here' in err and "unset" not in err, err
    argv = shlex.split(err.split("to resume it: ", 1)[1].split("; to discard", 1)[0])
    assert 'sampler.start="interior"' in argv
    assert run(argv[1:], comm) == 0


def test_sweeps_written_as_a_float_that_is_an_integer_are_accepted(write_scene):
    from mpiforce import load_scene, SceneError
    path = write_scene(sampler={"sweeps": 1e4, "burn_in": 2e2})
    plan = load_scene(path)
    assert plan.sampler.sweeps == 10000 and isinstance(plan.sampler.sweeps, int) and plan.sampler.burn_in == 200
    same = write_scene("b.toml", name="s", sampler={"sweeps": 10000, "burn_in": 200})
    assert plan.identity() == load_scene(same).identity()
    with pytest.raises(SceneError, match=r"sampler.sweeps must be int, got 10000.5; a whole number, such as 10000"):
        load_scene(write_scene("c.toml", sampler={"sweeps": 10000.5}))


@pytest.mark.parametrize("key, want", [("load.F", "load.overload"), ("load.p", "load.pressure"),
                                       ("packing.L", "packing.layers")])
def test_a_symbol_of_the_model_suggests_its_key(write_scene, key, want):
    from mpiforce import load_scene, SceneError
    with pytest.raises(SceneError, match=rf"unknown key '{key}'; did you mean '{want}'"):
        load_scene(write_scene(), [f"{key}=3"])


def test_export_and_export_arviz_have_a_default_output(tmp_path, comm, capsys, scene_file):
    scene, out = scene_file(sampler={"sweeps": 40, "trace_draws": 8})
    assert run(["export", str(scene)], comm) == 0
    assert out.with_suffix(".npz").is_file()
    assert run(["run", str(scene)], comm) == 0
    assert run(["export-arviz", str(out)], comm) == 0
    assert out.with_suffix(".nc").is_file() and str(out.with_suffix(".nc")) in capsys.readouterr().err
    assert run(["export-arviz", str(out)], comm) == 2  # an existing file is still not replaced without --force


def test_ranks_beyond_chains_get_a_notice(write_scene):
    from types import SimpleNamespace

    from mpiforce import load_scene
    from mpiforce.cli import ranks_notice
    plan = load_scene(write_scene(sampler={"chains": 1}))
    note = ranks_notice(plan, SimpleNamespace(size=2, rank=0))
    assert note == ("note: 2 ranks but sampler.chains = 1: 1 rank will sit idle (chains are not split over ranks); "
                    "set sampler.chains >= 2 to use them all")
    assert ranks_notice(plan, SimpleNamespace(size=1, rank=0)) is None


def _mcse_ratio(tmp_path, comm, scene_file, trace_draws):
    """A run and its arviz export: az.summary's mcse_mean over the file's mcse_W, grain by grain; and the export."""
    import arviz as az
    scene, out = scene_file(packing={"layers": 3}, sampler={"chains": 4, "sweeps": 4000, "burn_in": 200,
                                                            "trace_draws": trace_draws, "seed": 11})
    assert run(["run", str(scene)], comm) == 0
    nc = tmp_path / f"t{trace_draws}.nc"
    assert run(["export-arviz", str(out), "-o", str(nc)], comm) == 0
    idata = az.from_netcdf(nc)
    summary = az.summary(idata, var_names=["W_loaded"], kind="diagnostics")
    r = read_result(out)
    z = idata.posterior["z"].values
    file_mcse = r.loaded.mcse_W[z - 1].ravel()
    return summary["mcse_mean"].values / file_mcse, idata, r


@pytest.mark.slow
def test_arviz_export_of_every_draw_matches_the_files_mcse(tmp_path, comm, scene_file):
    """trace_draws >= sweeps: every recorded sweep is exported, and az.summary's mcse_mean is the file's mcse_W
    within 10% (median over grains; both are estimates of one quantity)."""
    ratio, idata, r = _mcse_ratio(tmp_path, comm, scene_file, trace_draws=4096)
    assert idata.posterior.attrs["thin_sweeps"] == 1 and idata.posterior.sizes["draw"] == 4000
    assert abs(np.median(ratio) - 1) < 0.10, np.median(ratio)
    assert "every recorded sweep is a draw" in idata.posterior.attrs["mcse_note"]
    # G beside W, per draw: its mean over every draw is the file's G (exact reference: the same means).
    G = idata.posterior["G"].values.mean(axis=(0, 1))
    np.testing.assert_allclose(G, r.G[idata.posterior["z"].values - 1], rtol=0, atol=1e-12)
    assert idata.posterior["G"].attrs["units"] and idata.posterior["x"].attrs["units"] == "grain spacing"
    assert idata.posterior["z"].attrs["units"] == "layer" and idata.posterior["draw"].attrs["units"] == "1"


def test_a_thinned_arviz_export_says_why_its_mcse_differs(tmp_path, comm, scene_file):
    """Negative control: at thinning 128 az.summary's mcse_mean misses the file's mcse_W by more than 10%, and the
    export's mcse_note states the ratio it finds (within 25%)."""
    ratio, idata, _ = _mcse_ratio(tmp_path, comm, scene_file, trace_draws=32)
    thin = idata.posterior.attrs["thin_sweeps"]
    assert thin == 128 and abs(np.median(ratio) - 1) > 0.10
    note = idata.posterior.attrs["mcse_note"]
    assert f"every {thin}-th recorded sweep" in note
    said = float(note.split("sqrt(ess_W / ess_bulk_W), here ")[1].split(" ")[0])
    assert abs(np.median(ratio) / said - 1) < 0.25, (np.median(ratio), said)
