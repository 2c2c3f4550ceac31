"""End-to-end: real processes, under mpirun and alone (a few, by design)."""

import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from conftest import scene_text

from mpiforce import read_result

pytestmark = pytest.mark.e2e

PACKING = {"kind": "rectangular", "layers": 4, "mu": 0.5}
SAMPLER = dict(chains=3, sweeps=300, burn_in=30, seed=99, baseline="sampled")
SCENE = scene_text("e2e", packing=PACKING, load={"overload": 3.0}, sampler=SAMPLER)


def mpi_env():
    env = dict(os.environ)
    if os.geteuid() == 0:
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    return env


def mpi_cmd(n, scene, out, *extra):
    return ["mpirun", "-n", str(n), "--oversubscribe", sys.executable, "-m", "mpi4py", "-m", "mpiforce",
            "run", str(scene), "-o", str(out), *extra]


def run_mpi(n, scene, out, *extra):
    return subprocess.run(mpi_cmd(n, scene, out, *extra), env=mpi_env(), capture_output=True, text=True,
                          timeout=300)


needs_mpirun = pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs Open MPI's mpirun")

LONG_SCENE = scene_text("e2e", packing={**PACKING, "layers": 6}, load={"overload": 3.0},
                        sampler={**SAMPLER, "chains": 4, "sweeps": 80000, "checkpoint_every": 1500,
                                 "trace_draws": 64})


def read(path):
    """The arrays a resumed or re-ranked run must reproduce bit for bit, and the result."""
    r = read_result(path)
    return {"G": r.G, "G_err": r.G_err, "loaded rhat_W": r.loaded.rhat_W, "reference ess_W": r.reference.ess_W,
            "loaded trace": r.loaded.chains.trace, "reference final_t": r.reference.chains.final_t}, r


def wait_for_first_checkpoint(out, job, timeout=60.0):
    """Block until sampling has written a chain checkpoint (so a signal now lands mid-run)."""
    ckpt = out.with_name(out.name + ".ckpt")
    deadline = time.monotonic() + timeout
    while not list(ckpt.glob("0-*.npz")):
        assert job.poll() is None and time.monotonic() < deadline, "run ended or stalled before its first checkpoint"
        time.sleep(0.05)


