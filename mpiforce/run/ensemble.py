"""The chains of one ensemble on this rank, with their checkpoints, and their pooling over all ranks."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from ..analysis.convergence import TraceDiagnostics
from ..analysis.diagnostics import EnsembleSummary, estimate_ensemble, exact_summary
from ..chains import Chain, ChainRunner, chains_of_rank
from ..store import CheckpointError
from .collective import gather_chains, max_over_ranks


class RankChains:
    """The chains of one ensemble that this rank runs, and their checkpoints.

    Parameters
    ----------
    polytope : ForcePolytope
    sampler : SamplerPlan
    ensemble : int
        0 for the loaded ensemble, 1 for the reference one.
    rows : ndarray of int
        Recorded grains.
    comm : communicator
    ckpt : Checkpoint
    resume : bool
        Restore each chain from its checkpoint (a missing one starts from its seed).
    """

    def __init__(self, polytope, sampler, ensemble, rows, comm, ckpt, resume):
        self.polytope, self.ensemble, self.comm, self.ckpt = polytope, ensemble, comm, ckpt
        self.runner = ChainRunner(polytope, sampler.chain_settings(), ensemble, rows)
        self.n_chains = sampler.chains
        self.every = sampler.checkpoint_every
        mine = chains_of_rank(self.n_chains, comm.rank, comm.size)
        self.local = [self._restore(c) if resume else self.runner.new_chain(c) for c in mine]
        self.saved = {c.index: c.done for c in self.local}

    def _restore(self, index):
        """Chain ``index`` from its checkpoint (checked against this run), or from its seed if it has none."""
        chain = checkpointed_chain(self.runner, self.ckpt, self.ensemble, index)
        return self.runner.new_chain(index) if chain is None else chain

    @property
    def sampled(self) -> bool:
        return not self.polytope.is_single_point

    def furthest(self) -> int:
        """Most sweeps done by any chain of this ensemble, over all ranks."""
        return max_over_ranks(self.comm, max((c.done for c in self.local), default=0))

    def run(self, until, should_stop, progress) -> None:
        """Advance every local chain to ``until`` sweeps, checkpointing as it goes."""
        def on_block(chain):
            if progress is not None:
                progress(chain)
            if chain.done // self.every > self.saved[chain.index] // self.every:
                self.save(chain)

        for chain in self.local:
            if chain.done < until:
                reached = self.runner.advance(chain, until=until, should_stop=should_stop, on_block=on_block)
                chain.max_violation = max(chain.max_violation, self.polytope.max_violation(chain.state.t))
                self.save(chain)
                chain.resume_point = None  # on disk now: one copy of a chain's arrays at a time, not one a chain
                if not reached:
                    return

    def save(self, chain) -> None:
        """Checkpoint the chain: its state, or where its last block was cut short, the block's start."""
        if self.saved[chain.index] != chain.done:
            arrays = chain.resume_point if chain.resume_point is not None else chain.to_arrays()
            self.ckpt.save(chain.ensemble, chain.index, arrays)
            self.saved[chain.index] = chain.done

    def gather(self) -> list:
        """Copies of every rank's chains in chain order, on every rank, without their sampler state."""
        return gather_chains(self.comm, [_light(c) for c in self.local])


def _light(chain):
    c = copy.copy(chain)
    c.radius = chain.state.radius
    c.n_directions = len(chain.state.directions)
    c.state = c.resume_point = None
    return c


@dataclass
class Pooled:
    """Both ensembles pooled over all ranks.

    Attributes
    ----------
    chains : list of list of Chain
        Per ensemble, every chain in chain order (empty where not sampled).
    summaries : list of EnsembleSummary
        Loaded, then reference (exact where the baseline is).
    diagnostics : list of TraceDiagnostics or None
        Per sampled ensemble.
    floored : list of ndarray of bool
        Per ensemble, where the traces raised the batch-means MCSE.
    """

    chains: list
    summaries: list
    diagnostics: list
    floored: list


def pool(ensembles: list, rows, exact_reference) -> Pooled:
    """Pool all ranks' chains (a collective call).

    Parameters
    ----------
    ensembles : list of RankChains
        The loaded ensemble, and the reference one where it is sampled.
    rows : ndarray of int
    exact_reference : ndarray or None
        ``<W>`` of the reference ensemble over ``rows`` when it is exact.
    """
    chains: list[list] = [ens.gather() if ens.sampled else [] for ens in ensembles]
    estimates = [estimate_ensemble(c, ens.polytope, rows) for c, ens in zip(chains, ensembles, strict=True)]
    summaries: list[EnsembleSummary] = [e[0] for e in estimates]
    diagnostics: list[TraceDiagnostics | None] = [e[1] for e in estimates]
    floored = [e[2] for e in estimates]
    if len(summaries) == 1:
        summaries.append(exact_summary(exact_reference))
        floored.append(np.zeros(len(rows), bool))
    return Pooled(chains, summaries, diagnostics, floored)


def rhats_and_bulk_ess(pooled: Pooled) -> tuple[list, list]:
    """Every R-hat array and every bulk-ESS array of the sampled ensembles (for the criteria)."""
    rhats, ess = [], []
    for summary, diag in zip(pooled.summaries, pooled.diagnostics, strict=False):
        if summary.exact or diag is None:
            continue
        rhats += [summary.rhat, diag.rhat_rank]
        ess.append(diag.ess_bulk)
    return rhats, ess


def grid(values, rows, shape, fill=np.nan) -> np.ndarray:
    """Values over ``rows`` placed on the ``(L, M)`` grid, ``fill`` elsewhere."""
    out = np.full(shape[0] * shape[1], fill)
    out[rows] = values
    return out.reshape(shape)


def checkpointed_chain(runner: ChainRunner, ckpt, name: int, index: int) -> Chain | None:
    """Chain ``index`` of ``runner`` from its file ``name``-``index`` in ``ckpt``, checked; None if it has none.

    The file must hold a chain of ``runner``'s shapes, its own ensemble and
    index, at most its total sweeps, and no more slow directions than it
    learns (of the polytope's dimension).  ``name`` is the ensemble the file
    is named after (a run's loaded or reference one).

    Raises
    ------
    CheckpointError
        If the file is damaged or belongs to another chain, scene or shape.
    """
    fresh = runner.new_chain(index, at=runner.polytope.t0)  # its shapes; no start's linear programme
    # The slow directions are learned at the end of burn-in: their number is checked below, not their shape.
    shapes = {k: np.shape(v) for k, v in fresh.to_arrays().items() if k not in ("meta", "directions", "A_directions")}
    arrays = ckpt.load(name, index, shapes)
    if arrays is None:
        return None
    path = ckpt.chain_path(name, index)
    try:
        chain = Chain.from_arrays(arrays)
    except (KeyError, ValueError, TypeError) as exc:
        raise CheckpointError(f"{path}: checkpoint file is damaged ({exc.__class__.__name__})") from None
    if (chain.index, chain.ensemble) != (index, runner.ensemble) or not 0 <= chain.done <= runner.total():
        raise CheckpointError(f"{path}: checkpoint file is damaged (its counters say chain {chain.index}, "
                              f"{chain.done} sweeps)")
    U, AU = chain.state.directions, chain.state.A_directions
    K, P = runner.settings.n_directions, runner.polytope
    if U.ndim != 2 or U.shape[1] != P.dim or AU.shape != (len(U), P.n_constraints) \
            or len(U) > K or (len(U) and chain.pilot is not None):
        raise CheckpointError(f"{path}: its slow directions have shape {U.shape}, this run's chains learn up to "
                              f"{K} of dimension {P.dim}; it cannot be resumed")
    return chain
