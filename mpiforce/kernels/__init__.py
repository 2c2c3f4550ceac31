"""Kernel layer: numba-compiled Markov moves on ``{t : A t + b >= 0}``.

Dependency rule: numpy and numba only (and ``mpiforce.version``, for the
cache's key).  No I/O, no MPI, no random number
generation: the caller draws every random number and passes it in, and a
kernel only computes and writes into the arrays it is given (QuantEcon's
style).  That makes every kernel deterministic under injected randomness.

All kernels keep the slack vector ``s = A t + b`` up to date incrementally;
:func:`refresh_slack` recomputes it from scratch and reports the drift.
A block of sweeps of any method runs through the one driver
:func:`run_sweeps`, which records ``W`` into a :class:`Recorder`.

The compiled kernels are cached in a directory keyed on the package version
and a hash of these sources (:mod:`mpiforce.kernels.cache`), set here before
any kernel module is imported, so an edit to any kernel is never hidden by
a stale cache.  ``CACHE_DIR`` is the directory in use.
"""

from .cache import keyed_cache

with keyed_cache() as CACHE_DIR:
    from .ball_walk import ball_walk
    from .coordinate import coordinate_hit_and_run, coordinate_hit_and_run_split
    from .directions import direction_chords
    from .hit_and_run import hit_and_run
    from .linalg import chord, refresh_slack
    from .record import Recorder, idle_recorder, record_welford
    from .sweeps import BALL_WALK, COORDINATE, HIT_AND_RUN, Draws, Move, run_sweeps

__all__ = ["BALL_WALK", "CACHE_DIR", "COORDINATE", "Draws", "HIT_AND_RUN", "Move", "Recorder", "ball_walk", "chord",
           "coordinate_hit_and_run", "coordinate_hit_and_run_split", "direction_chords", "hit_and_run", "idle_recorder",
           "record_welford", "refresh_slack", "run_sweeps"]
