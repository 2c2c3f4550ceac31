"""``W`` against ``delta``, the size of the horizontal-force fluctuations (the paper's last claim).

``delta[i, j]`` is the standard deviation, in the loaded ensemble, of the
fluctuation variable of :func:`~mpiforce.model.horizontal_fluctuation`,
compared with the mean load ``W`` on the lattice lines ``x = +-(z - 1)/2``
and at the centre.  Since ``W`` always includes the background load ``p +
i w``, the comparison that can cross over is the overload's share ``excess
= W - (p + i w) = F G`` on the lattice line against ``delta`` there;
``z_x`` is the first depth ``z >= 2`` where ``excess / delta < 1``.

Both come from the same chains, run here in-process on the scene's
polytope, recording ``W`` and the fluctuation variable of every grain.
Their random streams (spawn key ``(ANALYSIS_STREAM, chain)``) are
independent of the chains of ``mpiforce run`` on the same scene.  Errors:
a chain-level bootstrap of the per-chain Welford sums.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp

from ..analysis.profile import centre, crossing, lattice_line
from ..chains import merge_many, run_chains
from ..model import horizontal_fluctuation

# Spawn key of these chains, apart from the loaded (0) and reference (1) chains of ``mpiforce run``.
ANALYSIS_STREAM = 2


def scene_chains(plan, chains: int, sweeps: int):
    """Per-chain ``(n, mean, m2)`` of ``[W, fluctuation]`` of every grain, and the polytope.

    Burn-in is a tenth of ``sweeps``; the scene's sampler settings otherwise.
    """
    P = plan.polytope()
    D_fl, d0_fl = horizontal_fluctuation(P)
    both = P.with_observables(sp.vstack([P.C, D_fl]), np.concatenate([P.w0, d0_fl]))
    settings = dataclasses.replace(plan.sampler.chain_settings(), sweeps=sweeps, burn_in=max(1, sweeps // 10))
    done = run_chains(both, settings, range(chains), ANALYSIS_STREAM, np.arange(2 * P.layers * P.width))
    return P, [merge_many(*chain.batches.used()) for chain in done]


def profiles(P, stats, background):
    """Rows ``W line, delta line, W centre, delta centre, excess/delta line``, shape (5, L).

    ``W`` is the mean over the pooled chains; ``delta`` the square root of the
    mean within-chain variance (so that disagreement between unconverged
    chains does not count as fluctuation).
    """
    n, mean, _ = merge_many(np.array([s[0] for s in stats]), np.array([s[1] for s in stats]),
                            np.array([s[2] for s in stats]))
    within = np.mean([s[2] / max(s[0] - 1, 1) for s in stats], axis=0)
    k = P.layers * P.width
    W = mean[:k].reshape(P.layers, P.width)
    delta = np.sqrt(within[k:]).reshape(P.layers, P.width)
    zs = range(1, P.layers + 1)
    line = np.array([lattice_line(W, P.x, z) for z in zs])
    dline = np.array([lattice_line(delta, P.x, z) for z in zs])
    return np.array([line, dline, [centre(W, P.x, z) for z in zs], [centre(delta, P.x, z) for z in zs],
                     (line - background) / dline])


def measure(plan, chains: int, sweeps: int, n_boot: int, rng):
    """Run the chains of a scene and bootstrap its profiles.

    Returns
    -------
    P : ForcePolytope
    value, err : ndarray, shape (5, L)
        :func:`profiles` and its bootstrap standard deviation.
    zx, zx_err : float
        :func:`~mpiforce.analysis.profile.crossing` of ``excess / delta`` and
        its bootstrap spread (NaN with fewer than two finite resamples).
    never : float
        Fraction of resamples in which ``excess / delta`` never falls below 1.
    """
    P, stats = scene_chains(plan, chains, sweeps)
    background = plan.load.background(P.layers)
    value = profiles(P, stats, background)
    boot = np.array([profiles(P, [stats[j] for j in rng.integers(0, len(stats), len(stats))], background)
                     for _ in range(n_boot)])
    zx_boot = np.array([crossing(b[4]) for b in boot])
    finite = np.isfinite(zx_boot)
    zx_err = float(np.std(zx_boot[finite])) if finite.sum() > 1 else float("nan")
    return P, value, boot.std(axis=0), crossing(value[4]), zx_err, float(np.mean(~finite))
