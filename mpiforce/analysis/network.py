"""What a network run's file says beyond ``W`` and ``G``: the distribution of contact forces and the grains' stress.

Both are computed from the run file (:class:`~mpiforce.store.RunResult` with
``network``), nothing else:

- :func:`force_distribution`: ``P(f / <f>)`` of the normal forces between
  grains (supports left out), pooled over contacts and over the stored
  thinned draws of every chain; its error is the spread of the chains'
  own histograms, ``std / sqrt(C)`` (chains are independent, so this counts
  the correlation within each).  Few chains give a rough error.
- :func:`grain_stress`: the mean coarse-grained stress of every grain,
  ``sigma_i = (1 / A_i) sum_c r_ic (x) f_c``, with ``r_ic`` from the centre
  of grain ``i`` to its contact ``c`` (``r_i`` along the normal) and
  ``f_c`` the force grain ``i`` exerts there (the opposite of the one it
  receives), so compression is positive; ``A_i = pi r_i^2``, the grain's own
  area (divide by the packing fraction for the continuum stress).  It is
  linear in the forces, so its mean is that of the mean forces, exact
  from ``mean_f``; :func:`stress_mcse` gives its Monte Carlo standard error
  by the same batch means as ``mcse_f``, applied to the map
  (:func:`stress_map`) of every chain's per-batch mean forces.

The force distribution of the frictionless force network ensemble falls
faster than exponentially at large ``f`` (Snoeijer, Vlugt, van Hecke and
van Saarloos, PRL 92, 054302 (2004)).
"""

from __future__ import annotations

import numpy as np


def _sites(run):
    net = run.network
    if net is None:
        raise ValueError("not a network run")
    return len(net.contacts), len(net.contacts) + len(net.supports)


def normal_force_traces(run, ensemble: str = "loaded") -> np.ndarray:
    """Stored draws of every grain-grain contact's normal force, shape (C, D, c); only real draws."""
    c, _ = _sites(run)
    ens = run.ensembles[ensemble]
    if ens.chains is None:
        raise ValueError(f"the {ensemble} ensemble has no stored traces")
    n = run.x.shape[1]
    rec = list(np.asarray(ens.chains.recorded_grains))
    cols = [rec.index(n + k) for k in range(c)]
    draws = int(np.min(ens.chains.trace_draws))
    return np.asarray(ens.chains.trace)[:, :draws][:, :, cols]


BINS, F_MAX = 30, 5.0


def histograms(forces, bins: int = BINS, f_max: float = F_MAX):
    """``(edges, density, error)`` of ``f / <f>`` from draws ``forces`` of shape (C, D, c).

    See :func:`force_distribution`.
    """
    x = np.asarray(forces, float)
    mean = float(x.mean()) if x.size else np.nan
    x = x / mean
    edges = np.linspace(0.0, f_max, bins + 1)
    width = np.diff(edges)
    per_chain = np.array([np.histogram(xc.ravel(), edges)[0] / max(xc.size, 1) / width for xc in x])
    density = np.histogram(x.ravel(), edges)[0] / max(x.size, 1) / width
    C = len(per_chain)
    error = per_chain.std(axis=0, ddof=1) / np.sqrt(C) if C > 1 else np.full(bins, np.nan)
    return edges, density, error


def force_distribution(run, ensemble: str = "loaded", bins: int = BINS, f_max: float = F_MAX):
    """``P(f / <f>)`` of the grain-grain normal forces, with its error from the spread between chains.

    Parameters
    ----------
    run : RunResult
    ensemble : str
    bins : int
    f_max : float
        Largest ``f / <f>`` binned (the last bin's draws beyond it are left out).

    Returns
    -------
    edges : ndarray, shape (bins + 1,)
    density : ndarray, shape (bins,)
        Probability density of ``f / <f>``, ``<f>`` the mean normal force over contacts and draws.
    error : ndarray, shape (bins,)
        One-sigma error: standard deviation of the chains' densities over ``sqrt(C)`` (NaN with one chain).
    """
    return histograms(normal_force_traces(run, ensemble), bins, f_max)


def grain_stress(run, ensemble: str = "loaded") -> np.ndarray:
    """Mean coarse-grained stress of every grain from ``mean_f`` (compression positive); shape (n, 2, 2)."""
    return stress(run.network, run.ensembles[ensemble].mean_f)


