"""The report of a run: identity, warnings, a per-depth table, figures, the scene; as text, HTML and PDF.

Both the self-contained ``report.html`` and ``report.pdf`` stand alone: a
title, the run's identity (version, ranks, writer, stop reason, wall
time), its warnings, the per-depth table and the scene's text, then the
figures, all on pages of one size (A4 landscape).  The red cells use the
thresholds of :mod:`~mpiforce.analysis.criteria`, as the stopping rule and
the file's warnings do.

Reads only the run file (through ``store``); computes nothing that the run
did not store except the autocorrelation functions drawn and the
widths' batch-jackknife errors, each once (:class:`~mpiforce.analysis.report_text.RunReport`).
The parts: :mod:`~mpiforce.analysis.report_text` (the words and the
table), :mod:`~mpiforce.analysis.report_plots` (a lattice's figures),
:mod:`~mpiforce.analysis.report_network` (a network's); this module puts
them into files.
"""

from __future__ import annotations

import base64
import html
import io
import textwrap
from pathlib import Path

import numpy as np

from ..store import OutputFileError, OutputLock, check_writable, read_result, written_together
from .report_network import fig_force_distribution, fig_network, fig_stress
from .report_plots import (ESS_SCALE, PAGE, RHAT_SCALE, _plt, fig_autocorrelation, fig_broadening, fig_field,  # noqa: F401
                           fig_maps, fig_profiles, fig_traces, mark_not_converged, profile_depths, slowest)
from .report_text import (COLUMNS, TABLE_NOTES, WIDTH_NOTE, RunReport, _fmt, _width, exact_layers_note,  # noqa: F401
                          identity, is_bad, layer_table, report_verdict, scene_name, summary_text, verdict_line,
                          verdict_warnings, widths)


def report_figures(run, qmodel=False, report=None) -> tuple[list, list]:
    """``([(name, title, figure), ...], autocorrelation notes)``: every figure of the report, in order.

    ``report``: the run's :class:`~mpiforce.analysis.report_text.RunReport`, where already made.
    """
    report = RunReport(run) if report is None else report
    acf_fig, acf_notes = fig_autocorrelation(run)
    if run.network is not None:
        made = {"network_forces": fig_network(run, "f"), "network_G": fig_network(run, "G"),
                "force_distribution": fig_force_distribution(run), "stress_map": fig_stress(run),
                "traces_and_ranks": fig_traces(run), "autocorrelation": acf_fig}
    else:
        made = {"G_profiles": fig_profiles(run, qmodel), "G_map": fig_field(run, "G"),
                "G_err_map": fig_field(run, "G_err"), "broadening": fig_broadening(run, report.widths),
                "convergence_maps": fig_maps(run), "traces_and_ranks": fig_traces(run), "autocorrelation": acf_fig}
    verdict, line = report.verdict
    if not verdict.converged:
        for fig in made.values():
            if fig is not None:
                mark_not_converged(fig, line)
    return [(name, title, made[name]) for name, title in FIGURES if made.get(name) is not None], acf_notes


LINES_PER_PAGE = 56


def text_pages(run, text: str) -> list:
    """The PDF's first pages, as figures of the report's page size: the summary (identity, table,
    warnings), then the scene; long texts run over several pages."""
    plt = _plt()
    wrapped = []
    for line in text.splitlines():
        wrapped += textwrap.wrap(line, 130, subsequent_indent="    ") or [""]
    scene = ["scene (every default filled in):", ""] + str(run.scene).splitlines()
    pages = []
    for block in (wrapped[1:], scene):  # the first line is the title
        for start in range(0, len(block), LINES_PER_PAGE):
            fig = plt.figure(figsize=PAGE)
            fig.text(0.04, 0.95, wrapped[0], fontsize=16, weight="bold", va="top")
            fig.text(0.04, 0.89, "\n".join(block[start:start + LINES_PER_PAGE]), family="monospace", fontsize=8.5,
                     va="top")
            pages.append(fig)
    return pages


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


FIGURES = (("G_profiles", "G(x, z) at several depths"), ("G_map", "G(x, z) over the packing"),
           ("G_err_map", "G_err(x, z) over the packing"), ("broadening", "The width dx(z) with error bars"),
           ("convergence_maps", "R-hat and ESS over the packing"),
           ("traces_and_ranks", "Traces and rank plots of the slowest observables"),
           ("autocorrelation", "Autocorrelation of the slowest observables"),
           ("network_forces", "The network, contacts drawn by their mean normal force"),
           ("network_G", "The network, grains coloured by the response G"),
           ("force_distribution", "P(f / <f>) of the normal forces between grains"),
           ("stress_map", "Mean coarse-grained stress of every grain"))
REPORT_FILES = ("summary.txt",) + tuple(f"{name}.png" for name, _ in FIGURES) + ("report.pdf", "report.html")


def report_dir(run_path, out_dir=None) -> Path:
    """Where the report of ``run_path`` goes: ``out_dir``, or ``RUN_report/`` beside the run file."""
    run_path = Path(run_path)
    return Path(out_dir) if out_dir else run_path.with_name(run_path.stem + "_report")


