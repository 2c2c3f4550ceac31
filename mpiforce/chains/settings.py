"""What a chain is run with: :class:`ChainSettings`, a scene's sampler settings as the chains need them.

The method, the sweeps and burn-in, the seed, the batches, the slack
refreshes, the trace's length, the start, and the method's own options
(resolved against the sampler's declaration,
:func:`~mpiforce.chains.samplers.resolve_options`); the options the chains
use themselves, not the sampler (:data:`CHAIN_OPTIONS`: the slow
directions, learned in burn-in).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .samplers import resolve_options

# Options of coordinate moves the chains use themselves (they learn the slow directions in burn-in).
CHAIN_OPTIONS = ("slow_directions", "slow_lag")


@dataclass(frozen=True, init=False)
class ChainSettings:
    """Sampler settings of a scene, as the chains need them.

    Built by keyword: ``ChainSettings(method, sweeps, burn_in, seed, n_batches=..., **options)``,
    where ``options`` are the method's own (:attr:`~mpiforce.chains.samplers._Sampler.options`, for
    coordinate moves ``scan``, ``overrelaxation``, ``slow_directions``, ``slow_lag``), each with its
    declared default when not given; an option of another method is refused (ValueError).

    ``slow_directions`` (coordinate moves): ``K`` tICA directions learned
    from the second half of burn-in (:mod:`~mpiforce.chains.directions`),
    with lag ``slow_lag`` sweeps (default ``burn_in // 400``, at least one
    pilot draw); one chord along each after every recorded sweep.  0 (the
    default here) turns them off.  A chain keeps only the directions whose
    implied timescale its pilot spans at least 20 times, in at least 64
    draws (:func:`~mpiforce.chains.directions.slow_directions`): from a
    shorter pilot they are noise that costs a dense chord per sweep
    (measured: studies/results/speed_slow_directions.md), so a short
    burn-in learns fewer or none, and the run's warnings say so in a note
    (``mpiforce.analysis.criteria.learning_note``).  A scene's default depends on its packing
    (``mpiforce.run.plan.SLOW_DIRECTIONS``).

    Attributes
    ----------
    method : str
    sweeps, burn_in, seed, n_batches, refresh_every, trace_draws : int
    options : dict
        ``{name: value}`` of every option of ``method``.
    """

    method: str
    sweeps: int
    burn_in: int
    seed: int
    n_batches: int = 32
    refresh_every: int = 50
    trace_draws: int = 512
    start: str = "dispersed"
    options: dict = field(default_factory=dict)

    def __init__(self, method: str, sweeps: int, burn_in: int, seed: int, *, n_batches: int = 32,
                 refresh_every: int = 50, trace_draws: int = 512, start: str = "dispersed",
                 options: dict | None = None, **given):
        for name, value in (("method", method), ("sweeps", sweeps), ("burn_in", burn_in), ("seed", seed),
                            ("n_batches", n_batches), ("refresh_every", refresh_every),
                            ("trace_draws", trace_draws), ("start", start),
                            ("options", resolve_options(method, {**(options or {}), **given}))):
            object.__setattr__(self, name, value)

    @property
    def pilot_start(self) -> int:
        """First burn-in sweep whose point the slow-direction pilot keeps."""
        return self.burn_in // 2

    @property
    def n_directions(self) -> int:
        """``K``, the slow directions the chains learn in burn-in (0: none; only coordinate moves have them)."""
        return self.options.get("slow_directions") or 0

    @property
    def learns_directions(self) -> bool:
        return self.n_directions > 0

    @property
    def sampler_options(self) -> dict:
        """The options the sampler's constructor takes (the chains' own, the slow directions, left out)."""
        return {k: v for k, v in self.options.items() if k not in CHAIN_OPTIONS}

    # Most pilot draws kept (the pilot's thinning doubles when full).
    PILOT_DRAWS = 1024
