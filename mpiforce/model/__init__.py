"""Model layer: a packing under a load, as a sparse H-polytope.

Dependency rule: numpy and scipy.sparse only.  Nothing here knows about
sampling, MPI, files or the command line.
"""

from .hexagonal import hexagonal_packing
from .polytope import ForcePolytope
from .rectangular import rectangular_packing

__all__ = ["ForcePolytope", "hexagonal_packing", "rectangular_packing"]
