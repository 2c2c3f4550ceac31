"""The three samplers as a state plus ``step(state, n_sweeps, record)``.

Each sampler draws its random numbers from the chain's own
``numpy.random.Generator`` (held in the state) and hands them to a numba
kernel, which only computes.  A sweep is ``d`` steps of any method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.ball_walk import ball_walk_sweeps
from ..kernels.coordinate import coordinate_sweeps
from ..kernels.hit_and_run import hit_and_run_sweeps
from ..kernels.linalg import refresh_slack

METHODS = ("coordinate-hit-and-run", "hit-and-run", "ball-walk")
SCANS = ("random", "systematic")

# Random numbers drawn at once, at most (bounds the memory of one block).
RANDOM_BLOCK = 1 << 22


@dataclass
class ChainState:
    """Everything a chain needs to continue.

    Attributes
    ----------
    t : ndarray, shape (d,)
    slack : ndarray, shape (m,)
        ``A t + b``, kept up to date incrementally.
    rng : numpy.random.Generator
    radius : float
        Ball-walk radius (NaN for the hit-and-run methods).
    """

    t: np.ndarray
    slack: np.ndarray
    rng: np.random.Generator
    radius: float = float("nan")


@dataclass
class Recorder:
    """Where a block of sweeps writes ``W = C_rec t + w0_rec`` (one Welford batch)."""

    c_indptr: np.ndarray
    c_indices: np.ndarray
    c_data: np.ndarray
    w0: np.ndarray
    count: np.ndarray  # shape (1,), a view
    mean: np.ndarray
    m2: np.ndarray
    work: np.ndarray
    trace: np.ndarray  # (max_draws, n_obs)
    thin: int
    k0: int  # recorded-sweep index of the block's first sweep


class _Sampler:
    """Shared set-up: the polytope's CSC arrays, in the dtypes numba wants."""

    method = ""
    estimator = "point"

    def __init__(self, polytope):
        A = polytope.A
        self.indptr = np.ascontiguousarray(A.indptr, dtype=np.int64)
        self.indices = np.ascontiguousarray(A.indices, dtype=np.int64)
        self.data = np.ascontiguousarray(A.data, dtype=np.float64)
        self.absdata = np.abs(self.data)
        self.b = np.ascontiguousarray(polytope.b, dtype=np.float64)
        self.d = polytope.dim
        self.m = polytope.n_constraints
        self._idle = Recorder(np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0),
                              np.zeros(0), np.zeros(1), np.zeros(0), np.zeros(0), np.zeros(0),
                              np.zeros((0, 0)), 1, 0)

    def init(self, t0, rng) -> ChainState:
        t = np.array(t0, dtype=np.float64)
        slack = np.zeros(self.m)
        refresh_slack(t, slack, self.indptr, self.indices, self.data, self.b, self.absdata)
        return ChainState(t=t, slack=slack, rng=rng)

    def refresh(self, state) -> tuple[float, float]:
        """Recompute the slacks; returns ``(relative drift, relative violation)``."""
        return refresh_slack(state.t, state.slack, self.indptr, self.indices, self.data,
                             self.b, self.absdata)

    def max_block(self) -> int:
        """Sweeps whose random numbers fit one block."""
        return max(1, RANDOM_BLOCK // self.numbers_per_sweep())

    def step(self, state, n_sweeps, record=None) -> dict:
        raise NotImplementedError


class CoordinateHitAndRun(_Sampler):
    """Coordinate hit-and-run (Smith 1984), with a random or a systematic scan.

    A random scan draws the coordinate of every step; a systematic scan
    visits the coordinates ``0 .. d-1`` in order in every sweep.  Each step
    leaves the uniform measure invariant, so both scans do.
    """

    method = "coordinate-hit-and-run"

    def __init__(self, polytope, scan="systematic"):
        super().__init__(polytope)
        # Each column positives first, for the branch-free chord of the split kernel.
        order = np.lexsort((self.data <= 0, np.repeat(np.arange(self.d), np.diff(self.indptr))))
        self.c_indices = self.indices[order]
        self.c_data = self.data[order]
        positives = np.add.reduceat((self.c_data > 0).astype(np.int64), self.indptr[:-1]) if self.d else np.zeros(0, np.int64)
        positives[np.diff(self.indptr) == 0] = 0
        self.split = (self.indptr[:-1] + positives).astype(np.int64)
        self.neg_inv = -1.0 / self.c_data
        if scan not in SCANS:
            raise ValueError(f"unknown scan {scan!r}; choose one of {', '.join(SCANS)}")
        self.scan = scan
        self._order = np.zeros(0, dtype=np.int64)

    def numbers_per_sweep(self):
        return 2 * self.d

    def _coords(self, rng, n_sweeps):
        n = n_sweeps * self.d
        if self.scan == "random":
            return rng.integers(0, self.d, size=n)
        if len(self._order) < n:
            self._order = np.tile(np.arange(self.d, dtype=np.int64), n_sweeps)
        return self._order[:n]

    def step(self, state, n_sweeps, record=None):
        rec = record or self._idle
        n = n_sweeps * self.d
        coords = self._coords(state.rng, n_sweeps)
        uniforms = state.rng.random(n)
        degenerate = coordinate_sweeps(
            state.t, state.slack, self.indptr, self.split, self.c_indices, self.c_data, self.neg_inv, coords, uniforms,
            n_sweeps, rec.c_indptr, rec.c_indices, rec.c_data, rec.w0, rec.count, rec.mean,
            rec.m2, rec.work, rec.trace, rec.thin, rec.k0)
        return {"steps": n, "degenerate": int(degenerate), "accepted": n - int(degenerate)}


class _RandomDirection(_Sampler):
    """Moves along random directions: ``d`` normals and one uniform per step, a work row of ``m``."""

    def __init__(self, polytope):
        super().__init__(polytope)
        self.work = np.zeros(self.m)

    def numbers_per_sweep(self):
        return self.d * (self.d + 1)

    def draw(self, rng, n_sweeps):
        n = n_sweeps * self.d
        return n, rng.standard_normal((n, self.d)), rng.random(n)


class HitAndRun(_RandomDirection):
    """Random-direction hit-and-run (Smith 1984)."""

    method = "hit-and-run"

    def step(self, state, n_sweeps, record=None):
        rec = record or self._idle
        n, directions, uniforms = self.draw(state.rng, n_sweeps)
        degenerate = hit_and_run_sweeps(
            state.t, state.slack, self.indptr, self.indices, self.data, directions, uniforms,
            n_sweeps, self.work, rec.c_indptr, rec.c_indices, rec.c_data, rec.w0, rec.count,
            rec.mean, rec.m2, rec.work, rec.trace, rec.thin, rec.k0)
        return {"steps": n, "degenerate": int(degenerate), "accepted": n - int(degenerate)}


class BallWalk(_RandomDirection):
    """The ball walk, with a radius that is frozen outside burn-in."""

    method = "ball-walk"
    target_acceptance = 0.25

    def __init__(self, polytope):
        super().__init__(polytope)
        A = polytope.A
        row_norm = np.sqrt(np.asarray(A.multiply(A).sum(axis=1)).ravel())
        slack0 = polytope.slack(polytope.t0)
        # Radius of the largest ball around t0 inside the polytope.
        self.initial_radius = float(np.min(slack0[row_norm > 0] / row_norm[row_norm > 0]))

    def init(self, t0, rng):
        state = super().init(t0, rng)
        state.radius = self.initial_radius
        return state

    def step(self, state, n_sweeps, record=None):
        rec = record or self._idle
        n, directions, radial = self.draw(state.rng, n_sweeps)
        accepted = ball_walk_sweeps(
            state.t, state.slack, self.indptr, self.indices, self.data, directions, radial,
            state.radius, n_sweeps, self.work, rec.c_indptr, rec.c_indices, rec.c_data, rec.w0,
            rec.count, rec.mean, rec.m2, rec.work, rec.trace, rec.thin, rec.k0)
        return {"steps": n, "degenerate": 0, "accepted": int(accepted)}

    def adapt(self, state, acceptance: float, round_: int) -> None:
        """Robbins-Monro step on ``log(radius)`` toward the target acceptance."""
        gain = 1.0 / (1.0 + round_) ** 0.6
        state.radius *= float(np.exp(gain * (acceptance - self.target_acceptance) * 4.0))


_SAMPLERS = {cls.method: cls for cls in (CoordinateHitAndRun, HitAndRun, BallWalk)}


def make_sampler(method: str, polytope, scan: str = "systematic") -> _Sampler:
    """The sampler for ``method``, one of :data:`METHODS`; ``scan`` applies to coordinate moves."""
    if method not in _SAMPLERS:
        raise ValueError(f"unknown sampler method {method!r}; choose one of {', '.join(METHODS)}")
    if method == "coordinate-hit-and-run":
        return _SAMPLERS[method](polytope, scan=scan)
    return _SAMPLERS[method](polytope)
