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
