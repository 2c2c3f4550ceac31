"""Throughput of -n 2 against -n 1 (a measurement; run it on an otherwise idle machine).

Usage: .venv/bin/python studies/bench_ranks.py [--sweeps 20000]

Runs one hexagonal L = 20 scene of 4 chains with mpirun -n 1 and -n 2, side
by side in one invocation, and reports steps per sampling second from each
file's attributes, and their ratio.  Writes studies/results/bench_ranks.md.
"""

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from mpiforce import read_result
from mpiforce.harness import write_table

SCENE = """
[packing]
kind = "hexagonal"
layers = 20
[load]
overload = 10.0
[sampler]
chains = 4
sweeps = {sweeps}
burn_in = 100
seed = 1
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sweeps", type=int, default=20000)
    args = ap.parse_args()
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    rates = {}
    with tempfile.TemporaryDirectory() as d:
        scene = Path(d) / "s.toml"
        scene.write_text(SCENE.format(sweeps=args.sweeps))
        for n in (1, 2, 1, 2):
            out = Path(d) / f"n{n}.h5"
            subprocess.run(["mpirun", "-n", str(n), sys.executable, "-m", "mpi4py", "-m", "mpiforce", "run",
                            str(scene), "-o", str(out), "--force"], env=env, check=True, capture_output=True)
            r = read_result(out)
            rates.setdefault(n, []).append(r.steps / r.wall_seconds)
    r1, r2 = max(rates[1]), max(rates[2])
    text = (f"hexagonal L = 20, 4 chains x {args.sweeps} sweeps; best of two runs each\n\n"
            f"| ranks | steps per sampling second |\n|---|---|\n| 1 | {r1:.3g} |\n| 2 | {r2:.3g} |\n\n"
            f"-n 2 / -n 1 = {r2 / r1:.2f}\n")
    print(text)
    write_table(Path(__file__).parent / "results" / "bench_ranks", [text])


if __name__ == "__main__":
    main()
