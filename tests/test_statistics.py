"""The table of per-grain statistics (store.statistics) and every reader of it agree on each statistic's names."""

import dataclasses

from mpiforce.analysis.convergence import TraceDiagnostics
from mpiforce.analysis.criteria import LIMITS, WARNINGS
from mpiforce.analysis.diagnostics import EnsembleSummary
from mpiforce.store import STATISTICS, EnsembleResult, GrainStatistic, describe, statistic


def problems(stats) -> list[str]:
    """What is missing for each statistic: its estimate's attribute, its result's field, its limit or warning."""
    sources = {"batches": {f.name for f in dataclasses.fields(EnsembleSummary)},
               "traces": {f.name for f in dataclasses.fields(TraceDiagnostics)}}
    fields = {f.name for f in dataclasses.fields(EnsembleResult)}
    out = []
    for s in stats:
        if s.name not in sources.get(s.source, ()):
            out.append(f"{s.name}: no {s.source} estimate of that name")
        if s.dataset not in fields:
            out.append(f"{s.name}: EnsembleResult has no {s.dataset}")
        if s.criterion is not None and s.criterion not in LIMITS:
            out.append(f"{s.name}: no limit {s.criterion}")
        if s.warning is not None and s.warning not in WARNINGS:
            out.append(f"{s.name}: no warning {s.warning}")
        if (s.criterion or s.warning or s.column) and s.worst not in ("max", "min"):
            out.append(f"{s.name}: held to a limit or shown, but with no worst value")
    return out


def test_every_statistic_is_carried_by_its_one_name():
    assert problems(STATISTICS) == []
    assert len({s.name for s in STATISTICS}) == len(STATISTICS)
    assert statistic("rhat_W") is statistic("rhat") and statistic("rhat").label == "split R-hat"


def test_a_statistic_without_its_field_is_found():
    """Negative control: a row added to the table alone (no estimate, no field, a limit that does not exist)."""
    new = GrainStatistic("ess_mean", "mean ESS", "draws", "an ESS", source="traces", worst="min", criterion="nope")
    assert problems((new,)) == ["ess_mean: no traces estimate of that name",
                                "ess_mean: EnsembleResult has no ess_mean_W", "ess_mean: no limit nope"]


def test_the_run_file_describes_every_statistic_from_the_table():
    for s in STATISTICS:
        units, description, dims = describe(s.dataset, "loaded")
        assert (units, description, dims) == (s.units, s.description, ("z", "j"))
