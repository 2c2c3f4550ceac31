"""Errors of derived observables of ``G``: a chain-level bootstrap and a batch jackknife.

Both recompute ``G`` from parts of a run (its chains, or all but one batch
of every chain) and the observable from each such ``G``:

- :class:`ChainBootstrap` resamples the chains with replacement (Efron and
  Tibshirani 1993, "An Introduction to the Bootstrap"); it needs many chains.
- :class:`BatchJackknife` leaves out one batch index of every chain at a time
  (the delete-a-group jackknife; Quenouille 1956, Tukey 1958; on batch means of
  a Markov chain, Flegal and Jones 2010).  The chains' Welford batches are
  long against the autocorrelation time where batch means are valid, so it
  works with two chains, and it keeps every correlation between grains (the
  sum rule, for one).  Its error of ``G`` itself is the batch-means ``G_err``.

A sampled reference ensemble is resampled too (independently of the loaded
one); an exact baseline is held fixed.

Dependency rule: numpy, ``chains.accumulate`` (Welford merges) and a
:class:`~mpiforce.store.RunResult`.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..chains import merge_many


def chain_means(tables, shape) -> np.ndarray:
    """Each chain's mean ``W`` on the ``(L, M)`` grid (NaN where not recorded); shape (C, L, M).

    ``C`` counts the chains that have recorded a batch: in a run stopped
    during burn-in (a partial result) a chain may have none, and no mean.

    Parameters
    ----------
    tables : ChainTables
    shape : tuple
        ``(L, M)``.
    """
    out = []
    for c in range(len(tables.batch_count)):
        n = int(np.count_nonzero(tables.batch_count[c]))
        if n == 0:
            continue
        _, mu, _ = merge_many(tables.batch_count[c][:n], tables.batch_mean[c][:n], tables.batch_m2[c][:n])
        out.append(_on_grid(mu, tables.recorded_grains, shape))
    return np.array(out).reshape(len(out), *shape)


def _on_grid(values, grains, shape):
    """``values`` of the recorded ``grains`` on the ``(L, M)`` grid; rows past it (a network's forces) left out."""
    full = np.full(shape[0] * shape[1], np.nan)
    grains = np.asarray(grains)
    keep = grains < full.size
    full[grains[keep]] = np.asarray(values)[keep]
    return full.reshape(shape)


def batch_deleted_means(tables, shape) -> np.ndarray:
    """The pooled mean ``W`` of all chains with batch ``b`` of every chain left out, for every ``b``.

    Returns
    -------
    ndarray, shape (B, L, M)
        One row per batch index that holds any draws; NaN where not recorded.
    """
    count = np.asarray(tables.batch_count, dtype=float)            # (C, B)
    sums = np.where(count[..., None] > 0, count[..., None] * np.asarray(tables.batch_mean), 0.0)  # (C, B, n)
    group_n, group_sum = count.sum(axis=0), sums.sum(axis=0)       # (B,), (B, n)
    keep = np.flatnonzero(group_n > 0)
    deleted = (group_sum.sum(axis=0) - group_sum[keep]) / (group_n.sum() - group_n[keep])[:, None]
    return np.array([_on_grid(d, tables.recorded_grains, shape) for d in deleted])


class ChainBootstrap:
    """Bootstrap over the chains of one run.

    Parameters
    ----------
    G : ndarray, shape (L, M)
        The run's response.
    loaded : ndarray, shape (C, L, M)
        Each loaded chain's mean ``W``.
    reference : ndarray, shape (L, M)
        The reference ensemble's mean ``W`` (exact or pooled).
    overload : float
        ``F``.
    reference_chains : ndarray, shape (C', L, M), optional
        Each reference chain's mean, where the reference was sampled; then it is resampled too.
    """

    def __init__(self, G, loaded, reference, overload: float, reference_chains=None):
        self.G, self.means, self.ref, self.F = np.asarray(G), np.asarray(loaded), np.asarray(reference), float(overload)
        self.ref_means = None if reference_chains is None else np.asarray(reference_chains)

    @classmethod
    def from_run(cls, run, overload: float) -> ChainBootstrap:
        """The bootstrap of a :class:`~mpiforce.store.RunResult` (its chain tables)."""
        ref = run.reference
        return cls(run.G, chain_means(run.loaded.chains, run.G.shape), ref.mean_W, overload,
                   chain_means(ref.chains, run.G.shape) if ref.chains is not None else None)

    def estimate(self, fn, n: int, rng):
        """``fn(G)`` and its bootstrap standard deviation over ``n`` resamples of the chains (NaN below 2)."""
        value = fn(self.G)
        C = len(self.means)
        if C < 2:
            return value, np.full(np.shape(value), np.nan)
        samples = []
        for _ in range(n):
            pick = rng.integers(0, C, C)
            ref = self.ref
            if self.ref_means is not None:
                ref = self.ref_means[rng.integers(0, len(self.ref_means), len(self.ref_means))].mean(axis=0)
            G = (self.means[pick].mean(axis=0) - ref) / self.F
            G[0] = self.G[0]
            samples.append(fn(G))
        return value, np.nanstd(np.array(samples, dtype=float), axis=0)


class BatchJackknife:
    """Delete-a-batch jackknife of a run: the batch-means error of any function of ``G``.

    Parameters
    ----------
    G : ndarray, shape (L, M)
        The run's response.
    deleted : list of ndarray, each of shape (B, L, M)
        ``G`` with one group of draws left out, one array per independent
        ensemble (the loaded one; the sampled reference); their variances add.
    """

    def __init__(self, G, deleted):
        self.G = np.asarray(G)
        self.deleted = [np.asarray(d) for d in deleted]

    @classmethod
    def from_run(cls, run, overload: float) -> BatchJackknife:
        """The jackknife of a :class:`~mpiforce.store.RunResult` (its Welford batches)."""
        F, shape = float(overload), run.G.shape
        ref, loaded = run.reference.mean_W, run.loaded.mean_W
        deleted = []  # none where nothing was sampled (mu = 0): the error is zero
        def means(chains):  # (B, L, M); no batch at all (stopped before a recorded sweep): (0, L, M)
            return np.asarray(batch_deleted_means(chains, shape), dtype=float).reshape((-1,) + tuple(shape))
        if run.loaded.chains is not None:
            deleted.append((means(run.loaded.chains) - ref) / F)
        if run.reference.chains is not None:
            deleted.append((loaded - means(run.reference.chains)) / F)
        for d in deleted:
            d[:, 0] = run.G[0]
        return cls(run.G, deleted)

    def estimate(self, fn):
        """``fn(G)`` and its jackknife standard error, ``sqrt(sum over ensembles of (B-1)/B sum_b (fn_b - mean)^2)``."""
        value = np.asarray(fn(self.G), dtype=float)
        var = np.where(np.isfinite(value), 0.0, np.nan)
        for d in self.deleted:
            B = len(d)
            if B < 2:  # no spread to take from fewer than two batches: the error is unknown, not zero
                var = var + np.nan
                continue
            theta = np.array([fn(G) for G in d], dtype=float)
            with warnings.catch_warnings():  # an observable that is NaN in every resample (no grain there)
                warnings.simplefilter("ignore", RuntimeWarning)
                var = var + (B - 1) / B * np.nansum((theta - np.nanmean(theta, axis=0)) ** 2, axis=0)
        return value, np.sqrt(var)
