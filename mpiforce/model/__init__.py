"""Model layer: a packing under a load, as a sparse H-polytope.

Dependency rule: numpy and scipy.sparse only.  Nothing here knows about
sampling, MPI, files or the command line.
"""

# Bumped whenever a packing's parametrisation or constraints change, so that
# a checkpoint of the old model is refused.
MODEL_VERSION = 1

from .hexagonal import hexagonal_packing  # noqa: E402
from .polytope import ForcePolytope  # noqa: E402
from .rectangular import rectangular_packing  # noqa: E402

__all__ = ["MODEL_VERSION", "ForcePolytope", "hexagonal_packing", "rectangular_packing"]
