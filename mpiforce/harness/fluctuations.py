"""``W`` against ``delta``, the size of the horizontal-force fluctuations (the paper's last claim).

``delta[i, j]`` is the standard deviation, in the loaded ensemble, of the
fluctuation variable of :func:`~mpiforce.model.horizontal_fluctuation`,
compared with the mean load ``W`` on the lattice lines ``x = +-(z - 1)/2``
and at the centre.  Since ``W`` always includes the background load, the
comparison that can cross over is the overload's share ``excess = W - <W>_p =
F G`` on the lattice line against ``delta`` there.  The background is
``p + i w`` where symmetry makes it exact; between walls it is the mean of
reference chains run beside the loaded ones (its own error is not propagated).

The crossover depth where ``excess ~ delta`` comes in two readings of ``delta``
(:data:`DELTA_READINGS`), since the paper says only "the typical size":

- ``"std"``: ``delta`` is the standard deviation (threshold ``excess / delta = 1``);
- ``"range"``: the range of a uniform distribution of that standard deviation,
  ``2 sqrt(3) = 3.46`` times larger (threshold ``excess / delta = 3.46``).  It is
  not the exact range over the polytope, which is larger still and not computed.

and two definitions: ``z_x`` (:func:`~mpiforce.analysis.profile.crossing`), the
first depth ``z >= 2`` with ``excess / delta < 1``, a whole depth, as before; and
``z_x`` interpolated (:func:`~mpiforce.analysis.profile.first_sign_change`), the
same first depth with the threshold's crossing linearly interpolated between
it and the depth above, so that it moves continuously with the data (and its
bootstrap error is not a whole depth).

Both come from the same chains, run here in-process on the scene's
polytope, recording ``W`` and the fluctuation variable of every grain.
Their random streams (spawn key ``(ANALYSIS_STREAM, chain)``) are
independent of the chains of ``mpiforce run`` on the same scene.  Errors:
a chain-level bootstrap of the per-chain Welford sums.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..analysis.convergence import trace_diagnostics
from ..analysis.diagnostics import summarize_chains
from ..analysis.profile import centre, crossing, first_sign_change, lattice_line
from ..chains import ChainRunner, merge_many
from ..ensembles import LOADED, REFERENCE
from ..errors import SceneError
from ..model import ForcePolytope, horizontal_fluctuation
from ..run.ensemble import checkpointed_chain
from ..store.shared_checkpoint import SharedCheckpoint

# Spawn key of these chains, apart from the loaded (0) and reference (1) chains of ``mpiforce run``;
# the reference chains of a walled scene use ANALYSIS_STREAM + 1.
ANALYSIS_STREAM = 2
# Seconds of sampling between two checkpoints of a chain.
CHECKPOINT_EVERY = 300.0
# Reading of delta -> the threshold of excess / delta (standard deviation) that it means.
DELTA_READINGS = {"std": 1.0, "range": 2.0 * np.sqrt(3.0)}


def horizontal_forces(P):
    """``(D_h, d0_h)``: the horizontal contact force between neighbours in a layer of every grain (hexagonal: ``h``),
    flat over ``(i, j)``; shapes (L*M, d) and (L*M,), NaN in ``d0_h`` where a slot holds no grain; ``None`` for
    packings without one (:meth:`~mpiforce.model.Packing.horizontal_forces`)."""
    return P.packing.horizontal_forces(P)


class ChainsPending(Exception):
    """Raised by :func:`scene_chains` when chains that another process runs have not yet finished in ``checkpoints``."""


def scene_chains(plan, chains: int, sweeps: int, reference: bool = False, progress=None, checkpoints=None,
                 mine=None, trace_draws: int | None = None):
    """The polytope, per-chain ``(n, mean, m2)`` of ``[W, fluctuation, h]`` of every grain, and the chains'
    convergence ``(worst R-hat, smallest bulk ESS)`` over ``W`` and the fluctuation of every grain that varies
    (R-hat: the larger of split R-hat over batch halves and arviz's rank-normalised one; bulk ESS from the
    thinned traces; NaN without traces).

    Burn-in is a tenth of ``sweeps``; the scene's sampler settings otherwise
    (``trace_draws``, if given, replaces the scene's ``sampler.trace_draws``: the
    thinned trace's length, from which R-hat and ESS come; over thousands of
    grains the worst R-hat of a short trace is high from noise alone,
    ``studies/results/rhat_noise_floor.md``).
    ``reference``: the same scene at ``F = 0``, on its own streams.  Slots
    without a grain (walls) are NaN; ``h`` (:func:`horizontal_forces`) only
    where the packing has it.  ``progress``, if given, is called after every
    block of sweeps with ``(chain id, sweeps done, sweeps in all)`` of the chain.

    ``checkpoints``: a directory where every chain is saved as it runs (every
    :data:`CHECKPOINT_EVERY` seconds and at its end) and resumed from, bit for
    bit, by a later call with the same scene, ``chains`` and ``sweeps``: a
    :class:`~mpiforce.store.shared_checkpoint.SharedCheckpoint`, whose chain
    files are checked as a run's are (a directory of another scene or length,
    or a damaged file, raises :class:`~mpiforce.store.CheckpointError`).
    ``mine``: the chain ids this process runs (default all; fewer need
    ``checkpoints``).  They all run first; then the others are read from
    ``checkpoints``, and :class:`ChainsPending` is raised if any is not
    finished there, so that processes can share the chains.  Two calls
    should not run the same chain at once (each would write its file).
    """
    mine = range(chains) if mine is None else sorted(set(mine))
    if len(mine) < chains and checkpoints is None:
        raise ValueError("scene_chains: running some of the chains (mine) needs checkpoints, where the others are")
    if any(not 0 <= c < chains for c in mine):
        raise ValueError(f"scene_chains: mine = {list(mine)} is not within the chains 0..{chains - 1}")
    P = plan.polytope(reference=reference)
    h = horizontal_forces(P)
    fluctuation = horizontal_fluctuation(P)
    if fluctuation is None:
        raise SceneError(f"the horizontal-force fluctuation is not defined for a {P.packing.describe()} (only for "
                         "the lattices)")
    blocks = [(P.C, P.w0), fluctuation] + ([h] if h is not None else [])
    both = P.with_observables(sp.vstack([b[0] for b in blocks]), np.concatenate([b[1] for b in blocks]))
    settings = dataclasses.replace(plan.sampler.chain_settings(), sweeps=sweeps, burn_in=max(1, sweeps // 10))
    if trace_draws is not None:
        settings = dataclasses.replace(settings, trace_draws=int(trace_draws))
    rows = np.flatnonzero(np.isfinite(both.w0))
    total = settings.sweeps + settings.burn_in
    report = None if progress is None else (lambda chain: progress(chain.index, chain.done, total))
    ckpt = None if checkpoints is None else _checkpoint(checkpoints, plan, chains, sweeps, settings.trace_draws)
    done = _run(ChainRunner(both, settings, ANALYSIS_STREAM + int(reference), rows), chains, report, ckpt,
                REFERENCE if reference else LOADED, mine)
    summary, traces = summarize_chains(done), trace_diagnostics(done, len(rows))
    ours = rows < 2 * P.layers * P.width  # W and the fluctuation, not h
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: no traces
        convergence = (float(np.nanmax(np.fmax(summary.rhat[ours], traces.rhat_rank[ours]))),
                       float(np.nanmin(traces.ess_bulk[ours])))
    stats = []
    for chain in done:
        n, mean, m2 = merge_many(*chain.batches.used())
        full_mean, full_m2 = np.full(len(both.w0), np.nan), np.full(len(both.w0), np.nan)
        full_mean[rows], full_m2[rows] = mean, m2
        stats.append((n, full_mean, full_m2))
    return P, stats, convergence


def _checkpoint(root, plan, chains: int, sweeps: int, trace_draws: int) -> SharedCheckpoint:
    """``root``'s checkpoint of these chains (loaded and reference), started if new, else checked against them."""
    identity = plan.identity()
    scene = {**identity["scene"], "fluctuations.chains": chains, "fluctuations.sweeps": sweeps,
             "fluctuations.trace_draws": trace_draws}
    ckpt = SharedCheckpoint(Path(root), {**identity, "scene": scene})
    ckpt.join()
    return ckpt


