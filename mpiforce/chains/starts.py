"""Where a chain starts: its own point, spread over the polytope, strictly inside it.

R-hat compares the spread between chains with the spread within them; it can
reveal a chain that has not yet forgotten where it started only if the
chains start apart (Gelman and Rubin 1992; Vehtari et al. 2021).  Chains
that all start from the interior point ``t0`` agree with each other at first
for the wrong reason: they have not moved.

The *dispersed* start of chain ``c`` (the default) is

    t_c = t0 + SHRINK * (v_c - t0),

where ``v_c`` is the vertex that maximises ``g_c . t`` over the polytope,
``g_c`` a standard normal vector drawn from the chain's own start stream
(``chain_seed(seed, ensemble, c).spawn(1)[0]``, so the Markov stream itself
is the same as with the interior start).  A linear programme's optimum lies
at the far end of the polytope in the direction ``g_c``, along the slow,
long directions too, where a short random walk from ``t0`` would not reach.
Shrinking by ``SHRINK = 3/4`` towards ``t0`` keeps every slack at least a
quarter of ``t0``'s (the polytope is convex), so the start is strictly
inside.  Measured at L = 10, the starts' ``W`` spread 1.1-1.4 times as
widely as the ensemble's at the five slowest grains of the rectangular
packing (F = 3, mu = 0.5) and 1.1-1.7 times on the hexagonal one (F = 10)
(studies/results/speed_starts.md): over-dispersed, as R-hat wants.  A start
costs one linear programme, solved in the polytope's lifted form (every
force a variable too, a few nonzeros a row;
:class:`~mpiforce.model.polytope.LiftedForm`) where the packing gives one,
else in ``t``, whose rows hold light cones and whose cost grows much faster
(studies/results/start_cost.md).

The point depends only on the seed, the ensemble and the chain's global
index, never on the rank that runs it, so results stay bit-identical on any
number of ranks.  If the programme fails (it should not for a bounded
polytope), the vertex is replaced by the end of the chord from ``t0`` along
``g_c``.  A single-point ensemble starts at ``t0``; so does every chain with
``start = "interior"`` (the package's behaviour before dispersed starts).

References
----------
Gelman, A. and Rubin, D. B. (1992).  Inference from iterative simulation
using multiple sequences.  Statistical Science 7, 457.
Vehtari, A., Gelman, A., Simpson, D., Carpenter, B. and Buerkner, P.-C.
(2021).  Rank-normalization, folding, and localization: an improved R-hat
for assessing convergence of MCMC.  Bayesian Analysis 16, 667.
"""

from __future__ import annotations

import numpy as np

STARTS = ("dispersed", "interior")

# How far from t0 towards the random vertex a dispersed start lies.
SHRINK = 0.75

# Largest violation of A t + b >= 0, in units of t0's smallest slack, accepted from a vertex solved in the
# lifted form (a lifted form that does not match A misses by far more): HiGHS' feasibility tolerance
# propagated down the packing, far below the (1 - SHRINK) of t0's slack that the start keeps.
LIFTED_TOLERANCE = 1e-6


def start_point(polytope, start: str, seed_sequence: np.random.SeedSequence) -> np.ndarray:
    """The starting point of one chain, shape (d,).

    Parameters
    ----------
    polytope : ForcePolytope
    start : str
        ``"dispersed"`` or ``"interior"`` (:data:`STARTS`).
    seed_sequence : numpy.random.SeedSequence
        The chain's own start stream (used only for a dispersed start).
    """
    if start not in STARTS:
        raise ValueError(f"unknown start {start!r}; choose one of {', '.join(STARTS)}")
    t0 = np.asarray(polytope.t0, dtype=float)
    if start == "interior" or polytope.is_single_point or polytope.dim == 0:
        return t0.copy()
    g = np.random.Generator(np.random.PCG64(seed_sequence)).standard_normal(polytope.dim)
    v = _vertex(polytope, g)
    if v is None:
        v = _chord_end(polytope, t0, g)
    t = t0 + SHRINK * (v - t0)
    # Convexity keeps (1 - SHRINK) of t0's slack; a rounding-level violation of the vertex is absorbed by it.
    if not np.all(polytope.slack(t) > 0):
        t = t0 + SHRINK * (_chord_end(polytope, t0, g) - t0)
    return t


def _vertex(polytope, g):
    """A maximiser of ``g . t`` on ``{A t + b >= 0}`` (HiGHS, through :func:`scipy.optimize.linprog`), or None.

    Solved in the polytope's lifted form (every force a variable too, a few nonzeros a row) where it has one
    that matches ``A`` (:func:`_matching_lift`), else in ``t``.
    """
    from scipy.optimize import linprog
    lifted, d = _matching_lift(polytope), polytope.dim
    if lifted is not None:
        n = lifted.E.shape[1]
        res = linprog(np.concatenate([-g, np.zeros(n - d)]), A_ub=-lifted.S, b_ub=lifted.s, A_eq=lifted.E,
                      b_eq=lifted.e, bounds=[(None, None)] * n, method="highs-ipm")
        if res.status == 0 and polytope.slack(res.x[:d]).min() >= -LIFTED_TOLERANCE * polytope.slack(polytope.t0).min():
            return res.x[:d]
    res = linprog(-g, A_ub=-polytope.A, b_ub=polytope.b, bounds=[(None, None)] * d, method="highs-ipm")
    return res.x if res.status == 0 else None


def _matching_lift(polytope):
    """The polytope's :class:`~mpiforce.model.polytope.LiftedForm` if it describes this ``A``, ``b`` and ``D``
    (checked at one point off ``t0``: a polytope changed after it was built, by ``dataclasses.replace``,
    keeps a stale one), else None."""
    lifted = getattr(polytope, "lifted", None)
    if lifted is None or lifted.E.shape[1] != polytope.dim + polytope.D.shape[0]:
        return None
    t = polytope.t0 + np.sin(np.arange(polytope.dim) + 1.0)
    slack = polytope.slack(t)
    z = np.concatenate([t, np.nan_to_num(polytope.D @ t + polytope.d0)])
    scale = 1.0 + np.abs(z).max()
    if np.abs(lifted.E @ z - lifted.e).max() > 1e-9 * scale or \
            np.abs(lifted.S @ z + lifted.s - slack).max() > 1e-9 * scale:
        return None
    return lifted


def _chord_end(polytope, t0, g):
    """The far end of the chord from ``t0`` along ``g``."""
    Ag = polytope.A @ g
    s = polytope.slack(t0)
    neg = Ag < 0
    hi = float(np.min(-s[neg] / Ag[neg])) if neg.any() else 0.0
    return t0 + hi * g
