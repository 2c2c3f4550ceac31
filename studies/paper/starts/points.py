"""Natural starting points of a force network ensemble, and the response ``G`` of a single point.

Used by ``responses.py`` (the response at each start) and ``shortruns.py``
(short hit-and-run and ball-walk chains from each start).

Starting points (``starts/README.md``):

- ``t0``: the package's start, ``polytope.t0``.  With periodic sides it sets
  the paper's own free variable to one value in every grain: every
  horizontal contact ``h`` (the paper's ``N_4``) equal to the layer's mean
  ``k p / sqrt(3)`` in the hexagonal packing, every ``Ta`` (the paper's
  ``T_4``) zero in the rectangular one.  So the uniform-N4 / uniform-T4 point
  *is* ``t0``.  It is also a Chebyshev centre in the sense of
  :func:`mpiforce.model.polytope.deepest_interior_point` (its smallest
  slack is the largest any point has: checked by :func:`max_min_slack`).
- ``analytic``: the analytic centre, the maximiser of ``sum log(A t + b)``
  (:func:`analytic_centre`), unique, and independent of the
  parametrisation (an affine change of ``t`` leaves the slacks alone).
- ``lp``: the maximiser of the smallest slack that HiGHS returns
  (:func:`~mpiforce.model.polytope.deepest_interior_point`, the package's
  start between walls).  In the periodic scenes measured here HiGHS
  returns ``t0`` itself, within 2e-8 in ``t``.

Dependency: mpiforce (model layer) and numpy/scipy only.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from mpiforce.model import Load
from mpiforce.model.hexagonal import HexagonalPacking
from mpiforce.model.polytope import deepest_interior_point
from mpiforce.model.rectangular import RectangularPacking

STARTS = ("t0", "analytic", "lp")


def build(kind: str, L: int, F: float, mu: float | None = None, lateral_sum: str | None = None):
    """The loaded polytope of a paper scene (``p = 1``, ``k = 1``, periodic, ``M = 2 L + 1``)."""
    if kind == "hexagonal":
        return HexagonalPacking(L, lateral_sum=lateral_sum).polytope(Load(F, 1.0, 0.0))
    return RectangularPacking(L, mu=mu).polytope(Load(F, 1.0, 0.0))


def analytic_centre(P, t_init=None, tol: float = 1e-10, max_iter: int = 200):
    """The analytic centre of ``{t : A t + b >= 0}`` by damped Newton steps.

    Maximises ``phi(t) = sum_r log s_r``, ``s = A t + b``, rows with a zero
    row of ``A`` (constant slacks) left out.  The Newton step is
    ``dt = H^-1 g`` with ``g = A^T (1/s)``, ``H = A^T diag(1/s^2) A``, and
    its decrement ``lam = sqrt(g . dt)``; ``phi`` is self-concordant, so the
    damped step ``dt / (1 + lam)`` stays strictly inside, and full steps
    converge quadratically once ``lam < 1/4`` (Nesterov and Nemirovskii
    1994; Boyd and Vandenberghe, Convex Optimization, sec. 9.6).

    Parameters
    ----------
    P : ForcePolytope
    t_init : ndarray, shape (d,), optional
        A strictly interior point (default ``P.t0``).
    tol : float
        Stop when ``lam^2 / 2`` (the gap to the optimum of ``phi``) is below it.

    Returns
    -------
    t : ndarray, shape (d,)
    info : dict
        ``iterations``, ``decrement`` (the last ``lam``) and ``min_slack``.
    """
    A = sp.csr_array(P.A)
    varying = np.diff(A.indptr) > 0
    A, b = A[varying], P.b[varying]
    t = np.array(P.t0 if t_init is None else t_init, dtype=float)
    s = A @ t + b
    if not np.all(s > 0):
        raise ValueError("the starting point is not strictly interior")
    lam = np.inf
    for it in range(1, max_iter + 1):
        g = A.T @ (1.0 / s)
        As = sp.diags(1.0 / s) @ A
        H = (As.T @ As).toarray()
        dt = la.cho_solve(la.cho_factor(H), g)
        lam = float(np.sqrt(max(g @ dt, 0.0)))
        step = 1.0 if lam < 0.25 else 1.0 / (1.0 + lam)
        t_new = t + step * dt
        s_new = A @ t_new + b
        while not np.all(s_new > 0):  # rounding near the boundary only; the damped step is inside in exact arithmetic
            step /= 2
            t_new = t + step * dt
            s_new = A @ t_new + b
        t, s = t_new, s_new
        if lam * lam / 2 < tol:
            break
    return t, {"iterations": it, "decrement": lam, "min_slack": float(s.min())}


def max_min_slack(P):
    """The largest smallest slack any point of the polytope has, and a point that has it (HiGHS)."""
    t, margin = deepest_interior_point(P.A, P.b)
    return margin, t


def start_point(P, name: str, cache=None):
    """The starting point ``name`` (one of :data:`STARTS`) of ``P``, shape (d,).

    ``cache``: a folder; the analytic and LP points are kept there as
    ``<key>-<name>.npy`` (``key`` from the packing and load) and read back.
    """
    if name == "t0":
        return np.array(P.t0, dtype=float)
    if name not in STARTS:
        raise ValueError(f"unknown start {name!r}")
    path = None
    if cache is not None:
        from pathlib import Path
        pk = P.packing
        key = (f"hex-L{pk.layers}-{pk.lateral_sum}" if pk.kind == "hexagonal" else f"rect-L{pk.layers}-mu{pk.mu:g}")
        path = Path(cache) / f"{key}-F{P.load.overload:g}-{name}.npy"
        if path.exists():
            return np.load(path)
    t = analytic_centre(P)[0] if name == "analytic" else max_min_slack(P)[1]
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, t)
    return t


def point_response(P, t) -> np.ndarray:
    """``G = (W(t) - <W>_p) / F`` of one point, shape (L, M), against the exact baseline ``<W>_p = p``."""
    return (P.W(t) - P.exact_baseline()) / P.load.overload


def single_peak_depth(G, x, G_err=None, k: float = 3.0, tol: float = 0.0) -> float:
    """The paper's crossover: the first depth below which every profile is single-peaked.

    Single-peaked at a depth: the mirror average ``Gm(|x|)`` has its maximum
    at the smallest ``|x|`` and does not increase outward.  With ``G_err``
    a rise counts only beyond ``k`` standard errors of the difference of two
    neighbouring mirror averages (the far field of a sampled profile is
    flat noise); without it (an exact point response), any rise above
    ``1e-12`` of the depth's largest value counts, or above ``tol`` (in
    units of G) when given: a rise a figure with error bars of that size
    would not show.

    Parameters
    ----------
    G, x : ndarray, shape (L, M)
    G_err : ndarray, shape (L, M), optional

    Returns
    -------
    float
        The depth ``z`` (1-based); NaN if the deepest depth is not single-peaked.
    """
    from mpiforce.analysis.profile import mirror, mirror_error
    L = G.shape[0]
    single = np.zeros(L, bool)
    for i in range(L):
        keys, gm = mirror(G, x, i)
        if G_err is None:
            margin = max(tol, 1e-12 * np.max(np.abs(gm))) * np.ones(len(gm) - 1)
        else:
            e = mirror_error(G_err, x, i)
            margin = k * np.hypot(e[1:], e[:-1])
        single[i] = bool(np.all(np.diff(gm) <= margin))
    if not single[-1]:
        return float("nan")
    bad = np.flatnonzero(~single)
    return float(bad[-1] + 2) if bad.size else 1.0
