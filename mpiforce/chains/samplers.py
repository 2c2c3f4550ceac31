"""The three samplers as a state plus ``step(state, n_sweeps, record) -> StepInfo``, and their options.

Each sampler declares its scene options once (:attr:`~_Sampler.options`, a
tuple of :class:`~mpiforce.chains.options.Option`): name, scene types,
default, range or choices, and what it means.  The scene's schema and
validation (:mod:`mpiforce.scene`), the plan (:mod:`mpiforce.run.plan`),
the chains' settings (:class:`~mpiforce.chains.ChainSettings`) and the
report read them from there (:func:`all_options`, :func:`resolve_options`,
:func:`describe_options`); the sampler's constructor takes them by keyword
and hands its kernel arguments to the kernel by keyword
(:class:`~mpiforce.kernels.Move`).

Each sampler draws its random numbers from the chain's own
``numpy.random.Generator`` (held in the state) and hands them, with its
its :class:`~mpiforce.kernels.Move` (the arrays of ``A`` and the parameters it needs), to the one sweep driver
:func:`~mpiforce.kernels.run_sweeps`, which only computes.  A sweep is ``d``
steps of any method.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from ..kernels import BALL_WALK, COORDINATE, HIT_AND_RUN, Draws, Move, Recorder, idle_recorder, refresh_slack, \
    run_sweeps
from .options import Option, check_options
from .wheels import default_layer_modes, default_wheels, wheel_arrays

_NO_INTS = np.zeros(0, dtype=np.int64)
_NO_FLOATS = np.zeros(0)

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
    directions : ndarray, shape (K, d)
        Coordinate moves: the slow directions learned in burn-in (K = 0 before, or without them).
    A_directions : ndarray, shape (K, m)
        ``A u`` of each direction.
    """

    t: np.ndarray
    slack: np.ndarray
    rng: np.random.Generator
    radius: float = float("nan")
    directions: np.ndarray = None  # type: ignore[assignment]  # None: no directions (__post_init__: empty)
    A_directions: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self):
        if self.directions is None:
            self.directions = np.zeros((0, len(self.t)))
            self.A_directions = np.zeros((0, len(self.slack)))


class StepInfo(NamedTuple):
    """What a block of sweeps did: Markov steps, degenerate chords, accepted moves."""

    steps: int
    degenerate: int
    accepted: int


