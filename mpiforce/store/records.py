"""What a run file holds, in memory: :class:`RunResult` and its parts.

A run's result is a :class:`RunResult`: geometry, the response, one
:class:`EnsembleResult` per ensemble (estimates, diagnostics and, where the
ensemble was sampled, its :class:`ChainTables`), and the run's identity.
Their layout in the file is :mod:`~mpiforce.store.layout`'s; the per-grain
statistics of an ensemble are those of :mod:`~mpiforce.store.statistics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..ensembles import ENSEMBLES


@dataclass
class PerRank:
    """The rows of a one-row-per-chain dataset that this rank holds.

    Attributes
    ----------
    shape : tuple
        Shape of the whole dataset, ``(n_chains, ...)``.
    rows : dict
        ``{global chain index: row}``; rows no rank holds are NaN.
    """

    shape: tuple
    rows: dict

    def full(self) -> np.ndarray:
        out = np.full(self.shape, np.nan)
        for index, value in self.rows.items():
            out[index] = value
        return out


@dataclass
class ChainTables:
    """``/chains/<ensemble>``: what each chain of a sampled ensemble ended with.

    Shapes: ``C`` chains, ``B`` batches, ``n`` recorded grains, ``D`` trace
    rows, ``d`` parameters.

    Attributes
    ----------
    sweeps_done, batch_size, trace_thin, trace_draws : ndarray, shape (C,)
        Sweeps done (burn-in included), the Welford batch size, the trace's
        thinning and its number of real draws.
    batch_count : ndarray, shape (C, B)
    batch_mean, batch_m2 : ndarray, shape (C, B, n)
        Each chain's per-batch Welford summaries of ``W``.
    recorded_grains : ndarray of int, shape (n,)
        Flat grain index ``i M + j`` of each recorded ``W``.
    trace : ndarray, shape (C, D, n), or PerRank while writing
        Thinned draws; rows past ``trace_draws`` are NaN.
    final_t : ndarray, shape (C, d), or PerRank while writing
        Each chain's last point.
    radius : ndarray, shape (C,), or None
        The ball walk's frozen radius (ball walk only).
    """

    sweeps_done: np.ndarray
    batch_count: np.ndarray
    batch_mean: np.ndarray
    batch_m2: np.ndarray
    batch_size: np.ndarray
    trace_thin: np.ndarray
    trace_draws: np.ndarray
    recorded_grains: np.ndarray
    trace: object
    final_t: object
    radius: np.ndarray | None = None


@dataclass
class SamplingInfo:
    """Attributes of a sampled ensemble's group: accuracy of the points and the trace's verdicts.

    Attributes
    ----------
    max_slack_drift : float
        Largest relative drift of the incrementally updated slacks.
    max_violation : float
        Worst relative violation ``-s / scale`` of a checked point (negative: inside).
    degenerate_chords : int
    acceptance : float
        Accepted moves per step over the recorded sweeps.
    tau_status : list of str
        Per recorded grain, why ``tau_W`` is or is not given.
    trace_floor_grains : int
        Recorded grains whose ``mcse_W`` the traces raised above the batch
        means (a run short against ``tau``; see ``with_trace_floor``).
    """

    max_slack_drift: float
    max_violation: float
    degenerate_chords: int
    acceptance: float
    tau_status: list
    trace_floor_grains: int = 0


@dataclass
class EnsembleResult:
    """``/ensembles/<name>``: estimates of ``W`` over the packing, each of shape (L, M).

    One attribute ``<name>_W`` per statistic of
    :data:`~mpiforce.store.statistics.STATISTICS` (their meaning is said
    there): those from the Welford batches (``mean_W``, ``mcse_W``,
    ``ess_W``, ``rhat_W``, ``var_W``) in every ensemble, those from the
    traces (``rhat_rank_W``, ``rhat_tail_W``, ``ess_bulk_W``,
    ``ess_tail_W``, ``tau_W``) only in a sampled one, as are ``info`` and
    ``chains``.  Unrecorded grains are NaN.  A new statistic adds its field
    here, with the same name as in the table.
    """

    mean_W: np.ndarray
    mcse_W: np.ndarray
    ess_W: np.ndarray
    rhat_W: np.ndarray
    var_W: np.ndarray
    sampled: bool
    draws: int
    rhat_rank_W: np.ndarray | None = None
    rhat_tail_W: np.ndarray | None = None
    ess_bulk_W: np.ndarray | None = None
    ess_tail_W: np.ndarray | None = None
    tau_W: np.ndarray | None = None
    info: SamplingInfo | None = None
    chains: ChainTables | None = None
    mean_f: np.ndarray | None = None
    mcse_f: np.ndarray | None = None
    P_f: np.ndarray | None = None
    P_f_err: np.ndarray | None = None
    stress: np.ndarray | None = None
    stress_mcse: np.ndarray | None = None


@dataclass
class NetworkGeometry:
    """``/geometry`` of a network run (docs/networks.md): the network itself, beside the ``(1, n)`` grid of ``W``.

    With it, each :class:`EnsembleResult` has ``mean_f`` and ``mcse_f``,
    shape (n_f,): every force in the order of ``force``; ``stress`` (n, 3),
    the mean coarse-grained stress of every grain (``sxx, syy, sxy``), and
    ``stress_mcse`` its MCSE; and,
    where sampled, ``P_f`` and ``P_f_err`` (bins,), the distribution of
    ``f / <f>`` over the grain-grain normal forces on bins centred at ``f_bin``
    (``mpiforce.analysis.network``).

    Attributes
    ----------
    position : ndarray, shape (n, 2)
        Grain centres; grain ``g`` is ``j = g`` of the ``(1, n)`` datasets.
    radius : ndarray, shape (n,)
    external : ndarray, shape (n, 2)
        The file's external force on each grain (the reference load).
    contacts : ndarray of int, shape (c, 2)
    supports : ndarray of int, shape (s,)
    support_normal : ndarray, shape (s, 2)
    normal : ndarray, shape (c + s, 2)
        Unit normal of every contact (from its ``i`` to its ``j``, minimum image) and support (into its grain).
    force : list of str, length n_f
        What each force is: ``"N c3 (4-9)"``, ``"T s0 (grain 2)"``: every
        contact's normal force, then every support's, then (with friction)
        the tangential ones in the same order.
    """

    position: np.ndarray
    radius: np.ndarray
    external: np.ndarray
    contacts: np.ndarray
    supports: np.ndarray
    support_normal: np.ndarray
    normal: np.ndarray
    force: list
    f_bin: np.ndarray | None = None


@dataclass
class RunResult:
    """Everything one run file holds.

    Attributes
    ----------
    x : ndarray, shape (L, M)
        Position of each grain relative to the loaded one.
    z : ndarray of int, shape (L,)
        Depths 1..L.
    recorded : ndarray of bool, shape (L,)
        Which depths were recorded.
    G, G_err : ndarray, shape (L, M)
        Mean response and its one-sigma Monte Carlo error.
    loaded, reference : EnsembleResult
    scene : str
        The scene as TOML, every default filled in.
    identity : str
        What a checkpoint or a later ``--resume`` must match.
    version : str
    ranks, segments, steps : int
    wall_seconds : float
    baseline, writer, estimator, stop_reason, method : str
    warnings : list of str
    """

    x: np.ndarray
    z: np.ndarray
    recorded: np.ndarray
    G: np.ndarray
    G_err: np.ndarray
    loaded: EnsembleResult
    reference: EnsembleResult
    scene: str
    identity: str
    version: str
    ranks: int
    wall_seconds: float
    segments: int
    steps: int
    baseline: str
    writer: str
    estimator: str
    stop_reason: str
    method: str
    warnings: list = field(default_factory=list)
    network: NetworkGeometry | None = None

    @property
    def ensembles(self) -> dict:
        """``{"loaded": ..., "reference": ...}``."""
        return {name: getattr(self, name) for name in ENSEMBLES}

    @property
    def x_order(self) -> np.ndarray:
        """Per layer, the grains in order of increasing ``x``, shape (L, M): ``x[i, x_order[i]]`` is sorted.

        ``x`` is in lattice order and wraps at the seam; plot ``x[i, x_order[i]]``
        against ``G[i, x_order[i]]``.  Stored as ``/geometry/x_order``.
        """
        return np.argsort(self.x, axis=1, kind="stable")