def _run(runner, chains: int, report, ckpt, ensemble: int, mine) -> list:
    """Chains ``0 .. chains - 1``: those in ``mine`` run here (resumed from ``ckpt`` if saved), then the rest read.

    ``ensemble``: the chains' name in ``ckpt`` (:data:`~mpiforce.ensembles.LOADED` or ``REFERENCE``).
    """
    total = runner.total()

    def save(chain):
        ckpt.save(ensemble, chain.index, chain.to_arrays())

    def load(c):
        return None if ckpt is None else checkpointed_chain(runner, ckpt, ensemble, c)

    done = {}
    for c in mine:
        chain = load(c)
        finished = chain is not None and chain.done == total
        chain = chain or runner.new_chain(c)
        last = [time.monotonic()]

        def on_block(ch, last=last):
            if report is not None:
                report(ch)
            if ckpt is not None and time.monotonic() - last[0] >= CHECKPOINT_EVERY:
                save(ch)
                last[0] = time.monotonic()

        runner.advance(chain, on_block=on_block)
        if ckpt is not None and not finished:
            save(chain)
        done[c] = chain
    for c in sorted(set(range(chains)) - set(done)):
        chain = load(c)
        if chain is None or chain.done < total:
            raise ChainsPending(f"chain {c} of {chains} is not finished in {ckpt.directory}")
        done[c] = chain
    return [done[c] for c in range(chains)]


def pooled(stats):
    """The mean over the pooled chains and the mean within-chain variance of every recorded row; (n_rows,) each."""
    _, mean, _ = merge_many(*(np.array([s[f] for s in stats]) for f in range(3)))
    return mean, np.mean([s[2] / max(s[0] - 1, 1) for s in stats], axis=0)


