"""One sweep driver for every method (numba).

A block of sweeps of any method runs through :func:`run_sweeps`: the
method is an integer (:data:`COORDINATE`, :data:`HIT_AND_RUN`,
:data:`BALL_WALK`), what the method reads (the polytope's arrays, work
space, its parameters) is a :class:`Move` and the random numbers a
:class:`Draws`, both with the same types for every method
(unused fields are empty), so that the driver compiles once and is cached.
After each sweep of ``d`` steps it records ``W`` into a
:class:`~mpiforce.kernels.record.Recorder`.

The kernels it calls are compiled with ``inline="always"``: numba then
inlines them into this driver in its own IR, before LLVM sees it.  Left to
LLVM's inlining, the driver as loaded from numba's cache (what every
process of a user runs) was measurably slower than the same source
compiled afresh, or than the coordinate kernel called alone
(``studies/results/bench_kernel_inlining.md``).  The steps are the same, bit
for bit.
"""

from typing import NamedTuple

import numpy as np
from numba import njit

from .ball_walk import ball_walk
from .coordinate import coordinate_hit_and_run_split
from .directions import direction_chords, sparse_chords
from .hit_and_run import hit_and_run
from .record import record_welford

COORDINATE, HIT_AND_RUN, BALL_WALK = 0, 1, 2

# What a method that does not read a field of Move gives it: empty arrays of the dtypes the driver compiles for.
_NO_INTS = np.zeros(0, dtype=np.int64)
_NO_FLOATS = np.zeros(0, dtype=np.float64)


class Move(NamedTuple):
    """What a method reads besides the point and the random numbers: ``A``, work space, its parameters.

    Built by keyword, each sampler naming only the fields its method reads
    (``mpiforce.chains.samplers``); the others keep their empty defaults,
    so that every method passes the same types and the driver compiles once.

    Attributes
    ----------
    indptr, indices, data : ndarray
        ``A`` in CSC form; for coordinate moves each column's entries are
        stored positives first.
    split : ndarray of int, shape (d,)
        Coordinate moves: where each column's negative entries start (else empty).
    neg_inv : ndarray
        Coordinate moves: ``-1 / data`` (else empty).
    work : ndarray, shape (m,)
        Random-direction moves: room for ``A u`` (else empty).
    radius : float
        The ball walk's radius (else NaN).
    overrelaxation : float
        Coordinate moves: the probability ``q`` of a reflected step (else 0).
    directions : ndarray, shape (K, d)
        Coordinate moves: fixed directions, one chord along each after every
        sweep (:func:`~mpiforce.kernels.directions.direction_chords`); ``K = 0`` for none.
    A_directions : ndarray, shape (K, m)
        ``A u`` of each direction.
    v_ptr, v_idx, v_val, av_ptr, av_idx, av_val, av_neg_inv : ndarray
        Coordinate moves: sparse fixed directions ``V`` (CSC, shape (d, n)) and ``A V`` (CSC, shape (m, n)),
        one chord along each after every sweep, after the dense ones
        (:func:`~mpiforce.kernels.directions.sparse_chords`); empty for none.
    """

    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    directions: np.ndarray
    A_directions: np.ndarray
    split: np.ndarray = _NO_INTS
    neg_inv: np.ndarray = _NO_FLOATS
    work: np.ndarray = _NO_FLOATS
    radius: float = float("nan")
    overrelaxation: float = 0.0
    v_ptr: np.ndarray = _NO_INTS
    v_idx: np.ndarray = _NO_INTS
    v_val: np.ndarray = _NO_FLOATS
    av_ptr: np.ndarray = _NO_INTS
    av_idx: np.ndarray = _NO_INTS
    av_val: np.ndarray = _NO_FLOATS
    av_neg_inv: np.ndarray = _NO_FLOATS


class Draws(NamedTuple):
    """The random numbers of a block of ``n`` steps, drawn by the caller.

    Attributes
    ----------
    coords : ndarray of int, shape (n,)
        Coordinate moves: the coordinate of each step (else empty).
    uniforms : ndarray, shape (n,)
        A ``U(0, 1)`` number per step: the point on the chord, or the ball
        walk's radial draw.
    directions : ndarray, shape (n, d)
        Random-direction moves: a standard normal direction per step (else shape (0, d)).
    chord_uniforms : ndarray, shape (n_sweeps * K,)
        Coordinate moves with ``K`` fixed directions: a ``U(0, 1)`` per chord (else empty).
    sparse_uniforms : ndarray, shape (n_sweeps * n,)
        Coordinate moves with ``n`` sparse fixed directions: a ``U(0, 1)`` per chord (else empty).
    """

    coords: np.ndarray
    uniforms: np.ndarray
    directions: np.ndarray
    chord_uniforms: np.ndarray
    sparse_uniforms: np.ndarray = _NO_FLOATS


@njit(cache=True, nogil=True)
def sweep(method, t, slack, g, dr, s):
    """Sweep ``s`` of a block: ``d`` steps of ``method`` (coordinate moves: then ``K`` dense and ``n`` sparse chords).

    It reads that sweep's share of ``dr``.

    Returns the method's count: degenerate chords, or accepted ball-walk proposals.
    """
    d = t.shape[0]
    a, b = s * d, (s + 1) * d
    if method == COORDINATE:
        count = coordinate_hit_and_run_split(t, slack, g.indptr, g.split, g.indices, g.data, g.neg_inv,
                                             dr.coords[a:b], dr.uniforms[a:b], g.overrelaxation)
        K = g.directions.shape[0]
        if K > 0:
            count += direction_chords(t, slack, g.directions, g.A_directions, dr.chord_uniforms[s * K:(s + 1) * K],
                                      g.overrelaxation)
        n = g.v_ptr.shape[0] - 1
        if n > 0:
            count += sparse_chords(t, slack, g.v_ptr, g.v_idx, g.v_val, g.av_ptr, g.av_idx, g.av_val, g.av_neg_inv,
                                   dr.sparse_uniforms[s * n:(s + 1) * n], g.overrelaxation)
        return count
    if method == HIT_AND_RUN:
        return hit_and_run(t, slack, g.indptr, g.indices, g.data, dr.directions[a:b], dr.uniforms[a:b], g.work)
    return ball_walk(t, slack, g.indptr, g.indices, g.data, dr.directions[a:b], dr.uniforms[a:b], g.radius,
                     g.work)


@njit(cache=True, nogil=True)
def run_sweeps(method, t, slack, move, draws, n_sweeps, rec):
    """``n_sweeps`` sweeps of ``method``, recording ``W`` after each one.

    Parameters
    ----------
    method : int
        :data:`COORDINATE`, :data:`HIT_AND_RUN` or :data:`BALL_WALK`.
    t : ndarray, shape (d,)
    slack : ndarray, shape (m,)
    move : Move
    draws : Draws
        For ``n_sweeps * d`` steps.
    n_sweeps : int
    rec : Recorder
        Records nothing when its ``w0`` is empty.

    Returns
    -------
    int
        The sum of the sweeps' counts.
    """
    total = 0
    for s in range(n_sweeps):
        total += sweep(method, t, slack, move, draws, s)
        if rec.w0.shape[0] > 0:
            record_welford(slack if rec.from_slack else t, rec, rec.k0 + s)
    return total
