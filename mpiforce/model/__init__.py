"""Model layer: a packing under a load, as a sparse H-polytope.

Dependency rule: numpy, scipy.sparse (and scipy.optimize for the walled box's
and a network's interior point, scipy.linalg and scipy.sparse.linalg for a network's null space and the
rectangular wheels' stencil) and
``mpiforce.errors`` only.  A network's arrays are read by ``mpiforce.store``
and checked here (:class:`~mpiforce.model.Network`).  Nothing
here knows about sampling, MPI, files, scene keys or the command line.  Each
packing validates its own parameters and names them as it spells them
(:class:`~mpiforce.errors.ParameterError`); it also answers the physics
questions asked of it: is the ensemble a single point, and what is the
exact baseline.
"""

# Bumped whenever a packing's parametrisation or constraints change, so that
# a checkpoint of the old model is refused.
MODEL_VERSION = 1

from .hexagonal import HexagonalPacking, hexagonal_packing  # noqa: E402
from .lattice import grain_positions  # noqa: E402
from .load import Load  # noqa: E402
from .network import Network  # noqa: E402
from .network_ensemble import NetworkLoad, NetworkPacking, NetworkPolytope, network_packing  # noqa: E402
from .observables import horizontal_fluctuation  # noqa: E402
from .packing import Packing, missing_members  # noqa: E402
from .polytope import ForcePolytope, PolytopeSize  # noqa: E402
from .rectangular import RectangularPacking, rectangular_packing  # noqa: E402

# Every packing, by its scene's packing.kind; each meets the Packing protocol (tests/test_packing.py).
PACKINGS = {cls.kind: cls for cls in (HexagonalPacking, RectangularPacking, NetworkPacking)}

__all__ = ["MODEL_VERSION", "PACKINGS", "ForcePolytope", "HexagonalPacking", "PolytopeSize", "Load", "Network",
           "NetworkLoad", "NetworkPacking", "NetworkPolytope", "Packing", "RectangularPacking", "grain_positions",
           "hexagonal_packing", "horizontal_fluctuation", "missing_members", "network_packing", "rectangular_packing"]
