"""Welford accumulators in batches, merged with Chan's formula.

Each chain keeps, for every batch of consecutive recorded sweeps, the count,
mean and sum of squared deviations (``M2``) of every recorded ``W``.  From
these exact summaries follow:

- the chain's and the pooled mean and variance (merge all batches);
- the batch-means MCSE, which accounts for autocorrelation;
- classic and split R-hat (merge the batches of each half-chain).

References
----------
Welford, B. P. (1962).  Technometrics 4, 419.
Chan, T. F., Golub, G. H. and LeVeque, R. J. (1979).  Updating formulae and a
pairwise algorithm for computing sample variances.  Stanford CS-TR-79-773.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def merge_welford(n_a, mean_a, m2_a, n_b, mean_b, m2_b):
    """Chan's formula: the ``(n, mean, M2)`` of two disjoint samples together."""
    n = n_a + n_b
    if n == 0:
        return 0.0, mean_a.copy(), m2_a.copy()
    delta = mean_b - mean_a
    mean = mean_a + delta * (n_b / n)
    m2 = m2_a + m2_b + delta * delta * (n_a * n_b / n)
    return n, mean, m2


def merge_many(counts, means, m2s):
    """Merge summaries along axis 0, in order; returns ``(n, mean, M2)``."""
    n, mean, m2 = 0.0, np.zeros_like(means[0]), np.zeros_like(m2s[0])
    for k in range(len(counts)):
        n, mean, m2 = merge_welford(n, mean, m2, float(counts[k]), means[k], m2s[k])
    return n, mean, m2


@dataclass
class BatchWelford:
    """Per-batch Welford summaries of one chain.

    Attributes
    ----------
    count : ndarray, shape (n_batches,)
    mean : ndarray, shape (n_batches, n_obs)
    m2 : ndarray, shape (n_batches, n_obs)
    batch_size : int
        Sweeps per batch; the last batch takes the remainder.
    """

    count: np.ndarray
    mean: np.ndarray
    m2: np.ndarray
    batch_size: int

    @classmethod
    def empty(cls, sweeps: int, n_obs: int, n_batches: int) -> "BatchWelford":
        n_batches = max(1, min(n_batches, sweeps))
        return cls(np.zeros(n_batches), np.zeros((n_batches, n_obs)),
                   np.zeros((n_batches, n_obs)), sweeps // n_batches)

    def batch_of(self, recorded_sweep: int) -> int:
        """Index of the batch that recorded sweep number ``recorded_sweep`` goes to."""
        return min(recorded_sweep // self.batch_size, len(self.count) - 1)

    def batch_end(self, batch: int, total: int) -> int:
        """First recorded sweep after ``batch``."""
        return total if batch == len(self.count) - 1 else (batch + 1) * self.batch_size
