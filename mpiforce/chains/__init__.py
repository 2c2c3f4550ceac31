"""Chains layer: seeded Markov chains on a polytope, spread over MPI ranks.

Dependency rule: may use ``model`` and ``kernels``; never opens files.  The
MPI communicator is always passed in (anything with ``rank``, ``size`` and
mpi4py's lower-case collectives), never taken from ``MPI.COMM_WORLD`` here.
"""

from .accumulate import BatchWelford, ThinnedTrace, merge_welford
from .run import Chain, ChainRunner, ChainSettings, chain_seed, chains_of_rank, gather_chains, run_chains
from .samplers import METHODS, ChainState, make_sampler

__all__ = [
    "BatchWelford", "Chain", "ChainRunner", "ChainSettings", "ChainState", "METHODS", "ThinnedTrace",
    "chain_seed", "chains_of_rank", "gather_chains", "make_sampler", "merge_welford", "run_chains",
]
