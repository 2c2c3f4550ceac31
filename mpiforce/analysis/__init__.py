"""Analysis layer: estimates, diagnostics, convergence criteria, the response, its features, the report.

Dependency rule: numpy, scipy, matplotlib (and arviz for the export only); the results of
``chains`` (accumulators, chains) and ``model`` (polytopes) as inputs; files
only through ``store``.  Never runs a sampler.

- :mod:`~mpiforce.analysis.diagnostics`: batch-means MCSE and ESS, split R-hat, exact summaries;
- :mod:`~mpiforce.analysis.convergence`: rank R-hat and bulk/tail ESS (:mod:`~mpiforce.analysis.rankstats`,
  arviz's estimators without arviz), Sokal's tau;
- :mod:`~mpiforce.analysis.criteria`: the thresholds and the one verdict of the stopping rule, the warnings, the
  run's last line and the report (:mod:`~mpiforce.analysis.verdict` applies it to a run file and estimates the
  sweeps an unconverged run needs);
- :mod:`~mpiforce.analysis.drift`: the drift guard (a run still moving away from its start);
- :mod:`~mpiforce.analysis.response`: ``G``, its error, its width (docs/model.md's, and one robust to noise);
- :mod:`~mpiforce.analysis.profile`: peaks, the crossover depths, the width's slope;
- :mod:`~mpiforce.analysis.bootstrap`: chain bootstrap and batch jackknife errors of derived observables;
- :mod:`~mpiforce.analysis.elasticity`: Flamant's collapse, the width's exponent, linearity;
- :mod:`~mpiforce.analysis.elastic_slab`: the isotropic elastic slab on a rigid base (the continuum null model);
- :mod:`~mpiforce.analysis.stress`: the hexagonal stress response (mean forces from the mean ``W``, grain stress);
- :mod:`~mpiforce.analysis.qmodel`: the q-model's mean response;
- :mod:`~mpiforce.analysis.report` (with :mod:`~mpiforce.analysis.report_text`, :mod:`~mpiforce.analysis.report_plots`,
  :mod:`~mpiforce.analysis.report_network`), :mod:`~mpiforce.analysis.arviz_export`: the report, the arviz export.

The per-grain statistics they name are the table :data:`mpiforce.store.STATISTICS`.
"""

from .diagnostics import EnsembleSummary, exact_summary, summarize_chains, summarize_ensemble
from .response import broadening, clipped_width, lattice_line_response, response

__all__ = ["EnsembleSummary", "broadening", "clipped_width", "exact_summary",
           "lattice_line_response", "response",
           "summarize_chains", "summarize_ensemble"]
