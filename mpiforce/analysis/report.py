"""The report of a run: identity, warnings, a per-depth table, figures, the scene; as text, HTML and PDF.

Both the self-contained ``report.html`` and ``report.pdf`` stand alone: a
title, the run's identity (version, ranks, writer, stop reason, wall
time), its warnings, the per-depth table and the scene's text, then the
figures, all on pages of one size (A4 landscape).  The red cells use the
thresholds of :mod:`~mpiforce.analysis.criteria`, as the stopping rule and
the file's warnings do.

Reads only the run file (through ``store``); computes nothing that the run
did not store except the autocorrelation functions drawn and the
widths' batch-jackknife errors.
"""

from __future__ import annotations

import base64
import html
import io
import textwrap
import tomllib
from pathlib import Path

import numpy as np

from ..store import OutputFileError, OutputLock, check_writable, read_result, written_together
from .convergence import autocorrelation, integrated_time
from .criteria import (RHAT_LIMIT, TARGET_MIN_ESS, WARN_MIN_ESS, bulk_ess_too_small, ess_too_small, rhat_too_large,
                       sampling_warnings, unknown_error_warning)
from .verdict import extension, run_verdict
from .bootstrap import BatchJackknife
from .response import CLIP, clipped_width

N_SLOWEST = 3
PAGE = (11.69, 8.27)  # inches, A4 landscape: every figure and every PDF page
X_LABEL = "x (grain spacings from the loaded grain)"
Z_LABEL = "depth z (layers)"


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


def layer_table(run) -> list[dict]:
    """Per recorded depth: sum G, worst G_err, worst R-hats (split, rank, tail), smallest ESS, width ``dx``.

    The width comes with its error.
    """
    G, G_err, x, z, rec = run.G, run.G_err, run.x, run.z, run.recorded
    dx, dx_err = widths(run)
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
        present = np.isfinite(x[i])  # a walled odd layer's empty slot has no grain, and NaN everywhere
        rows.append(dict(  # NaN at a grain makes its layer's sum and worst error NaN: never a passing number
            z=int(depth), sum_G=float(np.sum(G[i][present])), max_G_err=float(np.max(G_err[i][present])),
            rhat=worst("rhat_W", i, np.max), rhat_rank=worst("rhat_rank_W", i, np.max),
            rhat_tail=worst("rhat_tail_W", i, np.max),
            ess=worst("ess_W", i, np.min), ess_bulk=worst("ess_bulk_W", i, np.min),
            tau=worst("tau_W", i, np.max), dx=float(dx[i]), dx_err=float(dx_err[i])))
    return rows


def _fmt(v, spec):
    return "n/a" if v is None or not np.isfinite(v) else format(v, spec)


def scene_name(run) -> str:
    """The scene's ``name`` (from its stored text)."""
    try:
        return str(tomllib.loads(str(run.scene)).get("name", "?"))
    except tomllib.TOMLDecodeError:
        return "?"


def identity(run) -> list[tuple[str, str]]:
    """``(label, value)`` pairs that say which run this is: the report's header in every format."""
    segments = f" in {run.segments} segments" if run.segments and run.segments > 1 else ""
    return [("scene", scene_name(run)), ("mpiforce version", str(run.version)),
            ("ranks", f"{run.ranks} rank" + ("s" if run.ranks != 1 else "")),
            ("writer", str(run.writer or "?")), ("stop reason", str(run.stop_reason)),
            ("wall time", f"{run.wall_seconds:.2f} s sampling{segments}"), ("steps", f"{run.steps:,}"),
            ("method", str(run.method or "?")), ("baseline", str(run.baseline)), ("estimator", str(run.estimator))]


TABLE_NOTES = ("rhat: split R-hat from the Welford batches; rank rhat, tail rhat, bulk ess: arviz's estimators on "
               "the thinned traces; ess: batch means (the estimator behind G_err); tau: sweeps, n/a where the trace "
               f"cannot support it. Limits: R-hat <= {RHAT_LIMIT} and bulk ESS >= {TARGET_MIN_ESS} to converge, "
               f"ESS >= {WARN_MIN_ESS} for a reliable MCSE (mpiforce.analysis.criteria).")


def verdict_line(run) -> str:
    """The run's verdict (the same line the run ended with), with how to extend it where it did not converge."""
    return report_verdict(run)[1]


def report_verdict(run):
    """``(Verdict, line)`` of a run, from its warnings and those its stored data shows (:func:`verdict_warnings`).

    The summary, the HTML banner and the figures' mark all read this one verdict.
    """
    v = run_verdict(run, verdict_warnings(run))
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


