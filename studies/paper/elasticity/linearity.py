"""Issue 20, item 6: linearity in the single-peaked regime, rectangular mu = 0.7: does G(F) - G(-F) scale with F?

Usage: .venv/bin/python studies/paper/elasticity/linearity.py [--runs runs/elasticity] [--out DIR]

Reads the pairs ``lin-rect-L10-F+X-mu0.7`` / ``lin-rect-L10-F-X-mu0.7`` (X = 0.1, 0.25, 0.5; scenes beside this
script, at a fixed precision in ``W``: ``W_err = 0.005`` for X = 0.5 and 0.25, ``0.0075`` for X = 0.1).  With ``W(F) = p + F G1 + F^2 G2 + ...``,
``D(F) = G(F) - G(-F) = 2 F G2 + O(F^3)``: linear response has ``D = 0``, the first correction grows as ``F``.
Per pair, over the grains at ``z >= 2``: ``chi^2`` per grain of ``D`` against 0 and its worst value in sigma;
the centre's sum ``S(F) = sum_z D(0, z)`` (the grain nearest the axis of each depth) and ``S(F) / F``;
and, against the largest ``F``'s ``D`` scaled by ``F / F_max``, the ``chi^2`` per grain of ``D(F) - (F /
F_max) D(F_max)`` (scaling holds: about 1) beside that of ``D(F) - D(F_max)`` (no scaling: ``D``
independent of ``F``, which a response with a cusp at ``F = 0`` gives, ``W(F) + W(-F) - 2 p ~ |F|``).  Errors: the
runs' ``G_err`` (batch means), independent runs adding in quadrature.  Writes ``linearity.md`` and
``linearity.png``.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

from mpiforce.harness import RunFile, pyplot, save_figure, write_table

HERE = Path(__file__).resolve().parent
PATTERN = re.compile(r"lin-rect-L(\d+)-F\+([0-9.]+)-mu0\.7$")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", default="runs/elasticity")
    ap.add_argument("--out", default=str(HERE))
    args = ap.parse_args()
    out = Path(args.out)
    pairs = {}
    for p in sorted(Path(args.runs).glob("lin-rect-L*-F+*-mu0.7.h5")):
        m = PATTERN.match(p.stem)
        other = p.with_name(p.name.replace("-F+", "-F-"))
        if m and other.exists():
            pairs[float(m[2])] = (RunFile(p), RunFile(other))
    if not pairs:
        raise SystemExit(f"no finished pairs in {args.runs}")
    F_max = max(pairs)
    Dm, sm = None, None
    rows, D_of = [], {}
    for F, (a, b) in sorted(pairs.items()):
        D = (a.G - b.G)[1:]
        sig = np.hypot(a.G_err, b.G_err)[1:]
        ok = np.isfinite(D) & (sig > 0)
        D_of[F] = (D, sig, ok, a, b)
    Dm, sm, okm, _, _ = D_of[F_max]
    lines = ["# Linearity at mu = 0.7 (issue 20, item 6): G(F) - G(-F) against F", "",
             "Rectangular mu = 0.7, L = 10; a fixed precision in W (target G_err = 0.005 / |F| at F = 0.5 and "
             "0.25, 0.0075 / |F| at 0.1). "
             "D(F) = G(F) - G(-F) over the grains at z >= 2; errors: the runs' G_err in quadrature.", "",
             "| F | runs (+F; -F): chains x sweeps, worst R-hat / min bulk ESS | max G_err | grains | "
             "chi^2 / grain of D | worst abs(D) / sigma | S(F) = sum_z D(0, z) | S(F) / F | "
             f"chi^2 / grain of D - (F / {F_max:g}) D({F_max:g}) | chi^2 / grain of D - D({F_max:g}) |",
             "|" + "---|" * 10]
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for F, (D, sig, ok, a, b) in sorted(D_of.items()):
        z = D[ok] / sig[ok]
        centre = [np.argmin(np.abs(a.x[i])) for i in range(1, a.L)]
        S = float(sum(D[i - 1, c] for i, c in zip(range(1, a.L), centre)))
        S_err = float(np.sqrt(sum(sig[i - 1, c] ** 2 for i, c in zip(range(1, a.L), centre))))
        both = ok & okm
        if F == F_max:
            scaled = const = "-"
        else:
            s2 = sig ** 2 + (F / F_max * sm) ** 2
            scaled = f"{np.mean((D - F / F_max * Dm)[both] ** 2 / s2[both]):.2f}"
            const = f"{np.mean((D - Dm)[both] ** 2 / (sig ** 2 + sm ** 2)[both]):.2f}"
        lines.append(f"| {F:g} | {a.precision}, {a.convergence}; {b.precision}, {b.convergence} | "
                     f"{max(np.nanmax(a.G_err[1:]), np.nanmax(b.G_err[1:])):.4f} | {int(ok.sum())} | "
                     f"{np.mean(z ** 2):.2f} | {np.max(np.abs(z)):.2f} | {S:+.4f} +- {S_err:.4f} | "
                     f"{S / F:+.3f} +- {S_err / F:.3f} | {scaled} | {const} |")
        print(lines[-1], flush=True)
        axes[0].errorbar([F], [S / F], yerr=[S_err / F], fmt="o", color="C0")
        zz = np.arange(2, a.L + 1)
        dc = np.array([D[i - 1, c] for i, c in zip(range(1, a.L), centre)])
        ec = np.array([sig[i - 1, c] for i, c in zip(range(1, a.L), centre)])
        axes[1].errorbar(zz + 0.05 * F, dc / F, yerr=ec / F, fmt="o-", ms=3, lw=0.8, label=f"F = {F:g}")
    axes[0].axhline(0, color="k", lw=0.5)
    axes[0].set_xlabel("F")
    axes[0].set_ylabel("S(F) / F = sum_z (G(F) - G(-F))(0, z) / F")
    axes[0].set_title("scaling with F: a constant (linear response: 0)", fontsize=8)
    axes[1].axhline(0, color="k", lw=0.5)
    axes[1].set_xlabel("z")
    axes[1].set_ylabel("(G(F) - G(-F)) / F at the centre")
    axes[1].legend(fontsize=7)
    save_figure(fig, out / "linearity")
    write_table(out / "linearity", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
