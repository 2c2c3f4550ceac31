"""Short runs from natural starts against the converged ensemble: tables and figures (issue 26, part 2).

    PYTHONPATH=. .venv/bin/python studies/paper/starts/analyse.py [--runs runs/starts]

Reads ``<runs>/short/short-*.npz`` and ``<runs>/short-extra*/`` (more chains of a scene and start, pooled
with the first file's for every run length they reach; ``shortruns.py``), the converged
references ``<runs>/ref-*.h5`` and the profiles of ``responses.py``
(``<runs>/responses-profiles.npz``); writes ``starts/shortruns.{csv,md}``,
``starts/trajectories.png`` and ``starts/profiles.png`` (and PDFs).

A run of ``n`` sweeps is the mean of ``W`` over sweeps ``1..n`` of every
chain from the start (no burn-in; ``window = "all"``), or over sweeps
``n/2+1..n`` (half of it burn-in; ``window = "half"``).  ``G = (<W> - p) / F``
against the exact baseline.  ``z_single`` uses within-run errors (10
batches of the window, pooled over chains), as the run's own author would.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from points import single_peak_depth  # noqa: E402

from mpiforce.analysis.profile import crossover_line_centre, line_centre_gap  # noqa: E402

LENGTHS = (1, 3, 10, 30, 100, 300, 1000, 3000, 10000)
GAP_DEPTHS = (5, 10, 15, 20, 30)


def short_profile(W, n, F, window="all", n_batches=10):
    """``G`` and its within-run error after ``n`` sweeps; ``W`` has shape (chains, sweeps + 1, L, M)."""
    lo = 1 if window == "all" else n // 2 + 1
    seg = W[:, lo:n + 1].astype(float)
    G = (seg.mean(axis=(0, 1)) - 1.0) / F
    k = seg.shape[1] // n_batches
    if k < 1:
        return G, None
    b = seg[:, :k * n_batches].reshape(seg.shape[0], n_batches, k, *seg.shape[2:]).mean(axis=2)
    err = b.reshape(-1, *seg.shape[2:]).std(axis=0, ddof=1) / np.sqrt(b.shape[0] * b.shape[1]) / F
    return G, err


def features(G, x, G_err=None) -> dict:
    gap = line_centre_gap(G, x)
    out = {"z_line": crossover_line_centre(G, x), "z_single": single_peak_depth(G, x, G_err)}
    for z in GAP_DEPTHS:
        out[f"gap{z}"] = float(gap[z - 1]) if z <= G.shape[0] else np.nan
    return out


def load_profiles(runs: Path) -> dict:
    path = runs / "responses-profiles.npz"
    if not path.exists():
        return {}
    d = np.load(path)
    return {tuple(k.split("|")): d[k] for k in d.files}


def fmt(v, spec=".3f"):
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs/starts")
    a = ap.parse_args(argv)
    runs = Path(a.runs)
    prof = load_profiles(runs)
    rows, curves = [], {}
    groups = {}
    for folder in sorted(p for p in runs.glob("short*") if p.is_dir()):
        for path in sorted(folder.glob("short-*.npz")):
            d = np.load(path)
            name = path.stem[len("short-"):].rsplit("-", 1)[0]
            groups.setdefault((name, str(d["start"])), []).append(d)
    for (name, start), files in sorted(groups.items()):
        x, F, method = files[0]["x"], float(files[0]["F"]), str(files[0]["method"])
        longest = max(int(d["sweeps"]) for d in files)
        conv = prof.get((name, "converged"))
        G0 = prof.get((name, start))
        for window in ("all", "half"):
            for n in [m for m in LENGTHS if m <= longest] + ([longest] if longest not in LENGTHS else []):
                if window == "half" and n < 2:
                    continue
                # every chain long enough: the files' chains, cut to n sweeps
                W = np.concatenate([d["W"][:, :n + 1] for d in files if int(d["sweeps"]) >= n])
                G, err = short_profile(W, n, F, window)
                row = {"scene": name, "start": start, "method": method, "chains": W.shape[0],
                       "sweeps": n, "window": window, **features(G, x, err)}
                if conv is not None:
                    row["rms_to_converged"] = float(np.sqrt(np.nanmean((G - conv[0]) ** 2)))
                rows.append(row)
                curves[(name, start, window, n)] = G
        if G0 is not None:
            rows.append({"scene": name, "start": start, "method": "-", "chains": 0, "sweeps": 0, "window": "start",
                         **features(G0[0], x),
                         **({"rms_to_converged": float(np.sqrt(np.nanmean((G0[0] - conv[0]) ** 2)))}
                            if conv is not None else {})})
    keys = ["scene", "start", "method", "chains", "sweeps", "window", "z_line", "z_single"] + \
        [f"gap{z}" for z in GAP_DEPTHS] + ["rms_to_converged"]
    with open(HERE / "shortruns.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    lines = ["# Short runs from natural starts (generated by `analyse.py`; see README.md)", "",
             "`gapZ` = G on the lattice line minus G at the centre at depth Z (mirror averages; > 0: the line "
             "leads); `z_line`, `z_single`: crossover depths ('-': not reached within the packing). "
             "`sweeps = 0`: the start itself. Every sweep from the start is averaged (window 'all'; the CSV also "
             "has 'half': the second half only). `z_single` uses the run's own batch errors, which a short chain "
             "underestimates. Converged rows: the reference runs named in responses.md.", "",
             "| scene | start | sampler | chains | sweeps | window | z_line | z_single | gap5 | gap10 | gap15 | gap20 | "
             "rms to converged |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    order = sorted(rows, key=lambda r: (r["scene"], r["start"], r["window"] != "start", r["window"], r["sweeps"]))
    for r in order:
        if r["window"] == "half":
            continue  # in the CSV only
        lines.append(f"| {r['scene']} | {r['start']} | {r['method']} | {r['chains']} | {r['sweeps']} | {r['window']} | "
                     f"{fmt(r['z_line'], '.1f')} | {fmt(r['z_single'], '.0f')} | {fmt(r['gap5'])} | {fmt(r['gap10'])} | "
                     f"{fmt(r['gap15'])} | {fmt(r['gap20'])} | {fmt(r.get('rms_to_converged'), '.4f')} |")
    for name in sorted({r["scene"] for r in rows}):
        conv = prof.get((name, "converged"))
        if conv is not None:
            f = features(conv[0], conv[1], conv[2])
            lines.append(f"| {name} | converged | - | - | - | - | {fmt(f['z_line'], '.1f')} | {fmt(f['z_single'], '.0f')} | "
                         f"{fmt(f['gap5'])} | {fmt(f['gap10'])} | {fmt(f['gap15'])} | {fmt(f['gap20'])} | 0 |")
    (HERE / "shortruns.md").write_text("\n".join(lines) + "\n")
    figures(rows, curves, prof)
    print("wrote", HERE / "shortruns.csv", HERE / "shortruns.md")


TRAJECTORIES = ("hex-L10-F10", "hex-L20-F10", "hex-L30-F10", "hex-L20-F1", "hex-L20-F3", "hex-L20-F30",
                "rect-L20-F3-mu0.5", "rect-L20-F3-mu0.7")
PROFILES = ("hex-L10-F10", "hex-L20-F10", "hex-L30-F10", "rect-L20-F3-mu0.5", "rect-L20-F3-mu0.7")


def figures(rows, curves, prof):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    have = {r["scene"] for r in rows}
    scenes = [s for s in TRAJECTORIES if s in have]
    # Trajectories: the line-minus-centre gap against run length.
    fig, axes = plt.subplots(2, (len(scenes) + 1) // 2, figsize=(3.2 * ((len(scenes) + 1) // 2), 6.2), squeeze=False)
    for ax in axes.ravel()[len(scenes):]:
        ax.axis("off")
    for ax, name in zip(axes.ravel(), scenes):
        L = int(name.split("-L")[1].split("-")[0])
        z = 15 if L >= 20 else 10
        z = min(z, L)
        key = f"gap{z}" if f"gap{z}" in rows[0] else "gap10"
        for start, colour in (("t0", "C3"), ("analytic", "C0")):
            pts = sorted((r["sweeps"], r[key]) for r in rows if r["scene"] == name and r["start"] == start
                         and r["window"] == "all")
            if pts:
                ax.plot(*zip(*pts), "o-", color=colour, label=f"from {start}")
            s0 = [r[key] for r in rows if r["scene"] == name and r["start"] == start and r["window"] == "start"]
            if s0:
                ax.axhline(s0[0], color=colour, ls=":", lw=1)
        conv = prof.get((name, "converged"))
        if conv is not None:
            ax.axhline(line_centre_gap(conv[0], conv[1])[z - 1], color="k", lw=1.5, label="converged")
        ax.axhline(0, color="grey", lw=0.5)
        ax.set_xscale("log")
        ax.set_xlabel("run length (sweeps)")
        ax.set_title(f"{name}: gap at z = {z}", fontsize=9)
        ax.set_ylabel("G(line) - G(centre)", fontsize=8)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(HERE / f"trajectories.{ext}", dpi=90)
    plt.close(fig)
    scenes = [s for s in PROFILES if s in have]
    # Profiles: start, longest short run, converged, at four depths.
    fig, axes = plt.subplots(len(scenes), 4, figsize=(12, 2.6 * len(scenes)), squeeze=False)
    for row_axes, name in zip(axes, scenes):
        L = int(name.split("-L")[1].split("-")[0])
        depths = (5, 10, 15, 20) if L >= 20 else (2, 5, 8, 10)
        for ax, z in zip(row_axes, depths):
            i = z - 1
            for start, colour in (("t0", "C3"), ("analytic", "C0")):
                p = prof.get((name, start))
                if p is not None:
                    o = np.argsort(p[1][i])
                    ax.plot(p[1][i][o], p[0][i][o], ":", color=colour, lw=1, label=f"{start} (point)")
                longest = max([k[3] for k in curves if k[:3] == (name, start, "all")], default=None)
                if longest is not None:
                    G = curves[(name, start, "all", longest)]
                    x = prof.get((name, "converged"), prof.get((name, "t0")))
                    xs = x[1][i] if x is not None else np.arange(G.shape[1]) - G.shape[1] // 2
                    o = np.argsort(xs)
                    ax.plot(xs[o], G[i][o], "-", color=colour, lw=1, label=f"{start}, {longest} sweeps")
            conv = prof.get((name, "converged"))
            if conv is not None:
                o = np.argsort(conv[1][i])
                ax.errorbar(conv[1][i][o], conv[0][i][o], conv[2][i][o], color="k", lw=1.2, label="converged")
            ax.set_title(f"{name}, z = {z}", fontsize=8)
            ax.set_xlim(-(z + 2) * 0.8, (z + 2) * 0.8)
        row_axes[0].set_ylabel("G")
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(HERE / f"profiles.{ext}", dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    main()
