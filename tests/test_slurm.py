"""Slurm: golden-file rendering, and real jobs on a real single-node cluster."""

import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import scene_text
from helpers import mpi_env, mpirun
from slurm_cluster import SlurmCluster, available

from mpiforce import read_result
from mpiforce.slurm import render_sbatch

GOLDEN = Path(__file__).parent.parent / "slurm" / "examples"
FIXED = dict(ntasks=2, time="02:00:00", workdir="/home/user/project", python="/opt/venv/bin/python",
             version="0.1.0")


@pytest.mark.parametrize("name,scenes,kw", [
    ("single.sbatch", ["/home/user/project/scenes/hex-L20-F10.toml"], dict(job_name="hex-L20-F10")),
    ("array.sbatch", ["/home/user/project/scenes/a.toml", "/home/user/project/scenes/b c.toml"],
     dict(job_name="mpiforce-array", partition="long")),
    ("srun.sbatch", ["/home/user/project/scenes/hex-L20-F10.toml"],
     dict(job_name="hex-L20-F10", launcher="srun", account="proj42", mem="8G", nodes=2, partition="long",
          preamble=["module purge", "module load openmpi/4.1 hdf5-mpi"])),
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


@pytest.mark.parametrize("kw,match", [
    (dict(time="2 hours"), "--time must look like"), (dict(time="00:61:00"), "--time must look like"),
    (dict(ntasks=0), "--ntasks"), (dict(launcher="aprun"), "--launcher"), (dict(mem="4 GB"), "--mem"),
    (dict(nodes=0), "--nodes"), (dict(nodes="two"), "--nodes"), (dict(account="a b"), "--account"),
    (dict(partition="x\ny"), "--partition"), (dict(preamble=["module load a\nrm -rf /"]), "--preamble"),
    (dict(preamble=[""]), "--preamble"),
])
def test_bad_options_are_refused(kw, match):
    from mpiforce import SceneError
    with pytest.raises(SceneError, match=match):
        render_sbatch(["/x/s.toml"], **{**FIXED, **kw})


@pytest.mark.parametrize("time,ok", [("00:01:00", False), ("00:04:59", False), ("00:05:00", True),
                                     ("1-00:00:00", True)])
def test_a_wall_time_inside_the_signal_margin_is_refused(time, ok):
    """--time must leave MIN_RUN_SECONDS of sampling before the checkpoint signal (120 s before the end)."""
    from mpiforce import SceneError
    from mpiforce.slurm import MIN_RUN_SECONDS
    assert MIN_RUN_SECONDS + 120 == 300
    if ok:
        assert f"#SBATCH --time={time}" in render_sbatch(["/x/s.toml"], **{**FIXED, "time": time})
    else:
        with pytest.raises(SceneError, match=r"too short.*give --time 00:05:00 or more"):
            render_sbatch(["/x/s.toml"], **{**FIXED, "time": time})
    with pytest.raises(SceneError, match="give --time 00:12:00"):
        render_sbatch(["/x/s.toml"], **{**FIXED, "time": "00:10:00", "signal_seconds": 540})


def test_the_launcher_comes_from_the_jobs_path_and_open_mpi_is_quiet():
    for launcher, line in (("mpirun", 'mpirun -n "${SLURM_NTASKS:-2}" /opt/venv/bin/python -m mpi4py'),
                           ("srun", "srun /opt/venv/bin/python -m mpi4py")):
        text = render_sbatch(["/x/s.toml"], **FIXED, launcher=launcher)
        assert line in text and f"command -v {launcher}" in text
        assert "/usr/bin/mpirun" not in text and "export OMPI_MCA_orte_execute_quiet=1" in text
    text = render_sbatch(["/x/s.toml"], **FIXED, preamble=["module load openmpi"])
    # The preamble runs before the launcher is looked up, so a module can provide it.
    assert text.index("module load openmpi ||") < text.index("command -v mpirun")


def _run_script_by_hand(text, tmp_path, env):
    script = tmp_path / "job.sh"
    script.write_text(text)
    return subprocess.run([shutil.which("bash"), str(script)], capture_output=True, text=True, env=env, timeout=60)


@pytest.mark.e2e
def test_a_failing_preamble_line_or_a_missing_launcher_ends_the_job_with_a_log_line(tmp_path):
    text = render_sbatch(["/x/s.toml"], **{**FIXED, "workdir": str(tmp_path)}, preamble=["true", "false"])
    proc = _run_script_by_hand(text, tmp_path, dict(os.environ))
    assert proc.returncode == 2
    assert "mpiforce: error: this preamble line failed: false\n" in proc.stderr
    text = render_sbatch(["/x/s.toml"], **{**FIXED, "workdir": str(tmp_path)}, launcher="srun")
    proc = _run_script_by_hand(text, tmp_path, dict(os.environ, PATH=str(tmp_path / "empty")))
    assert proc.returncode == 2
    assert "mpiforce: error: srun is not on PATH" in proc.stderr


def test_cli_renders_with_this_environment(tmp_path, capsys):
    from mpiforce.cli import main
    scene = tmp_path / "s.toml"
    scene.write_text('[packing]\nkind = "hexagonal"\nlayers = 2\n[load]\noverload = 1.0\n')
    assert main(["slurm", str(scene), "--ntasks", "3", "--time", "00:05:00"]) == 0
    text = capsys.readouterr().out
    assert shlex.quote(sys.executable) in text and "--ntasks=3" in text and str(scene) in text
    assert "/usr/bin/mpirun" not in text and 'mpirun -n "${SLURM_NTASKS:-3}"' in text
    assert main(["slurm", str(scene), str(scene), "-o", "x.h5"]) == 2
    assert main(["slurm", str(scene), "--launcher", "srun", "--account", "p1", "--mem", "2G", "--nodes", "1",
                 "--preamble", "module load openmpi", "--preamble", "export X=1"]) == 0
    text = capsys.readouterr().out
    for line in ("#SBATCH --account=p1", "#SBATCH --mem=2G", "#SBATCH --nodes=1", "srun " + shlex.quote(sys.executable),
                 "module load openmpi ||", "export X=1 ||"):
        assert line in text, line
    capsys.readouterr()
    assert main(["slurm", str(scene), "--time", "00:01:00"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "too short" in err and "Traceback" not in err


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
    cmd = mpirun(2, "-m", "mpiforce", "run", scene, "-o", out)
    subprocess.run(cmd, env=mpi_env(), check=True, capture_output=True, timeout=600)
    return compared(out)[0]


def submit(cluster, tmp_path, sweeps, launcher="mpirun", sbatch_options=()):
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
        # srun needs the cluster's MPI plugin for Open MPI (this one's MpiDefault is none): set by the preamble.
        preamble = ["export SLURM_MPI_TYPE=pmix"] if launcher == "srun" else []
        cmd_slurm(argparse.Namespace(scenes=[str(scene)], ntasks=2, time="00:20:00", partition=None, account=None,
                                     mem=None, nodes=None, preamble=preamble, launcher=launcher, output=None),
                  stream=buf)
    finally:
        os.chdir(cwd)
    script = tmp_path / "job.sh"
    script.write_text(buf.getvalue())
    job = cluster.run("sbatch", "--parsable", *sbatch_options, str(script)).stdout.strip().split(";")[0]
    return scene, out, job


@pytest.mark.slurm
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


def signal_after_first_checkpoint(cluster, job, out):
    cluster.wait_for(job, ("RUNNING",))
    ckpt = out.with_name(out.name + ".ckpt")
    deadline = time.monotonic() + 120
    while not list(ckpt.glob("0-*.npz")):
        assert time.monotonic() < deadline, "no checkpoint appeared"
        time.sleep(0.1)
    cluster.run("scancel", "--signal=USR1", "--batch", job)


@pytest.mark.slurm
@pytest.mark.parametrize("launcher", ["mpirun", "srun"])
def test_slurm_signal_checkpoints_requeues_and_finishes_identically(cluster, tmp_path, launcher):
    scene, out, job = submit(cluster, tmp_path, sweeps=80000, launcher=launcher)
    signal_after_first_checkpoint(cluster, job, out)
    f = cluster.wait_for(job, ("COMPLETED", "FAILED", "CANCELLED", "TIMEOUT"), timeout=600)
    log = "".join(p.read_text() for p in tmp_path.glob("mpiforce-*.log"))
    assert f["JobState"] == "COMPLETED", log
    assert int(f["Restarts"]) >= 1, log
    assert "requeueing" in log and "restart 1" in log
    # Open MPI's notice of a non-zero exit status ("Primary job terminated normally, but ...") is quieted.
    assert "Primary job" not in log and "-----" not in log, log
    want = mpirun_reference(scene, tmp_path / "ref.h5")
    got, r = compared(out)
    assert r.stop_reason == "sweeps"
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


@pytest.mark.slurm
def test_a_failed_requeue_fails_the_job_with_a_log_line(cluster, tmp_path):
    """Submitted with --no-requeue, the script's `scontrol requeue` fails: the job must not end COMPLETED."""
    scene, out, job = submit(cluster, tmp_path, sweeps=80000, sbatch_options=["--no-requeue"])
    signal_after_first_checkpoint(cluster, job, out)
    f = cluster.wait_for(job, ("COMPLETED", "FAILED", "CANCELLED", "TIMEOUT"), timeout=300, release=False)
    log = "".join(p.read_text() for p in tmp_path.glob("mpiforce-*.log"))
    assert f["JobState"] == "FAILED" and f["ExitCode"] == "3:0", (f, log)
    assert f"mpiforce: error: 'scontrol requeue {job}' failed" in log, log
    assert read_result(out).stop_reason == "signal"  # the partial output, and its checkpoint, are kept
    assert list(out.with_name(out.name + ".ckpt").glob("0-*.npz"))


@pytest.mark.e2e
def test_a_script_run_by_hand_exits_3_when_it_cannot_requeue(tmp_path):
    """Outside Slurm (no SLURM_JOB_ID) a checkpointed run cannot be requeued: exit 3 and a line, not exit 0."""
    out = tmp_path / "hand.h5"
    scene = tmp_path / "scene.toml"
    scene.write_text(scene_for(80000, out))
    text = render_sbatch([str(scene)], ntasks=1, workdir=str(tmp_path), python=sys.executable,
                         run_as_root=(os.geteuid() == 0))
    (tmp_path / "job.sh").write_text(text)
    env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}
    proc = subprocess.Popen(["bash", str(tmp_path / "job.sh")], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(out.with_name(out.name + ".ckpt").glob("0-*.npz")):
            assert time.monotonic() < deadline and proc.poll() is None, "no checkpoint appeared"
            time.sleep(0.1)
        proc.send_signal(signal.SIGUSR1)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3, err
    assert "cannot be requeued; the scene is not finished" in err, err
    assert "Primary job" not in err, err
