"""The convergence report: a summary table, figures, HTML (self-contained) and PDF.

Reads only the run file (through ``store``); computes nothing that the run
did not store except the autocorrelation functions drawn.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from ..store import OutputFileError, check_writable, read_result, written_new
from .convergence import autocorrelation, integrated_time
from .criteria import RHAT_LIMIT, rhat_too_large
from .response import broadening

N_SLOWEST = 3


def layer_table(run) -> list[dict]:
    """Per recorded depth: sum G, worst G_err, worst R-hats, smallest ESS, broadening."""
    G, G_err, x, z, rec = run.G, run.G_err, run.x, run.z, run.recorded
    dx = broadening(np.where(np.isfinite(G), G, 0.0), x)
    loaded = run.loaded

    def worst(name, i, fn):
        a = getattr(loaded, name)
        if a is None:
            return np.nan
        v = a[i][np.isfinite(a[i])]
        return float(fn(v)) if v.size else np.nan

    rows = []
    for i, depth in enumerate(z):
        if not rec[i]:
            continue
        rows.append(dict(
            z=int(depth), sum_G=float(np.nansum(G[i])), max_G_err=float(np.nanmax(G_err[i])),
            rhat=worst("rhat_W", i, np.max), rhat_rank=worst("rhat_rank_W", i, np.max),
            ess=worst("ess_W", i, np.min), ess_bulk=worst("ess_bulk_W", i, np.min),
            tau=worst("tau_W", i, np.max), dx=float(dx[i])))
    return rows


def _fmt(v, spec):
    return "n/a" if v is None or not np.isfinite(v) else format(v, spec)


def summary_text(run: dict) -> str:
    """Plain-text convergence and response summary of a run file's contents."""
    lines = [
        f"mpiforce {run.version} run: method {run.method or '?'}, baseline {run.baseline}, "
        f"estimator {run.estimator}, stop {run.stop_reason}, writer {run.writer or '?'}",
        f"ranks {run.ranks}, steps {run.steps}, sampling {run.wall_seconds:.2f} s",
        "",
        f"{'z':>4} {'sum G':>9} {'max G_err':>10} {'worst rhat':>10} {'rank rhat':>10} "
        f"{'min ess':>8} {'bulk ess':>9} {'max tau':>8} {'dx':>7}",
    ]
    for r in layer_table(run):
        lines.append(f"{r['z']:>4d} {r['sum_G']:>9.5f} {r['max_G_err']:>10.2e} {_fmt(r['rhat'], '.4f'):>10} "
                     f"{_fmt(r['rhat_rank'], '.4f'):>10} {_fmt(r['ess'], '.0f'):>8} {_fmt(r['ess_bulk'], '.0f'):>9} "
                     f"{_fmt(r['tau'], '.1f'):>8} {r['dx']:>7.3f}")
    lines.append("")
    lines.append("rhat: split R-hat from the Welford batches; rank rhat, bulk ess: arviz on the thinned traces;")
    lines.append("ess: batch means (the estimator behind G_err); tau: sweeps, n/a where the trace cannot support it.")
    lines.append("")
    lines.extend([f"WARNING: {w}" for w in run.warnings] or ["no warnings"])
    return "\n".join(lines) + "\n"


def profile_depths(z, recorded, n=4):
    """Up to ``n`` recorded depths spread from the top to the bottom."""
    zs = np.asarray(z)[np.asarray(recorded, bool)]
    zs = zs[zs > 1] if (zs > 1).any() else zs
    idx = np.unique(np.linspace(0, len(zs) - 1, min(n, len(zs))).round().astype(int))
    return zs[idx]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def fig_profiles(run, qmodel=False):
    """G(x, z) with one-sigma bands; with ``qmodel``, the q-model's mean dashed beside it."""
    plt = _plt()
    G, G_err, x, z, rec = run.G, run.G_err, run.x, run.z, run.recorded
    q_mean = None
    if qmodel:
        from .qmodel import qmodel_response
        q_mean, _ = qmodel_response(*x.shape)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for depth in profile_depths(z, rec):
        i = depth - 1
        order = np.argsort(x[i])
        xs, g, e = x[i][order], G[i][order], G_err[i][order]
        line, = ax.plot(xs, g, marker="o", ms=3, label=f"z = {depth}")
        ax.fill_between(xs, g - e, g + e, color=line.get_color(), alpha=0.3)
        if q_mean is not None:
            ax.plot(xs, q_mean[i][order], ls="--", lw=1, color=line.get_color(),
                    label=f"q-model z = {depth}")
    ax.set_xlabel("x - x0")
    ax.set_ylabel("G(x, z)")
    ax.legend()
    ax.set_title("mean response; bands: one sigma")
    fig.tight_layout()
    return fig


