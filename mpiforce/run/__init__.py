"""Run layer: one scene, end to end, on the ranks of a communicator.

Dependency rule: may use every layer below (model, kernels, chains, store,
analysis) and the scene schema; never the command line.  The communicator
is always passed in.

- :mod:`~mpiforce.run.plan`: a scene resolved into a typed, immutable :class:`RunPlan`;
- :mod:`~mpiforce.run.collective`: decisions on rank 0 or on every rank, maxima, gathering, the job-wide stop;
- :mod:`~mpiforce.run.memory`: a run that would not fit in memory is refused before anything is built;
- :mod:`~mpiforce.run.output`: the output's lock and the checks before a run;
- :mod:`~mpiforce.run.ensemble`: the chains of a rank with their checkpoints, and their pooling;
- :mod:`~mpiforce.run.assemble`: pooled chains to the run's result;
- :mod:`~mpiforce.run.progress`: start-up stages and progress over all ranks' chains;
- :mod:`~mpiforce.run.driver`: :func:`run_scene`.
"""

from .collective import JobStop, on_every_rank
from .driver import EXIT_STOPPED, RunOutcome, run_scene
from .memory import check_export_memory, check_memory
from .plan import MemoryNeed, OutputPlan, RunPlan, SamplerPlan, load_scene, plan_scene

__all__ = ["EXIT_STOPPED", "JobStop", "MemoryNeed", "OutputPlan", "RunOutcome", "RunPlan", "SamplerPlan", "check_export_memory",
           "check_memory", "load_scene", "on_every_rank", "plan_scene", "run_scene"]
