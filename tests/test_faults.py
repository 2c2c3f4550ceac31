"""Faults: a full disk, damaged and foreign files, two runs on one output."""

import os
import shutil
import subprocess

import h5py
import numpy as np
import pytest
from helpers import mpi_env, mpiforce_cmd, mpirun, needs_mpirun

from mpiforce import SceneError, load_scene, read_result, run_scene
from mpiforce.cli import main
from mpiforce.store import Checkpoint, checkpoint_dir

pytestmark = pytest.mark.faults

SAMPLER = dict(chains=2, sweeps=4000, burn_in=10, seed=1, checkpoint_every=200, trace_draws=512)


@pytest.fixture
def scene(write_scene):
    """``scene(**overrides)``: the plan of a hexagonal L = 5 scene of 2 chains x 4000 sweeps."""
    path = write_scene(packing={"layers": 5}, sampler=SAMPLER)
    return lambda **kw: load_scene(path, [f"{k}={v}" for k, v in kw.items()])


@pytest.fixture
def small_disk(tmpfs):
    """A 700 kB tmpfs: room for the first checkpoints, not for the later ones."""
    return tmpfs("size=700k")


def test_full_disk_keeps_the_previous_checkpoint_and_says_so(tmp_path, comm, small_disk, scene):
    sc = scene()
    out = small_disk / "o.h5"
    with pytest.raises(SceneError, match="checkpoint write failed.*previous checkpoint is still valid"):
        run_scene(sc, comm, out_path=out)
    ck = Checkpoint(checkpoint_dir(out), sc.identity())
    ck.validate()
    from mpiforce.chains import Chain
    chain = Chain.from_arrays(ck.load(0, 0))
    assert chain.done > 0
    assert not list(checkpoint_dir(out).glob("*.tmp"))
    # The saved state is a point of the polytope, and resuming elsewhere finishes the run.
    assert sc.polytope().max_violation(chain.state.t) <= 1e-12
    big = tmp_path / "big"
    shutil.copytree(checkpoint_dir(out), checkpoint_dir(big / "o.h5"))
    assert run_scene(sc, comm, out_path=big / "o.h5", resume=True).status == "complete"
    ref = run_scene(sc, comm, out_path=tmp_path / "ref.h5")
    np.testing.assert_array_equal(read_result(big / "o.h5").G, read_result(tmp_path / "ref.h5").G)
    assert ref.status == "complete"


@pytest.fixture
def run_file(tmp_path, comm, scene):
    out = tmp_path / "good.h5"
    run_scene(scene(**{"sampler.sweeps": 300}), comm, out_path=out)
    return out