def summary_text(run) -> str:
    """Plain-text report of a run file's contents: identity, verdict, the per-depth table, warnings."""
    lines = [f"mpiforce report: {scene_name(run)}", ""]
    lines += [f"{label:>17}: {value}" for label, value in identity(run)[1:]]
    lines += [f"{'verdict':>17}: {verdict_line(run)}"]
    lines += ["", f"{'z':>4} {'sum G':>9} {'max G_err':>10} {'worst rhat':>10} {'rank rhat':>10} {'tail rhat':>10} "
                  f"{'min ess':>8} {'bulk ess':>9} {'max tau':>8} {'dx +- error':>15}"]
    for r in layer_table(run):
        lines.append(f"{r['z']:>4d} {r['sum_G']:>9.5f} {r['max_G_err']:>10.2e} {_fmt(r['rhat'], '.4f'):>10} "
                     f"{_fmt(r['rhat_rank'], '.4f'):>10} {_fmt(r['rhat_tail'], '.4f'):>10} {_fmt(r['ess'], '.0f'):>8} "
                     f"{_fmt(r['ess_bulk'], '.0f'):>9} {_fmt(r['tau'], '.1f'):>8} {_width(r):>15}")
    lines.append("")
    lines += textwrap.wrap(TABLE_NOTES + " " + WIDTH_NOTE, 110)
    note = exact_layers_note(run)
    if note:
        lines += [""] + textwrap.wrap(note, 110)
    lines.append("")
    lines.extend([f"WARNING: {w}" for w in verdict_warnings(run)] or ["no warnings"])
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


def _depth_axis(ax) -> None:
    """Depth downwards, integer ticks, labelled."""
    from matplotlib.ticker import MaxNLocator
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    if not ax.yaxis_inverted():
        ax.invert_yaxis()
    ax.set_ylabel(Z_LABEL)


def fig_profiles(run, qmodel=False):
    """G(x, z) with one-sigma bands; with ``qmodel``, the q-model's mean dashed beside it."""
    plt = _plt()
    G, G_err, x, z, rec = run.G, run.G_err, run.x, run.z, run.recorded
    q_mean = None
    if qmodel:
        from .qmodel import qmodel_response
        q_mean, _ = qmodel_response(*x.shape)
    fig, ax = plt.subplots(figsize=PAGE)
    for depth in profile_depths(z, rec):
        i = depth - 1
        order = run.x_order[i]
        xs, g, e = x[i][order], G[i][order], G_err[i][order]
        line, = ax.plot(xs, g, marker="o", ms=3, label=f"z = {depth}")
        ax.fill_between(xs, g - e, g + e, color=line.get_color(), alpha=0.3)
        if q_mean is not None:
            ax.plot(xs, q_mean[i][order], ls="--", lw=1, color=line.get_color(),
                    label=f"q-model z = {depth}")
    ax.set_xlabel(X_LABEL)
    ax.set_ylabel("G(x, z) (response per unit overload)")
    ax.legend()
    ax.set_title("mean response at several depths; bands: one sigma")
    fig.tight_layout()
    return fig


def _bricks(ax, run, values, title, cmap="viridis", norm=None, label=None, limits=(), extend="neither"):
    """``values`` (L, M) drawn as the packing's rows of unit bricks at ``(x, z)``; returns the colour mapping.

    ``limits``: values marked on the colour bar (a criterion's limit), as red lines.
    """
    from matplotlib.colors import Normalize
    finite = values[np.isfinite(values)]
    if norm is None:
        norm = Normalize(*(finite.min(), finite.max()) if finite.size else (0, 1))
    mappable = None
    for i in np.flatnonzero(run.recorded):
        order = run.x_order[i]
        order = order[np.isfinite(run.x[i][order])]  # a walled odd layer's empty slot has no position
        xs = run.x[i][order]
        edges = np.concatenate([xs - 0.5, xs[-1:] + 0.5])
        row = np.ma.masked_invalid(values[i][order][None, :])
        mappable = ax.pcolormesh(edges, [run.z[i] - 0.5, run.z[i] + 0.5], row, cmap=cmap, norm=norm)
    if mappable is not None:
        bar = ax.figure.colorbar(mappable, ax=ax, label=label, extend=extend)
        if hasattr(bar.formatter, "set_useOffset"):
            bar.formatter.set_useOffset(False)  # R-hat reads 1.0004, not +1 and 0.0004
            bar.update_ticks()
        for value in limits:
            bar.ax.axhline(value, color="red", lw=2)
    ax.set_title(title)
    ax.set_xlabel(X_LABEL)
    _depth_axis(ax)
    return mappable


