"""Chains layer: seeded Markov chains on a polytope, their accumulators and checkpoints' contents.

Dependency rule: may use ``model`` and ``kernels``; never opens files and
never talks MPI (the run layer spreads chains over ranks and gathers them).

- :mod:`~mpiforce.chains.chain`: a seeded chain, its snapshot, and the runner that advances it block by block;
- :mod:`~mpiforce.chains.settings`: what a chain is run with (:class:`ChainSettings`);
- :mod:`~mpiforce.chains.samplers`: the three samplers, and their registry;
- :mod:`~mpiforce.chains.options`: a sampler's scene options (:class:`Option`), declared once;
- :mod:`~mpiforce.chains.starts`: where the chains start; :mod:`~mpiforce.chains.directions`: the slow
  directions (tICA); :mod:`~mpiforce.chains.accumulate`: batch Welford accumulators and thinned traces.
"""

from .accumulate import BatchWelford, ThinnedTrace, merge_many, merge_welford
from .chain import Chain, ChainRunner, chain_seed, chains_of_rank, run_chains
from .options import Option
from .samplers import (DEFAULT_METHOD, METHODS, SAMPLERS, SCANS, ChainState, StepInfo, all_options,
                       describe_options, make_sampler, resolve_options, sampler_class)
from .settings import ChainSettings
from .starts import STARTS, start_point

__all__ = [
    "BatchWelford", "Chain", "ChainRunner", "ChainSettings", "ChainState", "DEFAULT_METHOD", "METHODS", "Option",
    "SAMPLERS", "SCANS", "STARTS", "StepInfo", "ThinnedTrace", "all_options", "chain_seed", "chains_of_rank",
    "describe_options", "make_sampler", "merge_many", "merge_welford", "resolve_options", "run_chains",
    "sampler_class", "start_point",
]