def damaged_copies(run_file, tmp_path):
    data = run_file.read_bytes()
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(data[: len(data) // 3])
    corrupted = tmp_path / "corrupted.h5"
    flipped = bytearray(data)
    flipped[:8] = b"NOTHDF5!"
    corrupted.write_bytes(bytes(flipped))
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["data"] = np.arange(3)
    text = tmp_path / "text.h5"
    text.write_text("hello")
    return [truncated, corrupted, foreign, text, tmp_path / "missing.h5"]


@pytest.mark.parametrize("command", ["report", "export-arviz"])
def test_bad_files_for_report_and_export_arviz(run_file, tmp_path, capsys, command):
    for bad in damaged_copies(run_file, tmp_path):
        before = bad.read_bytes() if bad.exists() else None
        argv = [command, str(bad), "-o", str(tmp_path / ("rep" if command == "report" else "x.nc"))]
        assert main(argv) == 2, bad.name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("mpiforce: error:"), (bad.name, err)
        assert (bad.read_bytes() if bad.exists() else None) == before


def test_resume_over_a_damaged_or_foreign_output(run_file, tmp_path, comm, scene):
    sc = scene(**{"sampler.sweeps": 300})
    for bad in damaged_copies(run_file, tmp_path)[:4]:
        before = bad.read_bytes()
        with pytest.raises(SceneError):
            run_scene(sc, comm, out_path=bad, resume=True)
        assert bad.read_bytes() == before


def test_resume_over_another_scenes_finished_output_is_refused(run_file, tmp_path, comm, scene):
    other = scene(**{"sampler.sweeps": 300, "sampler.seed": 2})
    before = run_file.read_bytes()
    with pytest.raises(SceneError, match="another scene"):
        run_scene(other, comm, out_path=run_file, resume=True)
    assert run_file.read_bytes() == before


@pytest.mark.e2e
def test_two_runs_on_one_output_the_second_is_refused(tmp_path, write_scene):
    p = write_scene(packing={"layers": 5}, sampler={**SAMPLER, "sweeps": 400000})
    out = tmp_path / "o.h5"
    env = dict(os.environ)
    first = subprocess.Popen(mpiforce_cmd("run", str(p), "-o", str(out)), env=env,
                             stderr=subprocess.PIPE, text=True)
    try:
        lock = tmp_path / "o.h5.lock"
        import time
        deadline = time.monotonic() + 60
        while not (lock.exists() and lock.read_text()):
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        second = subprocess.run(mpiforce_cmd("run", str(p), "-o", str(out), "--force"),
                                env=env, capture_output=True, text=True, timeout=120)
        assert second.returncode == 2
        assert "another mpiforce run" in second.stderr and f"pid {first.pid}" in second.stderr
    finally:
        first.kill()
        first.wait()


# --- Nothing overwritten: exports, reports and --resume (issue: "nothing silently wrong, nothing overwritten") ---

def one_error_line(capsys, *words):
    """The captured stderr is one ``mpiforce: error:`` line holding every word."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mpiforce: error:"), err
    for w in words:
        assert w in err[0], (w, err[0])
    return err[0]


def test_export_arviz_never_writes_onto_its_run_file(run_file, capsys):
    before = run_file.read_bytes()
    for extra in ([], ["--force"]):
        assert main(["export-arviz", str(run_file), "-o", str(run_file), *extra]) == 2
        one_error_line(capsys, "input")
        assert run_file.read_bytes() == before


def test_export_and_export_arviz_replace_only_with_force(run_file, tmp_path, capsys, scene):
    scene_file = tmp_path / "s.toml"
    before = run_file.read_bytes()
    assert main(["export", str(scene_file), "-o", str(run_file)]) == 2
    one_error_line(capsys, "exists", "--force")
    assert run_file.read_bytes() == before
    assert main(["export", str(scene_file), "-o", str(scene_file), "--force"]) == 2  # its own input
    one_error_line(capsys, "input")
    nc = tmp_path / "t.nc"
    nc.write_bytes(b"keep me")
    assert main(["export-arviz", str(run_file), "-o", str(nc)]) == 2
    one_error_line(capsys, "exists")
    assert nc.read_bytes() == b"keep me"
    assert main(["export-arviz", str(run_file), "-o", str(nc), "--force"]) == 0
    assert nc.read_bytes()[:4] == b"\x89HDF"  # netCDF-4
    npz = tmp_path / "p.npz"
    assert main(["export", str(scene_file), "-o", str(npz)]) == 0
    assert main(["export", str(scene_file), "-o", str(npz), "--force"]) == 0
    assert not list(tmp_path.glob("*.partial"))


def test_run_never_writes_onto_its_scene(tmp_path, comm, capsys, write_scene):
    p = write_scene(packing={"layers": 3}, sampler={"sweeps": 50})
    before = p.read_bytes()
    assert main(["run", str(p), "-o", str(p), "--force"], comm=comm) == 2
    one_error_line(capsys, "input")
    assert p.read_bytes() == before


@pytest.mark.report
@pytest.mark.slow
def test_report_refuses_a_file_an_earlier_report_and_unwritable_places(run_file, tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("keep")
    assert main(["report", str(run_file), "-o", str(target)]) == 2
    one_error_line(capsys, "not a directory")
    assert target.read_text() == "keep"
    rep = tmp_path / "rep"
    assert main(["report", str(run_file), "-o", str(rep)]) == 0
    capsys.readouterr()
    first = (rep / "summary.txt").read_bytes()
    (rep / "summary.txt").write_text("my notes")
    assert main(["report", str(run_file), "-o", str(rep)]) == 2
    one_error_line(capsys, "summary.txt", "--force")
    assert (rep / "summary.txt").read_text() == "my notes"
    assert main(["report", str(run_file), "-o", str(rep), "--force"]) == 0
    assert (rep / "summary.txt").read_bytes() == first
    assert not list(rep.glob("*.partial"))


@pytest.mark.report
@pytest.mark.slow
def test_report_and_export_arviz_onto_full_or_read_only_file_systems(run_file, capsys, tmpfs):
    full = tmpfs("size=64k")
    read_only = tmpfs("ro,size=64k")
    for argv, words in ((["report", str(run_file), "-o", str(full / "rep")], ["writing failed"]),
                        (["report", str(run_file), "-o", str(read_only / "rep")], ["Read-only"]),
                        (["export-arviz", str(run_file), "-o", str(full / "t.nc")], ["nothing was written"]),
                        (["export-arviz", str(run_file), "-o", str(read_only / "t.nc")], ["not writable"])):
        assert main(argv) == 2, argv
        one_error_line(capsys, *words)
    assert not [p for p in full.rglob("*") if p.suffix == ".partial"]


def test_resume_with_another_scene_never_replaces_a_signal_stopped_output(tmp_path, comm, scene):
    from mpiforce.store import checkpoint_dir
    out = tmp_path / "o.h5"
    assert run_scene(scene(), comm, out_path=out, should_stop=lambda: True).status == "stopped"
    shutil.rmtree(checkpoint_dir(out))
    before = out.read_bytes()
    with pytest.raises(SceneError, match="belongs to another scene"):
        run_scene(scene(**{"load.overload": 2.0}), comm, out_path=out, resume=True)
    assert out.read_bytes() == before
    # The same scene starts over from its seeds (its checkpoint is gone) and gives the uninterrupted result.
    sc = scene(**{"sampler.sweeps": 300})
    assert run_scene(sc, comm, out_path=tmp_path / "ref.h5").status == "complete"
    run_scene(sc, comm, out_path=tmp_path / "p.h5", should_stop=lambda: True)
    shutil.rmtree(checkpoint_dir(tmp_path / "p.h5"))
    assert run_scene(sc, comm, out_path=tmp_path / "p.h5", resume=True).status == "complete"
    np.testing.assert_array_equal(read_result(tmp_path / "p.h5").G, read_result(tmp_path / "ref.h5").G)


class Killed(BaseException):
    """Ends a run where it stands, as ``kill -9`` would (nothing after it runs)."""


def kill_after(n):
    def poll():
        poll.n -= 1
        if poll.n < 0:
            raise Killed
        return False
    poll.n = n
    return poll


def test_forced_run_over_another_scenes_output_killed_then_resumed(run_file, tmp_path, comm, scene):
    """A --force run of scene B over A's output, killed: --resume of B finishes; another file is never replaced."""
    b = scene(**{"sampler.sweeps": 300, "load.overload": 2.0})
    before = run_file.read_bytes()
    with pytest.raises(Killed):
        run_scene(b, comm, out_path=run_file, force=True, should_stop=kill_after(40))
    assert run_file.read_bytes() == before  # A's result is still there while B runs
    assert run_scene(b, comm, out_path=run_file, resume=True).status == "complete"
    ref = tmp_path / "ref.h5"
    run_scene(b, comm, out_path=ref)
    np.testing.assert_array_equal(read_result(run_file).G, read_result(ref).G)
    # Negative control: a file that appeared at the output after B's start is not B's to replace.
    with pytest.raises(Killed):
        run_scene(b, comm, out_path=tmp_path / "x.h5", should_stop=kill_after(40))
    (tmp_path / "x.h5").write_bytes(before)
    with pytest.raises(SceneError, match="belongs to another scene"):
        run_scene(b, comm, out_path=tmp_path / "x.h5", resume=True)
    assert (tmp_path / "x.h5").read_bytes() == before
    # A checkpoint of another scene is discarded only when asked.
    with pytest.raises(SceneError, match="another scene.*--force"):
        run_scene(scene(**{"sampler.sweeps": 300}), comm, out_path=tmp_path / "x.h5", resume=True)
    assert run_scene(b, comm, out_path=tmp_path / "x.h5", resume=True, force=True).status == "complete"


def test_checkpoint_path_that_is_not_a_checkpoint_is_refused(tmp_path, comm, capsys, write_scene):
    p = write_scene(packing={"layers": 3}, sampler={"sweeps": 50})
    out = tmp_path / "o.h5"
    (tmp_path / "o.h5.ckpt").write_text("a plain file")
    for extra in ([], ["--force"], ["--resume"]):
        assert main(["run", str(p), "-o", str(out), *extra], comm=comm) == 2
        one_error_line(capsys, "o.h5.ckpt", "not a checkpoint directory")
    (tmp_path / "o.h5.ckpt").unlink()
    (tmp_path / "o.h5.ckpt").mkdir()
    (tmp_path / "o.h5.ckpt" / "thesis.tex").write_text("precious")
    assert main(["run", str(p), "-o", str(out), "--force"], comm=comm) == 2
    one_error_line(capsys, "thesis.tex")
    assert (tmp_path / "o.h5.ckpt" / "thesis.tex").read_text() == "precious"


def test_a_checkpoint_without_chain_files_does_not_block_a_fresh_run(tmp_path, comm, scene):
    """What a crash before the first chain checkpoint leaves (say, out of memory) is no work to lose."""
    from mpiforce.store import Checkpoint, checkpoint_dir
    sc = scene(**{"sampler.sweeps": 300})
    out = tmp_path / "o.h5"
    Checkpoint(checkpoint_dir(out), sc.identity()).create()
    assert run_scene(sc, comm, out_path=out).status == "complete"
    # Negative control: one chain file is work, and is not discarded silently.
    ckpt = checkpoint_dir(tmp_path / "p.h5")

    def killed_once_a_chain_is_saved():
        if list(ckpt.glob("*.npz")):
            raise Killed
        return False
    with pytest.raises(Killed):
        run_scene(sc, comm, out_path=tmp_path / "p.h5", should_stop=killed_once_a_chain_is_saved)
    assert list(checkpoint_dir(tmp_path / "p.h5").glob("*.npz"))
    with pytest.raises(SceneError, match="--resume"):
        run_scene(sc, comm, out_path=tmp_path / "p.h5")


def test_hdf5_files_that_are_almost_run_files(run_file, tmp_path, capsys):
    cases = {}
    with h5py.File(tmp_path / "g_only.h5", "w") as f:
        f["response/G"] = np.zeros((2, 3))
        f.attrs["scene"] = "x"
    cases["g_only.h5"] = "no "
    data = {}
    with h5py.File(run_file) as src:
        src.visititems(lambda name, obj: data.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        attrs = dict(src.attrs)
    with h5py.File(tmp_path / "no_version.h5", "w") as f:
        for name, value in data.items():
            f[name] = value
        for k, v in attrs.items():
            if k != "version":
                f.attrs[k] = v
    cases["no_version.h5"] = "version"
    for file, digest, word in (("no_chains_grains.h5", False, "damaged or incomplete"),
                               ("no_chains_grains_digest.h5", True, "do not match the digest")):
        with h5py.File(tmp_path / file, "w") as f:
            for name, value in data.items():
                if name != "chains/loaded/recorded_grains":
                    f[name] = value
            for k, v in attrs.items():
                if digest or k != "content_sha256":
                    f.attrs[k] = v
        cases[file] = word
    for name, word in cases.items():
        for command in ("report", "export-arviz"):
            argv = [command, str(tmp_path / name), "-o", str(tmp_path / f"{name}.{command}")]
            assert main(argv) == 2, (name, command)
            one_error_line(capsys, name, word)


@pytest.mark.e2e
def test_a_fifo_is_refused_not_waited_on(tmp_path, write_scene):
    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)
    os.mkfifo(tmp_path / "run.h5")
    for argv in (["run", str(fifo)], ["export", str(fifo), "-o", str(tmp_path / "x.npz")],
                 ["report", str(tmp_path / "run.h5")], ["export-arviz", str(tmp_path / "run.h5"), "-o", "x.nc"]):
        proc = subprocess.run(mpiforce_cmd(*argv), capture_output=True, text=True, timeout=120,
                              cwd=tmp_path)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and "not a regular file" in lines[0], (argv, proc.stderr)
    # --resume onto a FIFO output: refused, not opened.
    p = write_scene(file="ok.toml", packing={"layers": 3}, sampler={"sweeps": 50})
    proc = subprocess.run(mpiforce_cmd("run", str(p), "-o", str(tmp_path / "run.h5"),
                           "--resume"), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "not an mpiforce run file" in proc.stderr, proc.stderr


def test_control_characters_in_name_are_refused_before_sampling(tmp_path, comm, capsys, write_scene):
    p = write_scene(packing={"layers": 3}, sampler={"sweeps": 50})
    p.write_text('name = "bad\\u0000name"\n' + p.read_text())
    out = tmp_path / "o.h5"
    assert main(["run", str(p), "-o", str(out)], comm=comm) == 2
    one_error_line(capsys, "name", "control characters")
    assert not out.exists() and not (tmp_path / "o.h5.ckpt").exists()


# --- Nothing silently wrong, round two (issue 21) ---

def killed_once_saved(out, n=1):
    """A stop flag that ends the run as ``kill -9`` would once ``n`` chain files are in its checkpoint."""
    def poll():
        if len(list(checkpoint_dir(out).glob("*.npz"))) >= n:
            raise Killed
        return False
    return poll


def tiny(write_scene, file="t.toml", **sections):
    """A scene of 2 chains x 200 sweeps on a hexagonal L = 3 packing (fast)."""
    sampler = {"chains": 2, "sweeps": 200, "burn_in": 20, "trace_draws": 16, **sections.pop("sampler", {})}
    return write_scene(file=file, packing={"layers": 3, **sections.pop("packing", {})}, sampler=sampler, **sections)


def test_degenerate_chords_are_warned_and_their_errors_are_nan(tmp_path, comm, write_scene):
    """lateral = 1e16: every chord degenerate, the chains never move; said, and G_err NaN (not 0)."""
    from mpiforce.analysis.report import verdict_warnings
    p = tiny(write_scene)
    # From t0 (a dispersed start's LP lands elsewhere in this absurd box): the chords there are degenerate.
    bad = run_scene(load_scene(p, ["packing.lateral=1e16", "sampler.start=interior"]), comm,
                    out_path=tmp_path / "bad.h5").result
    assert any("degenerate" in w for w in bad.warnings), bad.warnings
    assert any("not a finite number" in w for w in bad.warnings)
    assert np.isnan(bad.G_err[1:]).all()  # below the loaded layer W varies, but the chains never moved it
    # The report says it too from the data alone, for a file whose warnings say nothing.
    stripped = read_result(tmp_path / "bad.h5")
    stripped.warnings = []
    said = verdict_warnings(stripped)
    assert any("degenerate" in w for w in said) and any("not a finite number" in w for w in said)
    # Negative control: the same scene at k = 1 warns of neither and has finite errors.
    good = run_scene(load_scene(p), comm, out_path=tmp_path / "good.h5").result
    assert not [w for w in good.warnings if "degenerate" in w or "finite" in w]
    assert np.isfinite(good.G_err).all() and (good.G_err[1:] > 0).all()
    assert verdict_warnings(read_result(tmp_path / "good.h5")) == good.warnings


def test_one_recorded_sweep_gives_nan_errors_that_never_pass(tmp_path, comm, write_scene):
    from mpiforce.analysis.criteria import target_verdict
    p = tiny(write_scene)
    r = run_scene(load_scene(p, ["sampler.sweeps=1"]), comm, out_path=tmp_path / "o.h5").result
    assert np.isnan(r.G_err[1:]).all() and np.isnan(r.loaded.mcse_W[1:]).all()
    assert (r.G_err[0] == 0).all()  # the top layer's W is a constant: exact, however short the run
    assert any("not a finite number" in w for w in r.warnings), r.warnings
    assert target_verdict(float("nan"), 100.0, [np.ones(3)], [np.full(3, 1e4)])[0] is False  # NaN < 100 fails
    # Negative control: a finite small error passes the same verdict, and two sweeps give finite errors.
    assert target_verdict(0.01, 100.0, [np.ones(3)], [np.full(3, 1e4)])[0] is True
    r2 = run_scene(load_scene(p, ["sampler.sweeps=2"]), comm, out_path=tmp_path / "o2.h5").result
    assert np.isfinite(r2.G_err).all()


def test_overflowing_variances_give_nan_errors_and_absurd_forces_are_refused(tmp_path, capsys, write_scene):
    from mpiforce.analysis.diagnostics import EnsembleSummary, unknown_where_stuck
    s = EnsembleSummary(mean=np.ones(3), var=np.array([np.inf, np.nan, 2.0]), mcse=np.zeros(3) + 0.1,
                        ess=np.full(3, 200.0), rhat=np.ones(3), draws=10)
    out = unknown_where_stuck(s, np.ones(3, bool))
    assert np.isnan(out.mcse[:2]).all() and out.mcse[2] == 0.1  # negative control: a finite variance is kept
    assert unknown_where_stuck(s, np.ones(3, bool)).ess[2] == 200.0
    p = tiny(write_scene)
    for key in ("load.overload=1e308", "load.pressure=1e-200", "packing.lateral=1e101"):
        assert main(["export", str(p), "-o", str(tmp_path / "x.npz"), "--set", key]) == 2, key
        one_error_line(capsys, key.split("=")[0], "magnitude")
    assert main(["export", str(p), "-o", str(tmp_path / "x.npz"), "--set", "load.overload=1e99"]) == 0


@pytest.mark.report
@pytest.mark.slow
def test_a_held_lock_refuses_a_second_export_export_arviz_and_report(run_file, tmp_path, capsys, write_scene):
    from mpiforce.store import OutputLock
    p = tiny(write_scene)
    capsys.readouterr()
    targets = {"export": (tmp_path / "p.npz", ["export", str(p), "-o", str(tmp_path / "p.npz")]),
               "export-arviz": (tmp_path / "t.nc", ["export-arviz", str(run_file), "-o", str(tmp_path / "t.nc")]),
               "report": (tmp_path / "rep" / "report", ["report", str(run_file), "-o", str(tmp_path / "rep")])}
    for name, (locked, argv) in targets.items():
        lock = OutputLock(locked).acquire()  # another process writing this output, as far as the lock says
        try:
            assert main(argv) == 2, name
            one_error_line(capsys, "another mpiforce", f"pid {os.getpid()}")
            assert not locked.exists() or name == "report"
        finally:
            lock.release()
        assert main(argv) == 0, name  # negative control: released, the same command writes
        capsys.readouterr()
    assert not list(tmp_path.rglob("*.partial")) and not list(tmp_path.rglob("*.lock"))


@pytest.mark.e2e
def test_concurrent_exports_never_print_what_they_did_not_write(tmp_path, write_scene):
    """Two exports of different scenes to one path at once: whoever exits 0 wrote the file it names."""
    p5 = tiny(write_scene, file="a.toml", load={"overload": 5.0}, packing={"layers": 8})
    p10 = tiny(write_scene, file="b.toml", load={"overload": 10.0}, packing={"layers": 8})
    out = tmp_path / "p.npz"
    for _ in range(3):
        jobs = [subprocess.Popen(mpiforce_cmd("export", str(s), "-o", str(out), "--force"),
                                 stderr=subprocess.PIPE, text=True) for s in (p5, p10)]
        results = [(j.wait(timeout=120), j.stderr.read()) for j in jobs]
        assert all(code in (0, 2) for code, _ in results), results
        winners = [err for code, err in results if code == 0]
        assert winners
        written = float(np.load(out)["scene"].item().split("overload = ")[1].split()[0])
        assert f"F = {written:g}" in winners[-1] or any(f"F = {written:g}" in w for w in winners), (written, results)
        for code, err in results:
            if code == 2:
                assert "another mpiforce" in err and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.glob("*.partial")) and not list(tmp_path.glob("*.lock"))


@pytest.fixture
def device(tmp_path):
    """A character device node (a copy of /dev/null's numbers) in tmp_path; root only."""
    if os.geteuid() != 0:
        pytest.skip("mknod needs root")
    import stat
    path = tmp_path / "dev"
    os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    return path


def test_a_device_is_never_replaced_even_with_force(tmp_path, comm, capsys, write_scene, run_file, device):
    import stat
    p = tiny(write_scene)
    capsys.readouterr()
    for argv in (["run", str(p), "-o", str(device), "--force"], ["export", str(p), "-o", str(device), "--force"],
                 ["export-arviz", str(run_file), "-o", str(device), "--force"]):
        assert main(argv, comm=comm) == 2, argv
        one_error_line(capsys, "character device")
        assert stat.S_ISCHR(os.lstat(device).st_mode)
    # Negative control: a regular file at that name is replaced with --force.
    plain = tmp_path / "plain.npz"
    plain.write_text("old")
    assert main(["export", str(p), "-o", str(plain), "--force"]) == 0
    assert plain.read_bytes()[:2] == b"PK"


def test_resume_keeps_chain_files_whose_meta_json_is_missing_or_not_a_file(tmp_path, comm, capsys, write_scene):
    p = tiny(write_scene, sampler={"sweeps": 4000, "checkpoint_every": 100})
    # A checkpoint of a killed run, then its meta.json lost, or replaced by a FIFO.
    with pytest.raises(Killed):
        run_scene(load_scene(p), comm, out_path=tmp_path / "s.h5", should_stop=killed_once_saved(tmp_path / "s.h5"))
    ckpt = checkpoint_dir(tmp_path / "s.h5")
    chains = sorted(ckpt.glob("*.npz"))
    assert chains
    before = {c.name: c.read_bytes() for c in chains}
    (ckpt / "meta.json").unlink()
    capsys.readouterr()
    for setup in (lambda: None, lambda: os.mkfifo(ckpt / "meta.json")):
        setup()
        for extra in ([], ["--resume"]):
            assert main(["run", str(p), "-o", str(tmp_path / "s.h5"), *extra], comm=comm) == 2
            one_error_line(capsys, "s.h5.ckpt")
            assert {c.name: c.read_bytes() for c in sorted(ckpt.glob("*.npz"))} == before
    # Negative control: --force discards them and the run completes.
    (ckpt / "meta.json").unlink()
    assert main(["run", str(p), "-o", str(tmp_path / "s.h5"), "--force"], comm=comm) == 0


@pytest.mark.e2e
def test_a_fifo_under_a_chain_files_name_is_refused_not_waited_on(tmp_path, write_scene):
    p = tiny(write_scene, sampler={"sweeps": 4000, "checkpoint_every": 100})
    out = tmp_path / "o.h5"
    from mpi4py import MPI
    with pytest.raises(Killed):
        run_scene(load_scene(p), MPI.COMM_SELF, out_path=out, should_stop=killed_once_saved(out))
    chain = sorted(checkpoint_dir(out).glob("*.npz"))[0]
    chain.unlink()
    os.mkfifo(chain)
    proc = subprocess.run(mpiforce_cmd("run", str(p), "-o", str(out), "--resume"),
                          capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and "FIFO" in lines[-1] and chain.name in lines[-1], proc.stderr
    # The chain file's own reader refuses it too (the check before it could have raced).
    from mpiforce.store import Checkpoint
    with pytest.raises(SceneError, match="not a regular file"):
        Checkpoint(checkpoint_dir(out), load_scene(p).identity()).load(*map(int, chain.stem.split("-")))


@pytest.mark.report
@pytest.mark.slow
def test_report_of_a_run_stopped_before_any_recorded_sweep(tmp_path, comm, capsys, write_scene):
    p = tiny(write_scene, sampler={"burn_in": 100000})
    out = tmp_path / "o.h5"
    assert run_scene(load_scene(p), comm, out_path=out, should_stop=lambda: True).status == "stopped"
    assert main(["report", str(out), "-o", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "summary.txt").read_text()
    assert "not a finite number" in text and "stopped by a signal" in text
    assert "   2       nan        nan" in text  # no sum of nothing shown as 0
    capsys.readouterr()
    assert main(["export-arviz", str(out), "-o", str(tmp_path / "t.nc")]) == 2
    one_error_line(capsys, "no trace draws")


@pytest.mark.report
@pytest.mark.slow
def test_interrupted_report_and_export_arviz_leave_nothing_and_say_one_line(run_file, tmp_path, capsys, monkeypatch):
    import signal

    import mpiforce.analysis.report as report
    rep = tmp_path / "rep"
    real = report.report_figures
    capsys.readouterr()

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(report, "report_figures", interrupted)
    assert main(["report", str(run_file), "-o", str(rep)]) == 128 + signal.SIGINT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interrupted by SIGINT" in err[0], err
    assert not [f for f in rep.iterdir() if f.name != "report.lock"] if rep.exists() else True
    # SIGTERM as well (a batch system's stop): the same, exit 128 + 15.
    monkeypatch.setattr(report, "report_figures", lambda *a, **k: os.kill(os.getpid(), signal.SIGTERM))
    assert main(["report", str(run_file), "-o", str(rep)]) == 128 + signal.SIGTERM
    assert "interrupted by SIGTERM" in capsys.readouterr().err
    assert not list(rep.glob("*")) if rep.exists() else True
    # Negative control: uninterrupted, the rerun needs no --force (nothing was left to protect).
    monkeypatch.setattr(report, "report_figures", real)
    assert main(["report", str(run_file), "-o", str(rep)]) == 0
    assert (rep / "summary.txt").exists() and not list(rep.glob("*.partial"))
    import xarray
    monkeypatch.setattr(xarray.Dataset, "to_netcdf", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt))
    assert main(["export-arviz", str(run_file), "-o", str(tmp_path / "t.nc")]) == 128 + signal.SIGINT
    assert not list(tmp_path.glob("t.nc*"))


def test_a_second_ctrl_c_stops_at_once_other_signals_do_not(monkeypatch):
    import signal

    from mpiforce.cli import Interrupted, StopFlag
    flag = StopFlag()
    flag.loud = False
    flag._handle(signal.SIGINT, None)
    assert flag()
    with pytest.raises(Interrupted):
        flag._handle(signal.SIGINT, None)
    other = StopFlag()
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGUSR1, signal.SIGTERM):  # negative control: no abort
        other._handle(sig, None)
    assert other.signum == signal.SIGTERM and "SIGHUP" in StopFlag.SIGNALS


def test_resume_accepts_10_for_10_0_and_older_identities(tmp_path, comm, write_scene):
    from mpiforce.run.output import same_identity
    p = tiny(write_scene, load={"overload": 10.0}, sampler={"sweeps": 4000, "checkpoint_every": 100})
    out = tmp_path / "o.h5"
    with pytest.raises(Killed):
        run_scene(load_scene(p, ["load.overload=10"]), comm, out_path=out, should_stop=killed_once_saved(out))
    assert run_scene(load_scene(p, ["load.overload=10.0"]), comm, out_path=out, resume=True).status == "complete"
    plan = load_scene(p, ["load.overload=10"])
    assert plan.scene["load.overload"] == 10.0 and isinstance(plan.scene["load.overload"], float)
    old = plan.identity()
    old["scene"] = {**old["scene"], "load.overload": 10}  # as files before canonical numbers held it
    import json
    assert same_identity(json.dumps(old, sort_keys=True), plan.identity())
    # Negative control: another value is another scene.
    with pytest.raises(SceneError, match="another scene"):
        run_scene(load_scene(p, ["load.overload=10.5"]), comm, out_path=out, resume=True)


def flip_a_data_byte(path, dataset="response/G"):
    with h5py.File(path) as f:
        offset = f[dataset].id.get_offset()
    data = bytearray(path.read_bytes())
    data[offset + 3] ^= 0x10
    path.write_bytes(bytes(data))


def test_a_flipped_byte_in_a_finished_run_file_is_found(run_file, tmp_path, comm, capsys, scene):
    sc = scene(**{"sampler.sweeps": 300})
    capsys.readouterr()
    copy = tmp_path / "copy.h5"
    shutil.copy(run_file, copy)
    assert run_scene(sc, comm, out_path=copy, resume=True).status == "already-complete"  # negative control
    flip_a_data_byte(copy)
    with pytest.raises(SceneError, match="damaged"):
        run_scene(sc, comm, out_path=copy, resume=True)
    for command in ("report", "export-arviz"):
        assert main([command, str(copy), "-o", str(tmp_path / f"x.{command}")]) == 2
        one_error_line(capsys, "digest")


def test_a_scene_name_that_is_a_path_is_refused(tmp_path, capsys, write_scene):
    p = tiny(write_scene, name="../../x")
    assert main(["export", str(p), "-o", str(tmp_path / "x.npz")]) == 2
    one_error_line(capsys, "name", "plain file name")
    assert load_scene(tiny(write_scene, file="ok.toml", name="x")).output.path == "runs/x.h5"  # negative control
    assert load_scene(p, ['output.path="o.h5"']).name == "../../x"  # harmless where it names no file


def test_rectangular_mu_just_below_tan_angle_is_warned(tmp_path, comm, write_scene):
    import math
    angle = 80.0
    mu = math.tan(math.radians(angle)) * (1 - 1e-14)
    # From t0 in Ta's coordinates without wheels (0.2.0's chains), where the rounding shows; elsewhere it may not.
    p = write_scene(packing={"kind": "rectangular", "layers": 6, "mu": mu, "angle": angle, "free_variable": "Ta"},
                    sampler={"chains": 2, "sweeps": 100, "burn_in": 20, "trace_draws": 16, "start": "interior",
                             "wheels": 0})
    r = run_scene(load_scene(p), comm, out_path=tmp_path / "o.h5").result
    assert r.loaded.info.max_violation > 1e-3
    assert any("left the polytope" in w for w in r.warnings), r.warnings
    # Negative control: mu well below tan(angle) stays inside and says nothing of it.
    r = run_scene(load_scene(p, ["packing.mu=1.0"]), comm, out_path=tmp_path / "p.h5").result
    assert r.loaded.info.max_violation < 0 and not any("polytope" in w for w in r.warnings)


def test_walls_with_a_huge_k_are_not_said_to_be_too_small(tmp_path, capsys, write_scene):
    p = tiny(write_scene, packing={"sides": "walls", "lateral": 1.5})
    assert main(["export", str(p), "-o", str(tmp_path / "x.npz"), "--set", "packing.lateral=1e12"]) == 2
    line = one_error_line(capsys, "lateral", "linear programme")
    assert "too small" not in line
    assert main(["export", str(p), "-o", str(tmp_path / "x.npz"), "--set", "packing.lateral=0.3"]) == 2
    one_error_line(capsys, "too small")  # negative control: a k really too small is still said to be


def test_export_checks_memory_and_dense_sizes_before_building(tmp_path, capsys, write_scene):
    from mpiforce.run import check_export_memory
    p = tiny(write_scene)
    plan = load_scene(p)
    with pytest.raises(SceneError, match="memory"):
        check_export_memory(plan, dense=True, available=10 ** 6)
    check_export_memory(plan, dense=True, available=10 ** 12)  # negative control
    big = tiny(write_scene, file="big.toml", packing={"layers": 300})
    assert main(["export", str(big), "-o", str(tmp_path / "b.npz")]) == 2
    one_error_line(capsys, "dense", "--sparse")
    assert main(["export", str(p), "-o", str(tmp_path / "s.npz"), "--sparse"]) == 0
    import scipy.sparse as sp
    d = np.load(tmp_path / "s.npz")
    C = sp.csr_array((d["C_data"], d["C_indices"], d["C_indptr"]), shape=tuple(d["C_shape"]))
    np.testing.assert_array_equal(C.toarray(), d["C"])
    np.testing.assert_array_equal(C.toarray(), plan.polytope().C.toarray())


@needs_mpirun
def test_file_commands_under_mpirun_run_on_rank_zero_only(tmp_path, write_scene):
    p = tiny(write_scene)
    env = mpi_env()
    out = tmp_path / "p.npz"
    for extra in ([], ["--force"]):
        proc = subprocess.run(mpirun(2, "-m", "mpiforce", "export", p, "-o", out, *extra), env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr.count("mpiforce: wrote") == 1, proc.stderr  # one rank wrote, the other raced no one
        assert "error" not in proc.stderr
    # An error on rank 0 is every rank's status, said once.
    proc = subprocess.run(mpirun(2, "-m", "mpiforce", "export", p, "-o", out), env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode != 0 and proc.stderr.count("mpiforce: error:") == 1, proc.stderr
    assert not list(tmp_path.glob("*.partial")) and not list(tmp_path.glob("*.lock"))
