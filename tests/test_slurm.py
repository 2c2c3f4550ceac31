"""Slurm: golden-file rendering, and real jobs on a real single-node cluster."""

import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import scene_text
from slurm_cluster import SlurmCluster, available

from mpiforce import read_result
from mpiforce.slurm import render_sbatch

GOLDEN = Path(__file__).parent.parent / "slurm" / "examples"
FIXED = dict(ntasks=2, time="02:00:00", workdir="/home/user/project", python="/opt/venv/bin/python",
             mpirun="/usr/bin/mpirun", version="0.1.0")


@pytest.mark.parametrize("name,scenes,kw", [
    ("single.sbatch", ["/home/user/project/scenes/hex-L20-F10.toml"], dict(job_name="hex-L20-F10")),
    ("array.sbatch", ["/home/user/project/scenes/a.toml", "/home/user/project/scenes/b c.toml"],
     dict(job_name="mpiforce-array", partition="long")),
])
def test_rendering_matches_golden_files(name, scenes, kw):
    text = render_sbatch(scenes, **FIXED, **kw)
    golden = GOLDEN / name
    if os.environ.get("MPIFORCE_UPDATE_GOLDEN"):
        golden.write_text(text)
    assert text == golden.read_text()


def test_rendered_script_is_valid_bash_and_asks_for_the_signal():
    text = render_sbatch(["/x/s.toml"], **FIXED)
    assert "#SBATCH --signal=B:USR1@120" in text and "#SBATCH --requeue" in text
    assert "scontrol requeue" in text and "--resume" in text
    proc = subprocess.run(["bash", "-n"], input=text, text=True, capture_output=True)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("kw,match", [(dict(time="2 hours"), "--time"), (dict(ntasks=0), "--ntasks")])
def test_bad_options_are_refused(kw, match):
    from mpiforce import SceneError
    with pytest.raises(SceneError, match=match):
        render_sbatch(["/x/s.toml"], **{**FIXED, **kw})


def test_cli_renders_with_this_environment(tmp_path, capsys):
    from mpiforce.cli import main
    scene = tmp_path / "s.toml"
    scene.write_text('[packing]\nkind = "hexagonal"\nlayers = 2\n[load]\noverload = 1.0\n')
    assert main(["slurm", str(scene), "--ntasks", "3", "--time", "00:05:00"]) == 0
    text = capsys.readouterr().out
    assert shlex.quote(sys.executable) in text and "--ntasks=3" in text and str(scene) in text
    assert main(["slurm", str(scene), str(scene), "-o", "x.h5"]) == 2


# ---------------------------------------------------------------- real cluster


def scene_for(sweeps, out):
    return scene_text("slurm-test", packing={"kind": "rectangular", "layers": 6, "mu": 0.5}, load={"overload": 3.0},
                      sampler=dict(chains=4, sweeps=sweeps, burn_in=100, seed=31, baseline="sampled",
                                   checkpoint_every=1500, trace_draws=64), output={"path": str(out)})


def compared(path):
    r = read_result(path)
    return {"G": r.G, "G_err": r.G_err, "loaded rhat_W": r.loaded.rhat_W, "loaded trace": r.loaded.chains.trace}, r


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    reason = available()
    if reason:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the Slurm tests: {reason}")
        pytest.skip(reason)
    c = SlurmCluster(tmp_path_factory.mktemp("slurm")).start()
    yield c
    c.stop()


def mpirun_reference(scene, out):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = ["mpirun", "-n", "2", sys.executable, "-m", "mpi4py", "-m", "mpiforce", "run", str(scene), "-o", str(out)]
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=600)
    return compared(out)[0]


def submit(cluster, tmp_path, sweeps):
    scene = tmp_path / "scene.toml"
    out = tmp_path / "slurm.h5"
    scene.write_text(scene_for(sweeps, out))
    from mpiforce.cli import cmd_slurm
    import argparse
    import io
    buf = io.StringIO()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        cmd_slurm(argparse.Namespace(scenes=[str(scene)], ntasks=2, time="00:20:00", partition=None, output=None),
                  stream=buf)
    finally:
        os.chdir(cwd)
    script = tmp_path / "job.sh"
    script.write_text(buf.getvalue())
    job = cluster.run("sbatch", "--parsable", str(script)).stdout.strip().split(";")[0]
    return scene, out, job


def test_slurm_job_gives_the_mpirun_result(cluster, tmp_path):
    scene, out, job = submit(cluster, tmp_path, sweeps=3000)
    f = cluster.wait_for(job, ("COMPLETED", "FAILED", "CANCELLED", "TIMEOUT"))
    log = "".join(p.read_text() for p in tmp_path.glob("mpiforce-*.log"))
    assert f["JobState"] == "COMPLETED", log
    want = mpirun_reference(scene, tmp_path / "ref.h5")
    got, r = compared(out)
    assert r.stop_reason == "sweeps" and r.ranks == 2
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


def test_slurm_signal_checkpoints_requeues_and_finishes_identically(cluster, tmp_path):
    scene, out, job = submit(cluster, tmp_path, sweeps=80000)
    cluster.wait_for(job, ("RUNNING",))
    ckpt = out.with_name(out.name + ".ckpt")
    deadline = time.monotonic() + 120
    while not list(ckpt.glob("0-*.npz")):
        assert time.monotonic() < deadline, "no checkpoint appeared"
        time.sleep(0.1)
    cluster.run("scancel", "--signal=USR1", "--batch", job)
    f = cluster.wait_for(job, ("COMPLETED", "FAILED", "CANCELLED", "TIMEOUT"), timeout=600)
    log = "".join(p.read_text() for p in tmp_path.glob("mpiforce-*.log"))
    assert f["JobState"] == "COMPLETED", log
    assert int(f["Restarts"]) >= 1, log
    assert "requeueing" in log and "restart 1" in log
    want = mpirun_reference(scene, tmp_path / "ref.h5")
    got, r = compared(out)
    assert r.stop_reason == "sweeps"
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
