"""What the report says of a run in words and numbers: identity, verdict, warnings, the per-depth table.

:class:`RunReport` computes each of them once for a report (the table
with its widths' batch-jackknife errors, the warnings, the verdict); the
text summary, the HTML page and the figures all read it.  The table's
statistic columns are those of :data:`~mpiforce.store.STATISTICS` that
have a ``column``, pooled over a layer by their ``worst``, red beyond
their ``criterion`` (:func:`~mpiforce.analysis.criteria.beyond`).
"""

from __future__ import annotations

import textwrap
import tomllib
from functools import cached_property

import numpy as np

from ..chains import describe_options
from ..store import STATISTICS
from .bootstrap import BatchJackknife
from .criteria import RHAT_LIMIT, TARGET_MIN_ESS, WARN_MIN_ESS, beyond, sampling_warnings, unknown_error_warning
from .response import CLIP, clipped_width
from .verdict import extension, run_verdict

COLUMNS = tuple(s for s in STATISTICS if s.column)  # the per-depth table's statistic columns, in order


def widths(run):
    """:func:`~mpiforce.analysis.response.clipped_width` of every depth and its batch-jackknife error; (L,) each."""
    if run.network is not None:  # no depths, no lattice lines: no width
        return np.full(len(run.z), np.nan), np.full(len(run.z), np.nan)
    overload = tomllib.loads(run.scene)["load"]["overload"]
    return BatchJackknife.from_run(run, overload).estimate(lambda G: clipped_width(G, run.x))


WIDTH_NOTE = (f"dx: standard deviation of G within {CLIP:g} dx of the loaded grain (clipped_width; no clamping, "
              "0 for the loaded layer, n/a where the window's variance is negative), error: batch jackknife.")


def _width(row) -> str:
    return "n/a" if not np.isfinite(row["dx"]) else f"{row['dx']:.3f} +- {row['dx_err']:.3f}"


def layer_table(run, dx_widths=None) -> list[dict]:
    """Per recorded depth: sum G, worst G_err, each column statistic's worst value (:data:`COLUMNS`, by its
    name), the width ``dx`` and its error.

    ``dx_widths``: :func:`widths` of the run, where already computed.
    """
    G, G_err, x, z, rec = run.G, run.G_err, run.x, run.z, run.recorded
    dx, dx_err = widths(run) if dx_widths is None else dx_widths
    loaded = run.loaded
    pools = {"max": np.max, "min": np.min}

    def worst(stat, i):
        a = getattr(loaded, stat.dataset)
        if a is None:
            return np.nan
        v = a[i][np.isfinite(a[i])]
        return float(pools[stat.worst](v)) if v.size else np.nan

    rows = []
    for i, depth in enumerate(z):
        if not rec[i]:
            continue
        present = np.isfinite(x[i])  # a walled odd layer's empty slot has no grain, and NaN everywhere
        rows.append(dict(  # NaN at a grain makes its layer's sum and worst error NaN: never a passing number
            z=int(depth), sum_G=float(np.sum(G[i][present])), max_G_err=float(np.max(G_err[i][present])),
            **{s.name: worst(s, i) for s in COLUMNS}, dx=float(dx[i]), dx_err=float(dx_err[i])))
    return rows


def is_bad(stat, value) -> bool:
    """Whether a table's value of ``stat`` is beyond its criterion (a red cell)."""
    return stat.criterion is not None and beyond(stat.criterion, value)


def _fmt(v, spec):
    return "n/a" if v is None or not np.isfinite(v) else format(v, spec)


def scene_name(run) -> str:
    """The scene's ``name`` (from its stored text)."""
    try:
        return str(tomllib.loads(str(run.scene)).get("name", "?"))
    except tomllib.TOMLDecodeError:
        return "?"


def sampler_line(run) -> str:
    """The method and its own options' values, as its sampler declares them (``describe_options``)."""
    try:
        values = tomllib.loads(str(run.scene)).get("sampler", {})
    except tomllib.TOMLDecodeError:
        values = {}
    return describe_options(str(run.method), values) if run.method else "?"


def identity(run) -> list[tuple[str, str]]:
    """``(label, value)`` pairs that say which run this is: the report's header in every format."""
    segments = f" in {run.segments} segments" if run.segments and run.segments > 1 else ""
    return [("scene", scene_name(run)), ("mpiforce version", str(run.version)),
            ("ranks", f"{run.ranks} rank" + ("s" if run.ranks != 1 else "")),
            ("writer", str(run.writer or "?")), ("stop reason", str(run.stop_reason)),
            ("wall time", f"{run.wall_seconds:.2f} s sampling{segments}"), ("steps", f"{run.steps:,}"),
            ("method", sampler_line(run)), ("baseline", str(run.baseline)), ("estimator", str(run.estimator))]


TABLE_NOTES = ("; ".join(f"{s.column}: {s.note}" for s in COLUMNS)
               + f". Limits: R-hat <= {RHAT_LIMIT} and bulk ESS >= {TARGET_MIN_ESS} to converge, "
               f"ESS >= {WARN_MIN_ESS} for a reliable MCSE (mpiforce.analysis.criteria).")


def verdict_line(run) -> str:
    """The run's verdict (the same line the run ended with), with how to extend it where it did not converge."""
    return report_verdict(run)[1]


