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


class BatchWelford:
    """Per-batch Welford summaries of one chain, with batches that double.

    Recorded sweep ``k`` (0-based) goes to batch ``k // batch_size``.  When
    all ``max_batches`` are full, neighbouring pairs are merged with Chan's
    formula and ``batch_size`` doubles, so a chain of any length keeps
    between ``max_batches / 2`` and ``max_batches`` batches (once it has that
    many sweeps), and its length need not be known in advance.

    Attributes
    ----------
    count : ndarray, shape (max_batches,)
    mean, m2 : ndarray, shape (max_batches, n_obs)
    batch_size : int
    recorded : int
        Sweeps recorded so far.
    """

    def __init__(self, n_obs: int, max_batches: int = 64):
        if max_batches < 2 or max_batches % 2:
            raise ValueError("max_batches must be even and >= 2")
        self.count = np.zeros(max_batches)
        self.mean = np.zeros((max_batches, n_obs))
        self.m2 = np.zeros((max_batches, n_obs))
        self.batch_size = 1
        self.recorded = 0

    @property
    def n_batches(self) -> int:
        return -(-self.recorded // self.batch_size)

    def used(self):
        """``(count, mean, m2)`` of the batches in use, shapes (B,), (B, n_obs), (B, n_obs)."""
        n = self.n_batches
        return self.count[:n], self.mean[:n], self.m2[:n]

    def open_batch(self) -> tuple[int, int]:
        """Batch that the next recorded sweep goes to, and the first sweep after it."""
        b = self.recorded // self.batch_size
        if b == len(self.count):
            self._halve()
            b = self.recorded // self.batch_size
        return b, (b + 1) * self.batch_size

    def _halve(self):
        half = len(self.count) // 2
        for i in range(half):
            n, mean, m2 = merge_welford(self.count[2 * i], self.mean[2 * i], self.m2[2 * i],
                                        self.count[2 * i + 1], self.mean[2 * i + 1], self.m2[2 * i + 1])
            self.count[i], self.mean[i], self.m2[i] = n, mean, m2
        self.count[half:] = 0.0
        self.mean[half:] = 0.0
        self.m2[half:] = 0.0
        self.batch_size *= 2

    def to_arrays(self, prefix: str) -> dict:
        return {f"{prefix}count": self.count, f"{prefix}mean": self.mean, f"{prefix}m2": self.m2,
                f"{prefix}shape": np.array([self.batch_size, self.recorded])}

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str) -> BatchWelford:
        bw = cls.__new__(cls)
        bw.count = np.array(arrays[f"{prefix}count"], dtype=float)
        bw.mean = np.array(arrays[f"{prefix}mean"], dtype=float)
        bw.m2 = np.array(arrays[f"{prefix}m2"], dtype=float)
        bw.batch_size, bw.recorded = (int(v) for v in arrays[f"{prefix}shape"])
        return bw


class ThinnedTrace:
    """Every ``thin``-th recorded ``W`` of one chain, with a thinning that doubles.

    Row ``r`` holds recorded sweep ``(r + 1) * thin - 1``.  When the buffer
    is full, every second row is kept and ``thin`` doubles, so a chain of
    any length keeps between ``max_draws / 2`` and ``max_draws`` draws
    (once it is long enough).  These are what arviz's rank-normalised R-hat
    and ESS, and the autocorrelation time, are computed from.

    Attributes
    ----------
    values : ndarray, shape (max_draws, n_obs)
    thin : int
    recorded : int
        Sweeps recorded so far (the same count as the chain's batches).
    """

    def __init__(self, n_obs: int, max_draws: int = 512):
        if max_draws < 2 or max_draws % 2:
            raise ValueError("max_draws must be even and >= 2")
        self.values = np.zeros((max_draws, n_obs))
        self.thin = 1
        self.recorded = 0

    @property
    def n_draws(self) -> int:
        return self.recorded // self.thin

    def used(self) -> np.ndarray:
        return self.values[:self.n_draws]

    def open_rows(self) -> int:
        """Make room for the next draw; returns the largest ``recorded`` the buffer can reach."""
        max_draws = len(self.values)
        if self.n_draws >= max_draws:
            kept = self.values[1::2].copy()
            self.values[:len(kept)] = kept
            self.values[len(kept):] = 0.0
            self.thin *= 2
        return (max_draws + 1) * self.thin - 1

    def to_arrays(self, prefix: str) -> dict:
        return {f"{prefix}values": self.values, f"{prefix}shape": np.array([self.thin, self.recorded])}

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str) -> ThinnedTrace:
        tr = cls.__new__(cls)
        tr.values = np.array(arrays[f"{prefix}values"], dtype=float)
        tr.thin, tr.recorded = (int(v) for v in arrays[f"{prefix}shape"])
        return tr
