"""mpiforce: uniform sampling of force network ensembles of granular packings.

Layers, each importing only those above it in this list:

- ``mpiforce.model``: packing -> sparse H-polytope (numpy, scipy.sparse);
- ``mpiforce.kernels``: numba Markov moves, no I/O;
- ``mpiforce.chains``: seeded chains, accumulators, MPI gathering;
- ``mpiforce.analysis``: estimates, diagnostics, response, figures;
- ``mpiforce.store``: the HDF5 output file;
- ``mpiforce.job`` and ``mpiforce.cli``: one scene end to end.

The science: S. Ostojic and D. Panja, "Elasticity from the force network
ensemble in granular media", Phys. Rev. Lett. 97, 208001 (2006).
"""

__version__ = "0.1.0"

from .errors import SceneError
from .model import ForcePolytope, hexagonal_packing, rectangular_packing

__all__ = ["ForcePolytope", "SceneError", "__version__", "hexagonal_packing",
           "load_scene", "rectangular_packing", "run_scene"]


def load_scene(path, overrides=()):
    """Read and validate a scene file; see :func:`mpiforce.scene.load_scene`."""
    from .scene import load_scene as _load
    return _load(path, overrides)


def run_scene(scene, comm, out_path=None, **options):
    """Run a scene on ``comm`` and write its file; see :func:`mpiforce.job.run_scene`."""
    from .job import run_scene as _run
    return _run(scene, comm, out_path=out_path, **options)
