"""Convergence diagnostics from the stored thinned traces.

The rank-normalised split R-hat and the bulk and tail ESS are those of
Vehtari, Gelman, Simpson, Carpenter and Buerkner (2021),
"Rank-normalization, folding, and localization: an improved R-hat",
Bayesian Analysis 16, 667, computed as arviz computes them, bit for bit,
without importing it (:mod:`~mpiforce.analysis.rankstats`: the import alone
took seconds at the end of every run).  The integrated autocorrelation time uses
Sokal's automatic window, as emcee's ``integrated_time`` does (Sokal 1997,
"Monte Carlo methods in statistical mechanics"; Foreman-Mackey et al. 2013,
PASP 125, 306): ``tau(M) = 1 + 2 sum_{t=1}^{M} rho(t)`` with the smallest
window ``M >= c tau(M)``, on the autocorrelation function averaged over
chains.

Dependency rule: numpy and :mod:`~mpiforce.analysis.rankstats`; inputs are plain arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import rankstats

SOKAL_C = 5.0
MIN_LENGTH_IN_TAU = 50.0


def rank_diagnostics(traces) -> dict:
    """Rank-normalised split R-hat, the tail R-hat and bulk and tail ESS of every observable.

    Parameters
    ----------
    traces : ndarray, shape (chain, draw, n_obs)

    Returns
    -------
    dict of ndarray, shape (n_obs,)
        ``rhat`` (arviz's default: the larger of the bulk and the tail
        R-hat), ``rhat_tail`` (the folded split R-hat alone: chains that
        differ in spread), ``ess_bulk``, ``ess_tail``; NaN for constant
        observables.  ESS counts thinned draws.  Identical to arviz's
        ``rhat``, ``rhat(method="folded")``, ``ess(method="bulk")`` and
        ``ess(method="tail")`` (:mod:`~mpiforce.analysis.rankstats`).
    """
    traces = np.asarray(traces, dtype=float)
    n_obs = traces.shape[2]
    out = {k: np.full(n_obs, np.nan) for k in ("rhat", "rhat_tail", "ess_bulk", "ess_tail")}
    varying = np.ptp(traces.reshape(-1, n_obs), axis=0) > 0
    if traces.shape[1] < 4 or not varying.any():
        return out
    for k in np.flatnonzero(varying):
        column = np.ascontiguousarray(traces[:, :, k])
        out["rhat"][k] = rankstats.rhat_rank(column)
        out["rhat_tail"][k] = rankstats.rhat_folded(column)
        out["ess_bulk"][k] = rankstats.ess_bulk(column)
        out["ess_tail"][k] = rankstats.ess_tail(column)
    return out


def autocorrelation(x) -> np.ndarray:
    """Normalised autocorrelation function, averaged over chains.

    Parameters
    ----------
    x : ndarray, shape (chain, draw)

    Returns
    -------
    ndarray, shape (draw,)
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n = x.shape[1]
    size = 1 << (2 * n - 1).bit_length()
    centred = x - x.mean(axis=1, keepdims=True)
    f = np.fft.rfft(centred, n=size, axis=1)
    acf = np.fft.irfft(f * np.conj(f), axis=1)[:, :n]
    acf = acf.mean(axis=0)
    return acf / acf[0] if acf[0] > 0 else np.full(n, np.nan)


@dataclass
class AutocorrelationTime:
    """``tau`` in draws of the trace, and whether the trace supports it.

    ``status`` is ``"ok"``, ``"too short"`` (fewer than 50 tau of draws: the
    number is not supported and is not reported), ``"below thinning"``
    (``tau < 1.5`` draws: the draws are nearly independent, so ``tau`` in
    sweeps is below about the thinning interval and is not reported) or
    ``"constant"``.
    """

    tau: float
    window: int
    status: str


def integrated_time(x, c: float = SOKAL_C, min_length: float = MIN_LENGTH_IN_TAU) -> AutocorrelationTime:
    """Integrated autocorrelation time with Sokal's automatic window.

    Parameters
    ----------
    x : ndarray, shape (chain, draw)
    c : float
        Window constant: the smallest ``M`` with ``M >= c tau(M)``.
    min_length : float
        Draws per chain needed, in units of ``tau``, to trust the estimate.
    """
    rho = autocorrelation(x)
    if not np.isfinite(rho[0]):
        return AutocorrelationTime(np.nan, 0, "constant")
    taus = 2.0 * np.cumsum(rho) - 1.0
    m = np.arange(len(taus))
    ok = m >= c * taus
    window = int(np.argmax(ok)) if ok.any() else len(taus) - 1
    tau = float(taus[window])
    n = np.atleast_2d(x).shape[1]
    if not ok.any() or n < min_length * tau:
        return AutocorrelationTime(np.nan, window, "too short")
    if tau < 1.5:
        return AutocorrelationTime(np.nan, window, "below thinning")
    return AutocorrelationTime(tau, window, "ok")


def autocorrelation_times(traces, thin: int) -> tuple[np.ndarray, list[str]]:
    """``tau`` in sweeps of every observable, NaN where unsupported; and the statuses.

    Parameters
    ----------
    traces : ndarray, shape (chain, draw, n_obs)
    thin : int
        Sweeps between stored draws.
    """
    traces = np.asarray(traces, dtype=float)
    taus, status = np.full(traces.shape[2], np.nan), []
    for k in range(traces.shape[2]):
        r = integrated_time(traces[:, :, k])
        taus[k] = r.tau * thin
        status.append(r.status)
    return taus, status


@dataclass
class TraceDiagnostics:
    """arviz's rank and tail R-hat and bulk and tail ESS, and ``tau`` in sweeps, of every recorded ``W``.

    All arrays have shape (n_obs,) and are NaN where the traces cannot
    support them; ``tau_status`` says why, per observable.  ``draws`` is
    the number of trace draws behind them, all chains together.  Each
    array is named as its statistic in :data:`~mpiforce.store.statistics.STATISTICS`
    (``source = "traces"``), which carries it into the run file.
    """

    rhat_rank: np.ndarray
    ess_bulk: np.ndarray
    ess_tail: np.ndarray
    tau: np.ndarray
    tau_status: list
    draws: int = 0
    rhat_tail: np.ndarray | None = None


def trace_diagnostics(chains, n_obs: int) -> TraceDiagnostics:
    """Diagnostics of a sampled ensemble from its chains' thinned traces (chain order).

    The traces are cut to the shortest chain's draws; chains thinned
    differently (or fewer than 4 draws) give no diagnostics.
    """
    draws = min(c.trace.n_draws for c in chains)
    thin = {c.trace.thin for c in chains}
    nan = np.full(n_obs, np.nan)
    if draws < 4 or len(thin) != 1:
        return TraceDiagnostics(rhat_rank=nan, ess_bulk=nan.copy(), ess_tail=nan.copy(), tau=nan.copy(),
                                tau_status=["no trace"] * n_obs, draws=0, rhat_tail=nan.copy())
    traces = np.stack([c.trace.values[:draws] for c in chains])
    rank = rank_diagnostics(traces)
    tau, status = autocorrelation_times(traces, thin.pop())
    return TraceDiagnostics(rhat_rank=rank["rhat"], ess_bulk=rank["ess_bulk"], ess_tail=rank["ess_tail"], tau=tau,
                            tau_status=status, draws=draws * len(chains), rhat_tail=rank["rhat_tail"])
