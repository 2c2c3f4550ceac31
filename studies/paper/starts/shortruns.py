"""Short chains of the paper's own samplers from a natural start, recording ``W`` after every sweep.

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 nice -n 10 .venv/bin/python studies/paper/starts/shortruns.py \\
        --kind hexagonal --L 20 --F 10 --start t0 --sweeps 1000 --chains 2 --out runs/starts/short

One file per (scene, start): ``<out>/short-<scene>-<start>.npz`` with
``W`` of shape (chains, sweeps + 1, L, M) (float32; row 0 is the start),
``x``, ``t_start`` and the settings.  Hit-and-run (Smith 1984) for the
hexagonal packing and the ball walk for the rectangular one, as the paper
says (``mpiforce.chains.samplers``); a sweep is ``d`` steps.  No burn-in:
every sweep from the start is kept, and ``analyse.py`` forms the running
means of a run of ``n`` sweeps, as a 2006 run of that length would have.
The ball walk starts at the radius of the largest ball around ``polytope.t0``
and adapts it to 25% acceptance over the first ``--adapt`` sweeps (part of
the run), as the package does in burn-in, then keeps it.  The reference
ensemble is not sampled: ``<W>_p = p`` exactly (translation invariance),
the least noisy baseline a short run could have.

Chain ``c`` draws from ``SeedSequence(seed, spawn_key=(26, c))``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from points import build, start_point  # noqa: E402

from mpiforce.chains.samplers import make_sampler  # noqa: E402

REFRESH_EVERY = 50


def scene_name(kind, L, F, mu=None) -> str:
    """``hex-L20-F10`` or ``rect-L20-F3-mu0.5``."""
    return f"hex-L{L}-F{F:g}" if kind == "hexagonal" else f"rect-L{L}-F{F:g}-mu{mu:g}"


def run_chain(P, sampler, t_start, sweeps: int, seed: int, chain: int, adapt: int = 0):
    """One chain from ``t_start``: ``W`` after each sweep, shape (sweeps + 1, L, M), and the acceptance."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(26, chain)))
    state = sampler.init(t_start, rng)
    out = np.empty((sweeps + 1, P.layers, P.width), np.float32)
    out[0] = P.W(state.t)
    accepted = steps = 0
    for k in range(1, sweeps + 1):
        info = sampler.step(state, 1)
        if k <= adapt and hasattr(sampler, "adapt"):
            sampler.adapt(state, info.accepted / info.steps, k)
        elif hasattr(sampler, "adapt"):
            accepted, steps = accepted + info.accepted, steps + info.steps
        if k % REFRESH_EVERY == 0:
            sampler.refresh(state)
        out[k] = P.W(state.t)
    return out, (accepted / steps if steps else float("nan")), float(state.radius)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", choices=("hexagonal", "rectangular"), required=True)
    ap.add_argument("--L", type=int, required=True)
    ap.add_argument("--F", type=float, required=True)
    ap.add_argument("--mu", type=float, default=None)
    ap.add_argument("--start", choices=("t0", "analytic", "lp"), required=True)
    ap.add_argument("--sweeps", type=int, required=True)
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2006)
    ap.add_argument("--adapt", type=int, default=20, help="ball walk: sweeps of radius adaptation (default 20)")
    ap.add_argument("--out", default="runs/starts/short")
    a = ap.parse_args(argv)
    P = build(a.kind, a.L, a.F, a.mu)
    method = "hit-and-run" if a.kind == "hexagonal" else "ball-walk"
    sampler = make_sampler(method, P)
    t_start = start_point(P, a.start, cache=Path(a.out).parent / "points")
    W, acc, radius = [], [], []
    t = time.process_time()
    for c in range(a.chains):
        w, ac, r = run_chain(P, sampler, t_start, a.sweeps, a.seed, c, a.adapt if method == "ball-walk" else 0)
        W.append(w)
        acc.append(ac)
        radius.append(r)
    cpu = time.process_time() - t
    name = scene_name(a.kind, a.L, a.F, a.mu)
    path = Path(a.out) / f"short-{name}-{a.start}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, W=np.stack(W), x=P.x, t_start=t_start, kind=a.kind, L=a.L, F=a.F,
                        mu=np.nan if a.mu is None else a.mu, start=a.start, method=method, sweeps=a.sweeps,
                        chains=a.chains, seed=a.seed, adapt=a.adapt, acceptance=np.array(acc),
                        radius=np.array(radius), cpu_seconds=cpu)
    print(f"{path}: {a.chains} x {a.sweeps} sweeps of {method}, {cpu:.0f} CPU s"
          + (f", acceptance {np.mean(acc):.2f}" if method == "ball-walk" else ""))


if __name__ == "__main__":
    main()
