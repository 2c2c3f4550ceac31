"""End-to-end: real processes, under mpirun and alone (a few, by design)."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import scene_text
from helpers import mpi_env, mpiforce_cmd, mpirun, needs_mpirun

from mpiforce import read_result

pytestmark = pytest.mark.e2e

PACKING = {"kind": "rectangular", "layers": 4, "mu": 0.5}
SAMPLER = dict(chains=3, sweeps=300, burn_in=30, seed=99, baseline="sampled")
SCENE = scene_text("e2e", packing=PACKING, load={"overload": 3.0}, sampler=SAMPLER)


def mpi_cmd(n, scene, out, *extra):
    return mpirun(n, "-m", "mpiforce", "run", scene, "-o", out, *extra)


def run_mpi(n, scene, out, *extra):
    return subprocess.run(mpi_cmd(n, scene, out, *extra), env=mpi_env(), capture_output=True, text=True,
                          timeout=300)

LONG_SCENE = scene_text("e2e", packing={**PACKING, "layers": 6}, load={"overload": 3.0},
                        sampler={**SAMPLER, "chains": 4, "sweeps": 80000, "checkpoint_every": 1500,
                                 "trace_draws": 64})


def read(path):
    """The arrays a resumed or re-ranked run must reproduce bit for bit, and the result."""
    r = read_result(path)
    arrays = {"G": r.G, "G_err": r.G_err, "loaded rhat_W": r.loaded.rhat_W, "reference ess_W": r.reference.ess_W,
              "loaded trace": r.loaded.chains.trace}
    if r.reference.chains is not None:  # a sampled baseline
        arrays["reference final_t"] = r.reference.chains.final_t
    return arrays, r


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
    proc = subprocess.run(mpiforce_cmd("run", scene), capture_output=True, text=True,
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
            if key not in ("writer", "wall_seconds", "content_sha256"):  # the digest covers those two
                def strip(v):
                    return str(v).replace('writer = "mpio"', "").replace('writer = "gather"', "")
                assert strip(a.attrs[key]) == strip(b.attrs[key]), key
    from mpiforce.store.result import verify_digest
    assert "content_sha256" in h5py.File(files["mpio"]).attrs
    assert verify_digest(files["mpio"]) is None and verify_digest(files["gather"]) is None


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
    for k, delay in enumerate(rng.uniform(0.0, 2.5, size=3)):
        extra = ["--resume"] if k else []
        job = subprocess.Popen(mpi_cmd(ranks[k], scene, out, *extra), env=mpi_env(), start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if k == 0:  # the first kill lands after a checkpoint exists, however loaded the machine: there is one
            wait_for_first_checkpoint(out, job)  # to resume from; the later ones at any moment of their run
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
@pytest.mark.parametrize("signum", [signal.SIGUSR1, signal.SIGUSR2])
def test_sigusr_checkpoints_exits_3_and_resume_finishes_identically(tmp_path, signum):
    scene = tmp_path / "s.toml"
    scene.write_text(LONG_SCENE)
    ref = tmp_path / "ref.h5"
    assert run_mpi(1, scene, ref).returncode == 0
    want, _ = read(ref)
    out = tmp_path / "out.h5"
    job = subprocess.Popen(mpi_cmd(2, scene, out), env=mpi_env(), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    wait_for_first_checkpoint(out, job)
    job.send_signal(signum)  # mpirun forwards SIGUSR1 and SIGUSR2 to every rank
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
    cmd = mpirun(2, "-m", "pytest", "-q", "-p", "no:cacheprovider", os.path.join(here, "test_mpi_inprocess.py"))
    proc = subprocess.run(cmd, env=mpi_env(), capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.stdout.count("3 passed") == 2, proc.stdout[-3000:]


# --- Signals stop the whole job; user errors are one line; a full disk at the end loses nothing. ---

MID_SCENE = scene_text("e2e", packing={**PACKING, "layers": 6}, load={"overload": 3.0},
                       sampler={**SAMPLER, "chains": 4, "sweeps": 24000, "checkpoint_every": 1000, "trace_draws": 64})


@pytest.fixture(scope="module")
def long_run(tmp_path_factory):
    """A scene that runs some seconds (MID_SCENE), and its uninterrupted result (one process)."""
    root = tmp_path_factory.mktemp("long")
    scene = root / "s.toml"
    scene.write_text(MID_SCENE)
    ref = root / "ref.h5"
    proc = subprocess.run(mpiforce_cmd("run", scene, "-o", ref), env=mpi_env(),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return scene, read(ref)[0]


def single_cmd(scene, out, *extra):
    return mpiforce_cmd("run", scene, "-o", out, *extra)


def assert_resumes_identically(cmd, want):
    """Run ``cmd`` (a ``--resume``); its output has the arrays of ``want``, bit for bit."""
    proc = subprocess.run(cmd, env=mpi_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    got, _ = read(Path(cmd[cmd.index("-o") + 1]))
    assert sorted(got) == sorted(want)
    assert_same(got, want)


def test_cli_imports_nothing_heavy_before_its_signal_handler():
    code = ("import sys, mpiforce.cli; "
            "print(sorted(m for m in ('numpy', 'scipy', 'h5py', 'mpi4py') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == "[]", proc.stdout + proc.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])  # SIGHUP: a closed terminal
def test_ctrl_c_or_sigterm_alone_checkpoints_and_exits_3(tmp_path, long_run, sig):
    scene, want = long_run
    out = tmp_path / "o.h5"
    job = subprocess.Popen(single_cmd(scene, out), env=mpi_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    wait_for_first_checkpoint(out, job)
    job.send_signal(sig)
    _, err = job.communicate(timeout=120)
    assert job.returncode == 3, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert read_result(out).stop_reason == "signal"
    assert_resumes_identically(single_cmd(scene, out, "--resume"), want)


def test_sigterm_during_start_up_checkpoints_and_exits_3(tmp_path, long_run):
    """The signal lands while the scene is being built (the lock is taken first): nothing is lost."""
    scene, want = long_run
    out = tmp_path / "o.h5"
    lock = tmp_path / "o.h5.lock"
    job = subprocess.Popen(single_cmd(scene, out), env=mpi_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    deadline = time.monotonic() + 60
    while not (lock.exists() and lock.read_text()):
        assert job.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    job.send_signal(signal.SIGTERM)
    _, err = job.communicate(timeout=120)
    assert job.returncode == 3, err
    assert read_result(out).stop_reason == "signal"
    assert_resumes_identically(single_cmd(scene, out, "--resume"), want)


def rank_pids(job):
    """The rank processes of a local mpirun job."""
    proc = subprocess.run(["pgrep", "-P", str(job.pid)], capture_output=True, text=True)
    return [int(p) for p in proc.stdout.split()]


@needs_mpirun
def test_sigterm_to_one_rank_stops_every_rank_at_its_next_block(tmp_path, long_run):
    scene, want = long_run
    out = tmp_path / "o.h5"
    job = subprocess.Popen(mpi_cmd(2, scene, out), env=mpi_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, start_new_session=True)
    try:
        wait_for_first_checkpoint(out, job)
        pids = rank_pids(job)
        assert len(pids) == 2, pids
        os.kill(pids[-1], signal.SIGTERM)
        _, err = job.communicate(timeout=120)
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGKILL)
    assert job.returncode == 3, err
    partial = read_result(out)
    assert partial.stop_reason == "signal"
    total = 30 + 24000
    for ens in (partial.loaded, partial.reference):
        done = ens.chains.sweeps_done
        # Neither rank ran its whole share (chains 0-1 on rank 0, 2-3 on rank 1) after the signal.
        assert done[:2].min() < total and done[2:].min() < total, done
    assert_resumes_identically(mpi_cmd(2, scene, out, "--resume"), want)


@needs_mpirun
def test_sigterm_to_mpirun_itself_leaves_a_resumable_checkpoint(tmp_path, long_run):
    """mpirun turns SIGTERM into its own kill (SIGTERM to the ranks, SIGKILL a second later) and exits 1,
    whatever the ranks return: the ranks checkpoint on the SIGTERM, and resume gives the identical result."""
    scene, want = long_run
    out = tmp_path / "o.h5"
    job = subprocess.Popen(mpi_cmd(2, scene, out), env=mpi_env(), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_for_first_checkpoint(out, job)
        job.send_signal(signal.SIGTERM)
        job.wait(timeout=120)
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGKILL)
    assert job.returncode != 0
    assert_resumes_identically(mpi_cmd(2, scene, out, "--resume"), want)


def mpiforce_lines(stderr):
    return [line for line in stderr.splitlines() if line.startswith("mpiforce:")]


def error_lines(stderr):
    """The ``mpiforce: error`` lines (a run that fails after sampling has shown its progress lines before)."""
    return [line for line in mpiforce_lines(stderr) if line.startswith("mpiforce: error")]


@needs_mpirun
@pytest.mark.parametrize("quiet", [False, True])
def test_user_error_under_mpirun_is_one_line_without_mpi_abort(tmp_path, quiet):
    scene = tmp_path / "bad.toml"
    scene.write_text(scene_text("e2e", packing={**PACKING, "mu": 1.5}, load={"overload": 3.0}, sampler=SAMPLER))
    env = mpi_env()
    if quiet:
        env["OMPI_MCA_orte_execute_quiet"] = "1"
    bad_option = mpi_cmd(2, scene, tmp_path / "o.h5")[:-2] + ["--frobnicate"]
    for cmd, word in ((mpi_cmd(2, scene, tmp_path / "o.h5"), "packing.mu"), (bad_option, "frobnicate")):
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, proc.stderr
        assert "MPI_ABORT" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        lines = mpiforce_lines(proc.stderr)
        assert len(lines) == 1 and word in lines[0], proc.stderr
        if quiet:  # mpirun's own notice of a non-zero exit status is silenced too: exactly one line
            assert proc.stderr.strip().splitlines() == lines, proc.stderr


@needs_mpirun
def test_tampered_checkpoint_under_mpirun_is_one_line_naming_the_rank(tmp_path, long_run):
    scene, _ = long_run
    out = tmp_path / "o.h5"
    job = subprocess.Popen(mpi_cmd(2, scene, out), env=mpi_env(), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    ckpt = out.with_name(out.name + ".ckpt")
    deadline = time.monotonic() + 120
    while not (ckpt / "0-000000.npz").exists() or not (ckpt / "0-000002.npz").exists():
        assert job.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    job.send_signal(signal.SIGUSR1)
    job.wait(timeout=120)
    (ckpt / "0-000002.npz").write_bytes((ckpt / "0-000000.npz").read_bytes())  # rank 1's chain 2 := chain 0
    env = {**mpi_env(), "OMPI_MCA_orte_execute_quiet": "1"}
    proc = subprocess.run(mpi_cmd(2, scene, out, "--resume"), env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == mpiforce_lines(proc.stderr), proc.stderr
    line, = mpiforce_lines(proc.stderr)
    assert "on rank 1" in line and "0-000002.npz" in line and "chain 0" in line, line


DISK_SCENE = scene_text("disk", packing={"kind": "hexagonal", "layers": 8}, load={"overload": 5.0},
                        sampler={"chains": 4, "sweeps": 1200, "burn_in": 20, "seed": 3, "checkpoint_every": 300,
                                 "trace_draws": 512})
NO_SPACE_CHECK = ("import sys, mpiforce.store.files as f; f.check_space = lambda path, nbytes: None; "
                  "from mpiforce.cli import main, exit_process; exit_process(main(sys.argv[1:]))")


@needs_mpirun
def test_full_disk_when_the_mpio_writer_writes_the_output(tmp_path, tmpfs):
    """Checkpoints fit, the output does not: exit 2 in one line, no .partial, the checkpoint resumes identically.

    Sizes (4 chain files of 0.70 MB, an output of 2.8 MB) put the failure in the space check (4.6 MB), and,
    with that check switched off, inside HDF5's collective writes: on one rank (4.9 MB) or on all (5.2 MB).
    """
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")  # before the reference run
    if not h5py.get_config().mpi:
        pytest.skip("h5py without MPI: no mpio writer")
    from mpi4py import MPI

    from mpiforce import load_scene, run_scene
    from mpiforce.store import Checkpoint, checkpoint_dir
    scene = tmp_path / "disk.toml"
    scene.write_text(DISK_SCENE)
    ref = tmp_path / "ref.h5"
    run_scene(load_scene(scene), MPI.COMM_SELF, out_path=ref)  # the same on any number of ranks
    want = read(ref)[0]
    env = {**mpi_env(), "OMPI_MCA_orte_execute_quiet": "1"}
    kept = []
    for size, check in (("4600k", True), ("4900k", False), ("5200k", False)):
        mnt = tmpfs(f"size={size}")
        out = mnt / "o.h5"
        cmd = mpi_cmd(2, scene, out) if check else mpirun(2, "-c", NO_SPACE_CHECK, "run", scene, "-o", out)
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, (size, proc.stderr)
        assert proc.stderr.strip().splitlines() == mpiforce_lines(proc.stderr), (size, proc.stderr)
        line, = error_lines(proc.stderr)
        assert mpiforce_lines(proc.stderr)[-1] == line
        assert "o.h5" in line and "nothing was written" in line and "--resume" in line, line
        assert not out.exists() and not (mnt / "o.h5.partial").exists(), (size, sorted(mnt.iterdir()))
        big = tmp_path / f"big{size}" / "o.h5"
        shutil.copytree(mnt / "o.h5.ckpt", checkpoint_dir(big))
        kept.append(big)
    for big in kept[1:]:  # every chain's final checkpoint is there and valid ...
        ck = Checkpoint(checkpoint_dir(big), load_scene(scene).identity())
        ck.validate()
        assert all(ck.load(0, c) is not None for c in range(4))
    assert_resumes_identically(mpi_cmd(2, scene, kept[0], "--resume"), want)  # ... and resumes identically
