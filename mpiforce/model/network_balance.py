"""A network's balance equations, its constraints and its observables as sparse maps (docs/networks.md).

Forces are ordered as in :class:`~mpiforce.model.NetworkPacking`: the normal
force ``N`` of every contact, then of every support, then (``mu > 0``) the
tangential ``T`` in the same order.  The force on grain ``j`` of contact
``(i, j)`` is ``N n + T t`` with ``n`` the unit normal from ``i`` to ``j`` and
``t = (-n_y, n_x)``; grain ``i`` gets the opposite; a support pushes its grain
with ``N nu + T t(nu)``.  Every tangential force turns both grains it touches
the same way, by ``-r T`` (Snoeijer, Vlugt, van Hecke and van Saarloos, PRL 92,
054302 (2004); Tighe, van Eerd and Vlugt, PRL 100, 238001 (2008)).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .network import Network
from .polytope import slack_map

# A contact or support whose normal's vertical component is below this is horizontal: above no grain's centre.
HORIZONTAL = 1e-9
# Below this mu, N = (s0 + s1) / (2 mu) amplifies the slacks' rounding too much to read forces from them.
SLACK_MIN_MU = 0.01


def per_grain(mu: float) -> int:
    """Balance equations per grain: 2 (force), or 3 with friction (and torque)."""
    return 3 if mu > 0 else 2


def n_forces(net: Network, mu: float) -> int:
    """``(c + s)`` normal forces, and as many tangential ones with friction."""
    return (len(net.contacts) + len(net.supports)) * (2 if mu > 0 else 1)


def active_equations(net: Network, mu: float) -> int:
    """Balance equations of the grains that touch something (a grain without contacts adds none to the rank)."""
    touched = np.zeros(net.n_grains, bool)
    touched[net.contacts.ravel()] = True
    touched[net.supports] = True
    return int(touched.sum()) * per_grain(mu)


def equilibrium_matrix(net: Network, mu: float) -> sp.csr_array:
    """``E``, shape (k n, n_f): ``E f`` is the net contact force (and torque / radius) on every grain.

    Rows ``k g + (0, 1[, 2])`` of grain ``g`` are its ``x``, ``y`` (and
    torque divided by its radius) balance, ``k`` = 2 or 3 (:func:`per_grain`).
    """
    k = per_grain(mu)
    c, s = len(net.contacts), len(net.supports)
    K = c + s
    nrm = net.normals()
    tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    i, j = net.contacts.T
    rows, cols, vals = [], [], []

    def put(grain, col, vec, axis_rows=(0, 1)):
        for a in axis_rows:
            rows.append(k * grain + a)
            cols.append(col)
            vals.append(vec[:, a])

    cN = np.arange(c)
    put(i, cN, -nrm[:c])
    put(j, cN, nrm[:c])
    put(net.supports, c + np.arange(s), nrm[c:])
    if mu > 0:
        cT = K + np.arange(c)
        put(i, cT, -tan[:c])
        put(j, cT, tan[:c])
        put(net.supports, K + c + np.arange(s), tan[c:])
        # torque / radius: every tangential force turns both grains the same way, -T r
        for grain, col in ((i, cT), (j, cT), (net.supports, K + c + np.arange(s))):
            rows.append(k * grain + 2)
            cols.append(col)
            vals.append(-np.ones(len(col)))
    E = sp.coo_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                     shape=(k * net.n_grains, n_forces(net, mu)))
    return sp.csr_array(E)


def height_order(net: Network, mu: float) -> np.ndarray:
    """The forces by the height of their contact point, lowest first (stable: ``N`` before ``T``), shape (n_f,).

    A contact's point is taken midway between its centres, a support's one radius from its grain's centre
    against its normal.  The ordered null space (:func:`~mpiforce.model.network_basis.ordered_null_space`)
    makes the lowest independent forces basic: a grain is held by the contacts below it, as the lattices'
    layer-by-layer elimination does.
    """
    i, j = net.contacts.T
    g = net.supports
    y = np.concatenate([(net.position[i, 1] + net.position[j, 1]) / 2,
                        net.position[g, 1] - net.radius[g] * net.support_normal[:, 1]])
    return np.argsort(np.tile(y, 2 if mu > 0 else 1), kind="stable")


def external_vector(net: Network, mu: float, load) -> np.ndarray:
    """``e`` of ``E f + e = 0``, shape (k n,): the file's external forces, plus ``(0, -F)`` on the loaded grain."""
    k = per_grain(mu)
    ext = net.external.copy()
    if load is not None and load.overload:
        ext[load.grain, 1] -= load.overload
    e = np.zeros(k * net.n_grains)
    e[0::k] = ext[:, 0]
    e[1::k] = ext[:, 1]
    return e


def constraints(Z, f0, n_contacts: int, mu: float):
    """``(A, b)`` of ``A t + b >= 0``: ``N`` per contact, or ``mu N - T``, ``mu N + T`` (interleaved) with friction.

    ``Z`` (n_f, d) and ``f0`` (n_f,) give the forces, ``f = Z t + f0``; ``A`` is (m, d) with ``m`` = 1 or 2
    rows per contact and support.
    """
    K = n_contacts
    if not mu > 0:
        return sp.csr_array(Z), f0.copy()
    ZN, ZT = Z[:K], Z[K:]
    order = (np.arange(2)[None, :] * K + np.arange(K)[:, None]).ravel()
    A = sp.vstack([mu * ZN - ZT, mu * ZN + ZT], format="csr")[order]
    b = np.concatenate([mu * f0[:K] - f0[K:], mu * f0[:K] + f0[K:]])[order]
    A.eliminate_zeros()
    return sp.csr_array(A), b


