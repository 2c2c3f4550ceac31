"""Faults: a full disk, damaged and foreign files, two runs on one output."""

import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from mpiforce import SceneError, load_scene, read_result, run_scene
from mpiforce.cli import main
from mpiforce.store import Checkpoint, checkpoint_dir

SAMPLER = dict(chains=2, sweeps=4000, burn_in=10, seed=1, checkpoint_every=200, trace_draws=512)


@pytest.fixture
def scene(write_scene):
    """``scene(**overrides)``: the plan of a hexagonal L = 5 scene of 2 chains x 4000 sweeps."""
    path = write_scene(packing={"layers": 5}, sampler=SAMPLER)
    return lambda **kw: load_scene(path, [f"{k}={v}" for k, v in kw.items()])


@pytest.fixture
def small_disk(tmp_path):
    """A 700 kB tmpfs: room for the first checkpoints, not for the later ones."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    mnt = tmp_path / "disk"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=700k", "tmpfs", str(mnt)], capture_output=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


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


def test_two_runs_on_one_output_the_second_is_refused(tmp_path, write_scene):
    p = write_scene(packing={"layers": 5}, sampler={**SAMPLER, "sweeps": 400000})
    out = tmp_path / "o.h5"
    env = dict(os.environ)
    first = subprocess.Popen([sys.executable, "-m", "mpiforce", "run", str(p), "-o", str(out)], env=env,
                             stderr=subprocess.PIPE, text=True)
    try:
        lock = tmp_path / "o.h5.lock"
        import time
        deadline = time.monotonic() + 60
        while not (lock.exists() and lock.read_text()):
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        second = subprocess.run([sys.executable, "-m", "mpiforce", "run", str(p), "-o", str(out), "--force"],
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


@pytest.fixture
def mounted(tmp_path):
    """``mounted(options) -> dir``: a tmpfs mounted with ``options``; unmounted at the end."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    mounts = []

    def mount(options):
        mnt = tmp_path / f"mnt{len(mounts)}"
        mnt.mkdir()
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)], capture_output=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.decode().strip()}")
        mounts.append(mnt)
        return mnt
    yield mount
    for mnt in mounts:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_report_and_export_arviz_onto_full_or_read_only_file_systems(run_file, capsys, mounted):
    full = mounted("size=64k")
    read_only = mounted("ro,size=64k")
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


def test_a_fifo_is_refused_not_waited_on(tmp_path, write_scene):
    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)
    os.mkfifo(tmp_path / "run.h5")
    for argv in (["run", str(fifo)], ["export", str(fifo), "-o", str(tmp_path / "x.npz")],
                 ["report", str(tmp_path / "run.h5")], ["export-arviz", str(tmp_path / "run.h5"), "-o", "x.nc"]):
        proc = subprocess.run([sys.executable, "-m", "mpiforce", *argv], capture_output=True, text=True, timeout=120,
                              cwd=tmp_path)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and "not a regular file" in lines[0], (argv, proc.stderr)
    # --resume onto a FIFO output: refused, not opened.
    p = write_scene(file="ok.toml", packing={"layers": 3}, sampler={"sweeps": 50})
    proc = subprocess.run([sys.executable, "-m", "mpiforce", "run", str(p), "-o", str(tmp_path / "run.h5"),
                           "--resume"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "not an mpiforce run file" in proc.stderr, proc.stderr


def test_control_characters_in_name_are_refused_before_sampling(tmp_path, comm, capsys, write_scene):
    p = write_scene(packing={"layers": 3}, sampler={"sweeps": 50})
    p.write_text('name = "bad\\u0000name"\n' + p.read_text())
    out = tmp_path / "o.h5"
    assert main(["run", str(p), "-o", str(out)], comm=comm) == 2
    one_error_line(capsys, "name", "control characters")
    assert not out.exists() and not (tmp_path / "o.h5.ckpt").exists()
