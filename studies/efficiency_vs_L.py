"""Cost growth: steps/s and efficiency against L, from the speed-vs-error runs.

Usage: .venv/bin/python studies/efficiency_vs_L.py

Reads ``studies/results/speed_vs_error_{packing}_L{L}.json`` (written by
``studies/speed_vs_error.py``) and fits ``log(value) = a + b log(L)`` per
method over the sizes present.  Note that each size comes from its own run,
so across sizes the machine's load may differ (ratios within one size come
from one run).  Writes ``studies/results/efficiency_vs_L.{md,png}``.
"""

import json
import re
from pathlib import Path

import numpy as np

from mpiforce.harness import pyplot, save_figure, write_table

RESULTS = Path(__file__).parent / "results"


def load():
    data = {}
    for path in sorted(RESULTS.glob("speed_vs_error_*_L*.json")):
        packing, L = re.match(r"speed_vs_error_(\w+)_L(\d+)\.json", path.name).groups()
        for method, curve in json.loads(path.read_text()).items():
            last = curve[-1]
            if "steps_per_s" not in last:
                continue  # an older run without the columns used here
            data.setdefault(packing, {}).setdefault(method, {})[int(L)] = last
    return data


def slope(Ls, values):
    Ls, values = np.asarray(Ls, float), np.asarray(values, float)
    ok = np.isfinite(values) & (values > 0)
    if ok.sum() < 2:
        return np.nan
    return float(np.polyfit(np.log(Ls[ok]), np.log(values[ok]), 1)[0])


def main():
    data = load()
    lines = ["Fitted exponents b of value ~ L^b, over the sizes shown; efficiency = 1/(var x CPU s) of the "
             "mean of W at z = L from replicas (studies/speed_vs_error.py).", ""]
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for packing, methods in data.items():
        lines += [f"## {packing}", "", "| method | L | steps/s | efficiency | own ESS/s | replica ESS/s |",
                  "|---|---|---|---|---|---|"]
        fits = []
        for method, by_L in methods.items():
            Ls = sorted(by_L)
            for L in Ls:
                r = by_L[L]
                lines.append(f"| {method} | {L} | {r['steps_per_s']:.3g} | {r['efficiency']:.3g} "
                             f"| {r['own_ess_per_s']:.3g} | {r['replica_ess_per_s']:.3g} |")
            sb = slope(Ls, [by_L[L]["steps_per_s"] for L in Ls])
            eb = slope(Ls, [by_L[L]["efficiency"] for L in Ls])
            fits.append(f"| {method} | {', '.join(map(str, Ls))} | {sb:.2f} | {eb:.2f} |")
            style = "-" if packing == "hexagonal" else "--"
            axes[0].loglog(Ls, [by_L[L]["steps_per_s"] for L in Ls], style, marker="o",
                           label=f"{packing[:4]} {method}")
            axes[1].loglog(Ls, [by_L[L]["efficiency"] for L in Ls], style, marker="o",
                           label=f"{packing[:4]} {method}")
        lines += ["", "| method | sizes | steps/s exponent | efficiency exponent |", "|---|---|---|---|"] + fits + [""]
    axes[0].set_ylabel("steps per CPU second")
    axes[1].set_ylabel("efficiency 1/(var x CPU s)")
    for ax in axes:
        ax.set_xlabel("L")
    axes[1].legend(fontsize=6, ncol=2)
    save_figure(fig, RESULTS / "efficiency_vs_L", formats=("png",), dpi=120)
    write_table(RESULTS / "efficiency_vs_L", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
