"""What else could cut tau at rectangular L = 10 now: overrelaxation, scan order, free variable, fixed directions.

Usage: .venv/bin/python studies/rectangular_levers.py [--layers 10] [--sweeps 40000] [--chains 4]
       [--variants default q=0 scan=random alpha=0.4 dikin=8 ...] [--tag TAG]

Rectangular, F = 3, mu = 0.5, the package's chains (:class:`~mpiforce.chains.ChainRunner`), burn-in 2000
sweeps from the dispersed starts, no slow directions, interleaved chain by chain in one process.  Each
variant changes one thing from ``default``, the chains before the rectangular wheels (q = 0.95, systematic
scan 0 .. d-1, free variable ``(Ta - Tb)/2``, ``sampler.wheels = 0``):

- ``q=Q``: the overrelaxation probability;
- ``scan=random``, ``scan=backward`` (d-1 .. 0 every sweep), ``scan=forward-backward`` (0 .. d-1, then
  d-1 .. 0 in the next sweep);
- ``alpha=A``: each grain's free variable ``Ta + A tau_up`` (``tau_up`` the torque the grains above pass
  down; 0.5 is the default half-difference, 0 is ``Ta``), a triangular reparametrisation of the same polytope;
- ``dikin=K``: one chord after every sweep along each of the ``K`` longest axes of the Dikin ellipsoid at the
  analytic centre (the eigenvectors of ``(A^T S^-2 A)^-1``), fixed from the geometry, no pilot;
- ``wheels=K``: ``sampler.wheels = K``, one overrelaxed chord after every sweep along each wheel (the smallest
  self-stress, 20 forces in four layers, ``mpiforce.model.rectangular_wheels``) with its top grain in the top
  ``K`` layers; ``K = L``: all of them;
- ``gauss-seidel=K``: the same along the ``K`` generalised eigenvectors of ``H v = lam diag(H) v`` with the
  smallest ``lam`` (``H = A^T S^-2 A``), the modes a coordinate sweep of a Gaussian of precision ``H`` is
  slowest on.

Reported: CPU ms per recorded sweep, tau of the slowest ``W`` (Sokal's window on the pooled traces, about
10-20% error), the worst grain's ``var_W x tau``, and the cost ``var_W x tau x ms`` relative to the default's.
Writes ``studies/results/speed_rectangular_levers_L{L}{_tag}.md``.
"""

import argparse
import inspect
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.linalg as sla

import mpiforce.model.rectangular as rectangular
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainRunner, ChainSettings
from mpiforce.harness import markdown_table, slowest_w, write_table
from mpiforce.model import Load

BURN_IN = 2000


def packing_with_alpha(L: int, alpha: float):
    """The rectangular polytope with free variable ``Ta + alpha tau_up`` (0.5: the package's own)."""
    src = textwrap.dedent(inspect.getsource(rectangular.RectangularPacking._propagate))
    if "Ta = free - 0.5 * tau" not in src:
        raise SystemExit("RectangularPacking._propagate no longer has the half-difference line this study edits")
    namespace = dict(vars(rectangular))
    exec(src.replace("Ta = free - 0.5 * tau", "Ta = free - self._alpha * tau"), namespace)
    cls = type("Alpha", (rectangular.RectangularPacking,), {"_propagate": namespace["_propagate"], "_alpha": alpha})
    return cls(L, None, 0.5).polytope(Load(3.0, 1.0, 0.0))


def geometry_directions(P, kind: str, K: int) -> np.ndarray:
    """``K`` unit directions from the barrier Hessian at the analytic centre (Newton on ``-sum log s``)."""
    A, b, t = P.A.toarray(), P.b, P.t0.copy()
    for _ in range(100):
        s = A @ t + b
        g, H = -(A.T @ (1 / s)), (A.T * (1 / s ** 2)) @ A
        dt = -np.linalg.solve(H, g)
        step = 1.0
        while np.any(A @ (t + step * dt) + b <= 0):
            step /= 2
        t = t + step * dt
        if abs(g @ dt) < 1e-12:
            break
    if kind == "dikin":
        _, V = np.linalg.eigh(H)
        U = V[:, :K].T  # smallest eigenvalues of H: the longest axes
    else:
        _, V = sla.eigh(H, np.diag(np.diag(H)), subset_by_index=[0, K - 1])
        U = V.T
    return np.ascontiguousarray(U / np.linalg.norm(U, axis=1)[:, None])


