"""Run seeded chains of one ensemble, and gather them across ranks.

Every chain has a *global* index ``c``; its random stream is
``SeedSequence(seed, spawn_key=(ensemble, c))``, the ``c``-th child of the
ensemble's child of the scene seed.  A chain's result therefore does not
depend on which rank ran it, and merging in order of ``c`` makes the merged
result independent of the number of ranks.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .accumulate import BatchWelford
from .samplers import Recorder, make_sampler

ENSEMBLES = ("loaded", "reference")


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


@dataclass
class ChainResult:
    """What one finished chain reports.

    Attributes
    ----------
    chain : int
        Global chain index.
    batches : BatchWelford
        Welford summaries of the recorded ``W``, batch by batch.
    steps : int
        Markov steps taken, burn-in included.
    max_drift : float
        Largest relative slack drift seen at a recomputation.
    max_violation : float
        Largest relative constraint violation ``-s / scale`` of any point
        checked (negative: strictly inside).
    degenerate, accepted : int
        Degenerate chords (hit-and-run) or accepted proposals (ball walk),
        over the recorded sweeps.
    radius : float
        Frozen ball-walk radius (NaN for other methods).
    t : ndarray, shape (d,)
        Final point.
    """

    chain: int
    batches: BatchWelford
    steps: int
    max_drift: float
    max_violation: float
    degenerate: int
    accepted: int
    radius: float
    t: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class ChainSettings:
    """Sampler settings of a scene, as the chains need them."""

    method: str
    sweeps: int
    burn_in: int
    seed: int
    n_batches: int = 32
    refresh_every: int = 50


def run_chains(polytope, settings: ChainSettings, chain_ids, ensemble: int, record_rows,
               progress=None) -> list[ChainResult]:
    """Run the chains ``chain_ids`` of one ensemble on this process.

    Parameters
    ----------
    polytope : ForcePolytope
    settings : ChainSettings
    chain_ids : iterable of int
        Global chain indices.
    ensemble : int
        0 for the loaded ensemble, 1 for the reference one.
    record_rows : ndarray of int, shape (n_obs,)
        Rows of ``C`` (flat grain indices) to record.
    progress : callable, optional
        Called with ``(chain, sweeps_done, sweeps_total)`` after every block.

    Returns
    -------
    list of ChainResult
    """
    sampler = make_sampler(settings.method, polytope)
    C = polytope.C[record_rows]
    c_indptr = np.ascontiguousarray(C.indptr, dtype=np.int64)
    c_indices = np.ascontiguousarray(C.indices, dtype=np.int64)
    c_data = np.ascontiguousarray(C.data, dtype=np.float64)
    w0 = np.ascontiguousarray(polytope.w0[record_rows], dtype=np.float64)
    work = np.zeros(len(record_rows))
    total = settings.burn_in + settings.sweeps
    results = []
    for c in chain_ids:
        rng = np.random.Generator(np.random.PCG64(chain_seed(settings.seed, ensemble, c)))
        state = sampler.init(polytope.t0, rng)
        batches = BatchWelford.empty(settings.sweeps, len(record_rows), settings.n_batches)
        done = steps = degenerate = accepted = 0
        max_drift, max_violation = 0.0, -math.inf
        adapt_round = 0
        adaptive = hasattr(sampler, "adapt")
        while done < total:
            recording = done >= settings.burn_in
            if recording:
                k = done - settings.burn_in
                batch = batches.batch_of(k)
                stop = settings.burn_in + batches.batch_end(batch, settings.sweeps)
            else:
                stop = settings.burn_in
            next_refresh = (done // settings.refresh_every + 1) * settings.refresh_every
            block = min(stop, next_refresh) - done
            block = min(block, sampler.max_block())
            if adaptive and not recording:
                block = 1
            record = None
            if recording:
                record = Recorder(c_indptr, c_indices, c_data, w0,
                                  batches.count[batch:batch + 1], batches.mean[batch],
                                  batches.m2[batch], work)
            info = sampler.step(state, block, record)
            steps += info["steps"]
            if recording:
                degenerate += info["degenerate"]
                accepted += info["accepted"]
            elif adaptive:
                sampler.adapt(state, info["accepted"] / info["steps"], adapt_round)
                adapt_round += 1
            done += block
            if done % settings.refresh_every == 0 or done == total:
                drift, violation = sampler.refresh(state)
                max_drift = max(max_drift, drift)
                max_violation = max(max_violation, violation)
            if progress is not None:
                progress(c, done, total)
        results.append(ChainResult(c, batches, steps, max_drift, max_violation, degenerate,
                                   accepted, state.radius, state.t.copy()))
    return results


def gather_chain_results(comm, local: list[ChainResult]) -> list[ChainResult]:
    """All chains of all ranks, on every rank, in order of global chain index."""
    everything = comm.allgather(local) if comm.size > 1 else [local]
    merged = [r for part in everything for r in part]
    return sorted(merged, key=lambda r: r.chain)


class ProgressLine:
    """Prints one progress line to ``stream`` at most every ``every`` seconds."""

    def __init__(self, label: str, n_chains: int, stream, every: float = 10.0):
        self.label, self.n_chains, self.stream, self.every = label, n_chains, stream, every
        self.start = self.last = time.monotonic()

    def __call__(self, chain, done, total):
        now = time.monotonic()
        if now - self.last >= self.every:
            self.last = now
            print(f"mpiforce: {self.label} chain {chain + 1}/{self.n_chains}: "
                  f"sweep {done}/{total} ({now - self.start:.0f} s)", file=self.stream, flush=True)
