"""Chains layer: seeded Markov chains on a polytope, their accumulators and checkpoints' contents.

Dependency rule: may use ``model`` and ``kernels``; never opens files and
never talks MPI (the run layer spreads chains over ranks and gathers them).
"""

from .accumulate import BatchWelford, ThinnedTrace, merge_many, merge_welford
from .chain import Chain, ChainRunner, ChainSettings, chain_seed, chains_of_rank, run_chains
from .samplers import METHODS, SCANS, ChainState, StepInfo, make_sampler
from .starts import STARTS, start_point

__all__ = [
    "BatchWelford", "Chain", "ChainRunner", "ChainSettings", "ChainState", "METHODS", "SCANS", "STARTS", "StepInfo",
    "ThinnedTrace", "chain_seed", "chains_of_rank", "make_sampler", "merge_many", "merge_welford", "run_chains", "start_point",
]
