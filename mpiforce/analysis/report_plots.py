"""The report's figures of a lattice run: the response, its error and width, convergence maps, traces.

Every figure has the report's page size (:data:`PAGE`, A4 landscape).
The convergence maps draw the statistics of :data:`~mpiforce.store.STATISTICS`
marked ``mapped``, on fixed scales, with their criterion's limit.
"""

from __future__ import annotations

import textwrap

import numpy as np

from ..store import STATISTICS
from .convergence import autocorrelation, integrated_time
from .criteria import LIMITS, RHAT_LIMIT, TARGET_MIN_ESS, WARN_MIN_ESS
from .response import CLIP
from .report_text import widths

N_SLOWEST = 3
PAGE = (11.69, 8.27)  # inches, A4 landscape: every figure and every PDF page
X_LABEL = "x (grain spacings from the loaded grain)"
Z_LABEL = "depth z (layers)"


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


def fig_broadening(run, dx_widths=None):
    """The width ``dx(z)`` (``clipped_width``) with its batch-jackknife error, beside the lattice-line width.

    ``dx_widths``: :func:`~mpiforce.analysis.report_text.widths` of the run, where already computed.
    """
    plt = _plt()
    from matplotlib.ticker import MaxNLocator
    dx, dx_err = widths(run) if dx_widths is None else dx_widths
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
    panels = [s for s in STATISTICS if s.mapped and getattr(run.loaded, s.dataset) is not None]
    rows = 2 if len(panels) > 2 else 1
    fig, axes = plt.subplots(rows, -(-len(panels) // rows), figsize=PAGE, squeeze=False)
    for ax, stat in zip(axes.ravel(), panels, strict=False):
        v = np.asarray(getattr(run.loaded, stat.dataset), dtype=float)
        assert stat.criterion is not None  # a mapped statistic is judged
        limit = LIMITS[stat.criterion][0]
        if stat.units != "draws":
            _bricks(ax, run, v, stat.label, cmap="viridis_r", label=stat.label, norm=Normalize(*RHAT_SCALE),
                    limits=(limit,), extend="max")
        else:
            _bricks(ax, run, np.where(np.isfinite(v) & (v > 0), v, np.nan), stat.label, label="draws",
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
    for row, (g, k) in zip(axes, picks, strict=False):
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