def assert_same(a, b):
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@needs_mpirun
def test_result_does_not_depend_on_the_number_of_ranks(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    results = {}
    for n in (1, 2, 3):
        out = tmp_path / f"n{n}.h5"
        proc = run_mpi(n, scene, out)
        assert proc.returncode == 0, proc.stderr
        r = read_result(out)
        assert r.ranks == n
        results[n] = {"G": r.G, "G_err": r.G_err, "loaded rhat_W": r.loaded.rhat_W}
    for n in (2, 3):
        for k, v in results[1].items():
            np.testing.assert_array_equal(results[n][k], v, err_msg=f"{k} differs between -n 1 and -n {n}")


def test_cli_process_bad_scene_is_one_line_exit_2(tmp_path):
    scene = tmp_path / "bad.toml"
    scene.write_text(scene_text("e2e", packing={**PACKING, "mu": 1.5}, load={"overload": 3.0}, sampler=SAMPLER))
    proc = subprocess.run([sys.executable, "-m", "mpiforce", "run", str(scene)], capture_output=True, text=True,
                          env=mpi_env(), timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "packing.mu" in lines[0] and "Traceback" not in proc.stderr


@needs_mpirun
def test_mpio_and_gather_writers_give_the_same_file(tmp_path):
    import h5py as h5
    if not h5.get_config().mpi:
        pytest.skip("h5py without MPI: only the gather writer exists")
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    files = {}
    for writer in ("mpio", "gather"):
        out = tmp_path / f"{writer}.h5"
        proc = run_mpi(2, scene, out, "--set", f"output.writer={writer}")
        assert proc.returncode == 0, proc.stderr
        files[writer] = out
    with h5py.File(files["mpio"]) as a, h5py.File(files["gather"]) as b:
        assert a.attrs["writer"] == "mpio" and b.attrs["writer"] == "gather"
        names_a, names_b = [], []
        a.visit(names_a.append)
        b.visit(names_b.append)
        assert names_a == names_b
        for name in names_a:
            if isinstance(a[name], h5py.Dataset):
                np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
                for key in ("units", "description"):
                    assert a[name].attrs[key] == b[name].attrs[key], name
                assert [d.label for d in a[name].dims] == [d.label for d in b[name].dims], name
                if not a[name].is_scale:
                    assert [len(d) for d in a[name].dims] == [1] * a[name].ndim, name  # a scale on every axis
        for key in a.attrs:
            if key not in ("writer", "wall_seconds"):
                strip = (lambda v: str(v).replace('writer = "mpio"', "").replace('writer = "gather"', ""))
                assert strip(a.attrs[key]) == strip(b.attrs[key]), key


@needs_mpirun
def test_kill_9_at_random_moments_then_resume_on_other_rank_counts(tmp_path):
    """kill -9 the whole job at seeded random moments; resume (on 1, 3, 2 ranks); same result."""
    scene = tmp_path / "s.toml"
    scene.write_text(LONG_SCENE)
    ref = tmp_path / "ref.h5"
    proc = run_mpi(2, scene, ref)
    assert proc.returncode == 0, proc.stderr
    want, attrs = read(ref)
    out = tmp_path / "out.h5"
    rng = np.random.default_rng(2026)
    ranks = [2, 1, 3]
    for k, delay in enumerate(rng.uniform(1.5, 4.0, size=3)):
        extra = ["--resume"] if k else []
        job = subprocess.Popen(mpi_cmd(ranks[k], scene, out, *extra), env=mpi_env(), start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        os.killpg(job.pid, signal.SIGKILL)
        job.wait(timeout=60)
        assert not out.exists(), "the kill landed after the run had finished"
    assert len(list(out.with_name(out.name + ".ckpt").glob("*.npz"))) > 0
    proc = run_mpi(3, scene, out, "--resume")
    assert proc.returncode == 0, proc.stderr
    got, got_result = read(out)
    assert_same(got, want)
    assert got_result.steps == attrs.steps and got_result.stop_reason == "sweeps"


@needs_mpirun
def test_sigusr1_checkpoints_exits_3_and_resume_finishes_identically(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(LONG_SCENE)
    ref = tmp_path / "ref.h5"
    assert run_mpi(1, scene, ref).returncode == 0
    want, _ = read(ref)
    out = tmp_path / "out.h5"
    job = subprocess.Popen(mpi_cmd(2, scene, out), env=mpi_env(), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    wait_for_first_checkpoint(out, job)
    job.send_signal(signal.SIGUSR1)  # mpirun forwards SIGUSR1 to every rank
    _, err = job.communicate(timeout=120)
    assert job.returncode == 3, err
    assert read_result(out).stop_reason == "signal"
    proc = run_mpi(2, scene, out, "--resume")
    assert proc.returncode == 0, proc.stderr
    got, _ = read(out)
    assert_same(got, want)


@needs_mpirun
def test_kill_9_of_one_rank_ends_the_job(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(LONG_SCENE)
    out = tmp_path / "out.h5"
    job = subprocess.Popen(mpi_cmd(2, scene, out), env=mpi_env(), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)
    time.sleep(2.5)
    ranks = subprocess.run(["pgrep", "-f", "-P", str(job.pid), "mpiforce"], capture_output=True, text=True)
    pids = [int(p) for p in ranks.stdout.split()]
    assert pids, "no rank processes found"
    os.kill(pids[-1], signal.SIGKILL)
    try:
        job.wait(timeout=60)
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGKILL)
    assert job.returncode != 0
    # The last checkpoint is valid: resume finishes the run.
    proc = run_mpi(2, scene, out, "--resume")
    assert proc.returncode == 0, proc.stderr


@needs_mpirun
def test_library_tests_pass_under_mpirun_pytest(tmp_path):
    here = os.path.dirname(__file__)
    cmd = ["mpirun", "-n", "2", sys.executable, "-m", "mpi4py", "-m", "pytest", "-q", "-p", "no:cacheprovider",
           os.path.join(here, "test_mpi_inprocess.py")]
    proc = subprocess.run(cmd, env=mpi_env(), capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.stdout.count("3 passed") == 2, proc.stdout[-3000:]
