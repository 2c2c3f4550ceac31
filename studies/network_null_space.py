"""The null-space basis of a network's balance equations: height-ordered elimination against pivoted QR.

Usage: nice -n 10 .venv/bin/python studies/network_null_space.py [--names bidisperse50 bidisperse100 bidisperse300]
       [--mus 0 0.5] [--sweeps 2000] [--chains 4] [--max-seconds 300] [--basis-only]

For each example network under ``scenes/networks/`` and each ``mu``, both bases of
:class:`~mpiforce.model.NetworkPacking` (``basis="height"``, ``"qr"``; docs/networks.md,
"Parametrisation") are built and sampled at equal sweeps: ``--chains`` chains of ``--sweeps`` recorded
sweeps after ``--sweeps // 4`` of burn-in (the scene's sampler settings otherwise: coordinate hit-and-run,
``q = 0.95``, the scene's seed), one after another in this process, the loaded ensemble.  Reported:
``d``, nonzeros of the basis ``Z`` and of ``A``, CPU seconds of the basis and of the whole model build
(both include the interior-point LP), CPU ms per sweep, the smallest batch-means ESS over every recorded
``W`` and force, ``tau = draws / ESS`` of that slowest observable, and its ESS per CPU second of the
recorded sweeps.  A pair whose estimated sampling time exceeds ``--max-seconds`` is sampled at fewer
sweeps (both bases alike) and says so.  Writes ``studies/results/network_null_space.md`` and ``.json``.

``--basis-only``: no sampling; for each basis the largest coefficient of ``Z`` and the largest balance
residual ``|E f0 + e|`` of the loaded polytope's particular solution; writes ``network_null_space_basis.md``.
"""

import argparse
import dataclasses
import time
from pathlib import Path


from mpiforce.harness import run_chains_timed
from mpiforce.harness.replicas import mixing_summary
from mpiforce.harness.tables import command_line, markdown_table, write_table
from mpiforce.model import network_packing
from mpiforce.run.plan import load_scene
from mpiforce.store import read_network_file

ROOT = Path(__file__).resolve().parents[1]


def build(plan, mu, basis):
    """``(packing, polytope, basis CPU s, build CPU s)`` of one example network under its scene's load."""
    arrays = read_network_file(plan.scene.values["packing.file"])
    t0 = time.process_time()
    packing = network_packing(arrays, mu=mu, basis=basis, file=plan.scene.values["packing.file"])
    t_basis = time.process_time() - t0
    P = packing.polytope(plan.load)
    return packing, P, t_basis, time.process_time() - t0


def basis_only(args):
    """The conditioning of both bases: largest coefficient, largest balance residual (no sampling)."""
    rows = []
    for name in args.names:
        for mu in args.mus:
            plan = load_scene(ROOT / "scenes" / "networks" / f"{name}.toml", [f"packing.mu={mu}"])
            for basis in ("height", "qr"):
                packing, P, _, _ = build(plan, mu, basis)
                b = packing._basis()
                e = packing.external_vector(plan.load)
                rows.append([name, f"{mu:g}", basis, P.dim, b.Z.nnz, f"{abs(b.Z).max():.3g}",
                             f"{abs(b.residual(b.solve(e), e)).max():.2g}"])
                print(" | ".join(map(str, rows[-1])), flush=True)
    lines = ["# Null-space bases of the example networks: largest coefficient and balance residual", "",
             *markdown_table(["network", "mu", "basis", "d", "nnz Z", "max |Z|", "max |E f0 + e|"], rows)]
    print(write_table(args.out + "_basis", lines))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--names", nargs="+", default=["bidisperse50", "bidisperse100", "bidisperse300"])
    ap.add_argument("--mus", nargs="+", type=float, default=[0.0, 0.5])
    ap.add_argument("--sweeps", type=int, default=2000)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--max-seconds", type=float, default=300.0)
    ap.add_argument("--out", default=str(ROOT / "studies" / "results" / "network_null_space"))
    ap.add_argument("--basis-only", action="store_true")
    args = ap.parse_args()
    if args.basis_only:
        return basis_only(args)
    header = ["network", "mu", "basis", "d", "nnz Z", "nnz A", "basis CPU s", "build CPU s", "sweeps x chains",
              "CPU ms / sweep", "min ESS", "tau slowest (sweeps)", "ESS / CPU s", "worst R-hat"]
    rows, data = [], []
    for name in args.names:
        for mu in args.mus:
            plan = load_scene(ROOT / "scenes" / "networks" / f"{name}.toml", [f"packing.mu={mu}"])
            built = {basis: build(plan, mu, basis) for basis in ("height", "qr")}
            # a probe of the slower basis: both are sampled at the same sweeps, cut to fit --max-seconds
            probe = dataclasses.replace(plan.sampler.chain_settings(), sweeps=100, burn_in=10)
            per_sweep = max(run_chains_timed(P, probe, packing.recorded_rows(), 1)[1] / 100
                            for packing, P, _, _ in built.values())
            sweeps = min(args.sweeps, max(200, int(args.max_seconds / (1.25 * args.chains * per_sweep))))
            for basis, (packing, P, t_basis, t_build) in built.items():
                settings = dataclasses.replace(plan.sampler.chain_settings(), sweeps=sweeps, burn_in=sweeps // 4)
                rec = packing.recorded_rows()
                chains, cpu = run_chains_timed(P, settings, rec, args.chains, recorded_only=True)
                assert max(c.max_violation for c in chains) < 1e-9
                s = mixing_summary(chains, rec, cpu, packing.width)
                draws = sweeps * args.chains
                tau = draws / s["min_ess_batch"]
                rec_row = dict(network=name, mu=mu, basis=basis, d=P.dim, nnz_Z=int(packing._basis().Z.nnz),
                               nnz_A=int(P.A.nnz), basis_cpu_s=t_basis, build_cpu_s=t_build, sweeps=sweeps,
                               chains=args.chains, cpu_ms_per_sweep=1e3 * cpu / draws,
                               min_ess=s["min_ess_batch"], tau=tau, ess_per_cpu_s=s["min_ess_batch"] / cpu,
                               worst_rhat=s["worst_rhat"])
                data.append(rec_row)
                rows.append([name, f"{mu:g}", basis, P.dim, rec_row["nnz_Z"], rec_row["nnz_A"], f"{t_basis:.2f}",
                             f"{t_build:.2f}", f"{sweeps} x {args.chains}", f"{rec_row['cpu_ms_per_sweep']:.3f}",
                             f"{s['min_ess_batch']:.0f}", f"{tau:.0f}", f"{rec_row['ess_per_cpu_s']:.2f}",
                             f"{s['worst_rhat']:.2f}"])
                print(" | ".join(map(str, rows[-1])), flush=True)
    lines = ["# Null-space basis of a network: height-ordered elimination against pivoted QR", "",
             f"Command: `{command_line()}`", "", *markdown_table(header, rows)]
    print(write_table(args.out, lines, data))


if __name__ == "__main__":
    main()
