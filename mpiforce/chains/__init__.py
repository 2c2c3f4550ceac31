"""Chains layer: seeded Markov chains on a polytope, spread over MPI ranks.

Dependency rule: may use ``model`` and ``kernels``; never opens files.  The
MPI communicator is always passed in (anything with ``rank``, ``size`` and
mpi4py's lower-case collectives), never taken from ``MPI.COMM_WORLD`` here.
"""

from .accumulate import BatchWelford, merge_welford
from .run import ChainResult, ChainSettings, chain_seed, chains_of_rank, gather_chain_results, run_chains
from .samplers import METHODS, ChainState, make_sampler

__all__ = [
    "BatchWelford", "ChainResult", "ChainSettings", "ChainState", "gather_chain_results", "METHODS", "chain_seed",
    "chains_of_rank", "make_sampler", "merge_welford", "run_chains",
]