def report_verdict(run, warnings=None):
    """``(Verdict, line)`` of a run, from its warnings and those its stored data shows (:func:`verdict_warnings`).

    The summary, the HTML banner and the figures' mark all read this one
    verdict (:attr:`RunReport.verdict`).  ``warnings``: :func:`verdict_warnings`
    of the run, where already known.
    """
    v = run_verdict(run, verdict_warnings(run) if warnings is None else warnings)
    return v, _verdict_text(run, v)


def _verdict_text(run, v) -> str:
    if v.converged:
        return v.line()
    if run.stop_reason == "signal":
        return v.line("resume it: mpiforce run SCENE --resume")
    ext = extension(run)
    if ext is not None:
        return v.line(f"extend it: mpiforce run SCENE --resume --set {ext[0]}={ext[1]} (an estimate)")
    return v.line("see the warnings")


def exact_layers_note(run) -> str | None:
    """Why a depth below the load has ``G`` with zero error (a rectangular packing's ``z = 2``), or None."""
    try:
        kind = tomllib.loads(str(run.scene))["packing"]["kind"]
    except (tomllib.TOMLDecodeError, KeyError):
        return None
    rec = np.asarray(run.recorded, bool)
    if kind != "rectangular" or len(run.z) < 2 or not rec[1]:
        return None
    err = run.G_err[1][np.isfinite(run.G_err[1])]
    if err.size == 0 or err.max() > 0:
        return None
    return ("z = 2 is exact (G = 0.5 below the loaded grain at x = -0.5 and +0.5, error 0): in the rectangular "
            "packing a top-layer grain has no load from above but its own, neither sideways nor as a torque, so "
            "horizontal and torque balance make its two lower contacts pass exactly half of its vertical load to "
            "each grain below, in every force network of the ensemble; the sampling starts to matter at z = 3.")


def verdict_warnings(run) -> list[str]:
    """The run's warnings, and those that the stored data itself shows and the run file does not say.

    A file written before these checks existed (or one edited by hand)
    still gets them: a ``G_err`` that is NaN at a recorded grain, and
    degenerate chords or points outside the polytope in a sampled ensemble
    (:mod:`~mpiforce.analysis.criteria`'s thresholds).
    """
    out = list(run.warnings)
    present = np.isfinite(run.x) & np.asarray(run.recorded, bool)[:, None]
    found = unknown_error_warning(run.G, run.G_err, present)
    for name, ens in run.ensembles.items():
        if ens.info is not None and ens.chains is not None:
            chords = int(np.sum(ens.chains.batch_count)) * int(np.shape(ens.chains.final_t)[1])
            found += sampling_warnings(name, int(ens.info.degenerate_chords), chords, float(ens.info.max_violation))
    for w in found:
        if not _already_said(w, out):
            out.append(w)
    return out


def _already_said(warning: str, said: list) -> bool:
    """Whether the run's own warnings already say ``warning`` (their text may count chains only the run knew)."""
    for marker in ("is not a finite number", "were degenerate", "points left the polytope"):
        if marker in warning:
            head = "" if warning.startswith("G or G_err") else warning.split(":")[0] + ":"
            return any(marker in w and w.startswith(head) for w in said)
    return warning in said


class RunReport:
    """What the report says of one run, each part computed once and read by the text, the page and the figures."""

    def __init__(self, run):
        self.run = run

    @cached_property
    def widths(self):
        return widths(self.run)

    @cached_property
    def rows(self) -> list[dict]:
        return layer_table(self.run, self.widths)

    @cached_property
    def warnings(self) -> list[str]:
        return verdict_warnings(self.run)

    @cached_property
    def verdict(self):
        """``(Verdict, line)``: :func:`report_verdict`."""
        return report_verdict(self.run, self.warnings)


def summary_text(run) -> str:
    """Plain-text report of a run file's contents: identity, verdict, the per-depth table, warnings.

    ``run``: a RunResult or its :class:`RunReport`.
    """
    report = run if isinstance(run, RunReport) else RunReport(run)
    run = report.run
    lines = [f"mpiforce report: {scene_name(run)}", ""]
    lines += [f"{label:>17}: {value}" for label, value in identity(run)[1:]]
    lines += [f"{'verdict':>17}: {report.verdict[1]}"]
    widths_ = [max(8, len(s.column)) for s in COLUMNS]  # type: ignore[arg-type]  # COLUMNS: each has a column
    lines += ["", f"{'z':>4} {'sum G':>9} {'max G_err':>10} "
              + " ".join(f"{s.column:>{w}}" for s, w in zip(COLUMNS, widths_, strict=False)) + f" {'dx +- error':>15}"]
    for r in report.rows:
        lines.append(f"{r['z']:>4d} {r['sum_G']:>9.5f} {r['max_G_err']:>10.2e} "
                     + " ".join(f"{_fmt(r[s.name], s.fmt):>{w}}" for s, w in zip(COLUMNS, widths_, strict=False))
                     + f" {_width(r):>15}")
    lines.append("")
    lines += textwrap.wrap(TABLE_NOTES + " " + WIDTH_NOTE, 110)
    note = exact_layers_note(run)
    if note:
        lines += [""] + textwrap.wrap(note, 110)
    lines.append("")
    lines.extend([f"WARNING: {w}" for w in report.warnings] or ["no warnings"])
    return "\n".join(lines) + "\n"