def scan_order(d: int, kind: str, n: int) -> np.ndarray:
    sweep = np.arange(d, dtype=np.int64)
    pattern = {"backward": sweep[::-1], "forward-backward": np.concatenate([sweep, sweep[::-1]])}[kind]
    return np.resize(pattern, n).astype(np.int64)


def build(L: int, spec: str, sweeps: int, base):
    """``(polytope, settings, directions or None, order or None)`` of one variant."""
    name, _, value = spec.partition("=")
    q, scan, P, U, order, wheels = 0.95, "systematic", base, None, None, 0
    if name == "q":
        q = float(value)
    elif name == "scan":
        scan = "random" if value == "random" else "systematic"
        order = None if value == "random" else value
    elif name == "alpha":
        P = packing_with_alpha(L, float(value))
    elif name == "wheels":
        wheels = int(value)
    elif name in ("dikin", "gauss-seidel"):
        U = geometry_directions(base, name, int(value))
    elif name != "default":
        raise SystemExit(f"unknown variant {spec!r}")
    settings = ChainSettings("coordinate-hit-and-run", sweeps, BURN_IN, 7, n_batches=64, trace_draws=16384,
                             overrelaxation=q, slow_directions=0, scan=scan, wheels=wheels)
    return P, settings, U, order


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--sweeps", type=int, default=40000)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--variants", nargs="+", default=["default", "q=0", "q=0.5", "q=0.99", "scan=random",
                                                       "scan=backward", "scan=forward-backward", "alpha=0.3",
                                                       "alpha=0.4", "alpha=0.6", "alpha=0.7", "dikin=8",
                                                       "gauss-seidel=8", "gauss-seidel=16"])
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    warnings.simplefilter("ignore", RuntimeWarning)
    base = rectangular.rectangular_packing(args.layers, overload=3.0, mu=0.5)
    rows = np.arange(base.width, base.layers * base.width)
    rows = rows[varies(base, rows)]
    runners = {}
    for spec in args.variants:
        P, settings, U, order = build(args.layers, spec, args.sweeps, base)
        runner = ChainRunner(P, settings, 0, rows)
        runner.warm_up()
        if order is not None:  # the sampler tiles its systematic order once; give it this one instead
            runner.sampler._order = scan_order(P.dim, order, (runner.sampler.max_block() + 2) * P.dim)
        runners[spec] = (runner, U, P)
    chains, cpu = {s: [] for s in runners}, dict.fromkeys(runners, 0.0)
    for c in range(args.chains):
        for spec, (runner, U, P) in runners.items():
            chain = runner.new_chain(c)
            if U is not None:
                chain.state.directions, chain.state.A_directions = U, np.ascontiguousarray((P.A @ U.T).T)
            runner.advance(chain, until=BURN_IN)
            t0 = time.process_time()
            runner.advance(chain)
            cpu[spec] += time.process_time() - t0
            chains[spec].append(chain)
    out, ref = [], None
    for spec in runners:
        s = slowest_w(chains[spec], cpu[spec], args.sweeps)
        cost = s["var_tau"] * s["ms"]
        ref = cost if ref is None else ref
        out.append([spec, f"{s['ms']:.4f}", f"{s['tau']:.1f}", f"{s['var_tau']:.3g}", f"{cost / ref:.2f}",
                    f"{s['ess']:.0f}"])
        print(out[-1], flush=True)
    L = args.layers
    lines = [f"# Rectangular L = {L}: levers on tau after the half-difference variable", "",
             f"Rectangular L = {L}, F = 3, mu = 0.5; {args.chains} chains x {args.sweeps} recorded sweeps per "
             f"variant after {BURN_IN} of burn-in from dispersed starts (seed 7), no slow directions, interleaved "
             "chain by chain in one process; CPU = process time of the recorded sweeps. Each variant changes one "
             "thing from the first row (see the script's docstring). Cost: the worst grain's var_W x tau x CPU ms "
             "per sweep, relative to the first row (lower is better); tau about 10-20% error.", "",
             *markdown_table(["variant", "CPU ms per sweep", "tau slowest W (sweeps)", "worst var_W x tau",
                              "cost / first row's", "smallest bulk ESS"], out)]
    tag = f"_{args.tag}" if args.tag else ""
    write_table(Path(__file__).parent / "results" / f"speed_rectangular_levers_L{L}{tag}", lines)


if __name__ == "__main__":
    main()
