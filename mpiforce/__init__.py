"""mpiforce: uniform sampling of force network ensembles of granular packings.

Layers, each importing only those before it in this list:

- ``mpiforce.model``: packing and load -> sparse H-polytope (numpy, scipy.sparse);
- ``mpiforce.kernels``: numba Markov moves and the one sweep driver, no I/O;
- ``mpiforce.chains``: seeded chains and their accumulators (model, kernels);
- ``mpiforce.store``: the run file and the checkpoints (h5py; nothing about sampling);
- ``mpiforce.analysis``: estimates, diagnostics, convergence criteria, response, report
  (chains' results, store);
- ``mpiforce.scene``: the scene schema (model and chains names);
- ``mpiforce.run``: one scene end to end on a communicator (everything above);
- ``mpiforce.harness``: warm-up, timing and replicas for benchmarks and science scripts (everything above);
- ``mpiforce.slurm`` and ``mpiforce.cli``: the command line (its grammar ``mpiforce.cli_parser``, its process's
  signals and exit ``mpiforce.process``).

``mpiforce.errors``, ``mpiforce.version``, ``mpiforce.ensembles`` (the two ensembles' names) and
``mpiforce.agreement`` (how MPI ranks agree) sit under them all.

The science: S. Ostojic and D. Panja, "Elasticity from the force network
ensemble in granular media", Phys. Rev. Lett. 97, 208001 (2006).
"""

from .errors import ParameterError, SceneError
from .version import __version__

# The model's names are imported when first used, so that ``python -m mpiforce`` installs its signal
# handler (``mpiforce.cli``) before numpy and scipy are loaded.
_MODEL_NAMES = ("ForcePolytope", "HexagonalPacking", "Load", "RectangularPacking", "hexagonal_packing",
                "rectangular_packing")


def __getattr__(name):
    if name in _MODEL_NAMES:
        from . import model
        return getattr(model, name)
    raise AttributeError(f"module 'mpiforce' has no attribute {name!r}")

__all__ = ["ForcePolytope", "HexagonalPacking", "Load", "ParameterError", "RectangularPacking", "SceneError",
           "__version__", "hexagonal_packing", "load_scene", "read_result", "rectangular_packing", "run_scene"]


def load_scene(path, overrides=(), allow_reference=False):
    """Read, check and resolve a scene file; see :func:`mpiforce.run.load_scene`."""
    from .run import load_scene as _load
    return _load(path, overrides, allow_reference)


def run_scene(plan, comm, out_path=None, force=False, resume=False, stream=None, should_stop=None):
    """Run a scene on ``comm`` and write its file; the parameters are :func:`mpiforce.run.run_scene`'s."""
    from .run import run_scene as _run
    return _run(plan, comm, out_path=out_path, force=force, resume=resume, stream=stream, should_stop=should_stop)


def read_result(path):
    """Read a run file; see :func:`mpiforce.store.read_result`."""
    from .store import read_result as _read
    return _read(path)