def stress_map(net, n_forces: int):
    """The linear map from forces to every grain's ``(sxx, syy, sxy)``: a sparse matrix of shape (3 n, n_f).

    Row ``3 g + k`` is component ``k`` of grain ``g``'s stress (:func:`grain_stress`; ``sxy`` is the
    symmetric part, ``(sigma_xy + sigma_yx) / 2``); column ``q`` is force ``q`` of ``mean_f``'s order.
    """
    import scipy.sparse as sp
    n = len(net.position)
    c, K = len(net.contacts), len(net.contacts) + len(net.supports)
    nrm = np.asarray(net.normal, float)
    tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    r = np.asarray(net.radius, float)
    i, j = np.asarray(net.contacts).reshape(-1, 2).T
    grains = [i, j, np.asarray(net.supports)]
    sites = [np.arange(c), np.arange(c), c + np.arange(K - c)]
    rows, colidx, vals = [], [], []
    for g, k in zip(grains, sites, strict=False):
        lever = r[g, None] * nrm[k]  # r_ic, with the sign that makes the product compressive-positive
        for q0, direction in ((0, nrm[k]), (K, tan[k])):
            if q0 and n_forces < 2 * K:
                continue
            outer = lever[:, :, None] * direction[:, None, :] / (np.pi * r[g] ** 2)[:, None, None]
            for comp, value in ((0, outer[:, 0, 0]), (1, outer[:, 1, 1]), (2, 0.5 * (outer[:, 0, 1] + outer[:, 1, 0]))):
                rows.append(3 * g + comp)
                colidx.append(q0 + k)
                vals.append(value)
    return sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(colidx))), shape=(3 * n, n_forces))


def stress_mcse(net, batches, force_cols) -> np.ndarray:
    """Monte Carlo standard error of every grain's mean stress, shape (n, 3) (``sxx, syy, sxy``).

    The batch-means estimator of ``mcse_f`` (:func:`~mpiforce.analysis.summarize_chains`) applied to the
    stress: each chain's per-batch mean forces are mapped by :func:`stress_map` (the stress is linear in
    the forces, so a batch's mean stress is the map of its mean forces), the asymptotic variance is
    ``sum_b n_b (s_b - s)^2 / (B - 1)`` averaged over chains, and ``mcse^2`` is that over the draws.
    NaN where a chain has one batch only.  (The run's ``mcse_f`` may also carry a floor from the
    traces where batches are too short; this does not.)

    Parameters
    ----------
    net : NetworkGeometry
    batches : sequence of ``(count, mean)``
        Every chain's used batches: counts (B,) and per-batch means (B, n_obs) of the recorded rows.
    force_cols : ndarray of int, shape (n_f,)
        The recorded column of every force, in ``mean_f``'s order.
    """
    n = len(net.position)
    S = stress_map(net, len(force_cols))
    sigma2, N, C = np.zeros(3 * n), 0, 0
    for count, bmean in batches:
        count = np.asarray(count, float)
        if len(count) < 2:
            return np.full((n, 3), np.nan)
        s_b = (S @ np.asarray(bmean)[:, force_cols].T).T  # (B, 3n)
        s = (count[:, None] * s_b).sum(axis=0) / count.sum()
        sigma2 += (count[:, None] * (s_b - s) ** 2).sum(axis=0) / (len(count) - 1)
        N += count.sum()
        C += 1
    if not C:
        return np.full((n, 3), np.nan)
    return np.sqrt(sigma2 / C / N).reshape(n, 3)


def grain_stress_mcse(run, ensemble: str = "loaded") -> np.ndarray:
    """:func:`stress_mcse` from a run file's chain tables (the batch summaries it stores), shape (n, 3).

    Zero for an ensemble that was not sampled (a single point); works on run files written before
    ``/ensembles/*/stress_mcse`` was stored.
    """
    ens = run.ensembles[ensemble]
    n = len(run.network.position)
    if ens.chains is None:
        return np.zeros((n, 3))
    rec = np.asarray(ens.chains.recorded_grains)
    n_f = len(run.network.force)
    force_cols = np.array([int(np.flatnonzero(rec == n + q)[0]) for q in range(n_f)])
    counts, means = np.asarray(ens.chains.batch_count), np.asarray(ens.chains.batch_mean)
    batches = [(cnt[cnt > 0], mean[cnt > 0]) for cnt, mean in zip(counts, means, strict=False)]
    return stress_mcse(run.network, batches, force_cols)


def stress(net, mean_f) -> np.ndarray:
    """:func:`grain_stress` of a :class:`~mpiforce.store.NetworkGeometry` and forces ``mean_f`` (n_f,)."""
    c, K = len(net.contacts), len(net.contacts) + len(net.supports)
    mean_f = np.asarray(mean_f)
    N = mean_f[:K]
    T = mean_f[K:2 * K] if len(mean_f) == 2 * K else np.zeros(K)
    nrm = np.asarray(net.normal)
    tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    force = N[:, None] * nrm + T[:, None] * tan  # on grain j of a contact, on the grain of a support
    n = len(net.position)
    sigma = np.zeros((n, 2, 2))
    i, j = np.asarray(net.contacts).T if c else (np.zeros(0, int), np.zeros(0, int))
    r = np.asarray(net.radius, float)
    # grain i: branch +r_i n, exerts +force; grain j: branch -r_j n, exerts -force; support's grain: -r nu, -force
    np.add.at(sigma, i, (r[i, None] * nrm[:c])[:, :, None] * force[:c, None, :])
    np.add.at(sigma, j, (r[j, None] * nrm[:c])[:, :, None] * force[:c, None, :])
    g = np.asarray(net.supports)
    np.add.at(sigma, g, (r[g, None] * nrm[c:])[:, :, None] * force[c:, None, :])
    return sigma / (np.pi * r ** 2)[:, None, None]
