"""Issue 20, item 6: the hexagonal G against the isotropic elastic slab on a rigid base, not Flamant alone.

Usage: .venv/bin/python studies/paper/elasticity/slab.py RUN.h5 [RUN.h5 ...] [--out studies/paper/elasticity]

For each hexagonal run with periodic sides (its ``G`` only, so either lateral sum) and, beside it, the
continuum (:mod:`mpiforce.analysis.elastic_slab`): a strip of the packing's width ``M``, periodic, of
thickness ``H = L h`` (``h = sqrt(3)/2``; the cut above layer ``z`` is at depth ``s = (z - 1) h``, the
pegs' at ``L h``), on a rough or a smooth rigid base, two-dimensional Poisson ratio ``nu_2d = 1/3``
(plane stress at ``nu = 1/3``; the triangular lattice's), and Flamant's half-plane.  The continuum is
sampled on the grains' ``(x, s)``.  Writes ``slab.md`` and ``slab.png``:

- ``s G(0)`` against ``s / H`` (the run, the slabs, Flamant) and the issue's reference values (the table: at the grain
  nearest the axis, ``x = 0`` or ``+-1/2``, the slab at the same grain; the figure: the layers with a grain on the axis);
- per run, over the depths with ``s / H <= 1/2`` (``z >= 3``): the rms of ``G - G_model`` in units of
  ``G_err`` and relative to Flamant's peak, for each model;
- the width's exponent ``alpha`` (``clipped_width ~ s^alpha``, ``s / H <= 1/2`` only, ``z >= 3``),
  with its batch-jackknife error, beside the same fit on each continuum model sampled on the grains;
  and, to show why the fit must stop there, the same over ``z = 4 .. L`` (issue 15's range): there the
  floor and the packing's width (the clipping window, three widths, reaches the periodic image) pull
  every model's ``alpha`` below 1, Flamant's included.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mpiforce.analysis.elastic_slab import flamant_stress, periodic_slab_stress
from mpiforce.analysis.elasticity import profile_width_exponent
from mpiforce.harness import RunFile, pyplot, save_figure, write_table

HERE = Path(__file__).resolve().parent
NU2 = 1.0 / 3.0
ISSUE = {"s/H": (0.2, 0.45, 0.7, 0.95), "rough": (0.640, 0.666, 0.726, 0.803), "smooth 0.95": 0.878}
Z_MIN = 3  # the first depth fitted and compared (z = 2 is the loaded grain's two contacts)


def continuum(r, model: str):
    """``G`` of a continuum model on the run's grains, shape (L, M); row 0 (s = 0) is the load itself."""
    L, M = r.G.shape
    h = r.packing.layer_spacing
    H = L * h
    s = (np.arange(1, L)) * h
    G = np.zeros((L, M))
    G[0] = r.G[0]
    for i in range(1, L):
        x = r.x[i]
        if model == "flamant":
            G[i] = flamant_stress(x, s[i - 1])[2]
        else:
            G[i] = periodic_slab_stress(x, [s[i - 1]], H, M, NU2, model)[2][0]
    return G


def upper_half(L):
    """Depths ``z`` with ``s / H = (z - 1) / L <= 1/2`` from ``Z_MIN`` down."""
    return np.array([z for z in range(Z_MIN, L + 1) if (z - 1) / L <= 0.5])