def check_report_dir(run_path, out_dir=None, force: bool = False) -> Path:
    """Refuse, before any work, a report place that is a file or holds an earlier report (unless ``force``)."""
    out_dir = report_dir(run_path, out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputFileError(f"{out_dir}: exists and is not a directory (the report is a directory of files)")
    for name in REPORT_FILES:
        check_writable(out_dir / name, force=force, inputs=[run_path])
    return out_dir


def write_report(run_path, out_dir=None, qmodel=False, force=False) -> tuple[str, list[Path]]:
    """Summary text, PNGs, a self-contained ``report.html`` and ``report.pdf``.

    With ``qmodel`` the response profiles show the q-model's mean beside ``G``.
    Files of an earlier report are replaced only with ``force``; every file
    is written to a temporary name and they are renamed into place together
    once all are written (so an error or Ctrl-C on the way leaves no half
    report), under the directory's ``report.lock``.

    Returns ``(summary text, [files written])``.
    """
    run = read_result(run_path)
    out_dir = check_report_dir(run_path, out_dir, force)
    with OutputLock(out_dir / "report"):  # report.lock: one report at a time into one directory
        check_report_dir(run_path, out_dir, force)  # again, now that no other report can write there
        with written_together(force) as new:
            text, files = _write_files(run, out_dir, qmodel, new)
    return text, files


def _write_files(run, out_dir, qmodel, new) -> tuple[str, list[Path]]:
    """Every file of the report, each to the temporary name ``new(path)`` gives (published together)."""
    from matplotlib.backends.backend_pdf import PdfPages
    plt = _plt()
    report = RunReport(run)
    text = summary_text(report)
    files = []

    def write(name, data: bytes):
        tmp = new(out_dir / name)
        tmp.write_bytes(data)
        files.append(out_dir / name)

    write("summary.txt", text.encode())
    figures, acf_notes = report_figures(run, qmodel, report)
    images = {}
    pdf_tmp = new(out_dir / "report.pdf")
    with PdfPages(pdf_tmp) as pdf:
        pdf.infodict()["Title"] = f"mpiforce report: {scene_name(run)}"
        for page in text_pages(run, text):
            pdf.savefig(page)
            plt.close(page)
        for name, _, fig in figures:
            images[name] = _png(fig)
            write(f"{name}.png", images[name])
            pdf.savefig(fig)
            plt.close(fig)
    files.append(out_dir / "report.pdf")
    write("report.html", _html(report, figures, images, acf_notes).encode())
    return text, files


def _cell(value, spec, bad) -> str:
    return f"<td class='bad'>{_fmt(value, spec)}</td>" if bad else f"<td>{_fmt(value, spec)}</td>"


def _html(report, figures, images, acf_notes) -> str:
    run = report.run
    warn = report.warnings
    head = ("<tr><th>z</th><th>sum G</th><th>max G_err</th>" + "".join(f"<th>{html.escape(s.column)}</th>"  # type: ignore[arg-type]  # COLUMNS: each has one
                                                                      for s in COLUMNS)
            + "<th>dx +- error</th></tr>")
    body = "".join(
        f"<tr><td>{r['z']}</td>" + _cell(r["sum_G"], ".5f", not np.isfinite(r["sum_G"]))
        + _cell(r["max_G_err"], ".2e", not np.isfinite(r["max_G_err"]))
        + "".join(_cell(r[s.name], s.fmt, is_bad(s, r[s.name])) for s in COLUMNS)
        + f"<td>{_width(r)}</td></tr>" for r in report.rows)
    ident = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in identity(run))
    verdict, line = report.verdict
    line = html.escape(line)
    banner = f"<p class='ok' id='verdict'><b>{line}</b></p>" if verdict.converged else \
        f"<div class='warn' id='verdict'><b>{line}</b></div>"
    if warn:
        banner += ("<div class='warn'><b>Warnings</b><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in warn)
                   + "</ul></div>")
    note = exact_layers_note(run)
    if note:
        banner += f"<p id='exact-layers'>{html.escape(note)}</p>"
    figs = "".join(
        f"<h2>{html.escape(title)}</h2><img alt='{name}' src='data:image/png;base64,"
        f"{base64.b64encode(images[name]).decode()}'>" for name, title, _ in figures)
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in acf_notes)
    title = f"mpiforce report: {html.escape(scene_name(run))}"
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}} table{{border-collapse:collapse}}
td,th{{border:1px solid #999;padding:2px 8px;text-align:right}} .bad{{background:#f99}}
#identity th{{text-align:left}} #identity td{{text-align:left}}
.warn{{background:#fdd;border:2px solid #c00;padding:0.5em}} .ok{{color:#060}} img{{max-width:100%}}
pre{{background:#f4f4f4;padding:0.5em}}</style></head><body>
<h1>{title}</h1>
<table id="identity">{ident}</table>
{banner}
<h2>Per depth</h2><table id="per-depth">{head}{body}</table>
<p>{html.escape(TABLE_NOTES)} {html.escape(WIDTH_NOTE)} Red: beyond a limit.</p>
<ul>{notes}</ul>
<h2>Scene</h2><pre>{html.escape(str(run.scene))}</pre>
{figs}
</body></html>
"""
