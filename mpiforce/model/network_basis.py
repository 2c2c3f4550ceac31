"""The null space of a network's balance equations: ``f = Z t + f_p(e)`` (docs/networks.md, "Parametrisation").

The equilibrium equations ``E f + e = 0`` (``E`` sparse, 2 or 3 rows per
grain, one column per force) are split into ``rho`` basic and
``d = n_forces - rho`` non-basic forces: the non-basic ones are the free
parameters ``t`` (as in the lattices, ``t`` is a set of contact forces), and
the basic ones follow, ``f_B = -B^-1 (e + N t)`` for the basic block ``B``.
So ``f = Z t + f_p`` with ``Z`` holding an identity row for every non-basic
force; a linear map with constant Jacobian, the uniform measure on ``t`` is
the uniform measure on the polytope of forces.  Which forces are basic sets
how sparse ``Z`` is:

- :func:`ordered_null_space` (the default, with the forces by height): the
  earliest independent forces of a given order, by a dense Gauss-Jordan
  elimination with threshold pivoting, then a sparse LU of ``B``;
- :func:`null_space`: a rank-revealing QR with column pivoting of dense
  ``E`` (LAPACK ``geqp3``), ``E P = Q R``, ``f_B = -R11^-1 (Q1^T e + R12 t)``.

Both cost ``8 r n_f`` bytes and ``O(r n_f rho)`` time for ``r`` equations
and ``n_f`` forces, once per network (measured:
studies/results/network_null_space.md); the packing refuses a network whose
elimination would not fit in the memory available.  Coefficients of ``Z``
below ``1e-12`` of their column's largest are rounding and are dropped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

# Coefficients of the null-space basis below this fraction of their column's largest are rounding residue.
DROP = 1e-12
# Ordered elimination: a column is basic in the first pass where its pivot is at least this share of its largest
# entry (threshold pivoting: a nearly dependent force is left free rather than amplified).
THRESHOLD = 1e-3


@dataclass(frozen=True)
class Basis:
    """The equilibrium equations solved once: ``f = Z t + solve(e)`` for external forces ``e``.

    Attributes
    ----------
    Z : scipy.sparse.csr_array, shape (n_f, d)
        A basis of the null space of ``E``, with an identity row for every non-basic force.
    solve : callable
        ``e`` (n_eq,) -> a particular solution (n_f,) of ``E f + e = 0`` with every non-basic force zero
        (the least-squares one where ``e`` cannot be balanced: :attr:`residual` says so).
    residual : callable
        ``(f, e)`` -> ``E f + e``, the balance residual per equation, shape (n_eq,).
    n_eq : int
        Rows of ``E``.
    """

    Z: sp.csr_array
    solve: Callable[[np.ndarray], np.ndarray]
    residual: Callable[[np.ndarray, np.ndarray], np.ndarray]
    n_eq: int


def null_space(E: sp.csr_array) -> Basis:
    """The basic/non-basic split of ``E`` by a dense QR with column pivoting (the module docstring).

    Parameters
    ----------
    E : scipy.sparse.csr_array, shape (n_eq, n_f)
        The equilibrium matrix.

    Returns
    -------
    Basis
    """
    import scipy.linalg as la
    n_eq, n_f = E.shape
    if n_f == 0:
        return Basis(sp.csr_array((0, 0)), lambda e: np.zeros(0), lambda f, e: e, n_eq)
    Q, R, P = la.qr(E.toarray(), mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    tol = max(E.shape) * np.finfo(float).eps * (diag[0] if diag.size else 0.0)
    rho = int(np.count_nonzero(diag > tol))
    basic, free = P[:rho], P[rho:]
    X = -la.solve_triangular(R[:rho, :rho], R[:rho, rho:]) if rho else np.zeros((0, n_f))
    d = n_f - rho
    Zd = np.zeros((n_f, d))
    Zd[basic] = X
    Zd[free, np.arange(d)] = 1.0
    col_max = np.abs(Zd).max(axis=0) if d else np.zeros(0)
    Zd[np.abs(Zd) < DROP * col_max] = 0.0
    Z = sp.csr_array(Zd)
    Q1, R11 = Q[:, :rho], R[:rho, :rho]

    def solve(e):
        f = np.zeros(n_f)
        if rho:
            f[basic] = la.solve_triangular(R11, -(Q1.T @ e))
        return f

    return Basis(Z, solve, lambda f, e: E @ f + e, n_eq)


def ordered_null_space(E: sp.csr_array, order: np.ndarray) -> Basis:
    """The basic/non-basic split of ``E`` that takes the earliest independent forces of ``order`` as basic.

    A Gauss-Jordan elimination of dense ``E`` visits its columns in ``order``
    (partial pivoting over the rows still free) and
    makes a column basic where its pivot is at least :data:`THRESHOLD` of the
    column's largest entry; a second pass over the columns it passed by takes
    any rank left (a pivot above ``n_eq eps``).  The basic block ``B`` (the
    pivot rows of the basic columns, square and nonsingular) is then factorised
    by a sparse LU (SuperLU, COLAMD ordering), which gives ``Z_B = -B^-1 N``
    and every particular solution.

    Parameters
    ----------
    E : scipy.sparse.csr_array, shape (n_eq, n_f)
        The equilibrium matrix.
    order : ndarray of int, shape (n_f,)
        A permutation of the forces, the preferred basic ones first.

    Returns
    -------
    Basis
    """
    from scipy.sparse.linalg import splu
    n_eq, n_f = E.shape
    if n_f == 0:
        return Basis(sp.csr_array((0, 0)), lambda e: np.zeros(0), lambda f, e: e, n_eq)
    M = E.toarray()[:, order]
    col_max = np.abs(M).max(axis=0)
    tol = max(E.shape) * np.finfo(float).eps * max(float(col_max.max()), 1e-300)
    used = np.zeros(n_eq, bool)
    basic_at = np.full(n_f, -1)   # the pivot row of each basic column (in order's numbering)
    for threshold in (THRESHOLD, 0.0):
        for j in np.flatnonzero(basic_at < 0):
            col = np.where(used, 0.0, np.abs(M[:, j]))
            p = int(np.argmax(col))
            if not col[p] > max(tol, threshold * col_max[j]):
                continue
            M[p] /= M[p, j]
            used[p] = True
            rows = np.flatnonzero((M[:, j] != 0) & ~used)  # Gaussian elimination of the rows still free
            M[rows] -= np.outer(M[rows, j], M[p])
            basic_at[j] = p
    basic = order[basic_at >= 0]
    prow = basic_at[basic_at >= 0]
    free = order[basic_at < 0]
    rho, d = len(basic), n_f - len(basic)
    Ecsc = sp.csc_array(E)
    Z = sp.coo_array((np.ones(d), (free, np.arange(d))), shape=(n_f, d))
    lu = None
    if rho:
        B = sp.csc_array(Ecsc[:, basic][prow])
        lu = splu(B, permc_spec="COLAMD")
        X = -lu.solve(np.asarray(sp.csc_array(Ecsc[:, free])[prow].toarray()))
        X[np.abs(X) < DROP * np.maximum(np.abs(X).max(axis=0, initial=0.0), 1.0)] = 0.0
        r, c = np.nonzero(X)
        Z = sp.coo_array((np.concatenate([Z.data, X[r, c]]), (np.concatenate([Z.row, basic[r]]),
                                                               np.concatenate([Z.col, c]))), shape=(n_f, d))
    Z = sp.csr_array(Z)

    def solve(e):
        f = np.zeros(n_f)
        if lu is not None:
            f[basic] = lu.solve(-e[prow])
        return f

    return Basis(Z, solve, lambda f, e: E @ f + e, n_eq)