def describe(r) -> str:
    pk = r.scene["packing"]
    return (f"L = {r.L}, F = {r.F:g}, k = {pk.get('lateral', 1.0):g}, "
            f"{pk.get('lateral_sum', 'layer')} sum{'s' if pk.get('lateral_sum', 'layer') == 'layer' else ''}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--out", default=str(HERE))
    args = ap.parse_args()
    out = Path(args.out)
    runs = {Path(p).stem: RunFile(p) for p in args.runs}
    models = ("rough", "smooth", "flamant")
    lines = ["# The hexagonal G against the elastic slab on a rigid base (issue 20, item 6)", "",
             f"Continuum: a periodic strip of the packing's width M, thickness H = L h (h = sqrt(3)/2), "
             f"nu_2d = {NU2:.4g} (plane stress at nu = 1/3), on a rough (no-slip) or smooth (free-slip) rigid "
             "base; Flamant's half-plane beside it. Sampled on the grains at s = (z - 1) h. "
             "Errors: batch jackknife over each run's Welford batches.", "",
             "## The slab's s G(0) against the issue's values (infinite slab, nu_2d = 1/3)", "",
             "| s/H | issue, rough | slab, rough | slab, smooth | Flamant |", "|---|---|---|---|---|"]
    from mpiforce.analysis.elastic_slab import slab_stress
    sH = np.array(ISSUE["s/H"])
    rough = sH * slab_stress([0.0], sH, 1.0, NU2, "rough")[2][:, 0]
    smooth = sH * slab_stress([0.0], sH, 1.0, NU2, "smooth")[2][:, 0]
    for q in range(len(sH)):
        lines.append(f"| {sH[q]:g} | {ISSUE['rough'][q]:.3f}"
                     f"{' (smooth: %.3f)' % ISSUE['smooth 0.95'] if q == len(sH) - 1 else ''} | {rough[q]:.4f} | "
                     f"{smooth[q]:.4f} | {2 / np.pi:.4f} |")
    lines += ["", "## Runs: the profile at s/H <= 1/2 and the width's exponent there", "",
              "| run | scene | chains x sweeps | worst R-hat / min bulk ESS | max G_err (z >= 2) | z compared | "
              "rms (G - slab rough) / G_err | rms (G - slab smooth) / G_err | rms (G - Flamant) / G_err | "
              "rms (G - slab rough) / (2/pi) | alpha (run) | alpha (slab rough / smooth / Flamant on the grains) | "
              "alpha over z = 4..L, not to be used (run; slab rough / smooth / Flamant) | "
              "s G at the grain nearest the axis (x = 0, or +-1/2 in odd layers), s/H = 0.2, 0.45, 0.7, 0.95 (run; slab rough) |",
              "|" + "---|" * 14]
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, r in runs.items():
        zs = upper_half(r.L)
        rows = zs - 1
        G_models = {m: continuum(r, m) for m in models}
        keep = np.isfinite(r.x[rows])
        rms = {}
        for m in models:
            dev = (r.G[rows] - G_models[m][rows])[keep]
            rms[m] = float(np.sqrt(np.mean((dev / r.G_err[rows][keep]) ** 2)))
        rel = float(np.sqrt(np.mean(((r.G[rows] - G_models["rough"][rows])[keep]) ** 2 * ((zs[:, None] - 1)
                                                                                         * r.packing.layer_spacing
                                                                                         ).repeat(r.M, 1)[keep] ** 2))
                    / (2 / np.pi))
        z_range = (int(zs[0]), int(zs[-1]))
        alpha, alpha_err = r.jackknife(lambda G: profile_width_exponent(G, r.x, z_range))
        alphas = [profile_width_exponent(G_models[m], r.x, z_range) for m in models]
        full = (4, r.L)  # the whole depth, as issue 15's table fitted it (floor and width included)
        alpha_full, alpha_full_err = r.jackknife(lambda G: profile_width_exponent(G, r.x, full))
        alpha_full_m = [profile_width_exponent(G_models[m], r.x, full) for m in models]
        h = r.packing.layer_spacing
        centre = np.array([r.G[i][np.argmin(np.abs(r.x[i]))] for i in range(r.L)])
        c_err = np.array([r.G_err[i][np.argmin(np.abs(r.x[i]))] for i in range(r.L)])
        slab_c = np.array([G_models["rough"][i][np.argmin(np.abs(r.x[i]))] for i in range(r.L)])
        s = np.arange(r.L) * h
        at = []
        for q in sH:
            z = int(round(q * r.L)) + 1
            if z <= r.L:
                at.append(f"{s[z - 1] * centre[z - 1]:.3f} +- {s[z - 1] * c_err[z - 1]:.3f}; "
                          f"{s[z - 1] * slab_c[z - 1]:.3f} (z = {z})")
        lines.append(f"| {name} | {describe(r)} | {r.precision} | {r.convergence} | {np.nanmax(r.G_err[1:]):.4f} | "
                     f"{z_range[0]}-{z_range[1]} | {rms['rough']:.1f} | {rms['smooth']:.1f} | {rms['flamant']:.1f} | "
                     f"{rel:.3f} | {alpha:.3f} +- {alpha_err:.3f} | "
                     f"{alphas[0]:.3f} / {alphas[1]:.3f} / {alphas[2]:.3f} | "
                     f"{alpha_full:.3f} +- {alpha_full_err:.3f}; {alpha_full_m[0]:.3f} / {alpha_full_m[1]:.3f} / "
                     f"{alpha_full_m[2]:.3f} | {'<br>'.join(at)} |")
        print(lines[-1], flush=True)
        even = np.array([np.any(np.isclose(r.x[i], 0.0)) for i in range(r.L)])  # a grain on the axis
        sel = even & (np.arange(r.L) >= 1)
        line, = axes[0].plot((s / (r.L * h))[sel], (s * centre)[sel], "o", ms=3, label=f"{name}")
        axes[0].errorbar((s / (r.L * h))[sel], (s * centre)[sel], yerr=(s * c_err)[sel], fmt="none",
                         color=line.get_color())
        axes[0].plot((s / (r.L * h))[sel], (s * slab_c)[sel], "-", color=line.get_color(), lw=0.8)
        z_mid = zs[-1]
        i = z_mid - 1
        order = np.argsort(r.x[i])
        axes[1].plot(r.x[i][order] / s[i], s[i] * r.G[i][order], "o-", ms=2, lw=0.6, color=line.get_color(),
                     label=f"{name}, z = {z_mid}")
        axes[1].plot(r.x[i][order] / s[i], s[i] * G_models["rough"][i][order], "--", color=line.get_color(), lw=1)
    sh = np.linspace(0.05, 1.0, 60)
    axes[0].plot(sh, sh * slab_stress([0.0], sh, 1.0, NU2, "rough")[2][:, 0], "k-", lw=1.2,
                 label="slab, rough, infinite width")
    axes[0].plot(sh, sh * slab_stress([0.0], sh, 1.0, NU2, "smooth")[2][:, 0], "k:", lw=1.2,
                 label="slab, smooth, infinite width")
    axes[0].axhline(2 / np.pi, color="grey", lw=0.8, ls="--", label="Flamant 2/pi")
    axes[0].plot(sH, ISSUE["rough"], "kx", label="issue 20's values (rough)")
    axes[0].set_xlabel("s / H")
    axes[0].set_ylabel("s G(0)")
    axes[0].set_title("centre of the response (lines: the periodic slab of each run's width, rough)", fontsize=8)
    axes[0].legend(fontsize=6)
    uu = np.linspace(-3, 3, 200)
    axes[1].plot(uu, 2 / (np.pi * (1 + uu ** 2) ** 2), color="grey", lw=0.8, ls="--", label="Flamant")
    axes[1].set_xlabel("u = x / s")
    axes[1].set_ylabel("s G")
    axes[1].set_xlim(-3, 3)
    axes[1].set_title("the deepest profile with s/H <= 1/2 (dashed: the rough slab)", fontsize=8)
    axes[1].legend(fontsize=6)
    save_figure(fig, out / "slab")
    write_table(out / "slab", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