def surely_bounded(net: Network, mu: float) -> bool:
    """The virial argument, without an LP: bounded if not periodic and every support pushes along one side of
    some direction ``u``, by more than friction can turn it (``nu.u > mu |tau.u|``).

    A self-stress (no external force) then has zero total force along ``u``, which only supports give, and
    they all push the same way: every support force is zero; the trace of the virial, ``sum_c N_c l_c =
    sum_i r_i . F_i`` with no force from outside, then makes every contact force zero too.
    """
    if net.periodic_x is not None:
        return False
    nu = net.support_normal
    if len(nu) == 0:
        return True
    u = nu.sum(axis=0)
    if not np.hypot(*u) > 0:
        return False
    u = u / np.hypot(*u)
    tangent_u = np.abs(-nu[:, 1] * u[0] + nu[:, 0] * u[1])
    return bool(np.all(nu @ u > mu * tangent_u + 1e-12))


def self_stress(Z, n_contacts: int, mu: float):
    """A self-stress of repulsive forces, shape (n_f,), or None: an LP for a nonzero ``t`` with ``A t >= 0``.

    It maximises ``sum (A t)`` over ``0 <= A t <= 1`` (HiGHS dual simplex); a positive optimum is an
    unbounded direction of every ensemble of the network.
    """
    d = Z.shape[1]
    A, _ = constraints(Z, np.zeros(Z.shape[0]), n_contacts, mu)
    from scipy.optimize import linprog
    res = linprog(-np.asarray(A.sum(axis=0)).ravel(), A_ub=sp.vstack([-A, A], format="csr"),
                  b_ub=np.concatenate([np.zeros(A.shape[0]), np.ones(A.shape[0])]),
                  bounds=[(None, None)] * d, method="highs-ds")
    if res.status == 0 and -res.fun > 1e-9:
        return Z @ res.x
    return None


def W_map(net: Network, mu: float):
    """``(Wm, wext)``: ``W = Wm f + wext``, shapes (n, n_f) and (n,).

    The vertical load from contacts above each centre plus its external load.
    """
    c, K = len(net.contacts), len(net.contacts) + len(net.supports)
    nrm = net.normals()
    tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    rows, cols, vals = [], [], []
    i, j = net.contacts.T
    up = nrm[:c, 1] > HORIZONTAL    # above i: the load on i is N n_y + T t_y
    down = nrm[:c, 1] < -HORIZONTAL  # above j: the load on j is -(N n_y + T t_y)
    lid = nrm[c:, 1] < -HORIZONTAL  # a support pushing down: its load is -(N nu_y + T t_y)
    sup = np.arange(len(net.supports))
    for sel, grain, cidx, sign in ((up, i, np.arange(c), 1.0), (down, j, np.arange(c), -1.0),
                                   (lid, net.supports, c + sup, -1.0)):
        rows.append(grain[sel])
        cols.append(cidx[sel])
        vals.append(sign * nrm[cidx[sel], 1])
        if mu > 0:
            rows.append(grain[sel])
            cols.append(K + cidx[sel])
            vals.append(sign * tan[cidx[sel], 1])
    Wm = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(net.n_grains, n_forces(net, mu)))
    return Wm, -net.external[:, 1]


def from_slack(n_contacts: int, mu: float, A, Wm, wext, C, w0):
    """``(E, e0)`` with ``[W; f] = E (A t + b) + e0``: the slacks are the forces (or ``mu N -/+ T``).

    None where ``0 < mu <`` :data:`SLACK_MIN_MU` (the forces are then read from ``t``).
    """
    K, m = n_contacts, A.shape[0]
    if not mu > 0:
        F = sp.identity(m, format="csr")
    elif mu >= SLACK_MIN_MU:
        k = np.arange(K)
        rows = np.concatenate([k, k, K + k, K + k])
        cols = np.concatenate([2 * k, 2 * k + 1, 2 * k, 2 * k + 1])
        vals = np.concatenate([np.full(K, 0.5 / mu), np.full(K, 0.5 / mu), np.full(K, -0.5),
                               np.full(K, 0.5)])
        F = sp.csr_array((vals, (rows, cols)), shape=(2 * K, m))
    else:
        return None
    E = sp.vstack([Wm @ F, F], format="csr")
    e0 = np.concatenate([wext, np.zeros(F.shape[0])])
    return slack_map(E, e0, C, w0)


def deepest_point(A, b):
    """:func:`~mpiforce.model.polytope.deepest_interior_point` by HiGHS's dual simplex: ``(t, smallest slack)``.

    It is faster than HiGHS's interior point method on a network's dense constraints (measured on the
    300-grain frictional example: studies/results/network_lp.md).
    """
    from scipy.optimize import linprog
    m, d = A.shape
    cost = np.zeros(d + 1)
    cost[-1] = -1.0
    lhs = sp.hstack([-sp.csr_array(A), sp.csr_array(np.ones((m, 1)))], format="csr")
    res = linprog(cost, A_ub=lhs, b_ub=b, bounds=[(None, None)] * d + [(None, float(np.abs(b).max()))],
                  method="highs-ds")
    if res.status != 0:
        return np.zeros(d), float("nan")
    t = res.x[:d]
    return t, float(np.min(A @ t + b))


def same_pattern(big, small) -> np.ndarray:
    """``big``'s values at ``small``'s nonzeros, aligned with ``small.data``.

    ``small``'s pattern is a subset of ``big``'s.
    """
    small = sp.csr_array(small)
    rows = np.repeat(np.arange(small.shape[0]), np.diff(small.indptr))
    return np.asarray(sp.csr_array(big)[rows, small.indices]).ravel()
