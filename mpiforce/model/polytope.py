"""The force network ensemble as a sparse H-polytope.

Every contact force of a packing is an affine function of the free
parameters ``t`` (docs/model.md, "Why it is a polytope").  This module holds the
result of that construction; the packings that build it live in
``hexagonal.py`` and ``rectangular.py``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

if TYPE_CHECKING:
    from .packing import Packing


@dataclass(frozen=True)
class ForcePolytope:
    """Uniform ensemble ``{t : A t + b >= 0}`` with observables ``W = C t + w0``.

    Built by a packing (:class:`~mpiforce.model.HexagonalPacking`,
    :class:`~mpiforce.model.RectangularPacking`) under a
    :class:`~mpiforce.model.Load`; both are kept, so the physics questions
    (is the ensemble one point, what is the exact baseline) are asked of it.

    Attributes
    ----------
    A : scipy.sparse.csc_array, shape (m, d)
        Constraint matrix, column-major so a coordinate move reads one column;
        one row per contact that exists (between walls, fewer than ``3 L M``).
    b : ndarray, shape (m,)
    C : scipy.sparse.csr_array, shape (L*M, d)
        ``W`` of every grain slot, flat over ``(i, j)`` in row-major order.
    w0 : ndarray, shape (L*M,)
        NaN in a slot that holds no grain (the last slot of an odd layer between walls).
    D : scipy.sparse.csr_array, shape (n_forces, d)
        Every contact force ``f = D t + d0``, slot by slot in row-major
        order (``h, a, b`` or ``Na, Ta, Nb, Tb`` per grain; ``h, a, b, wall``
        between walls).
    d0 : ndarray, shape (n_forces,)
        NaN for a contact that does not exist (between walls).
    t0 : ndarray, shape (d,)
        A strictly interior point.
    x : ndarray, shape (L, M)
        Horizontal position of each grain relative to the loaded one; NaN in an empty slot.
    packing : Packing
        The packing that built it (:class:`~mpiforce.model.Packing`).
    load : Load or NetworkLoad
    W_from_slack : tuple or None
        ``(E, e0)`` with ``W = E (A t + b) + e0``, ``E`` a sparse CSR of
        shape (L*M, m) with a few nonzeros per row (the forces just above a
        grain), where the packing can say it without amplifying rounding;
        else None (between walls, for one).  Recording ``W`` from the slacks costs a few operations per
        grain instead of a light cone of ``t``.
    lifted : LiftedForm or None
        The same polytope with every contact force a variable too
        (:class:`LiftedForm`: a few nonzeros a row where ``A`` holds a light
        cone), for linear programmes over it; None where the packing does not
        give one (then they are solved in ``t``).
    """

    A: sp.csc_array
    b: np.ndarray
    C: sp.csr_array
    w0: np.ndarray
    D: sp.csr_array
    d0: np.ndarray
    t0: np.ndarray
    x: np.ndarray
    packing: Packing
    load: object
    W_from_slack: tuple | None = None
    lifted: LiftedForm | None = None

    @property
    def layers(self) -> int:
        """``L``."""
        return self.packing.layers

    @property
    def width(self) -> int:
        """``M``."""
        return self.packing.width

    @property
    def force_names(self) -> tuple:
        """Names of the forces owned by one grain, in the order of ``D``."""
        return self.packing.force_names

    @property
    def is_single_point(self) -> bool:
        """True where the ensemble is one point (``mu = 0``): ``t0`` is all of it, nothing needs sampling."""
        return self.packing.is_single_point()

    def with_observables(self, C, w0) -> ForcePolytope:
        """The same ensemble recording other affine observables ``C t + w0`` in place of ``W``.

        ``W_from_slack`` describes ``W`` only, so it is dropped: the chains then
        record ``C t + w0``.
        """
        return dataclasses.replace(self, C=sp.csr_array(C), w0=np.asarray(w0, dtype=float), W_from_slack=None)

    def exact_baseline(self):
        """``<W>`` of the reference ensemble where symmetry fixes it exactly, shape (L, M); else None."""
        return self.packing.exact_baseline(self.load)

    @property
    def dim(self) -> int:
        """Number of free parameters ``d``."""
        return self.A.shape[1]

    @property
    def n_constraints(self) -> int:
        """Number of inequalities ``m``."""
        return self.A.shape[0]

    def slack(self, t: np.ndarray) -> np.ndarray:
        """``A t + b``, shape (m,)."""
        return self.A @ t + self.b

    def W(self, t: np.ndarray) -> np.ndarray:
        """Vertical load on every grain, shape (L, M)."""
        return (self.C @ t + self.w0).reshape(self.layers, self.width)

    def forces(self, t: np.ndarray) -> np.ndarray:
        """Contact forces, shape (L, M, len(force_names))."""
        return (self.D @ t + self.d0).reshape(self.layers, self.width, len(self.force_names))

    def row_scale(self, t: np.ndarray) -> np.ndarray:
        """Scale of each constraint at ``t``: ``|b| + |A| |t|``, shape (m,).

        A slack is a sum of terms of this size, so its rounding error is a
        small multiple of ``eps`` times it.  Tolerances are relative to it.
        """
        return np.abs(self.b) + abs(self.A) @ np.abs(t)

    def max_violation(self, t: np.ndarray) -> float:
        """Worst ``-(A t + b) / scale`` over all rows (negative when inside)."""
        return float(np.max(-self.slack(t) / np.maximum(self.row_scale(t), 1e-300)))


@dataclass(frozen=True)
class LiftedForm:
    """A polytope ``{t : A t + b >= 0}`` as the projection of a sparse one with the forces as variables.

    Variables ``z = (t, f)``: the ``d`` free parameters first, then every
    force of ``D``'s rows.  The polytope is ``{t : E z = e and S z + s >= 0
    for some f}``.  Each row of ``E`` is one force's balance with the forces
    of the layer just above it and its own grain's parameter, so ``E`` and
    ``S`` have a few nonzeros a row, where ``A`` holds every parameter of the
    light cone above a contact (``O(L^3 M)`` nonzeros in all for the
    rectangular packing).  A linear programme in this form costs far less
    to solve than in ``t`` (studies/results/start_cost.md).

    Attributes
    ----------
    E : scipy.sparse.csr_array, shape (n_forces, d + n_forces)
    e : ndarray, shape (n_forces,)
    S : scipy.sparse.csr_array, shape (m, d + n_forces)
        Row ``r`` is ``A``'s row ``r`` written in the forces.
    s : ndarray, shape (m,)
    """

    E: sp.csr_array
    e: np.ndarray
    S: sp.csr_array
    s: np.ndarray

    @classmethod
    def from_layers(cls, per_grain: list[list[AffineLayer]], d: int, slack_rows) -> LiftedForm:
        """From a packing's forces written in the lifted variables.

        ``per_grain[i][q]``: force ``q`` of layer ``i`` as an affine function
        of ``z`` (``AffineLayer`` objects of ``d + n_forces + 1`` columns) in the
        layer's parameters and the force variables of the layer above; the
        force variables are numbered as ``D``'s rows (:func:`assemble`).
        ``slack_rows(F, f0)`` maps forces ``F z + f0`` to the polytope's
        rows, as the packing maps ``(D, d0)`` to ``(A, b)``.
        """
        n = d + sum(q.mat.shape[0] for layer in per_grain for q in layer)
        Dz, dz0 = assemble(per_grain, n)
        n_forces = Dz.shape[0]
        F = sp.hstack([sp.csr_array((n_forces, d)), sp.eye_array(n_forces, format="csr")], format="csr")
        S, s = slack_rows(F, np.zeros(n_forces))
        return cls(E=sp.csr_array(F - Dz), e=dz0, S=sp.csr_array(S), s=np.asarray(s, dtype=float))

    @staticmethod
    def force_variables(first: int, count: int, stride: int, n: int) -> AffineLayer:
        """The force variables ``z[first], z[first + stride], ...`` (``count`` of them) as an :class:`AffineLayer`."""
        return AffineLayer(sp.csr_array((np.ones(count), (np.arange(count), first + stride * np.arange(count))),
                                        shape=(count, n + 1)))


@dataclass(frozen=True)
class PolytopeSize:
    """How big a packing's polytope will be, known before it is built.

    The dimensions are exact; the nonzeros of ``A`` are estimates from
    formulas in ``L`` and ``M`` that each packing fits to its built
    matrices (``L = 3..60``, ``M = 7..301``), at or above the true counts
    (closest with periodic sides and layer sums, loosest between walls: the
    ratios are in studies/results/model_size.md); those of ``C`` and ``D``
    are upper bounds.

    Attributes
    ----------
    dim, n_constraints, n_grains, n_forces : int
        ``d``, ``m``, ``L M`` and the rows of ``D``.
    nnz_A, nnz_C, nnz_D : int
        Estimated nonzeros of ``A``, ``C`` and ``D``.
    """

    dim: int
    n_constraints: int
    n_grains: int
    n_forces: int
    nnz_A: int
    nnz_C: int
    nnz_D: int


class AffineLayer:
    """Affine functions of ``t`` for the ``M`` grains of one layer.

    A sparse matrix of shape (M, d + 1): column ``d`` holds the constant.
    Only sums, scalings and periodic shifts are needed to propagate the
    balance equations down the packing, and each keeps the matrix sparse.
    """

    __slots__ = ("mat",)

    def __init__(self, mat):
        self.mat = sp.csr_array(mat)

    @classmethod
    def constant(cls, values, d: int) -> AffineLayer:
        values = np.asarray(values, dtype=float)
        m = len(values)
        return cls(sp.csr_array((values, (np.arange(m), np.full(m, d))), shape=(m, d + 1)))

    def __add__(self, other):
        return AffineLayer(self.mat + other.mat)

    def __sub__(self, other):
        return AffineLayer(self.mat - other.mat)

    def __mul__(self, scalar: float):
        return AffineLayer(self.mat * float(scalar))

    __rmul__ = __mul__

    def __neg__(self):
        return AffineLayer(-self.mat)

    def shift(self, k: int) -> AffineLayer:
        """Row ``j`` of the result is row ``(j + k) mod M`` of this one."""
        m = self.mat.shape[0]
        return AffineLayer(self.mat[(np.arange(m) + k) % m])

    def take(self, rows) -> AffineLayer:
        """Row ``j`` of the result is row ``rows[j]`` of this one, or zero where ``rows[j] < 0`` (no wrap)."""
        rows = np.asarray(rows)
        keep = np.flatnonzero(rows >= 0)
        pick = sp.csr_array((np.ones(keep.size), (keep, rows[keep])), shape=(rows.size, self.mat.shape[0]))
        return AffineLayer(pick @ self.mat)


def deepest_interior_point(A, b):
    """The point of ``{t : A t + b >= 0}`` whose smallest slack is largest, and that slack.

    One linear programme (HiGHS interior point, through :func:`scipy.optimize.linprog`):
    maximise ``s`` subject to ``A t + b >= s``.  A positive slack means a
    strictly interior point; zero or less, an empty or flat polytope.

    Parameters
    ----------
    A : sparse matrix, shape (m, d)
    b : ndarray, shape (m,)

    Returns
    -------
    t : ndarray, shape (d,)
    margin : float
        ``min(A t + b)``, recomputed (NaN if the programme failed).
    """
    from scipy.optimize import linprog
    m, d = A.shape
    cost = np.zeros(d + 1)
    cost[-1] = -1.0
    lhs = sp.hstack([-sp.csr_array(A), sp.csr_array(np.ones((m, 1)))], format="csr")
    bound = float(np.abs(b).max()) if m else 1.0
    res = linprog(cost, A_ub=lhs, b_ub=b, bounds=[(None, None)] * d + [(None, bound)], method="highs-ipm")
    if res.status != 0:
        return np.zeros(d), float("nan")
    t = res.x[:d]
    return t, float(np.min(A @ t + b))


def assemble(per_grain: list[list[AffineLayer]], d: int):
    """Stack per-layer affine blocks into one ``(D, d0)`` pair.

    ``per_grain[i][q]`` is quantity ``q`` of layer ``i``.  Rows come out grain
    by grain: layer-major, then ``j``, then quantity.
    """
    n_q = len(per_grain[0])
    blocks = []
    for layer in per_grain:
        m = layer[0].mat.shape[0]
        stacked = sp.vstack([q.mat for q in layer], format="csr")  # q-major
        order = (np.arange(n_q)[None, :] * m + np.arange(m)[:, None]).ravel()
        blocks.append(stacked[order])
    return split_affine(sp.vstack(blocks, format="csr"), d)


def split_affine(mat, d: int, rel: float = 1e-15):
    """Split a sparse affine block (rows, d + 1) into ``(linear, constant)``.

    Coefficients below ``rel`` times their row's largest coefficient are rounding
    residue of cancellations (the second rectangular layer's ``W`` is exactly
    constant, for example) and are dropped, so constant observables are
    structurally constant.
    """
    mat = sp.csr_array(mat)
    rows = np.repeat(np.arange(mat.shape[0]), np.diff(mat.indptr))
    linear = mat.indices < d
    row_max = np.zeros(mat.shape[0])
    np.maximum.at(row_max, rows[linear], np.abs(mat.data[linear]))
    mat.data[linear & (np.abs(mat.data) <= rel * row_max[rows])] = 0.0
    mat.eliminate_zeros()
    return sp.csr_array(mat[:, :d]), mat[:, [d]].toarray().ravel()


def slack_map(E, e0, C, w0):
    """``(E, e0)`` of ``W = E s + e0``, with every structurally constant ``W`` (an empty row of ``C``) kept exact.

    A grain whose load does not depend on ``t`` (layer 0; the second
    rectangular layer) must not pick up the slacks' rounding: its row of
    ``E`` is emptied and its constant is ``w0``'s.
    """
    constant = np.diff(C.indptr) == 0
    E = sp.csr_array(E)
    keep = np.repeat(~constant, np.diff(E.indptr))
    E = sp.csr_array((E.data[keep], E.indices[keep],
                      np.concatenate([[0], np.cumsum(np.where(constant, 0, np.diff(E.indptr)))])), shape=E.shape)
    return E, np.where(constant, w0, e0)
