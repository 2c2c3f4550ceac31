"""The numbers behind the paper's claims, from the runs of studies/paper/reproduce.

Usage: .venv/bin/python studies/paper/claims.py [--runs runs/paper [DIR ...]] [--out studies/paper/figures/claims.md]

``--runs`` takes one directory or more; a scene found in two is an error.

Every number printed here is quoted in studies/paper/README.md.  Differences
between two runs are compared point by point at the same ``x`` and depth,
in units of their combined one-sigma error ``sqrt(err1^2 + err2^2)`` (the
files' ``G_err``); "max" is over ``x``.  Definitions of peaks and ``z*``
are those of mpiforce.analysis.profile.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mpiforce.analysis.profile import SIGNIFICANCE, crossover, mirror, peaks
from mpiforce.harness import RunFile as Run


def compare(a, b, z):
    """``(max |G_a - G_b|, that difference in sigma, max |diff| / sigma)`` at depth ``z`` over common ``x``."""
    i = z - 1
    xa, xb = np.round(a.x[i], 6), np.round(b.x[i], 6)
    common = np.intersect1d(xa, xb)
    ia = [int(np.flatnonzero(xa == v)[0]) for v in common]
    ib = [int(np.flatnonzero(xb == v)[0]) for v in common]
    d = a.G[i][ia] - b.G[i][ib]
    s = np.hypot(a.G_err[i][ia], b.G_err[i][ib])
    k = int(np.argmax(np.abs(d)))
    return abs(d[k]), abs(d[k]) / s[k], float(np.max(np.abs(d) / s))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", nargs="+", default=["runs/paper"])
    ap.add_argument("--out", default=str(Path(__file__).parent / "figures" / "claims.md"))
    args = ap.parse_args()
    paths = sorted((p for d in args.runs for p in Path(d).glob("*.h5")), key=lambda p: p.name)
    twice = sorted({p.name for p in paths if sum(q.name == p.name for q in paths) > 1})
    if twice:
        raise SystemExit(f"claims.py: {', '.join(twice)} found in more than one of --runs: keep one")
    runs = {p.stem: Run(p) for p in paths}
    out = []

    def say(text):
        out.append(text)
        print(text)

    say(f"# Numbers behind the claims (runs in {', '.join(args.runs)}; a second peak must stand "
        f"{SIGNIFICANCE:g} standard errors above the centre)")
    say("")
    say("## Precision and convergence")
    for name, r in runs.items():
        say(f"- {name}: {r.precision} sweeps, stop {r.result.stop_reason}, R-hat / bulk ESS (stopping) "
            f"{r.convergence}; split R-hat of W {r.rhat:.3f}, batch-means ESS {r.min_ess:.0f}")
    say("")
    say("## 1. Two peaks on the lattice lines near the top; one central peak deeper")
    for name in ("fig2a-hex-L20-F10", "fig2a-hex-L30-F10", "fig3-rect-L20-F3-mu0.1", "fig3-rect-L20-F3-mu0.7"):
        if name not in runs:
            continue
        r = runs[name]
        pos, height, double = peaks(r.G, r.x, r.G_err)
        # z = 2 cannot be double-peaked: its lattice-line grains are the central ones.
        on_line = [z for z in range(3, r.L + 1) if double[z - 1] and np.isclose(pos[z - 1], (z - 1) / 2)]
        text = ", ".join(f"z={z}: |x|={pos[z - 1]:g} G={height[z - 1]:.3f}" for z in (2, 5, 10, 15, 20) if z <= r.L)
        say(f"- {name}: peaks {text}; double-peaked on the lattice line at {len(on_line)} of {r.L - 2} "
            f"depths z >= 3; z* = {crossover(r.G, r.x, r.G_err)}")
    say("")
    say("## 2. Independent of system size (hexagonal F = 10)")
    for a, b in (("fig2a-hex-L20-F10", "fig2a-hex-L30-F10"), ("fig2a-hex-L10-F10", "fig2a-hex-L20-F10")):
        if a in runs and b in runs:
            for z in (2, 5, 10, 15):
                if z <= min(runs[a].L, runs[b].L):
                    d, ds, worst = compare(runs[a], runs[b], z)
                    say(f"- {a} vs {b}, z = {z}: max |dG| = {d:.4f} ({ds:.1f} sigma); worst point {worst:.1f} sigma")
    say("")
    say("## 3. z* grows with F (hexagonal L = 20, z = 15 profiles)")
    for F in ("1", "3", "10", "30"):
        name = "fig2a-hex-L20-F10" if F == "10" else f"fig2b-hex-L20-F{F}"
        if name in runs:
            r = runs[name]
            keys, gm = mirror(r.G, r.x, 14)
            k = int(np.argmax(gm))
            say(f"- F = {F}: z* = {crossover(r.G, r.x, r.G_err)}; at z = 15 centre G = {gm[0]:.4f}, "
                f"max G = {gm[k]:.4f} at |x| = {keys[k]:g}")
    say("")
    say("## 4. z* falls with mu (rectangular F = 3, and F = 0.5, 10, 30)")
    for F in ("0.5", "3", "10", "30"):
        parts = []
        for mu in ("0.1", "0.3", "0.5", "0.7"):
            name = f"fig3-rect-L20-F3-mu{mu}" if F == "3" else f"fig4-rect-L20-F{F}-mu{mu}"
            if name in runs:
                r = runs[name]
                parts.append(f"mu {mu}: z* = {crossover(r.G, r.x, r.G_err)} (R-hat {r.rhat:.2f})")
        say(f"- F = {F}: " + "; ".join(parts))
    say("")
    say("## 5. Linear at small F, not at large F")
    base = runs.get("fig2b-hex-L20-F1")
    for other in ("fig2b-hex-L20-F3", "fig2a-hex-L20-F10", "fig2b-hex-L20-F30"):
        if base is not None and other in runs:
            for z in (5, 10, 15):
                d, ds, worst = compare(base, runs[other], z)
                say(f"- hexagonal F = 1 vs {other}, z = {z}: max |dG| = {d:.4f} ({ds:.1f} sigma)")
    for mu in ("0.1", "0.3", "0.5", "0.7"):
        a, b = f"fig4-rect-L20-F0.5-mu{mu}", f"fig3-rect-L20-F3-mu{mu}"
        if a in runs and b in runs:
            d, ds, worst = compare(runs[a], runs[b], 10)
            say(f"- rectangular mu = {mu}, F = 0.5 vs 3, z = 10: max |dG| = {d:.4f} ({ds:.1f} sigma)")
    Path(args.out).write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