def fig_maps(run):
    plt = _plt()
    x, z = run.x, run.z
    panels = [(k, t) for k, t in (("rhat_W", "split R-hat (Welford)"), ("rhat_rank_W", "rank R-hat (arviz)"),
                                  ("ess_W", "ESS (batch means)"), ("ess_bulk_W", "bulk ESS (arviz)"))
              if getattr(run.loaded, k) is not None]
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6), squeeze=False)
    zz = np.repeat(z[:, None], x.shape[1], axis=1)
    for ax, (key, title) in zip(axes[0], panels):
        v = getattr(run.loaded, key)
        ok = np.isfinite(v)
        sc = ax.scatter(x[ok], zz[ok], c=v[ok], s=18, cmap="viridis_r" if "R-hat" in title else "viridis")
        fig.colorbar(sc, ax=ax)
        ax.invert_yaxis()
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x - x0")
        ax.set_ylabel("z")
    fig.tight_layout()
    return fig


def slowest(run, n=N_SLOWEST):
    """Flat grain indices of the ``n`` observables with the smallest ESS, and their trace columns."""
    loaded = run.loaded
    ess = (loaded.ess_bulk_W if loaded.ess_bulk_W is not None else loaded.ess_W).ravel()
    if loaded.chains is None:
        return []
    rec = loaded.chains.recorded_grains
    order = [g for g in np.argsort(np.where(np.isfinite(ess), ess, np.inf)) if np.isfinite(ess[g])][:n]
    column = {g: k for k, g in enumerate(rec)}
    return [(int(g), column[g]) for g in order if g in column]


def _trace(run):
    chains = run.loaded.chains
    if chains is None:
        return None, 1
    draws = int(np.min(chains.trace_draws))
    return chains.trace[:, :draws], int(chains.trace_thin[0])


def _label(run, g):
    M = run.x.shape[1]
    return f"W at z = {g // M + 1}, x = {run.x.ravel()[g]:+.1f}"


def fig_traces(run):
    plt = _plt()
    tr, thin = _trace(run)
    picks = slowest(run)
    if tr is None or not picks or tr.shape[1] < 4:
        return None
    fig, axes = plt.subplots(len(picks), 2, figsize=(10, 2.6 * len(picks)), squeeze=False)
    for row, (g, k) in zip(axes, picks):
        data = tr[:, :, k]
        sweeps = (np.arange(data.shape[1]) + 1) * thin
        for c in range(data.shape[0]):
            row[0].plot(sweeps, data[c], lw=0.7, label=f"chain {c}")
        row[0].set_title(f"trace: {_label(run, g)}", fontsize=9)
        row[0].set_xlabel("recorded sweep")
        ranks = np.argsort(np.argsort(data.ravel())).reshape(data.shape)
        bins = np.linspace(0, data.size, 21)
        for c in range(data.shape[0]):
            row[1].hist(ranks[c], bins=bins, histtype="step", label=f"chain {c}")
        row[1].axhline(data.shape[1] / 20, color="k", lw=0.8, ls="--")
        row[1].set_title("rank plot (flat if the chains agree)", fontsize=9)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def fig_autocorrelation(run):
    plt = _plt()
    tr, thin = _trace(run)
    picks = slowest(run)
    if tr is None or not picks or tr.shape[1] < 4:
        return None, []
    fig, ax = plt.subplots(figsize=(6.5, 4))
    notes = []
    for g, k in picks:
        rho = autocorrelation(tr[:, :, k])
        r = integrated_time(tr[:, :, k])
        lags = np.arange(len(rho)) * thin
        text = f"tau = {r.tau * thin:.0f} sweeps" if r.status == "ok" else f"tau: {r.status}"
        ax.plot(lags[: max(10, 4 * r.window)], rho[: max(10, 4 * r.window)], label=f"{_label(run, g)}; {text}")
        notes.append(f"{_label(run, g)}: {text} (thinning {thin}, window {r.window} draws)")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("lag (sweeps)")
    ax.set_ylabel("autocorrelation")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig, notes


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