class _Sampler:
    """Shared set-up: the polytope's CSC arrays, in the dtypes numba wants.

    A sampler's :attr:`options` are its scene options; its constructor takes
    each by keyword, with the declared default.
    """

    method = ""
    estimator = "point"
    options: ClassVar[tuple[Option, ...]] = ()
    kernel: ClassVar[int]  # each sampler's kernel number (mpiforce.kernels)

    def __init__(self, polytope):
        A = polytope.A
        self.indptr = np.ascontiguousarray(A.indptr, dtype=np.int64)
        self.indices = np.ascontiguousarray(A.indices, dtype=np.int64)
        self.data = np.ascontiguousarray(A.data, dtype=np.float64)
        self.absdata = np.abs(self.data)
        self.b = np.ascontiguousarray(polytope.b, dtype=np.float64)
        self.d = polytope.dim
        self.m = polytope.n_constraints
        self._idle = idle_recorder()

    def init(self, t0, rng) -> ChainState:
        t = np.array(t0, dtype=np.float64)
        slack = np.zeros(self.m)
        refresh_slack(t, slack, self.indptr, self.indices, self.data, self.b, self.absdata)
        return ChainState(t=t, slack=slack, rng=rng)

    def refresh(self, state) -> tuple[float, float]:
        """Recompute the slacks; returns ``(relative drift, relative violation)``."""
        return refresh_slack(state.t, state.slack, self.indptr, self.indices, self.data,
                             self.b, self.absdata)

    def numbers_per_sweep(self) -> int:
        """Random numbers one sweep draws."""
        raise NotImplementedError

    def draw(self, state, n_sweeps) -> Draws:
        """The random numbers of ``n_sweeps`` sweeps."""
        raise NotImplementedError

    def move(self, state) -> Move:
        """The kernel's arguments for ``state``."""
        raise NotImplementedError

    def max_block(self) -> int:
        """Sweeps whose random numbers fit one block."""
        return max(1, RANDOM_BLOCK // self.numbers_per_sweep())

    def step(self, state: ChainState, n_sweeps: int, record: Recorder | None = None) -> StepInfo:
        """Advance ``state`` by ``n_sweeps`` sweeps in place, recording ``W`` into ``record`` if given."""
        draws = self.draw(state, n_sweeps)
        count = int(run_sweeps(self.kernel, state.t, state.slack, self.move(state), draws, n_sweeps,
                               record or self._idle))
        return self.info(n_sweeps * self.d, count)

    def info(self, n: int, count: int) -> StepInfo:
        """The kernels count degenerate chords; the ball walk counts acceptances instead."""
        return StepInfo(n, count, n - count)


class CoordinateHitAndRun(_Sampler):
    """Coordinate hit-and-run (Smith 1984), with a random or a systematic scan, optionally overrelaxed.

    A random scan draws the coordinate of every step; a systematic scan
    visits the coordinates ``0 .. d-1`` in order in every sweep.  With
    ``overrelaxation = q``, each step reflects through its chord's midpoint
    with probability ``q`` instead of drawing a uniform point of it (Adler
    1981; Neal 1998).  Each step leaves the uniform measure invariant, so
    every combination does.
    """

    method = "coordinate-hit-and-run"
    kernel = COORDINATE
    options = (
        Option[str]("scan", (str,), "systematic", "the order of the coordinates: drawn at random, or 0 .. d-1 in "
                    "every sweep", choices=SCANS),
        # 0.95 by measurement (studies/results/overrelaxation.md).
        Option[float]("overrelaxation", (int, float), 0.95, "the probability of a reflected step", low=0.0,
                      below=1.0),
        Option[int | None]("slow_directions", (int,), None, "tICA directions learned in burn-in, one chord along "
                           "each after every recorded sweep; by default by packing "
                           "(mpiforce.run.plan.SLOW_DIRECTIONS)", low=0),
        Option[int | None]("slow_lag", (int,), None, "the slow directions' lag in sweeps; by default "
                           "burn_in // 400", low=1),
        # Measured: studies/results/speed_hexagonal_seam_wheels.md (hexagonal L = 20, F = 1-30: 4-11x) and
        # studies/results/speed_rectangular_wheels.md.
        Option[int | None]("wheels", (int,), None, "hexagonal (periodic sides, layer sums, pegs) and rectangular: "
                           "after every sweep one chord along each wheel move (a self-stress of a few contacts: "
                           "one loop of the hexagonal packing, a 3 x 3 block of the rectangular one) with its top "
                           "in this many top layers, and in the hexagonal cut sums along every layer's seam pair; "
                           "0: none; by default by packing (mpiforce.chains.wheels.default_wheels)",
                           low=0, later=True, earlier=0),
        Option[int | None]("layer_modes", (int,), None, "hexagonal, periodic sides, layer sums and pegs: after "
                           "every sweep one chord along each of every layer's this many longest waves of its "
                           "contacts (a cosine and a sine each); 0: none; by default by packing "
                           "(mpiforce.chains.wheels.default_layer_modes)", low=0, later=True, earlier=0),
    )

    def __init__(self, polytope, *, scan: str = options[0].default, overrelaxation: float = options[1].default,
                 slow_directions: int | None = None, slow_lag: int | None = None, wheels: int | None = None,
                 layer_modes: int | None = None):
        """``slow_directions`` and ``slow_lag`` are the chains' to use (:class:`~mpiforce.chains.ChainRunner`)."""
        super().__init__(polytope)
        check_options(self.options, scan=scan, overrelaxation=overrelaxation, slow_directions=slow_directions,
                      slow_lag=slow_lag, wheels=wheels, layer_modes=layer_modes)
        # Each column positives first, for the branch-free chord of the split kernel.
        order = np.lexsort((self.data <= 0, np.repeat(np.arange(self.d), np.diff(self.indptr))))
        self.c_indices = self.indices[order]
        self.c_data = self.data[order]
        positives = (np.add.reduceat((self.c_data > 0).astype(np.int64), self.indptr[:-1]) if self.d
                     else np.zeros(0, np.int64))
        positives[np.diff(self.indptr) == 0] = 0
        self.split = (self.indptr[:-1] + positives).astype(np.int64)
        self.neg_inv = -1.0 / self.c_data
        self.scan = scan
        self._order = np.zeros(0, dtype=np.int64)
        self.overrelaxation = float(overrelaxation)
        self._no_directions = np.zeros((0, self.d))
        self.wheels = wheel_arrays(polytope, default_wheels(polytope.packing) if wheels is None else wheels,
                                   default_layer_modes(polytope.packing) if layer_modes is None else layer_modes)
        self.n_wheels = len(self.wheels["v_ptr"]) - 1 if self.wheels else 0

    def numbers_per_sweep(self):
        return 2 * self.d + self.n_wheels

    def move(self, state) -> Move:
        return Move(indptr=self.indptr, indices=self.c_indices, data=self.c_data, split=self.split,
                    neg_inv=self.neg_inv, overrelaxation=self.overrelaxation, directions=state.directions,
                    A_directions=state.A_directions, **self.wheels)

    def draw(self, state, n_sweeps) -> Draws:
        """The coordinate of every step (drawn, or in order) and its uniform; a uniform per slow-direction chord."""
        rng, n = state.rng, n_sweeps * self.d
        if self.scan == "random":
            coords = rng.integers(0, self.d, size=n)
        else:
            if len(self._order) < n:
                self._order = np.tile(np.arange(self.d, dtype=np.int64), n_sweeps)
            coords = self._order[:n]
        uniforms = rng.random(n)
        K = state.directions.shape[0]
        chords = rng.random(n_sweeps * K) if K else _NO_FLOATS
        if not self.n_wheels:
            return Draws(coords, uniforms, self._no_directions, chords)
        return Draws(coords, uniforms, self._no_directions, chords, rng.random(n_sweeps * self.n_wheels))



class _RandomDirection(_Sampler):
    """Moves along random directions: ``d`` normals and one uniform per step, a work row of ``m``."""

    def __init__(self, polytope):
        super().__init__(polytope)
        self.work = np.zeros(self.m)

    def numbers_per_sweep(self):
        return self.d * (self.d + 1)

    def draw(self, state, n_sweeps) -> Draws:
        """A standard normal direction and a uniform per step."""
        rng, n = state.rng, n_sweeps * self.d
        directions = rng.standard_normal((n, self.d))
        return Draws(_NO_INTS, rng.random(n), directions, _NO_FLOATS)

    def move(self, state) -> Move:
        return Move(indptr=self.indptr, indices=self.indices, data=self.data, work=self.work,
                    radius=float(state.radius), directions=state.directions, A_directions=state.A_directions)


class HitAndRun(_RandomDirection):
    """Random-direction hit-and-run (Smith 1984)."""

    method = "hit-and-run"
    kernel = HIT_AND_RUN


class BallWalk(_RandomDirection):
    """The ball walk, with a radius that is frozen outside burn-in."""

    method = "ball-walk"
    kernel = BALL_WALK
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

    def info(self, n, count):
        return StepInfo(n, 0, count)

    def adapt(self, state, acceptance: float, round_: int) -> None:
        """Robbins-Monro step on ``log(radius)`` toward the target acceptance."""
        gain = 1.0 / (1.0 + round_) ** 0.6
        state.radius *= float(np.exp(gain * (acceptance - self.target_acceptance) * 4.0))


SAMPLERS = {cls.method: cls for cls in (CoordinateHitAndRun, HitAndRun, BallWalk)}
METHODS = tuple(SAMPLERS)
DEFAULT_METHOD = CoordinateHitAndRun.method


def sampler_class(method: str) -> type[_Sampler]:
    """The sampler of ``method``, one of :data:`METHODS`."""
    if method not in SAMPLERS:
        raise ValueError(f"unknown sampler method {method!r}; choose one of {', '.join(METHODS)}")
    return SAMPLERS[method]


def all_options() -> dict:
    """Every sampler's options, by name, in declaration order; each with the methods that declare it.

    Returns
    -------
    dict
        ``{name: (Option, methods)}``.  Two samplers that share an option share its declaration.
    """
    out: dict = {}
    for method, cls in SAMPLERS.items():
        for option in cls.options:
            known, methods = out.get(option.name, (option, ()))
            if known != option:
                raise AssertionError(f"samplers declare option {option.name!r} differently")
            out[option.name] = (option, methods + (method,))
    return out


def resolve_options(method: str, given: dict) -> dict:
    """``{name: value}`` of every option of ``method``: ``given``, else its declared default.

    Raises
    ------
    ValueError
        For an unknown method, or an option ``method`` does not have.
    """
    declared = {o.name: o for o in sampler_class(method).options}
    unknown = sorted(set(given) - set(declared))
    if unknown:
        raise ValueError(f"{method} has no option {unknown[0]!r}" + (f"; its options: {', '.join(declared)}"
                                                                     if declared else ""))
    check_options(sampler_class(method).options, **given)
    return {name: given.get(name, o.default) for name, o in declared.items()}


def describe_options(method: str, values: dict) -> str:
    """``"coordinate-hit-and-run (scan systematic, overrelaxation 0.95, ...)"``: the method and its own options'
    values among ``values`` (a scene's ``[sampler]`` section; other methods' options left out)."""
    own = [f"{o.name} {values[o.name]:g}" if isinstance(values.get(o.name), float) else f"{o.name} {values.get(o.name)}"
           for o in SAMPLERS[method].options if values.get(o.name) is not None] if method in SAMPLERS else []
    return method + (f" ({', '.join(own)})" if own else "")


def make_sampler(method: str, polytope, **options) -> _Sampler:
    """The sampler for ``method``, one of :data:`METHODS`, with its options by keyword (the declared default for
    one not given; :func:`resolve_options`)."""
    return sampler_class(method)(polytope, **resolve_options(method, options))
