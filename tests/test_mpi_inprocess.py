"""Library calls on COMM_WORLD: run alone, and under ``mpirun -n 2 python -m pytest`` (see test_e2e).

Under plain pytest COMM_WORLD has one rank and these are ordinary tests;
under mpirun every rank runs them together, and the results must not depend
on how many ranks there are.
"""

import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import scene_text

from mpiforce import load_scene, read_result, run_scene

SCENE = scene_text(packing={"kind": "hexagonal", "layers": 4}, load={"overload": 5.0},
                   sampler=dict(chains=3, sweeps=400, burn_in=20, seed=77, baseline="sampled", trace_draws=32))


@pytest.fixture
def world():
    from mpi4py import MPI
    return MPI.COMM_WORLD


@pytest.fixture
def shared_dir(world):
    """One temporary directory, the same on every rank."""
    path = tempfile.mkdtemp(prefix="mpiforce-mpi-") if world.rank == 0 else None
    return Path(world.bcast(path, root=0))


@pytest.mark.parametrize("writer", ["auto", "gather"])
def test_world_run_equals_self_run(world, shared_dir, writer):
    from mpi4py import MPI
    scene_file = shared_dir / "s.toml"
    if world.rank == 0:
        scene_file.write_text(SCENE)
    world.barrier()
    scene = load_scene(scene_file, [f"output.writer={writer}"])
    out_world = shared_dir / f"world-{writer}.h5"
    res = run_scene(scene, world, out_path=out_world, force=True)
    assert res.status == "complete"
    if world.rank == 0:
        out_self = shared_dir / f"self-{writer}.h5"
        run_scene(scene, MPI.COMM_SELF, out_path=out_self, force=True)
        a, b = read_result(out_world), read_result(out_self)
        assert a.ranks == world.size
        np.testing.assert_array_equal(a.G, b.G)
        np.testing.assert_array_equal(a.G_err, b.G_err)
        np.testing.assert_array_equal(a.loaded.chains.trace, b.loaded.chains.trace)
        np.testing.assert_array_equal(a.reference.chains.final_t, b.reference.chains.final_t)
    world.barrier()


def test_errors_are_raised_on_every_rank_together(world, shared_dir):
    """An existing output is refused on all ranks (rank 0 decides; nobody hangs)."""
    from mpiforce import SceneError
    scene_file = shared_dir / "e.toml"
    out = shared_dir / "exists.h5"
    if world.rank == 0:
        scene_file.write_text(SCENE)
        out.write_bytes(b"keep")
    world.barrier()
    with pytest.raises(SceneError, match="--force"):
        run_scene(load_scene(scene_file), world, out_path=out)
    world.barrier()
    assert out.read_bytes() == b"keep"
