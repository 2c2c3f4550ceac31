import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))


@pytest.fixture(scope="session")
def comm():
    """A communicator for in-process runs: COMM_SELF, so the same tests work under mpirun."""
    from mpi4py import MPI
    return MPI.COMM_SELF


def interior_points(polytope, n, seed=0, sweeps=20):
    """``n`` points of the polytope from short coordinate hit-and-run chains."""
    from mpiforce.chains.samplers import make_sampler
    sampler = make_sampler("coordinate-hit-and-run", polytope)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        state = sampler.init(polytope.t0, rng)
        sampler.step(state, sweeps)
        out.append(state.t.copy())
    return np.array(out)