def profiles(P, stats, background):
    """Rows ``W line, delta line, W centre, delta centre, excess/delta line``, shape (5, L).

    ``W`` is the mean over the pooled chains; ``delta`` the square root of the
    mean within-chain variance (so that disagreement between unconverged
    chains does not count as fluctuation).  ``background``: ``<W>_p`` per
    depth, shape (L,), or per grain, shape (L, M).
    """
    mean, within = pooled(stats)
    k = P.layers * P.width
    W = mean[:k].reshape(P.layers, P.width)
    delta = np.sqrt(within[k:2 * k]).reshape(P.layers, P.width)
    zs = range(1, P.layers + 1)
    background = np.asarray(background, dtype=float)
    if background.ndim == 2:
        background = np.array([lattice_line(background, P.x, z) for z in zs])
    line = np.array([lattice_line(W, P.x, z) for z in zs])
    dline = np.array([lattice_line(delta, P.x, z) for z in zs])
    return np.array([line, dline, [centre(W, P.x, z) for z in zs], [centre(delta, P.x, z) for z in zs],
                     (line - background) / dline])


def excess_crossing(ratio, reading: str = "std") -> float:
    """The first depth ``z >= 2`` where ``excess / delta`` falls to the reading's threshold.

    Interpolated; NaN: never.
    """
    return first_sign_change(np.asarray(ratio) - DELTA_READINGS[reading], first=2)


@dataclasses.dataclass
class Fluctuations:
    """What :func:`measure` found for one scene.

    Attributes
    ----------
    polytope : ForcePolytope
    value, err : ndarray, shape (5, L)
        :func:`profiles` and its bootstrap standard deviation.
    z_x, z_x_err : float
        :func:`~mpiforce.analysis.profile.crossing` of ``excess / delta`` (a whole depth) and
        its bootstrap spread (NaN with fewer than two finite resamples).
    never : float
        Fraction of resamples in which ``excess / delta`` never falls below 1.
    crossings : dict
        ``{reading: (depth, bootstrap error)}`` of :func:`excess_crossing` for each of :data:`DELTA_READINGS`.
    mean_h : ndarray, shape (L, M), or None
        ``<h>(x, z)``, the mean horizontal contact force of every grain (NaN where none; None without ``h``).
    delta : ndarray, shape (L, M)
        ``delta`` of every grain (see :func:`profiles`).
    convergence : tuple
        ``(worst R-hat, smallest bulk ESS)`` of the loaded chains (:func:`scene_chains`).
    """

    polytope: ForcePolytope
    value: np.ndarray
    err: np.ndarray
    z_x: float
    z_x_err: float
    never: float
    crossings: dict
    mean_h: np.ndarray | None = None
    delta: np.ndarray | None = None
    convergence: tuple = (float("nan"), float("nan"))


def _spread(samples):
    finite = np.isfinite(samples)
    return float(np.std(samples[finite])) if finite.sum() > 1 else float("nan")


def measure(plan, chains: int, sweeps: int, n_boot: int, rng, progress=None, checkpoints=None,
            mine=None, trace_draws: int | None = None) -> Fluctuations:
    """Run the chains of a scene (and, without an exact baseline, of its reference) and bootstrap its profiles.

    ``progress``, ``checkpoints``, ``mine``, ``trace_draws``: as for :func:`scene_chains`."""
    same = dict(progress=progress, checkpoints=checkpoints, mine=mine, trace_draws=trace_draws)
    try:
        P, stats, convergence = scene_chains(plan, chains, sweeps, **same)
    except ChainsPending:
        if plan.polytope().exact_baseline() is None:  # this process's reference chains still run now
            scene_chains(plan, chains, sweeps, reference=True, **same)
        raise
    background = P.exact_baseline()
    if background is None:
        R, ref_stats, _ = scene_chains(plan, chains, sweeps, reference=True, **same)
        _, ref_mean, _ = merge_many(np.array([s[0] for s in ref_stats]), np.array([s[1] for s in ref_stats]),
                                    np.array([s[2] for s in ref_stats]))
        background = ref_mean[:P.layers * P.width].reshape(P.layers, P.width)
    value = profiles(P, stats, background)
    boot = np.array([profiles(P, [stats[j] for j in rng.integers(0, len(stats), len(stats))], background)
                     for _ in range(n_boot)])
    zx_boot = np.array([crossing(b[4]) for b in boot])
    crossings = {reading: (excess_crossing(value[4], reading),
                           _spread(np.array([excess_crossing(b[4], reading) for b in boot])))
                 for reading in DELTA_READINGS}
    mean, within = pooled(stats)
    k, shape = P.layers * P.width, (P.layers, P.width)
    mean_h = mean[2 * k:3 * k].reshape(shape) if len(mean) >= 3 * k else None
    return Fluctuations(P, value, boot.std(axis=0), crossing(value[4]), _spread(zx_boot),
                        float(np.mean(~np.isfinite(zx_boot))), crossings, mean_h,
                        np.sqrt(within[k:2 * k]).reshape(shape), convergence)
