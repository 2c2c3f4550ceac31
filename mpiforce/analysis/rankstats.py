"""Rank-normalised split R-hat and bulk and tail ESS without arviz, bit for bit as arviz 0.23 computes them.

The estimators are those of Vehtari, Gelman, Simpson, Carpenter and
Buerkner (2021), "Rank-normalization, folding, and localization: an
improved R-hat for assessing convergence of MCMC", Bayesian Analysis 16,
667, in the form of arviz's ``stats.diagnostics`` (``_rhat_rank``,
``_rhat_folded``, ``_ess_bulk``, ``_ess_tail``; Apache-2.0): split chains,
rank-normalise (Blom's offset 3/8), then the classic R-hat, or Geyer's
initial monotone sequence on the FFT autocovariance for the ESS.  Every
floating-point operation is the one arviz performs, in the same order (its
numba variance included), so the numbers are identical, not only close;
``tests/test_diagnostics.py`` checks that against arviz itself.  Importing
arviz costs seconds (xarray, pandas, matplotlib); this costs nothing
beyond numpy and ``scipy.special.ndtri``.

Dependency rule: numpy and scipy.special; inputs are plain arrays.
"""

from __future__ import annotations

import numpy as np

BLOM = 3 / 8
TAIL_PROBS = (0.05, 0.95)


def _var(x, ddof: int) -> float:
    """arviz's ``stats_variance_1d``: sum and sum of squares accumulated in order, then ``E x^2 - (E x)^2``."""
    n = len(x)
    a = np.cumsum(x)[-1]
    b = np.cumsum(x * x)[-1]
    m = a / n
    var = b / n - m * m
    return var * (n / (n - ddof))


def _split(ary) -> np.ndarray:
    """Each chain cut in two halves, stacked: (2 chains, draws // 2)."""
    half = ary.shape[1] // 2
    return np.vstack((ary[:, :half], ary[:, -half:]))


def _rankdata(x) -> np.ndarray:
    """scipy's ``rankdata(x, method="average")`` over the flattened array (ties get their mean rank)."""
    flat = x.ravel()
    j = np.argsort(flat, kind="stable")
    y = flat[j]
    unique = np.concatenate([[True], y[:-1] != y[1:]])
    indices = np.arange(flat.size)[unique]
    counts = np.diff(indices, append=np.asarray([flat.size], dtype=indices.dtype))
    ordinal = np.arange(1, flat.size + 1, dtype=float)
    ranks = np.repeat(ordinal[unique] + (np.asarray(counts, dtype=float) - 1) / 2, counts)
    out = np.empty_like(ranks)
    out[j] = ranks
    return out


def _z_scale(ary) -> np.ndarray:
    """Ranks of all draws, back-transformed to normal scores (Blom 1958)."""
    from scipy.special import ndtri
    rank = _rankdata(ary)
    rank = (rank - BLOM) / (rank.size - 2 * BLOM + 1)
    return ndtri(rank).reshape(ary.shape)


def _rhat(ary) -> float:
    """The classic R-hat of a (chain, draw) array."""
    n = ary.shape[1]
    chain_mean = np.mean(ary, axis=1)
    chain_var = np.array([_var(row, 1) for row in ary])
    between = n * _var(chain_mean, 1)
    within = np.mean(chain_var)
    return np.sqrt((between / within + n - 1) / n)


def _fast_len(target: int) -> int:
    """The smallest 5-smooth number ``>= target`` (scipy.fftpack's ``next_fast_len``)."""
    n = max(int(target), 1)
    while True:
        m = n
        for p in (2, 3, 5):
            while m % p == 0:
                m //= p
        if m == 1:
            return n
        n += 1


def _autocov(ary) -> np.ndarray:
    """Autocovariance of every chain at every lag (FFT, zero-padded), divided by the draws."""
    n = ary.shape[1]
    m = _fast_len(2 * n)
    ary = ary - ary.mean(1, keepdims=True)
    f = np.fft.rfft(ary, n=m, axis=1)
    f *= np.conjugate(f)
    cov = np.fft.irfft(f, n=m, axis=1)[:, :n]
    cov /= n
    return cov


