"""Harness layer: what benchmarks, science scripts and tests need beside a run.

Dependency rule: may use every layer below the command line (model,
chains, store, analysis, run); nothing imports it but scripts and tests.

- :mod:`~mpiforce.harness.timing`: CPU time per sweep, sweeps for a budget (compilation excluded);
- :mod:`~mpiforce.harness.replicas`: replicas and timed chains in this process (interleaved too), mixing summaries;
- :mod:`~mpiforce.harness.tables`: a result's table and figure, with the command that made them;
- :mod:`~mpiforce.harness.exact`: exact centroids of small polytopes (the tests' exact answers);
- :mod:`~mpiforce.harness.fluctuations`: ``W`` against ``delta``, the horizontal-force fluctuations;
- :mod:`~mpiforce.harness.runs`: a finished run file as the science scripts use it.
"""

from .exact import exact_centroid, exact_mean_W, vertex_centroid
from .runs import RunFile
from .replicas import (Replica, geometric_checkpoints, mixing_summary, run_chains_timed, run_interleaved, run_replica,
                       running_mean, slowest_w)
from .tables import command_line, markdown_table, pyplot, save_figure, write_table
from .timing import chain_seconds_per_sweep, cpu_seconds, seconds_per_sweep, sweeps_for

__all__ = ["Replica", "RunFile", "chain_seconds_per_sweep", "command_line", "cpu_seconds", "exact_centroid",
           "exact_mean_W", "geometric_checkpoints", "markdown_table", "mixing_summary", "pyplot", "run_chains_timed",
           "run_interleaved", "run_replica", "running_mean", "save_figure", "seconds_per_sweep", "slowest_w",
           "sweeps_for", "vertex_centroid", "write_table"]
