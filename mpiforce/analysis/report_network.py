"""The report's figures of a network run: the network's forces and response, ``P(f / <f>)``, the grains' stress."""

from __future__ import annotations

import numpy as np

from .report_plots import PAGE, _plt


def _grains(ax, run, values, cmap, label, norm=None):
    """The network's grains as disks coloured by ``values`` (n,), its supports as short grey strokes."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle
    net = run.network
    disks = PatchCollection([Circle(p, r) for p, r in zip(net.position, net.radius, strict=True)], cmap=cmap,
                            norm=norm, edgecolor="0.3", linewidth=0.3)
    disks.set_array(np.ma.masked_invalid(np.asarray(values, float)))
    ax.add_collection(disks)
    c = len(net.contacts)
    for g, nu in zip(net.supports, np.asarray(net.normal)[c:], strict=False):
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
        lines = LineCollection(ends, array=N, cmap="viridis", linewidths=0.5 + 4 * N / max(N.max(), 1e-300))  # type: ignore[arg-type]  # (n, 2, 2): n segments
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
