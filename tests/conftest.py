"""Shared fixtures: the communicator, scene files written from sections, points inside a polytope, tmpfs mounts.

Shared functions that are not fixtures (mpirun, the command line in a subprocess, a finished small run) are
in ``helpers.py``.
"""

import numpy as np
import pytest
from helpers import mount_tmpfs, unmount

from mpiforce.scene import toml_text


# Tests that start real processes are in the slow lane whatever their own time: ``pytest -m "not slow"``
# (CONTRIBUTING.md) leaves out these kinds and every test marked ``slow`` (the markers: pyproject.toml).
SLOW_KINDS = ("e2e", "mpirun", "slurm", "wheel")


def pytest_collection_modifyitems(items):
    for item in items:
        if any(item.get_closest_marker(kind) for kind in SLOW_KINDS):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True)
def close_figures():
    """The figures a test draws (``report_figures``, the studies' plots) are its own: closed after it, so that
    they do not pile up in the process (matplotlib warns beyond 20 open figures)."""
    yield
    import sys
    if "matplotlib.pyplot" in sys.modules:  # only where a test drew: importing pyplot costs
        sys.modules["matplotlib.pyplot"].close("all")


@pytest.fixture(scope="session")
def comm():
    """A communicator for in-process runs: COMM_SELF, so the same tests work under mpirun."""
    from mpi4py import MPI
    return MPI.COMM_SELF


def scene_text(name=None, **sections) -> str:
    """TOML of a scene: ``scene_text(packing={...}, load={...}, sampler={...}, output={...})``."""
    return toml_text({"": {"name": name}, **sections})


@pytest.fixture
def write_scene(tmp_path):
    """``write_scene(file="s.toml", name=None, packing=..., load=..., sampler=..., output=...) -> Path``.

    Sections default to a small hexagonal scene (L = 4, F = 5); the given
    ones replace them key by key.
    """
    def write(file="s.toml", name=None, **sections):
        base = {"packing": {"kind": "hexagonal", "layers": 4}, "load": {"overload": 5.0}}
        for section, items in sections.items():
            base[section] = {**base.get(section, {}), **items}
        path = tmp_path / file
        path.write_text(scene_text(name, **base))
        return path
    return write


@pytest.fixture
def tmpfs(tmp_path):
    """``tmpfs(options) -> dir``: a fresh tmpfs mounted with ``options``; skips unless root; unmounted at the end."""
    mounts = []

    def mount(options):
        mnt = mount_tmpfs(tmp_path / f"tmpfs{len(mounts)}", options)
        mounts.append(mnt)
        return mnt
    yield mount
    for mnt in mounts:
        unmount(mnt)


def interior_points(polytope, n, seed=0, sweeps=20):
    """``n`` points of the polytope from short coordinate hit-and-run chains."""
    from mpiforce.chains import make_sampler
    sampler = make_sampler("coordinate-hit-and-run", polytope)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        state = sampler.init(polytope.t0, rng)
        sampler.step(state, sweeps)
        out.append(state.t.copy())
    return np.array(out)
