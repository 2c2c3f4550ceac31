"""Shared set-up of the tests that start processes or need a finished run.

``from helpers import ...`` (``tests/`` is on the path, as for ``conftest``):

- :func:`needs_mpirun`, :func:`mpi_env`, :func:`mpirun`: a local ``mpirun`` job of this Python,
  allowed as root and oversubscribed (the tests run ``-n 2`` and ``-n 3`` on any machine);
- :func:`mpiforce_cmd`: the command line in a subprocess (``python -m mpiforce ...``);
- :func:`mount_tmpfs`: a small file system, to fill up (the ``tmpfs`` fixture of ``conftest`` unmounts it);
- :func:`finished_run`: a run file of a small scene, run in-process on ``COMM_SELF``.

Every subprocess inherits the environment, so ``PYTHONPATH`` picks the checkout under test.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest



def needs_mpirun(test):
    """Mark ``test`` ``mpirun`` (so: slow, see ``conftest``), skipped without Open MPI's ``mpirun``."""
    test = pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs Open MPI's mpirun")(test)
    return pytest.mark.mpirun(test)


def mpi_env(**extra: str) -> dict:
    """The environment of an ``mpirun`` job: root allowed (in containers), oversubscription allowed."""
    env = dict(os.environ)
    if os.geteuid() == 0:
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    env.update(extra)
    return env


def mpirun(n: int, *argv: str) -> list[str]:
    """``mpirun -n n python -m mpi4py *argv``: e.g. ``mpirun(2, "-m", "mpiforce", "run", scene)``."""
    return ["mpirun", "-n", str(n), "--oversubscribe", sys.executable, "-m", "mpi4py", *map(str, argv)]


def mpiforce_cmd(*argv) -> list[str]:
    """``python -m mpiforce *argv``: the command line in a process of its own."""
    return [sys.executable, "-m", "mpiforce", *map(str, argv)]


def mount_tmpfs(mnt: Path, options: str) -> Path:
    """Mount a fresh tmpfs with ``options`` (e.g. ``"size=700k"``, ``"ro,size=64k"``) on ``mnt``.

    Skips the test unless it runs as root with ``mount`` and the mount succeeds. Unmount with
    :func:`unmount` (the ``tmpfs`` fixture does).
    """
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    mnt.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    return mnt


def unmount(mnt: Path) -> None:
    """Lazy unmount: a file still open (a killed job's) does not keep the mount."""
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def finished_run(directory: Path, scene: str, out: str = "run.h5", quiet: bool = True) -> Path:
    """Run the scene text ``scene`` on ``COMM_SELF`` into ``directory / out``: the run file's path.

    The scene is written beside it (``run.h5`` from ``run.toml``); ``quiet``: no progress on stderr.
    """
    from mpi4py import MPI

    from mpiforce import load_scene, run_scene
    path = (directory / out).with_suffix(".toml")
    path.write_text(scene)
    stream = open(os.devnull, "w") if quiet else None
    try:
        run_scene(load_scene(path), MPI.COMM_SELF, out_path=directory / out, stream=stream)
    finally:
        if stream is not None:
            stream.close()
    return directory / out


class StopAfter:
    """A should_stop that turns true after ``n`` polls: a signal at a known moment."""

    def __init__(self, n):
        self.n = n

    def __call__(self):
        self.n -= 1
        return self.n < 0


def mean_W(P, seed, sweeps=6000, chains=4, **options):
    """Pooled mean and batch-means standard error of every non-constant W, from ``chains`` chains of the
    coordinate sampler with sampler ``options``: shapes (n_obs,), (n_obs,).

    Batch means over 16 batches per chain give the standard error without assuming independent draws.
    """
    import numpy as np

    from mpiforce.analysis.diagnostics import varies
    from mpiforce.chains import ChainRunner, ChainSettings
    rows = np.arange(P.width, P.layers * P.width)
    rows = rows[varies(P, rows)]
    settings = ChainSettings("coordinate-hit-and-run", sweeps, sweeps // 10, seed, trace_draws=2048, **options)
    runner = ChainRunner(P, settings, 0, rows)
    runner.warm_up()
    traces = []
    for k in range(chains):
        chain = runner.new_chain(k)
        runner.advance(chain)
        traces.append(chain.trace.used().copy())
    x = np.concatenate(traces)
    batches = np.array([b.mean(axis=0) for t in traces for b in np.array_split(t, 16)])
    return x.mean(axis=0), batches.std(axis=0, ddof=1) / np.sqrt(len(batches))
