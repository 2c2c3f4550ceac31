"""Means, MCSE, ESS and R-hat of ``W`` from per-batch Welford summaries.

One estimator gives ``mcse_W``, ``ess_W`` and hence ``G_err`` (docs/reference.md):
batch means over each chain, pooled over chains, with a floor from the
traces (:func:`with_trace_floor`) where a run is too short for its batches.  With ``B`` batches of
sizes ``n_b`` and means ``m_b`` in a chain of mean ``m``, the chain's
asymptotic variance is estimated as ``sum_b n_b (m_b - m)^2 / (B - 1)``
(Flegal and Jones 2010, "Batch means and spectral variance estimators in
Markov chain Monte Carlo", Ann. Stat. 38, 1034); the estimates are averaged
over chains, and ``mcse^2 = sigma^2 / N`` for ``N`` draws in all.  Then
``ess = var / mcse^2``.

R-hat here is the classic split R-hat (Gelman et al., Bayesian Data
Analysis, 3rd ed., eq. 11.4) over half-chains, exact from the Welford
summaries of each half.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..chains.accumulate import merge_many
from .convergence import trace_diagnostics


@dataclass
class EnsembleSummary:
    """Estimates for the recorded observables of one ensemble.

    All arrays have shape (n_obs,).  ``exact`` marks a summary that was not
    sampled (the exact-symmetry baseline, or a single-point ensemble).
    """

    mean: np.ndarray
    var: np.ndarray
    mcse: np.ndarray
    ess: np.ndarray
    rhat: np.ndarray
    draws: int
    exact: bool = False


def summarize_chains(results) -> EnsembleSummary:
    """Pool chain results (in the given order, which must be chain order)."""
    n_obs = results[0].batches.mean.shape[1]
    chain_n, chain_mean, chain_m2 = [], [], []
    sigma2 = np.zeros(n_obs)
    halves = []
    too_few_batches = False
    for r in results:
        count, bmean, bm2 = r.batches.used()
        n, mean, m2 = merge_many(count, bmean, bm2)
        chain_n.append(n)
        chain_mean.append(mean)
        chain_m2.append(m2)
        B = len(count)
        if B > 1:
            sigma2 += (count[:, None] * (bmean - mean) ** 2).sum(axis=0) / (B - 1)
        else:
            too_few_batches = True  # one batch: no batch-means variance, so no MCSE (not a zero one)
        half = max(1, B // 2)
        for sl in (slice(0, half), slice(half, B)):
            if len(count[sl]):
                halves.append(merge_many(count[sl], bmean[sl], bm2[sl]))
    sigma2 /= len(results)
    if too_few_batches:
        sigma2[:] = np.nan
    N, mean, m2 = merge_many(np.array(chain_n), np.array(chain_mean), np.array(chain_m2))
    var = m2 / max(N - 1, 1)
    mcse = np.sqrt(sigma2 / N)
    with np.errstate(divide="ignore", invalid="ignore"):
        ess = np.where(mcse > 0, var / mcse**2, np.where(var > 0, np.nan, np.inf))
    return EnsembleSummary(mean=mean, var=var, mcse=mcse, ess=ess, rhat=split_rhat(halves),
                           draws=int(N))


def split_rhat(halves) -> np.ndarray:
    """Classic R-hat over the given sub-chains ``[(n, mean, M2), ...]``.

    Returns NaN where the within-chain variance is zero (a constant
    observable) or where there are fewer than two sub-chains.
    """
    if len(halves) < 2:
        n_obs = halves[0][1].shape[0] if halves else 0
        return np.full(n_obs, np.nan)
    n = np.array([h[0] for h in halves], dtype=float)
    means = np.array([h[1] for h in halves])
    s2 = np.array([h[2] / max(h[0] - 1, 1) for h in halves])
    nbar = n.mean()
    between = nbar * means.var(axis=0, ddof=1)
    within = s2.mean(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        var_plus = (nbar - 1) / nbar * within + between / nbar
        rhat = np.sqrt(var_plus / within)
    return np.where(within > 0, rhat, np.nan)


def exact_summary(values) -> EnsembleSummary:
    """A summary of exactly known means: zero error, infinite ESS, NaN R-hat."""
    values = np.asarray(values, dtype=float)
    z = np.zeros_like(values)
    return EnsembleSummary(mean=values, var=z, mcse=z.copy(), ess=np.full_like(values, np.inf),
                           rhat=np.full_like(values, np.nan), draws=0, exact=True)


def estimate_ensemble(chains, polytope, rows):
    """Everything a run reports about one ensemble, from its chains (chain order).

    Returns
    -------
    summary : EnsembleSummary
        Batch means with the traces' floor (:func:`with_trace_floor`); exact
        for a single-point ensemble.
    diagnostics : TraceDiagnostics or None
        None where nothing is sampled.
    floored : ndarray of bool, shape (n_obs,)
        Where the traces' floor raised the MCSE.
    """
    summary = summarize_ensemble(chains, polytope, rows)
    if summary.exact:
        return summary, None, np.zeros(len(rows), bool)
    diagnostics = trace_diagnostics(chains, len(rows))
    summary, floored = with_trace_floor(summary, diagnostics.ess_bulk, diagnostics.draws)
    varying = varies(polytope, rows)
    summary = unknown_where_stuck(summary, varying)
    return constant_where_fixed(summary, diagnostics, varying, polytope.w0[np.asarray(rows)]) + (floored,)


# A row of C whose coefficients are all below this (they are dimensionless: W and t are both forces) is a
# constant W whose coefficients are rounding residue: at a contact angle of 40 degrees the second layer's
# W = C t + w0 has coefficients of 1.1e-16 where the exact ones are 0.
CONSTANT_COEFFICIENT = 1e-12


def varies(polytope, rows) -> np.ndarray:
    """Where ``W`` is not the same at every point of the polytope, shape (n_obs,).

    That is where its row of ``C`` has a coefficient above
    :data:`CONSTANT_COEFFICIENT`: rounding in the model leaves residues of
    order 1e-16 in rows that are exactly zero.
    """
    C = polytope.C.tocsr()[np.asarray(rows)]
    return np.asarray(abs(C).max(axis=1).todense()).ravel() > CONSTANT_COEFFICIENT


def constant_where_fixed(summary: EnsembleSummary, diagnostics, varying, exact) -> tuple:
    """``(summary, diagnostics)`` with every ``W`` that does not vary made exact: its mean ``exact``
    (``w0``), no error, and no R-hat, ESS or ``tau`` (as for a constant trace).

    Without this, the rounding noise of a constant ``W`` (of order 1e-16)
    gives it an R-hat of noise that a target run never brings to 1.01.
    """
    fixed = ~np.asarray(varying, bool)
    if not fixed.any():
        return summary, diagnostics
    summary = EnsembleSummary(mean=np.where(fixed, exact, summary.mean), var=np.where(fixed, 0.0, summary.var),
                              mcse=np.where(fixed, 0.0, summary.mcse), ess=np.where(fixed, np.inf, summary.ess),
                              rhat=np.where(fixed, np.nan, summary.rhat), draws=summary.draws, exact=summary.exact)
    nan = {name: np.where(fixed, np.nan, getattr(diagnostics, name))
           for name in ("rhat_rank", "ess_bulk", "ess_tail", "tau", "rhat_tail")
           if getattr(diagnostics, name) is not None}
    status = ["constant" if f else s for f, s in zip(fixed, diagnostics.tau_status, strict=True)]
    return summary, replace(diagnostics, **nan, tau_status=status)


def unknown_where_stuck(summary: EnsembleSummary, varying) -> EnsembleSummary:
    """The MCSE (and ESS) made NaN where the draws cannot give one.

    That is where the variance is not finite (``W`` so large that its
    squares overflow), or where it is exactly zero although ``W`` varies
    over the polytope (``varying``): the chains did not move it (every
    chord degenerate, say), so its error is unknown, not zero.  A NaN MCSE
    gives a NaN ``G_err``, which :mod:`~mpiforce.analysis.criteria` never
    counts as converged.
    """
    unknown = ~np.isfinite(summary.var) | ((summary.var == 0) & np.asarray(varying, bool))
    if not unknown.any():
        return summary
    mcse = np.where(unknown, np.nan, summary.mcse)
    ess = np.where(unknown, np.nan, summary.ess)
    return EnsembleSummary(mean=summary.mean, var=summary.var, mcse=mcse, ess=ess, rhat=summary.rhat,
                           draws=summary.draws, exact=summary.exact)


def summarize_ensemble(chains, polytope, rows) -> EnsembleSummary:
    """Batch-means estimates for the recorded rows of one ensemble from its chains (chain order).

    A single-point ensemble is exact; an ensemble none of whose chains has
    recorded a sweep yet gives NaN estimates.
    """
    if polytope.is_single_point:
        return exact_summary(polytope.C[rows] @ polytope.t0 + polytope.w0[rows])
    recorded = [c for c in chains if c.batches.recorded > 0]
    if not recorded:
        nan = np.full(len(rows), np.nan)
        return EnsembleSummary(nan, nan.copy(), nan.copy(), np.zeros(len(rows)), nan.copy(), 0)
    return summarize_chains(recorded)


# The trace resolves a W's correlation when its bulk ESS is at most this fraction of its draws.
TRACE_RESOLVES = 0.5


def with_trace_floor(summary: EnsembleSummary, ess_bulk, trace_draws: int) -> tuple[EnsembleSummary, np.ndarray]:
    """The MCSE raised, where needed, to what the traces' rank-normalised bulk ESS implies.

    Batch means underestimate the MCSE when the batches are not much longer
    than the autocorrelation time, which happens in runs of a few tens of
    ``tau``; the thinned traces (arviz's bulk ESS, Vehtari et al. 2021)
    then still see the correlation.  Where a trace resolves it -- its bulk
    ESS is at most :data:`TRACE_RESOLVES` of its draws, so the correlation
    spans at least two stored draws -- the MCSE is at least
    ``sqrt(var / ess_bulk)``.  Where the draws are nearly independent the
    trace only bounds ``tau`` by the thinning, and says nothing the batch
    means do not; no floor then, so converged runs keep their error bars.

    Parameters
    ----------
    summary : EnsembleSummary
        From the batch means.
    ess_bulk : ndarray, shape (n_obs,)
        Bulk ESS of every observable over the pooled traces (NaN where none).
    trace_draws : int
        Trace draws behind ``ess_bulk``, summed over the chains.

    Returns
    -------
    EnsembleSummary
        With ``mcse = max(batch means, trace floor)`` and ``ess = var / mcse^2``.
    floored : ndarray of bool, shape (n_obs,)
        Where the floor is larger than the batch-means MCSE.
    """
    ess_bulk = np.asarray(ess_bulk, dtype=float)
    resolves = np.isfinite(ess_bulk) & (ess_bulk > 0) & (ess_bulk <= TRACE_RESOLVES * trace_draws)
    with np.errstate(divide="ignore", invalid="ignore"):
        floor = np.where(resolves, np.sqrt(summary.var / np.where(resolves, ess_bulk, 1.0)), 0.0)
    floored = floor > summary.mcse
    if not floored.any():
        return summary, floored
    mcse = np.where(floored, floor, summary.mcse)
    with np.errstate(divide="ignore", invalid="ignore"):
        ess = np.where(mcse > 0, summary.var / mcse**2, summary.ess)
    return EnsembleSummary(mean=summary.mean, var=summary.var, mcse=mcse, ess=ess, rhat=summary.rhat,
                           draws=summary.draws, exact=summary.exact), floored
