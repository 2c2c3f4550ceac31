"""The null space of a network's balance equations: ``f = Z t + f_p(e)`` (docs/networks.md, "Parametrisation").

The equilibrium equations ``E f + e = 0`` (``E`` sparse, 2 or 3 rows per
grain, one column per force) are split into basic and non-basic forces by a
rank-revealing QR with column pivoting of ``E`` (LAPACK ``geqp3``, dense):
``E P = Q R``, rank ``rho``.  The ``d = n_forces - rho`` non-basic forces are
the free parameters ``t`` (as in the lattices, ``t`` is a set of contact
forces), and the basic forces follow from ``R11 f_B = -(Q1^T e + R12 t)``.
So ``f = Z t + f_p`` with ``Z`` holding an identity block for the non-basic
forces.  A linear map with constant Jacobian, the uniform measure on ``t``
is the uniform measure on the polytope of forces.  Cost: ``8 r n_f`` bytes
and ``O(r n_f rho)`` time for ``r`` equations and ``n_f`` forces, once per
network (measured: studies/results/network_null_space.md); the packing refuses
a network whose factorisation would not fit in the memory available.  ``Z``
is sparse where the network is (a force that is not in a grain's light cone
has a zero coefficient); coefficients below ``1e-12`` of their column's
largest are rounding and are dropped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

# Coefficients of the null-space basis below this fraction of their column's largest are rounding residue.
DROP = 1e-12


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