def fig_field(run, key="G"):
    """A map of ``G(x, z)`` (``key = "G"``) or of its error ``G_err`` over the whole packing."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=PAGE)
    if key == "G":
        _bricks(ax, run, run.G, "mean response G(x, z)", cmap="magma", label="G (per unit overload)")
    else:
        _bricks(ax, run, run.G_err, "one-sigma error G_err(x, z)", cmap="cividis", label="G_err (per unit overload)")
    fig.tight_layout()
    return fig


def fig_broadening(run):
    """The width ``dx(z)`` (``clipped_width``) with its batch-jackknife error, beside the lattice-line width."""
    plt = _plt()
    from matplotlib.ticker import MaxNLocator
    dx, dx_err = widths(run)
    rec = np.asarray(run.recorded, bool) & np.isfinite(dx)
    fig, ax = plt.subplots(figsize=PAGE)
    ax.errorbar(run.z[rec], dx[rec], yerr=dx_err[rec], marker="o", capsize=3, label="dx(z), one-sigma error bars")
    ax.plot(run.z, (run.z - 1) / 2, ls="--", color="0.5", label="lattice lines only: (z - 1) / 2")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(Z_LABEL)
    ax.set_ylabel("dx(z) (grain spacings)")
    ax.set_title(f"width dx(z): standard deviation of G within {CLIP:g} dx of the loaded grain; "
                 "errors: batch jackknife")
    ax.legend()
    fig.tight_layout()
    return fig


# Fixed colour scales of the convergence maps, so that every run's maps read alike and the limits show.
RHAT_SCALE = (1.0, 1.05)
ESS_SCALE = (10.0, 1e5)


def fig_maps(run):
    """R-hat and ESS of every grain of the loaded ensemble, on the packing, on fixed scales with the limits drawn."""
    plt = _plt()
    from matplotlib.colors import LogNorm, Normalize
    panels = [(k, t) for k, t in (("rhat_W", "split R-hat (Welford)"), ("rhat_rank_W", "rank R-hat"),
                                  ("ess_W", "ESS (batch means)"), ("ess_bulk_W", "bulk ESS"))
              if getattr(run.loaded, k) is not None]
    rows = 2 if len(panels) > 2 else 1
    fig, axes = plt.subplots(rows, -(-len(panels) // rows), figsize=PAGE, squeeze=False)
    for ax, (key, title) in zip(axes.ravel(), panels, strict=False):
        v = np.asarray(getattr(run.loaded, key), dtype=float)
        if "ESS" not in title:
            _bricks(ax, run, v, title, cmap="viridis_r", label="R-hat", norm=Normalize(*RHAT_SCALE),
                    limits=(RHAT_LIMIT,), extend="max")
        else:
            limit = TARGET_MIN_ESS if key == "ess_bulk_W" else WARN_MIN_ESS
            _bricks(ax, run, np.where(np.isfinite(v) & (v > 0), v, np.nan), title, label="draws",
                    norm=LogNorm(*ESS_SCALE), limits=(limit,), extend="both")
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(f"loaded ensemble; converged: R-hat <= {RHAT_LIMIT}, bulk ESS >= {TARGET_MIN_ESS}; reliable MCSE: "
                 f"ESS >= {WARN_MIN_ESS} (red lines); blank: constant or not recorded")
    fig.tight_layout()
    return fig


def mark_not_converged(fig, line: str) -> None:
    """Stamp an unconverged run's figure: a red line of its verdict on top, and a faint diagonal NOT CONVERGED."""
    fig.text(0.5, 0.5, "NOT CONVERGED", color="red", alpha=0.12, fontsize=90, weight="bold", ha="center",
             va="center", rotation=25, zorder=1000)
    fig.text(0.005, 0.995, textwrap.shorten(line, 170), color="red", fontsize=8, weight="bold", ha="left", va="top")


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
    if run.network is not None:
        x, y = run.network.position[g]
        return f"W of grain {g} at ({x:+.1f}, {y:+.1f})"
    return f"W at z = {g // M + 1}, x = {run.x.ravel()[g]:+.1f}"