FIGURES = (("G_profiles", "G(x, z) at several depths"),
           ("convergence_maps", "R-hat and ESS over the packing"),
           ("traces_and_ranks", "Traces and rank plots of the slowest observables"),
           ("autocorrelation", "Autocorrelation of the slowest observables"))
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
    Files of an earlier report are replaced only with ``force``; each file
    is written to ``NAME.partial`` and renamed.

    Returns ``(summary text, [files written])``.
    """
    from matplotlib.backends.backend_pdf import PdfPages
    plt = _plt()
    run = read_result(run_path)
    out_dir = check_report_dir(run_path, out_dir, force)
    text = summary_text(run)
    files = []

    def write(name, data: bytes):
        with written_new(out_dir / name, force) as tmp:
            tmp.write_bytes(data)
        files.append(out_dir / name)

    write("summary.txt", text.encode())
    acf_fig, acf_notes = fig_autocorrelation(run)
    made = {"G_profiles": fig_profiles(run, qmodel), "convergence_maps": fig_maps(run),
            "traces_and_ranks": fig_traces(run), "autocorrelation": acf_fig}
    figures = [(name, title, made[name]) for name, title in FIGURES if made[name] is not None]
    images = {}
    for name, _, fig in figures:
        images[name] = _png(fig)
        write(f"{name}.png", images[name])
    with written_new(out_dir / "report.pdf", force) as tmp:
        with PdfPages(tmp) as pdf:
            for _, _, fig in figures:
                pdf.savefig(fig)
                plt.close(fig)
    files.append(out_dir / "report.pdf")
    write("report.html", _html(run, text, figures, images, acf_notes).encode())
    return text, files


def _html(run, text, figures, images, acf_notes) -> str:
    warn = run.warnings
    rows = layer_table(run)
    head = ("<tr><th>z</th><th>sum G</th><th>max G_err</th><th>worst R-hat</th><th>worst rank R-hat</th>"
            "<th>min ESS</th><th>min bulk ESS</th><th>max tau (sweeps)</th><th>dx</th></tr>")
    body = "".join(
        f"<tr><td>{r['z']}</td><td>{r['sum_G']:.5f}</td><td>{r['max_G_err']:.2e}</td>"
        f"<td class='{'bad' if rhat_too_large(r['rhat']) else ''}'>{_fmt(r['rhat'], '.4f')}</td>"
        f"<td class='{'bad' if rhat_too_large(r['rhat_rank']) else ''}'>"
        f"{_fmt(r['rhat_rank'], '.4f')}</td><td>{_fmt(r['ess'], '.0f')}</td><td>{_fmt(r['ess_bulk'], '.0f')}</td>"
        f"<td>{_fmt(r['tau'], '.1f')}</td><td>{r['dx']:.3f}</td></tr>" for r in rows)
    banner = ("<div class='warn'><b>Warnings</b><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in warn)
              + "</ul></div>") if warn else f"<p class='ok'>No warnings: R-hat at most {RHAT_LIMIT} everywhere.</p>"
    figs = "".join(
        f"<h2>{html.escape(title)}</h2><img alt='{name}' src='data:image/png;base64,"
        f"{base64.b64encode(images[name]).decode()}'>" for name, title, _ in figures)
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in acf_notes)
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>mpiforce report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}} table{{border-collapse:collapse}}
td,th{{border:1px solid #999;padding:2px 8px;text-align:right}} .bad{{background:#f99}}
.warn{{background:#fdd;border:2px solid #c00;padding:0.5em}} .ok{{color:#060}} img{{max-width:100%}}
pre{{background:#f4f4f4;padding:0.5em}}</style></head><body>
<h1>mpiforce report</h1>
<p>mpiforce {html.escape(str(run.version))}; method {html.escape(str(run.method or '?'))};
stop reason <b>{html.escape(str(run.stop_reason))}</b>; baseline {html.escape(str(run.baseline))};
{run.ranks} ranks; {run.steps} steps; {run.wall_seconds:.2f} s sampling.</p>
{banner}
<h2>Per layer</h2><table>{head}{body}</table>
<p>R-hat: split, from the Welford batches; rank R-hat and bulk ESS: arviz on the thinned traces; ESS: batch
means, the estimator behind G_err; tau: integrated autocorrelation time with Sokal's window, n/a where the
trace is too short or too thinned to support it.</p>
<ul>{notes}</ul>
{figs}
<h2>Scene</h2><pre>{html.escape(str(run.scene))}</pre>
</body></html>
"""
