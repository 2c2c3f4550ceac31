"""Seeded chains of one ensemble: advance and snapshot.

Every chain has a *global* index ``c``; its random stream is
``SeedSequence(seed, spawn_key=(ensemble, c))``.  A chain's trajectory
depends only on its seed and on its own sweep counter: blocks of sweeps end
at boundaries that are functions of the sweep index alone (the end of
burn-in, slack refreshes, batch and trace boundaries, the random-number
budget).  So a chain gives the same numbers whichever rank runs it, however
often it is stopped at a block boundary and resumed, and merging chains in
order of ``c`` makes results independent of the number of ranks (the
gathering itself is the run layer's: ``mpiforce.run.collective``).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from .accumulate import BatchWelford, ThinnedTrace
from .directions import slow_directions
from ..kernels import Recorder
from .samplers import ChainState, make_sampler
from .settings import ChainSettings
from .starts import start_point


def chain_seed(seed: int, ensemble: int, chain: int) -> np.random.SeedSequence:
    """Seed of global chain ``chain`` of ensemble ``ensemble`` (0 loaded, 1 reference)."""
    return np.random.SeedSequence(seed, spawn_key=(ensemble, chain))


def chains_of_rank(n_chains: int, rank: int, size: int) -> range:
    """Contiguous block of global chain indices that ``rank`` of ``size`` runs.

    Works for any ``n_chains`` and ``size``; some ranks may get none.
    """
    base, extra = divmod(n_chains, size)
    start = rank * base + min(rank, extra)
    return range(start, start + base + (1 if rank < extra else 0))


class Chain:
    """One Markov chain: the sampler state, its accumulators and counters.

    Attributes
    ----------
    index, ensemble : int
        Global chain index; 0 for the loaded ensemble, 1 for the reference.
    state : ChainState
    batches : BatchWelford
        Welford summaries of the recorded ``W``, batch by batch.
    trace : ThinnedTrace
        Thinned draws of the recorded ``W``.
    done : int
        Sweeps done, burn-in included.
    steps : int
        Markov steps taken, burn-in included.
    max_drift : float
        Largest relative slack drift seen at a recomputation.
    max_violation : float
        Largest relative violation ``-s / scale`` of any point checked
        (negative: strictly inside).
    degenerate, accepted : int
        Degenerate chords, and accepted moves, over the recorded sweeps.
    adapt_round : int
        Ball-walk radius adaptations made (burn-in only).
    pilot : ThinnedTrace or None
        Thinned points ``t`` of the second half of burn-in, from which the slow
        directions are learned; None when there is none (other methods,
        ``slow_directions = 0``, or once the directions are learned).
    start_W : ndarray, shape (n_obs,) or None
        The recorded ``W`` at the chain's starting point (the drift guard
        compares each chain with its own start); None for a chain restored
        from a checkpoint written before it was kept.
    resume_point : dict or None
        :meth:`to_arrays` of the chain at the start of the last block, where
        :meth:`ChainRunner.advance` ended that block early at its ``until``;
        the checkpoint to continue from (None: the chain's state itself).
    """

    def __init__(self, index, ensemble, state, n_obs, settings, start_W=None):
        self.index, self.ensemble, self.state = index, ensemble, state
        self.start_W = start_W
        self.batches = BatchWelford(n_obs, 2 * settings.n_batches)
        self.trace = ThinnedTrace(n_obs, settings.trace_draws)
        self.pilot = ThinnedTrace(len(state.t), ChainSettings.PILOT_DRAWS) if settings.learns_directions else None
        self.done = self.steps = self.degenerate = self.accepted = self.adapt_round = 0
        self.max_drift, self.max_violation = 0.0, -math.inf
        self.resume_point = None

    _COUNTERS = ("index", "ensemble", "done", "steps", "degenerate", "accepted", "adapt_round",
                 "max_drift", "max_violation")

    def to_arrays(self) -> dict:
        """Everything needed to continue the chain bit for bit, as named arrays."""
        meta = {k: getattr(self, k) for k in self._COUNTERS}
        meta["radius"] = self.state.radius
        meta["rng"] = self.state.rng.bit_generator.state
        arrays = {"t": self.state.t, "slack": self.state.slack,
                  "meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)}
        arrays.update(self.batches.to_arrays("batch_"))
        arrays.update(self.trace.to_arrays("trace_"))
        arrays.update(directions=self.state.directions, A_directions=self.state.A_directions)
        if self.start_W is not None:
            arrays["start_W"] = self.start_W
        if self.pilot is not None:
            arrays.update(self.pilot.to_arrays("pilot_"))
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict) -> Chain:
        meta = json.loads(bytes(np.asarray(arrays["meta"], dtype=np.uint8)).decode())
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = meta["rng"]
        chain = cls.__new__(cls)
        chain.state = ChainState(t=np.array(arrays["t"], dtype=float), slack=np.array(arrays["slack"], dtype=float),
                                 rng=rng, radius=float(meta["radius"]),
                                 directions=np.ascontiguousarray(arrays["directions"], dtype=float),
                                 A_directions=np.ascontiguousarray(arrays["A_directions"], dtype=float))
        for k in cls._COUNTERS:
            setattr(chain, k, meta[k])
        chain.batches = BatchWelford.from_arrays(arrays, "batch_")
        chain.trace = ThinnedTrace.from_arrays(arrays, "trace_")
        chain.pilot = ThinnedTrace.from_arrays(arrays, "pilot_") if "pilot_values" in arrays else None
        chain.start_W = np.array(arrays["start_W"], dtype=float) if "start_W" in arrays else None
        chain.resume_point = None
        return chain


class ChainRunner:
    """Advances chains of one ensemble of one polytope.

    Parameters
    ----------
    polytope : ForcePolytope
    settings : ChainSettings
    ensemble : int
        0 for the loaded ensemble, 1 for the reference one.
    record_rows : ndarray of int, shape (n_obs,)
        Rows of ``C`` (flat grain indices) to record.
    """

    def __init__(self, polytope, settings: ChainSettings, ensemble: int, record_rows):
        self.polytope, self.settings, self.ensemble = polytope, settings, ensemble
        self.sampler = make_sampler(settings.method, polytope, **settings.sampler_options)
        rows = np.asarray(record_rows)
        # W from the slacks where the model says how (a few nonzeros a grain), else from t.
        self.from_slack = polytope.W_from_slack is not None
        R, w0 = polytope.W_from_slack if self.from_slack else (polytope.C, polytope.w0)
        R = R[rows]
        self._R = R
        self.c_parts = (np.ascontiguousarray(R.indptr, dtype=np.int64),
                        np.ascontiguousarray(R.indices, dtype=np.int64),
                        np.ascontiguousarray(R.data, dtype=np.float64))
        self.w0 = np.ascontiguousarray(w0[rows], dtype=np.float64)
        self.work = np.zeros(len(self.w0))
        self._pilot_parts: tuple | None = None

    def new_chain(self, index: int, at=None) -> Chain:
        """Chain ``index`` at its start (:func:`~mpiforce.chains.starts.start_point`), before its first sweep.

        ``at``: start there instead (no linear programme; for a chain about to
        be overwritten by its checkpoint).
        """
        s = self.settings
        seq = chain_seed(s.seed, self.ensemble, index)
        t = start_point(self.polytope, s.start, seq.spawn(1)[0]) if at is None else np.array(at, dtype=float)
        rng = np.random.Generator(np.random.PCG64(seq))
        state = self.sampler.init(t, rng)
        start_W = self._R @ (state.slack if self.from_slack else state.t) + self.w0
        return Chain(index, self.ensemble, state, len(self.w0), s, start_W=np.asarray(start_W, dtype=float))

    def total(self) -> int:
        return self.settings.burn_in + self.settings.sweeps

    def _pilot_recorder(self, chain) -> Recorder:
        """Records ``t`` itself into the chain's pilot trace (and a scratch Welford batch) during burn-in."""
        d = len(chain.state.t)
        if self._pilot_parts is None:
            self._pilot_parts = (*_identity_rows(d), np.zeros(d), np.zeros(1), np.zeros(d), np.zeros(d), np.zeros(d))
        indptr, indices, data, w0, count, mean, m2, work = self._pilot_parts
        return Recorder(indptr, indices, data, w0, count, mean, m2, work, chain.pilot.values, chain.pilot.thin,
                        chain.done - self.settings.pilot_start, False)

    def _learn_directions(self, chain) -> None:
        """At the end of burn-in: the slow directions from the pilot, frozen in the chain's state."""
        pilot, s = chain.pilot, self.settings
        lag = s.options["slow_lag"]
        lag_sweeps = lag if lag is not None else s.burn_in // 400
        U = slow_directions(pilot.used(), max(1, round(lag_sweeps / pilot.thin)), s.n_directions)
        chain.state.directions = U
        chain.state.A_directions = np.ascontiguousarray((self.polytope.A @ U.T).T) if len(U) \
            else np.zeros((0, len(chain.state.slack)))
        chain.pilot = None

    def warm_up(self) -> None:
        """Compile the kernels (or load them from numba's cache): a throwaway chain of 2 sweeps.

        Run it before a clock starts, so that timings do not count compilation.
        A single-point polytope needs nothing.
        """
        if self.polytope.is_single_point:
            return
        s = self.settings
        # Every option as the run's (the kernels compile for the same types), but no slow directions to learn.
        no_pilot = {"slow_directions": 0} if "slow_directions" in s.options else {}
        settings = dataclasses.replace(s, sweeps=2, burn_in=1, seed=0, n_batches=1, refresh_every=1, trace_draws=2,
                                       start="interior", options={**s.options, **no_pilot})
        probe = ChainRunner(self.polytope, settings, 0, np.arange(1))
        probe.advance(probe.new_chain(0))

    def advance(self, chain: Chain, until: int | None = None, should_stop=None, on_block=None) -> bool:
        """Run ``chain`` to ``until`` sweeps (default: burn-in plus sweeps).

        Parameters
        ----------
        should_stop : callable, optional
            Checked before every block; when it returns True the chain stops
            at that block boundary.
        on_block : callable, optional
            Called with the chain after every block (progress, checkpoints).

        Returns
        -------
        bool
            True if the chain reached ``until``.
        """
        s = self.settings
        until = self.total() if until is None else until
        sampler = self.sampler
        chain.resume_point = None
        adapt = getattr(sampler, "adapt", None)  # only the ball walk adapts
        adaptive = adapt is not None
        while chain.done < until:
            if should_stop is not None and should_stop():
                return False
            recording = chain.done >= s.burn_in
            record = None
            if recording:
                k = chain.done - s.burn_in
                batch, batch_end = chain.batches.open_batch()
                trace_end = chain.trace.open_rows()
                stop = s.burn_in + min(batch_end, trace_end)
                record = Recorder(*self.c_parts, self.w0, chain.batches.count[batch:batch + 1],
                                  chain.batches.mean[batch], chain.batches.m2[batch], self.work,
                                  chain.trace.values, chain.trace.thin, k, self.from_slack)
            elif chain.pilot is not None and chain.done >= s.pilot_start:
                stop = min(s.burn_in, s.pilot_start + chain.pilot.open_rows())
                record = self._pilot_recorder(chain)
            else:
                stop = s.burn_in if chain.pilot is None else s.pilot_start
            next_refresh = (chain.done // s.refresh_every + 1) * s.refresh_every
            block = min(stop, next_refresh, until) - chain.done
            block = min(block, sampler.max_block())
            if chain.done + block == until < min(stop, next_refresh) and block < sampler.max_block():
                # ``until`` cuts a block short (the end of a run or a round): a block's random numbers are
                # drawn together, so a later continuation must start from the block's beginning to be bit for
                # bit the run that never stopped here.  The chain's state there is its resume point.
                chain.resume_point = {k: np.array(v, copy=True) for k, v in chain.to_arrays().items()}
            if adaptive and not recording:
                block = 1
            info = sampler.step(chain.state, block, record)
            chain.steps += info.steps
            if recording:
                chain.degenerate += info.degenerate
                chain.accepted += info.accepted
                chain.batches.recorded += block
                chain.trace.recorded += block
            elif record is not None:
                assert chain.pilot is not None  # a recorder before the burn-in's end is the pilot's
                chain.pilot.recorded += block
            elif adapt is not None:
                adapt(chain.state, info.accepted / info.steps, chain.adapt_round)
                chain.adapt_round += 1
            chain.done += block
            if chain.pilot is not None and chain.done == s.burn_in:
                self._learn_directions(chain)
            if chain.done % s.refresh_every == 0 or chain.done == self.total():
                drift, violation = sampler.refresh(chain.state)
                chain.max_drift = max(chain.max_drift, drift)
                chain.max_violation = max(chain.max_violation, violation)
            if on_block is not None:
                on_block(chain)
        return True


def _identity_rows(d):
    return (np.arange(d + 1, dtype=np.int64), np.arange(d, dtype=np.int64), np.ones(d))


def run_chains(polytope, settings: ChainSettings, chain_ids, ensemble: int, record_rows,
               progress=None) -> list[Chain]:
    """Run the chains ``chain_ids`` of one ensemble to the end, on this process."""
    runner = ChainRunner(polytope, settings, ensemble, record_rows)
    out = []
    for c in chain_ids:
        chain = runner.new_chain(c)
        runner.advance(chain, on_block=progress)
        out.append(chain)
    return out