def _ess(ary) -> float:
    """ESS of a (chain, draw) array: Geyer's initial monotone sequence on the pooled autocorrelation."""
    ary = np.asarray(ary, dtype=float)
    if np.isnan(ary).any():
        return np.nan
    if (np.max(ary) - np.min(ary)) < np.finfo(float).resolution:
        return ary.size
    n_chain, n_draw = ary.shape
    acov = _autocov(ary)
    chain_mean = ary.mean(axis=1)
    mean_var = np.mean(acov[:, 0]) * n_draw / (n_draw - 1.0)
    var_plus = mean_var * (n_draw - 1.0) / n_draw
    if n_chain > 1:
        var_plus += _var(chain_mean, 1)
    rho = np.zeros(n_draw)
    rho_even = 1.0
    rho[0] = rho_even
    rho_odd = 1.0 - (mean_var - np.mean(acov[:, 1])) / var_plus
    rho[1] = rho_odd
    t = 1
    while t < (n_draw - 3) and (rho_even + rho_odd) > 0.0:
        rho_even = 1.0 - (mean_var - np.mean(acov[:, t + 1])) / var_plus
        rho_odd = 1.0 - (mean_var - np.mean(acov[:, t + 2])) / var_plus
        if (rho_even + rho_odd) >= 0:
            rho[t + 1] = rho_even
            rho[t + 2] = rho_odd
        t += 2
    max_t = t - 2
    if rho_even > 0:
        rho[max_t + 1] = rho_even
    t = 1
    while t <= max_t - 2:
        if (rho[t + 1] + rho[t + 2]) > (rho[t - 1] + rho[t]):
            rho[t + 1] = (rho[t - 1] + rho[t]) / 2.0
            rho[t + 2] = rho[t + 1]
        t += 2
    ess = n_chain * n_draw
    tau = -1.0 + 2.0 * np.sum(rho[: max_t + 1]) + np.sum(rho[max_t + 1: max_t + 2])
    tau = max(tau, 1 / np.log10(ess))
    ess = ess / tau
    if np.isnan(rho).any():
        ess = np.nan
    return ess


def _quantile(ary, p: float) -> float:
    """R's type-7 quantile of all draws, as ``scipy.stats.mstats.mquantiles(alphap=1, betap=1)`` computes it."""
    x = np.sort(ary.ravel())
    n = len(x)
    if n == 1:
        return float(x[0])
    q = np.atleast_1d(np.asarray(p))
    aleph = n * q + (1.0 + q * (1.0 - 1.0 - 1.0))
    k = np.floor(aleph.clip(1, n - 1)).astype(int)
    gamma = (aleph - k).clip(0, 1)
    return ((1. - gamma) * x[(k - 1).tolist()] + gamma * x[k.tolist()])[0]


def rhat_rank(ary) -> float:
    """Rank-normalised split R-hat, the larger of its bulk and tail versions (arviz's ``method="rank"``).

    Parameters
    ----------
    ary : ndarray, shape (chain, draw)
        NaN if any draw is NaN, or with fewer than 2 chains or 4 draws.
    """
    ary = np.asarray(ary, dtype=float)
    if np.isnan(ary).any() or ary.shape[0] < 2 or ary.shape[1] < 4:
        return np.nan
    split = _split(ary)
    bulk = _rhat(_z_scale(split))
    tail = _rhat(_z_scale(abs(split - np.median(split))))
    return max(bulk, tail)


def rhat_folded(ary) -> float:
    """Split R-hat of the folded, rank-normalised draws (arviz's ``method="folded"``); (chain, draw)."""
    ary = np.asarray(ary, dtype=float)
    if np.isnan(ary).any() or ary.shape[0] < 2 or ary.shape[1] < 4:
        return np.nan
    split = _split(ary)
    return _rhat(_z_scale(abs(split - np.median(split))))


def ess_bulk(ary) -> float:
    """Bulk ESS: the ESS of the rank-normalised split chains; (chain, draw), NaN under 4 draws."""
    ary = np.asarray(ary, dtype=float)
    if np.isnan(ary).any() or ary.shape[1] < 4:
        return np.nan
    return _ess(_z_scale(_split(ary)))


def ess_tail(ary) -> float:
    """Tail ESS: the smaller ESS of the indicators of the 5% and 95% quantiles; (chain, draw)."""
    ary = np.asarray(ary, dtype=float)
    if np.isnan(ary).any() or ary.shape[1] < 4:
        return np.nan
    return min(_ess(_split(ary <= _quantile(ary, p))) for p in TAIL_PROBS)
