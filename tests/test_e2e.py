"""End-to-end: real processes, under mpirun and alone (a few, by design)."""

import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

pytestmark = pytest.mark.e2e

SCENE = """
name = "e2e"
[packing]
kind = "rectangular"
layers = 4
mu = 0.5
[load]
overload = 3.0
[sampler]
chains = 3
sweeps = 300
burn_in = 30
seed = 99
baseline = "sampled"
"""


def mpi_env():
    env = dict(os.environ)
    if os.geteuid() == 0:
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    return env


def run_mpi(n, scene, out):
    cmd = ["mpirun", "-n", str(n), "--oversubscribe", sys.executable, "-m", "mpi4py", "-m", "mpiforce",
           "run", str(scene), "-o", str(out)]
    return subprocess.run(cmd, env=mpi_env(), capture_output=True, text=True, timeout=300)


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs Open MPI's mpirun")
def test_result_does_not_depend_on_the_number_of_ranks(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    results = {}
    for n in (1, 2, 3):
        out = tmp_path / f"n{n}.h5"
        proc = run_mpi(n, scene, out)
        assert proc.returncode == 0, proc.stderr
        with h5py.File(out) as f:
            assert f.attrs["ranks"] == n
            results[n] = {k: f[k][()] for k in ("/response/G", "/response/G_err", "/ensembles/loaded/rhat_W")}
    for n in (2, 3):
        for k, v in results[1].items():
            np.testing.assert_array_equal(results[n][k], v, err_msg=f"{k} differs between -n 1 and -n {n}")


def test_cli_process_bad_scene_is_one_line_exit_2(tmp_path):
    scene = tmp_path / "bad.toml"
    scene.write_text(SCENE.replace("mu = 0.5", "mu = 1.5"))
    proc = subprocess.run([sys.executable, "-m", "mpiforce", "run", str(scene)], capture_output=True, text=True,
                          env=mpi_env(), timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "packing.mu" in lines[0] and "Traceback" not in proc.stderr
