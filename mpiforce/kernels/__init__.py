"""Kernel layer: numba-compiled Markov moves on ``{t : A t + b >= 0}``.

Dependency rule: numpy and numba only.  No I/O, no MPI, no random number
generation: the caller draws every random number and passes it in, and a
kernel only computes and writes into the arrays it is given (QuantEcon's
style).  That makes every kernel deterministic under injected randomness.

All kernels keep the slack vector ``s = A t + b`` up to date incrementally;
:func:`refresh_slack` recomputes it from scratch and reports the drift.
"""

from .ball_walk import ball_walk
from .coordinate import coordinate_hit_and_run
from .hit_and_run import hit_and_run
from .linalg import refresh_slack

__all__ = ["ball_walk", "coordinate_hit_and_run", "hit_and_run", "refresh_slack"]