def fig_traces(run):
    plt = _plt()
    tr, thin = _trace(run)
    picks = slowest(run)
    if tr is None or not picks or tr.shape[1] < 4:
        return None
    fig, axes = plt.subplots(len(picks), 2, figsize=PAGE, squeeze=False)
    for row, (g, k) in zip(axes, picks, strict=True):
        data = tr[:, :, k]
        sweeps = (np.arange(data.shape[1]) + 1) * thin
        for c in range(data.shape[0]):
            row[0].plot(sweeps, data[c], lw=0.7, label=f"chain {c}")
        row[0].set_title(f"trace: {_label(run, g)}", fontsize=9)
        row[0].set_xlabel("recorded sweep")
        row[0].set_ylabel("W (force)")
        ranks = np.argsort(np.argsort(data.ravel())).reshape(data.shape)
        bins = np.linspace(0, data.size, 21)
        for c in range(data.shape[0]):
            row[1].hist(ranks[c], bins=bins, histtype="step", label=f"chain {c}")
        row[1].axhline(data.shape[1] / 20, color="k", lw=0.8, ls="--")
        row[1].set_title("rank plot (flat if the chains agree; dashed: the flat level)", fontsize=9)
        row[1].set_xlabel("rank of the draw among all chains' draws")
        row[1].set_ylabel("draws per bin")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def fig_autocorrelation(run):
    plt = _plt()
    tr, thin = _trace(run)
    picks = slowest(run)
    if tr is None or not picks or tr.shape[1] < 4:
        return None, []
    fig, ax = plt.subplots(figsize=PAGE)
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
    ax.set_title("autocorrelation of the slowest observables (thinned traces, averaged over chains)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig, notes


def report_figures(run, qmodel=False) -> tuple[list, list]:
    """``([(name, title, figure), ...], autocorrelation notes)``: every figure of the report, in order."""
    acf_fig, acf_notes = fig_autocorrelation(run)
    if run.network is not None:
        made = {"network_forces": fig_network(run, "f"), "network_G": fig_network(run, "G"),
                "force_distribution": fig_force_distribution(run), "stress_map": fig_stress(run),
                "traces_and_ranks": fig_traces(run), "autocorrelation": acf_fig}
    else:
        made = {"G_profiles": fig_profiles(run, qmodel), "G_map": fig_field(run, "G"),
                "G_err_map": fig_field(run, "G_err"), "broadening": fig_broadening(run),
                "convergence_maps": fig_maps(run), "traces_and_ranks": fig_traces(run), "autocorrelation": acf_fig}
    verdict, line = report_verdict(run)
    if not verdict.converged:
        for fig in made.values():
            if fig is not None:
                mark_not_converged(fig, line)
    return [(name, title, made[name]) for name, title in FIGURES if made.get(name) is not None], acf_notes


def _grains(ax, run, values, cmap, label, norm=None):
    """The network's grains as disks coloured by ``values`` (n,), its supports as short grey strokes."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle
    net = run.network
    disks = PatchCollection([Circle(p, r) for p, r in zip(net.position, net.radius, strict=True)], cmap=cmap, norm=norm,
                            edgecolor="0.3", linewidth=0.3)
    disks.set_array(np.ma.masked_invalid(np.asarray(values, float)))
    ax.add_collection(disks)
    c = len(net.contacts)
    for g, nu in zip(net.supports, np.asarray(net.normal)[c:], strict=True):
        foot = net.position[g] - net.radius[g] * nu
        ax.plot(*np.array([foot, foot - 0.4 * net.radius[g] * nu]).T, color="0.4", lw=1.5)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if label is not None:
        ax.figure.colorbar(disks, ax=ax, label=label)
    return disks


def fig_network(run, key="f"):
    """The network: contacts as segments with width and colour by the loaded ``<N>`` (``key = "f"``), or the grains
    coloured by ``G`` (``key = "G"``)."""
    plt = _plt()
    from matplotlib.collections import LineCollection
    net = run.network
    fig, ax = plt.subplots(figsize=PAGE)
    if key == "G":
        _grains(ax, run, run.G[0], "coolwarm", "G (per unit overload)")
        ax.set_title("response G = (<W>_F - <W>_0) / F of every grain")
    else:
        _grains(ax, run, np.full(len(net.position), np.nan), "Greys", None)
        c = len(net.contacts)
        N = np.asarray(run.loaded.mean_f)[:c]
        i, j = np.asarray(net.contacts).T
        # along the normal by the sum of the radii: a periodic contact is drawn to its partner's image
        ends = np.stack([net.position[i], net.position[i] + np.asarray(net.normal)[:c] *
                         (net.radius[i] + net.radius[j])[:, None]], axis=1)
        lines = LineCollection(list(ends), array=N, cmap="viridis", linewidths=0.5 + 4 * N / max(N.max(), 1e-300))
        ax.add_collection(lines)
        fig.colorbar(lines, ax=ax, label="<N> (force), loaded ensemble")
        ax.set_title("mean normal force of every contact (loaded ensemble); width and colour by <N>")
    fig.tight_layout()
    return fig


def fig_force_distribution(run):
    """``P(f / <f>)`` on log-linear axes, both ensembles, with one-sigma error bars (spread between chains)."""
    from .network import force_distribution
    plt = _plt()
    fig, ax = plt.subplots(figsize=PAGE)
    drawn = False
    for name, ens in run.ensembles.items():
        if ens.chains is None:
            continue
        edges, p, err = force_distribution(run, name)
        mid = 0.5 * (edges[1:] + edges[:-1])
        ok = p > 0
        ax.errorbar(mid[ok], p[ok], yerr=np.nan_to_num(err[ok]), marker="o", ms=3, capsize=2, ls="none",
                    label=f"{name} ensemble")
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    f = np.linspace(0, edges[-1], 100)
    ax.plot(f, np.exp(-f), ls="--", color="0.5", label="exp(-f / <f>), for comparison")
    ax.set_yscale("log")
    ax.set_xlabel("f / <f> (normal forces between grains)")
    ax.set_ylabel("P(f / <f>)")
    ax.set_title("distribution of the normal contact forces, pooled over contacts and stored draws; "
                 "errors: spread between chains")
    ax.legend()
    fig.tight_layout()
    return fig


def fig_stress(run):
    """The mean coarse-grained stress of every grain: pressure ``tr(sigma) / 2`` and shear ``(sxx - syy) / 2``."""
    from .network import grain_stress
    plt = _plt()
    sigma = grain_stress(run, "loaded")
    fig, axes = plt.subplots(1, 2, figsize=PAGE)
    _grains(axes[0], run, 0.5 * (sigma[:, 0, 0] + sigma[:, 1, 1]), "magma", "tr(sigma) / 2 (force / length)")
    axes[0].set_title("pressure of every grain (loaded ensemble)")
    _grains(axes[1], run, 0.5 * (sigma[:, 0, 0] - sigma[:, 1, 1]), "coolwarm", "(sxx - syy) / 2")
    axes[1].set_title("normal stress difference of every grain")
    fig.suptitle("sigma_i = (1 / (pi r_i^2)) sum_c r_ic (x) f_c, compression positive, from the mean forces")
    fig.tight_layout()
    return fig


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
    text = summary_text(run)
    files = []

    def write(name, data: bytes):
        tmp = new(out_dir / name)
        tmp.write_bytes(data)
        files.append(out_dir / name)

    write("summary.txt", text.encode())
    figures, acf_notes = report_figures(run, qmodel)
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
    write("report.html", _html(run, text, figures, images, acf_notes).encode())
    return text, files


def _cell(value, spec, bad) -> str:
    return f"<td class='bad'>{_fmt(value, spec)}</td>" if bad else f"<td>{_fmt(value, spec)}</td>"


def _html(run, text, figures, images, acf_notes) -> str:
    warn = verdict_warnings(run)
    rows = layer_table(run)
    head = ("<tr><th>z</th><th>sum G</th><th>max G_err</th><th>worst R-hat</th><th>worst rank R-hat</th>"
            "<th>worst tail R-hat</th><th>min ESS</th><th>min bulk ESS</th><th>max tau (sweeps)</th>"
            "<th>dx +- error</th></tr>")
    body = "".join(
        f"<tr><td>{r['z']}</td>" + _cell(r["sum_G"], ".5f", not np.isfinite(r["sum_G"]))
        + _cell(r["max_G_err"], ".2e", not np.isfinite(r["max_G_err"]))
        + _cell(r["rhat"], ".4f", rhat_too_large(r["rhat"]))
        + _cell(r["rhat_rank"], ".4f", rhat_too_large(r["rhat_rank"]))
        + _cell(r["rhat_tail"], ".4f", rhat_too_large(r["rhat_tail"])) + _cell(r["ess"], ".0f", ess_too_small(r["ess"]))
        + _cell(r["ess_bulk"], ".0f", bulk_ess_too_small(r["ess_bulk"]))
        + f"<td>{_fmt(r['tau'], '.1f')}</td><td>{_width(r)}</td></tr>" for r in rows)
    ident = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in identity(run))
    verdict, line = report_verdict(run)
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
