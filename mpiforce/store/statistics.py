"""The per-grain statistics of an ensemble: one table, read by every layer that names one.

Each :class:`GrainStatistic` is one quantity estimated at every recorded
grain, with one name all the way: ``name`` is the attribute of the
estimate that computes it (:class:`~mpiforce.analysis.EnsembleSummary`
for the batch means, :class:`~mpiforce.analysis.convergence.TraceDiagnostics`
for the traces), ``name + "_W"`` its dataset in the run file
(``/ensembles/<ensemble>/rhat_W``) and its attribute of
:class:`~mpiforce.store.EnsembleResult`.  Its ``label`` is how the report
and the warnings say it.

The readers:

- the run file (:mod:`~mpiforce.store.layout`): which datasets an
  ensemble has, their units and descriptions;
- the run (:mod:`mpiforce.run.assemble`): what goes from the estimates
  into the result;
- the criteria (:mod:`~mpiforce.analysis.criteria`): ``criterion`` and
  ``warning`` name the limit a grain's value is held to and the warning
  about an ensemble's worst value (the numbers are the criteria's);
- the report (:mod:`~mpiforce.analysis.report_tables`): the per-depth
  table's columns (``column``), pooled over a layer by ``worst``, and
  the convergence maps (``mapped``);
- the arviz export: the descriptions.

Dependency rule: nothing but the standard library.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GrainStatistic:
    """One per-grain statistic of an ensemble.

    Attributes
    ----------
    name : str
        The one name: the estimate's attribute; ``name + "_W"`` is the
        dataset and :class:`~mpiforce.store.EnsembleResult`'s attribute.
    label : str
        How a person is told of it ("split R-hat").
    units : str
        ``"force"`` (the scene's unit), ``"draws"``, ``"sweeps"``, ``"1"``, ...
    description : str
        The dataset's ``description`` attribute (and the export's).
    source : str
        ``"batches"``: from the Welford batches, in every ensemble (an exact
        one too); ``"traces"``: from the thinned traces, sampled ensembles only.
    worst : str or None
        How grains pool into a layer's or a run's worst value: ``"max"``
        (R-hat, tau), ``"min"`` (an ESS), or None (a statistic that has no
        worst value, such as a mean).
    criterion : str or None
        The criteria's limit a grain's value is held to (a red cell, the
        verdict): a key of :data:`mpiforce.analysis.criteria.LIMITS`.
    warning : str or None
        The criteria's warning about an ensemble's worst value: a key of
        :data:`mpiforce.analysis.criteria.WARNINGS`.  Statistics that
        share one warning pool their values into it (the split and the rank
        R-hat: one "worst R-hat").
    column : str or None
        The report's per-depth column header ("worst rhat"); None: not shown.
    fmt : str
        Format of a value in the report.
    note : str
        What the column is, in the report's notes.
    mapped : bool
        Drawn on the report's convergence maps.
    required : bool
        Every run file has it (the batches' five since the first format); a
        file without it is no run file.  A statistic added later is not
        required, so that older files still read (its value is then None).
    """

    name: str
    label: str
    units: str
    description: str
    source: str = "batches"
    worst: str | None = None
    criterion: str | None = None
    warning: str | None = None
    column: str | None = None
    fmt: str = ".4g"
    note: str = ""
    mapped: bool = False
    required: bool = False

    @property
    def dataset(self) -> str:
        """Its dataset's name in an ensemble's group, and its attribute of an ensemble's result."""
        return f"{self.name}_W"


STATISTICS = (
    GrainStatistic("mean", "mean of W", "force", "ensemble mean of W, the vertical force on grain (i, j) from above",
                   required=True),
    GrainStatistic("mcse", "Monte Carlo standard error", "force",
                   "Monte Carlo standard error of mean_W (batch means, pooled over chains; 0 where exact)",
                   required=True),
    GrainStatistic("var", "variance of W", "force^2", "variance of W over the ensemble", required=True),
    GrainStatistic("rhat", "split R-hat", "1", "classic split R-hat over half-chains (NaN where W is constant or "
                   "exact)", worst="max", criterion="rhat", warning="rhat", column="worst rhat", fmt=".4f",
                   note="split R-hat from the Welford batches", mapped=True, required=True),
    GrainStatistic("rhat_rank", "rank R-hat", "1", "arviz's rank-normalised R-hat on the thinned traces (the larger "
                   "of bulk and tail)", source="traces", worst="max", criterion="rhat", warning="rhat",
                   column="rank rhat", fmt=".4f", note="arviz's estimator on the thinned traces", mapped=True),
    GrainStatistic("rhat_tail", "tail R-hat", "1", "arviz's folded (tail) split R-hat on the thinned traces",
                   source="traces", worst="max", criterion="rhat", warning="rhat_tail", column="tail rhat",
                   fmt=".4f", note="arviz's folded split R-hat on the thinned traces"),
    GrainStatistic("ess", "ESS", "draws", "effective sample size var_W / mcse_W^2 (inf where exact)",
                   worst="min", criterion="ess", warning="ess", column="min ess", fmt=".0f",
                   note="batch means (the estimator behind G_err)", mapped=True, required=True),
    GrainStatistic("ess_bulk", "bulk ESS", "draws", "arviz's bulk ESS on the thinned traces (counts thinned draws)",
                   source="traces", worst="min", criterion="bulk_ess", warning="ess_bulk", column="bulk ess",
                   fmt=".0f", note="arviz's estimator on the thinned traces", mapped=True),
    GrainStatistic("ess_tail", "tail ESS", "draws", "arviz's tail ESS on the thinned traces (counts thinned draws)",
                   source="traces", worst="min"),
    GrainStatistic("tau", "tau", "sweeps", "integrated autocorrelation time (Sokal's window); NaN where the trace "
                   "cannot support it, see the group attribute tau_status", source="traces", worst="max",
                   column="max tau", fmt=".1f", note="sweeps, n/a where the trace cannot support it"),
)
BY_NAME = {s.name: s for s in STATISTICS}
ESTIMATES = tuple(s for s in STATISTICS if s.source == "batches")
DIAGNOSTICS = tuple(s for s in STATISTICS if s.source == "traces")


def statistic(name: str) -> GrainStatistic:
    """The statistic called ``name`` (``"rhat"``) or stored as ``name`` (``"rhat_W"``)."""
    return BY_NAME[name[:-2] if name.endswith("_W") and name[:-2] in BY_NAME else name]
