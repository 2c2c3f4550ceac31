"""A first report: a text summary and a PNG of ``G(x, z)`` at several depths."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..store.hdf5 import read_run
from .response import broadening


def summary_text(run: dict) -> str:
    """Plain-text convergence and response summary of a run file's contents."""
    a = run["attrs"]
    G, G_err = run["/response/G"], run["/response/G_err"]
    z = run["/geometry/z"]
    x = run["/geometry/x"]
    rec = run.get("/geometry/recorded", np.ones(len(z), bool))
    lines = [
        f"mpiforce {a['version']} run: method {a.get('method', '?')}, baseline {a['baseline']}, "
        f"estimator {a['estimator']}, stop {a['stop_reason']}",
        f"ranks {a['ranks']}, steps {a['steps']}, sampling {a['wall_seconds']:.2f} s",
        "",
        f"{'z':>4} {'sum G':>10} {'max G_err':>10} {'worst rhat':>10} {'min ess':>10} {'dx':>8}",
    ]
    rhat = run["/ensembles/loaded/rhat_W"]
    ess = run["/ensembles/loaded/ess_W"]
    dx = broadening(np.where(np.isfinite(G), G, 0.0), x)
    for i, depth in enumerate(z):
        if not rec[i]:
            continue
        r = rhat[i][np.isfinite(rhat[i])]
        e = ess[i][np.isfinite(ess[i])]
        lines.append(f"{depth:>4d} {np.nansum(G[i]):>10.5f} {np.nanmax(G_err[i]):>10.2e} "
                     f"{(f'{r.max():.4f}' if r.size else 'n/a'):>10} "
                     f"{(f'{e.min():.0f}' if e.size else 'exact'):>10} {dx[i]:>8.3f}")
    warnings = a.get("warnings", [])
    if isinstance(warnings, str):
        warnings = [warnings]
    lines.append("")
    lines.extend([f"WARNING: {w}" for w in warnings] or ["no warnings"])
    return "\n".join(lines) + "\n"


def profile_depths(z, recorded, n=4):
    """Up to ``n`` recorded depths spread from the top to the bottom."""
    zs = np.asarray(z)[np.asarray(recorded, bool)]
    zs = zs[zs > 1] if (zs > 1).any() else zs
    idx = np.unique(np.linspace(0, len(zs) - 1, min(n, len(zs))).round().astype(int))
    return zs[idx]


def plot_profiles(run: dict, path) -> Path:
    """PNG of ``G(x, z)`` with one-sigma error bands at several depths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    G, G_err, x = run["/response/G"], run["/response/G_err"], run["/geometry/x"]
    z = run["/geometry/z"]
    rec = run.get("/geometry/recorded", np.ones(len(z), bool))
    fig, ax = plt.subplots(figsize=(6, 4))
    for depth in profile_depths(z, rec):
        i = depth - 1
        order = np.argsort(x[i])
        xs, g, e = x[i][order], G[i][order], G_err[i][order]
        line, = ax.plot(xs, g, marker="o", ms=3, label=f"z = {depth}")
        ax.fill_between(xs, g - e, g + e, color=line.get_color(), alpha=0.3)
    ax.set_xlabel("x - x0")
    ax.set_ylabel("G(x, z)")
    ax.legend()
    ax.set_title(f"mean response ({run['attrs'].get('method', '')}), bands: 1 sigma")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_report(run_path, out_dir=None) -> tuple[str, list[Path]]:
    """Summary text and figures of a run file; returns ``(text, [files])``."""
    run = read_run(run_path)
    run_path = Path(run_path)
    out_dir = Path(out_dir) if out_dir else run_path.with_name(run_path.stem + "_report")
    out_dir.mkdir(parents=True, exist_ok=True)
    text = summary_text(run)
    (out_dir / "summary.txt").write_text(text)
    png = plot_profiles(run, out_dir / "G_profiles.png")
    return text, [out_dir / "summary.txt", png]
