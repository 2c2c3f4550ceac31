"""A scene resolved once into a typed, immutable run plan.

:func:`plan_scene` turns a schema-checked :class:`~mpiforce.scene.Scene` into
a :class:`RunPlan`: the model's packing and load (which validate the
physics, with the model's own parameter names, here mapped back to the
scene's keys), the sampler's plan and the output's.  Every default is
applied once, here or where the concept lives, and each value keeps its
name on the way down: ``packing.mu`` is ``RectangularPacking.mu``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..chains import ChainSettings, sampler_class
from ..chains.wheels import default_layer_modes, default_wheels
from ..errors import ParameterError, SceneError
from ..model import MODEL_VERSION, PACKINGS, ForcePolytope, Load, Packing
from ..scene import LATER_KEYS, PARAMETER_KEYS, Scene, read_scene
from ..store import read_network_file

# sampler.slow_directions by packing, chosen by measurement (studies/results/overrelaxation.md): with
# q = 0.95, 8 tICA directions gave 3.25x (L = 10) and 2.2x (L = 14) the worst grain's efficiency on the
# rectangular packing, but 1.24x (L = 10) and 0.80x (L = 20) on the hexagonal one.
# A kind not listed (the network, or a new packing) has none until measured.
SLOW_DIRECTIONS = {"rectangular": 8, "hexagonal": 0}

# Bumped whenever the checkpoint's contents change.
CHECKPOINT_FORMAT = 2  # 2: chains carry their slow directions and burn-in pilot


@dataclass(frozen=True)
class SamplerPlan:
    """The ``[sampler]`` section, resolved.

    Attributes
    ----------
    method : str
    chains, sweeps, burn_in, seed, batches, refresh_every, trace_draws, checkpoint_every : int
    options : dict
        ``{name: value}`` of the method's own options, as its sampler declares
        them (:attr:`~mpiforce.chains.samplers._Sampler.options`; coordinate
        moves: ``scan``, ``overrelaxation``, ``slow_directions``, ``slow_lag``),
        the packing's default of ``slow_directions`` filled in.
    start : str
        Where the chains start: ``"dispersed"`` or ``"interior"`` (:mod:`mpiforce.chains.starts`).
    baseline : str
        ``"exact-symmetry"`` or ``"sampled"`` (``"auto"`` resolved against the packing).
    depths : tuple of int
        Recorded depths ``z``.
    target_G_err : float or None
    max_sweeps : int or None
        The cap of a target run (default ``20 x sweeps``).
    """

    method: str
    chains: int
    sweeps: int
    burn_in: int
    seed: int
    baseline: str
    depths: tuple
    batches: int
    refresh_every: int
    trace_draws: int
    checkpoint_every: int
    options: dict
    target_G_err: float | None
    max_sweeps: int | None
    start: str = "dispersed"

    @property
    def target_run(self) -> bool:
        return self.target_G_err is not None

    def chain_settings(self) -> ChainSettings:
        """What the chains need; a target run's chains may go to ``max_sweeps`` (rounds stop them earlier)."""
        sweeps = self.max_sweeps if self.target_run else self.sweeps
        assert sweeps is not None  # a target run has max_sweeps (filled in by the plan)
        return ChainSettings(method=self.method, sweeps=sweeps,
                             burn_in=self.burn_in, seed=self.seed, n_batches=self.batches,
                             refresh_every=self.refresh_every, trace_draws=self.trace_draws, options=self.options,
                             start=self.start)

    def round_ends(self) -> list[int]:
        """Sweep counts (burn-in included) after which the chains are pooled: the end, or a target run's rounds."""
        if not self.target_run:
            return [self.burn_in + self.sweeps]
        assert self.max_sweeps is not None  # a target run has max_sweeps (filled in by the plan)
        n = -(-self.max_sweeps // self.sweeps)
        return [self.burn_in + min(k * self.sweeps, self.max_sweeps) for k in range(1, 1 + n)]


# Bytes per estimated nonzero of A held while one polytope is built and sampled (A, C, D in CSR/CSC, the
# sampler's column copies and the build's temporaries). The peak RSS per nonzero and the runtime's own peak
# are measured in studies/results/model_size.md; the constant is the largest packing's (the hexagonal one),
# rounded up, so that the check overestimates the rectangular model rather than underestimate any.
MODEL_BYTES_PER_NONZERO = 165
# The interpreter with numpy, scipy, numba's kernels and h5py loaded, per rank.
RUNTIME_BYTES = 250 * 2 ** 20


@dataclass(frozen=True)
class MemoryNeed:
    """Bytes one rank needs for a run, by part, estimated from the plan before anything is built.

    Attributes
    ----------
    model : int
        The polytopes (both ensembles' where the baseline is sampled) and the runtime.
    slacks : int
        The local chains' points, slacks and the sampler's work arrays.
    traces : int
        Thinned traces: the local chains', every chain's again after the
        gathering (twice: the messages and the copies), the diagnostics'
        copies, and the writer's table.
    batches : int
        Welford batches of the local chains and, gathered, of every chain.
    checkpoints : int
        One chain's arrays being written.
    """

    model: int
    slacks: int
    traces: int
    batches: int
    checkpoints: int

    @property
    def total(self) -> int:
        return self.model + self.slacks + self.traces + self.batches + self.checkpoints

    def describe(self) -> str:
        parts = ", ".join(f"{name} {_gb(getattr(self, name))}" for name in
                          ("model", "slacks", "traces", "batches", "checkpoints"))
        return f"{_gb(self.total)} ({parts})"


def _gb(n: int) -> str:
    return f"{n / 2 ** 30:.3g} GB"


@dataclass(frozen=True)
class OutputPlan:
    """The ``[output]`` section: the run file's path and the writer asked for (``auto``, ``gather``, ``mpio``)."""

    path: str
    writer: str


@dataclass(frozen=True)
class RunPlan:
    """One scene, resolved: what to build, how to sample it, where to write.

    Attributes
    ----------
    name : str
    packing : Packing
        Any packing (:class:`~mpiforce.model.Packing`); the plan asks only its protocol's members.
    load : Load or NetworkLoad
    sampler : SamplerPlan
    output : OutputPlan
    scene : Scene
        The scene with every default filled in (its text is stored in the run file).
    """

    name: str
    packing: Packing
    load: Load
    sampler: SamplerPlan
    output: OutputPlan
    scene: Scene

    def polytope(self, reference: bool = False) -> ForcePolytope:
        """The loaded ensemble, or with ``reference`` the same scene at ``F = 0``.

        Raises
        ------
        SceneError
            Where the model finds no ensemble (walls too weak for the load, say), naming the scene's key;
            every rank raises it alike.
        """
        return _model(lambda: self.packing.polytope(self.load.reference() if reference else self.load),
                      collective=True)

    @property
    def recorded_rows(self) -> np.ndarray:
        """Flat grain indices ``(z - 1) M + j`` of the recorded ``W``, shape (n_obs,); slots without a grain left out.

        A network records every grain's ``W``, then every force (rows ``n..``; :class:`~mpiforce.model.NetworkPacking`).
        """
        return self.packing.recorded_rows(self.sampler.depths)

    def identity(self) -> dict:
        """What a checkpoint or a finished output must match to belong to this run.

        Keys added later (:data:`~mpiforce.scene.LATER_KEYS`) are left out at the
        values that mean the scene as it was before them, and so is a later sampler
        option that the method does not have (the plan leaves it ``None``).
        """
        values = {k: v for k, v in self.scene.values.items()
                  if not k.startswith("output.") and not (k in LATER_KEYS and v == LATER_KEYS[k])
                  and not (k in LATER_KEYS and k.startswith("sampler.") and v is None)}
        return {"format": CHECKPOINT_FORMAT, "model_version": MODEL_VERSION, "scene": values,
                **self.packing.identity()}

    def memory_need(self, ranks: int = 1) -> MemoryNeed:
        """What one of ``ranks`` ranks needs, from the scene alone (nothing is built).

        Every rank builds the polytopes and gathers every chain's batches and
        traces (:func:`~mpiforce.run.collective.gather_chains`); it runs at
        most ``ceil(chains / ranks)`` chains itself.
        """
        size = self.packing.size()
        s = self.sampler
        sampled = 0 if self.packing.is_single_point() else (2 if s.baseline == "sampled" else 1)
        n_obs = len(self.recorded_rows)
        local = -(-s.chains // ranks)
        f8 = 8
        point = (3 * size.dim + 2 * size.n_constraints) * f8 + 4096  # t, slack, work arrays, the Chain object
        trace = s.trace_draws * n_obs * f8
        batches = 2 * s.batches * (2 * n_obs + 1) * f8
        return MemoryNeed(
            model=max(sampled, 1) * MODEL_BYTES_PER_NONZERO * size.nnz_A + RUNTIME_BYTES,
            slacks=sampled * local * point,
            traces=sampled * (local + 2 * s.chains + 2 * s.chains + s.chains) * trace,
            batches=sampled * (local + 2 * s.chains) * batches,
            checkpoints=min(sampled, 1) * (trace + batches + point))

    def with_output(self, path) -> RunPlan:
        """The same plan writing to ``path`` (``-o``); the scene's own ``output.path`` is kept in its text."""
        return RunPlan(self.name, self.packing, self.load, self.sampler, OutputPlan(str(path), self.output.writer),
                       self.scene)


def _model(make, collective=False):
    """Build a model object; its :class:`ParameterError` is said in the scene's keys.

    ``collective``: every rank builds the same object and fails alike (see :class:`~mpiforce.errors.SceneError`).
    """
    try:
        return make()
    except ParameterError as exc:
        error = SceneError(exc.render(PARAMETER_KEYS))
        error.collective = collective
        raise error from None


def plan_scene(scene: Scene) -> RunPlan:
    """Resolve a schema-checked scene into a :class:`RunPlan`.

    Raises
    ------
    SceneError
        For physics no ensemble satisfies, naming the scene's key.
    """
    cls = PACKINGS[scene.kind]
    packing_values = scene.section("packing")
    packing_values.pop("kind")
    packing = _model(lambda: cls.from_parameters(packing_values, read_network_file))
    load = _model(lambda: cls.load_class(**scene.section("load")))
    # The packing's own defaults (width 2L + 1, the lateral sum of its sides) go into the scene's text.
    filled = {f"packing.{key}": getattr(packing, key) for key, value in packing_values.items()
              if value is None and getattr(packing, key, None) is not None}
    return _resolved(scene, packing, load, filled)


# The sampler's sparse fixed moves: option, its default by packing, the packing's member that says it has them.
_HEXAGONAL_RING = "the hexagonal packing with periodic sides, one lateral sum per layer and pegs"
_SPARSE_MOVES = (("wheels", default_wheels, "has_wheel_moves",
                  f"{_HEXAGONAL_RING}, and the rectangular packing of 4 layers or more,"),
                 ("layer_modes", default_layer_modes, "has_layer_modes", _HEXAGONAL_RING))


def _resolved(scene: Scene, packing, load, filled: dict) -> RunPlan:
    """The plan of a scene whose packing and load are built: the sampler's and the output's defaults."""
    scene = scene.with_values(**filled)
    s = scene.section("sampler")
    baseline = s["baseline"]
    if baseline == "auto":
        baseline = "exact-symmetry" if packing.exact_baseline(load) is not None else "sampled"
    declared = [o.name for o in sampler_class(s["method"]).options]
    if s["slow_directions"] is None:  # by packing, for a method that has them (the scene's text holds 0 otherwise)
        s["slow_directions"] = SLOW_DIRECTIONS.get(packing.kind, 0) if "slow_directions" in declared else 0
        scene = scene.with_values(**{"sampler.slow_directions": s["slow_directions"]})
    for key, default, has, where in _SPARSE_MOVES:
        if key in declared and s[key] is None:  # by packing (the scene's text holds the number)
            s[key] = default(packing)
            scene = scene.with_values(**{f"sampler.{key}": s[key]})
        if s.get(key) and not getattr(packing, has, False):
            raise SceneError(f"sampler.{key} = {s[key]} applies to {where} only (set it to 0)")
    depths = tuple(range(1, packing.layers + 1)) if s.get("layers") is None else tuple(s["layers"])
    sampler = SamplerPlan(method=s["method"], chains=s["chains"], sweeps=s["sweeps"], burn_in=s["burn_in"],
                          seed=s["seed"], baseline=baseline, depths=depths, batches=s["batches"],
                          refresh_every=s["refresh_every"], trace_draws=s["trace_draws"],
                          checkpoint_every=s["checkpoint_every"], options={k: s[k] for k in declared},
                          target_G_err=s["target_G_err"],
                          max_sweeps=s["max_sweeps"], start=s["start"])
    output = OutputPlan(path=scene["output.path"], writer=scene["output.writer"])
    return RunPlan(name=scene["name"], packing=packing, load=load, sampler=sampler, output=output, scene=scene)


def load_scene(path, overrides=(), allow_reference: bool = False) -> RunPlan:
    """Read a scene file, apply ``--set`` overrides, check it and resolve it into a :class:`RunPlan`.

    Parameters
    ----------
    path : str or Path
    overrides : iterable of str
        ``KEY=VALUE`` strings, as given to ``--set``.
    allow_reference : bool
        Accept ``load.overload = 0``, the reference ensemble (for ``export``).
    """
    return plan_scene(read_scene(path, overrides, allow_reference=allow_reference))
