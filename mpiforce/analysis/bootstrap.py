"""Errors of derived observables from a chain-level bootstrap of a run file.

The chains of a run are resampled with replacement, ``G`` is recomputed
from the resampled chains' means (from their Welford batches), and the
observable from ``G``.

Dependency rule: numpy, ``chains.accumulate`` (Welford merges) and a
:class:`~mpiforce.store.RunResult`.
"""

from __future__ import annotations

import numpy as np

from ..chains import merge_many


def chain_means(tables, shape) -> np.ndarray:
    """Each chain's mean ``W`` on the ``(L, M)`` grid (NaN where not recorded); shape (C, L, M).

    Parameters
    ----------
    tables : ChainTables
    shape : tuple
        ``(L, M)``.
    """
    out = []
    for c in range(len(tables.batch_count)):
        n = int(np.count_nonzero(tables.batch_count[c]))
        _, mu, _ = merge_many(tables.batch_count[c][:n], tables.batch_mean[c][:n], tables.batch_m2[c][:n])
        full = np.full(shape[0] * shape[1], np.nan)
        full[tables.recorded_grains] = mu
        out.append(full.reshape(shape))
    return np.array(out)


class ChainBootstrap:
    """Bootstrap over the loaded ensemble's chains of one run.

    Parameters
    ----------
    run : RunResult
    overload : float
        ``F`` of the run's scene.
    """

    def __init__(self, run, overload: float):
        self.G = run.G
        self.F = float(overload)
        self.ref = run.reference.mean_W
        self.means = chain_means(run.loaded.chains, run.G.shape)

    def estimate(self, fn, n: int, rng):
        """``fn(G)`` and its bootstrap standard deviation over ``n`` resamples of the chains."""
        value = fn(self.G)
        C = len(self.means)
        samples = []
        for _ in range(n):
            pick = rng.integers(0, C, C)
            G = (self.means[pick].mean(axis=0) - self.ref) / self.F
            G[0] = self.G[0]
            samples.append(fn(G))
        return value, np.nanstd(np.array(samples, dtype=float), axis=0)
