"""Hexagonal packing of frictionless grains (MODEL.md, "Hexagonal packing" and "Boundaries").

Three boundaries (``sides``, ``lateral_sum``):

- periodic sides, one lateral sum per layer (the default): free parameters
  ``h[i, 0..M-2]`` of every layer, ``h[i, M-1]`` from the layer's sum;
  ``d = L (M - 1)``, ``3 L M`` rows;
- periodic sides, one global lateral sum: every ``h`` but the last,
  ``d = L M - 1``, ``3 L M`` rows;
- walls: the box of ``docs/boundaries.md``.  Even layers (``i = 0, 2, ...``)
  hold ``M`` grains at ``x = -(M-1)/2 .. (M-1)/2`` and touch both walls at
  ``x = +-M/2``; odd layers hold ``M - 1`` grains at ``x = -(M-2)/2 ..
  (M-2)/2`` and touch neither.  Free parameters: the contacts between
  neighbours in a layer, ``h[i, 0..M-2]`` (even) and ``h[i, 0..M-3]`` (odd),
  but for the two next to the walls in the deepest even layer, which follow
  from the walls' fixed totals; ``d = ceil(L/2) (M-1) + floor(L/2) (M-2) - 2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from .lattice import (check_choice, check_magnitude, check_positive, grain_positions, lattice_width,
                      translation_invariant_baseline)
from .load import Load
from .polytope import AffineLayer, ForcePolytope, PolytopeSize, assemble, deepest_interior_point, slack_map, split_affine

SQRT3 = math.sqrt(3.0)
SIDES = ("periodic", "walls")
LATERAL_SUMS = ("layer", "global")


@dataclass(frozen=True)
class HexagonalPacking:
    """A hexagonal packing of frictionless grains, validated.

    Attributes
    ----------
    layers : int
        ``L >= 1``.
    width : int
        ``M``, odd and ``>= 3``; ``None`` gives ``2 L + 1``.  Between walls,
        the number of grains of the even layers (the odd ones hold ``M - 1``).
    lateral : float
        ``k > 0`` (``k = 1`` is isotropic stress; at ``k = 0`` the periodic
        ensemble would be a single point).  Periodic sides fix
        ``sum_j h[i, j] = M k (p + (i + 1/2) w) / sqrt(3)`` in every layer
        (``lateral_sum = "layer"``) or summed over the layers (``"global"``);
        walls fix each wall's total force to ``sum_i k (p + (i + 1/2) w) / sqrt(3)``.
    sides : str
        ``"periodic"`` or ``"walls"``.
    lateral_sum : str or None
        ``"layer"`` or ``"global"``, periodic sides only; ``None`` gives
        ``"layer"`` with periodic sides and stays ``None`` between walls.
    """

    layers: int
    width: int | None = None
    lateral: float = 1.0
    sides: str = "periodic"
    lateral_sum: str | None = None

    kind: ClassVar[str] = "hexagonal"

    def __post_init__(self):
        object.__setattr__(self, "width", lattice_width(self.layers, self.width))
        object.__setattr__(self, "lateral", check_magnitude("lateral", check_positive(
            "lateral", self.lateral, "at k = 0 the ensemble is a single point")))
        check_choice("sides", self.sides, SIDES)
        if self.sides == "walls":
            if self.lateral_sum is not None:
                raise ParameterError("lateral_sum", "{lateral_sum} applies to periodic sides only: between walls "
                                     "the walls' totals confine the packing, and no layer sum is fixed")
            if self.layers == 1 and self.width == 3:
                raise ParameterError("width", "one layer of {width} = 3 grains between walls leaves no free force")
        else:
            object.__setattr__(self, "lateral_sum", check_choice("lateral_sum", self.lateral_sum or "layer",
                                                                 LATERAL_SUMS))

    @property
    def layer_spacing(self) -> float:
        """Vertical distance between layers, in grain spacings: ``sqrt(3) / 2`` (touching disks)."""
        return SQRT3 / 2

    @property
    def walls(self) -> bool:
        """True for the walled box."""
        return self.sides == "walls"

    @property
    def force_names(self) -> tuple:
        """Forces owned by one grain: ``h, a, b``, and between walls ``wall`` (the wall's push on an edge grain)."""
        return ("h", "a", "b", "wall") if self.walls else ("h", "a", "b")

    @property
    def dim(self) -> int:
        """Number of free parameters ``d``."""
        L, M = self.layers, self.width
        if self.walls:
            return (L + 1) // 2 * (M - 1) + L // 2 * (M - 2) - 2
        return L * (M - 1) if self.lateral_sum == "layer" else L * M - 1

    def grains(self) -> np.ndarray:
        """Which slots of the ``(L, M)`` grid hold a grain, shape (L, M): all but ``j = M-1`` of odd walled layers."""
        present = np.ones((self.layers, self.width), bool)
        if self.walls:
            present[1::2, -1] = False
        return present

    def positions(self) -> np.ndarray:
        """``x`` of every grain relative to the loaded one, shape (L, M); NaN where no grain is."""
        if not self.walls:
            return grain_positions(self.layers, self.width)
        i = np.arange(self.layers)[:, None]
        x = np.arange(self.width)[None, :] - (self.width - 1) / 2 + (i % 2) / 2
        return np.where(self.grains(), x, np.nan)

    def is_single_point(self) -> bool:
        """Never: ``k > 0`` leaves every ``h`` room to move."""
        return False

    def exact_baseline(self, load: Load) -> np.ndarray | None:
        """``<W[i, j]>_p = p + i w`` with periodic sides (translation invariance), shape (L, M); None between walls."""
        if self.walls:
            return None
        return translation_invariant_baseline(load, self.layers, self.width)

    def size(self) -> PolytopeSize:
        """The polytope's size, before it is built.

        Periodic, one lateral sum per layer: ``d = L (M - 1)``, ``m = 3 L M``; one global
        sum: ``d = L M - 1``.  Between walls (``docs/boundaries.md``): ``d = ceil(L/2) (M - 1)
        + floor(L/2) (M - 2) - 2``, and ``m = 3 L M - 5 floor(L/2) - (L mod 2)``: an even layer
        has no seam contact and its edge grains' outer contacts below are replaced by the
        two wall contacts (one fewer), an odd layer has no seam contact and no empty slot's
        three (four fewer); ``L mod 2`` is the extra even layer of an odd ``L``.  ``D`` has a row
        per force of every slot (``3 L M``, or ``4 L M`` with ``wall``).  A change of ``h`` runs
        down a few lattice lines, so ``A`` has about ``4 L^2 M + 6 L M`` nonzeros (measured
        with layer sums: ``(4.0 .. 5.2) L^2 M``); with a global sum or walls that is an upper
        bound (measured 1.5-1.8x and 2.1-2.8x the true count), and ``C``, ``D`` no more.
        """
        L, M = self.layers, self.width
        nnz = 4 * L * L * M + 6 * L * M
        if self.walls:
            dim = (L + 1) // 2 * (M - 1) + L // 2 * (M - 2) - 2
            m = 3 * L * M - 5 * (L // 2) - L % 2
        else:
            dim = L * M - 1 if self.lateral_sum == "global" else L * (M - 1)
            m = 3 * L * M
        return PolytopeSize(dim=dim, n_constraints=m, n_grains=L * M, n_forces=len(self.force_names) * L * M,
                            nnz_A=nnz, nnz_C=nnz, nnz_D=nnz)

    def polytope(self, load: Load) -> ForcePolytope:
        """The ensemble under ``load``.

        Returns
        -------
        ForcePolytope
            Periodic: ``A`` has shape ``(3 L M, d)``, forces per grain
            ``(h, a, b)``.  Walls: one row of ``A`` per contact, forces per
            grain ``(h, a, b, wall)``, NaN in ``d0`` where a grain lacks that
            contact or the slot holds no grain.

        Raises
        ------
        ParameterError
            Between walls, when ``k`` is too small for the walls to hold the
            edge grains (no strictly interior point exists).

        Notes
        -----
        The forces are propagated layer by layer as sparse affine maps of
        ``t``, so no dense ``m x d`` matrix is ever formed.
        """
        if self.walls:
            return self._walled(load)
        return self._periodic(load)

    def _periodic(self, load: Load) -> ForcePolytope:
        L, M, k = self.layers, self.width, self.lateral
        p, w = load.pressure, load.gravity
        one_sum = self.lateral_sum == "global"
        nfree = M if one_sum else M - 1
        d = self.dim
        total = sum(M * k * (p + (i + 0.5) * w) / SQRT3 for i in range(L))
        per_grain, w_rows = [], []
        a_up = b_up = None
        for i in range(L):
            if one_sum and i < L - 1:
                # Every h of the layer is a parameter.
                h = AffineLayer(sp.csr_array((np.ones(M), (np.arange(M), i * M + np.arange(M))), shape=(M, d + 1)))
            elif one_sum:
                # The very last h closes the global sum: total minus every other parameter.
                rows = np.concatenate([np.arange(M - 1), np.full(d, M - 1), [M - 1]])
                cols = np.concatenate([i * M + np.arange(M - 1), np.arange(d), [d]])
                vals = np.concatenate([np.ones(M - 1), -np.ones(d), [total]])
                h = AffineLayer(sp.csr_array((vals, (rows, cols)), shape=(M, d + 1)))
            else:
                lateral_sum = M * k * (p + (i + 0.5) * w) / SQRT3
                # h[i, j] for j < M-1 is parameter i*(M-1)+j; h[i, M-1] = sum - others.
                rows = np.concatenate([np.arange(nfree), np.full(nfree, M - 1), [M - 1]])
                cols = np.concatenate([i * nfree + np.arange(nfree), i * nfree + np.arange(nfree), [d]])
                vals = np.concatenate([np.ones(nfree), -np.ones(nfree), [lateral_sum]])
                h = AffineLayer(sp.csr_array((vals, (rows, cols)), shape=(M, d + 1)))
            if i == 0:
                W = AffineLayer.constant(load.top(M), d)
                aUR = bUL = AffineLayer.constant(np.zeros(M), d)
            else:
                aUR = a_up.shift(1)
                bUL = b_up
                W = (SQRT3 / 2) * (bUL + aUR)
            w_rows.append(W.mat)
            passed = W + AffineLayer.constant(np.full(M, w), d) if w else W
            dh = h - h.shift(-1)
            skew = 0.5 * (aUR - bUL) + dh
            a = passed * (1 / SQRT3) + skew
            b = passed * (1 / SQRT3) - skew
            per_grain.append([h, a, b])
            a_up, b_up = a, b

        D, d0 = assemble(per_grain, d)
        C, w0 = split_affine(sp.vstack(w_rows, format="csr"), d)
        t0 = np.concatenate([np.full(nfree, k * (p + (i + 0.5) * w) / SQRT3) for i in range(L)])[:d]
        return ForcePolytope(A=sp.csc_array(D), b=d0.copy(), C=C, w0=w0, D=D, d0=d0, t0=t0,
                             x=self.positions(), packing=self, load=load,
                             W_from_slack=slack_map(*self._W_from_forces(load), C, w0))

    def _W_from_forces(self, load: Load):
        """``W[i, j] = (sqrt(3)/2) (b[i-1, j] + a[i-1, j+1])``; the slacks are the forces ``(h, a, b)``."""
        L, M = self.layers, self.width
        i, j = np.meshgrid(np.arange(1, L), np.arange(M), indexing="ij")
        row = (i * M + j).ravel()
        b_ul = (((i - 1) * M + j) * 3 + 2).ravel()
        a_ur = (((i - 1) * M + (j + 1) % M) * 3 + 1).ravel()
        E = sp.csr_array((np.full(2 * row.size, SQRT3 / 2), (np.concatenate([row, row]), np.concatenate([b_ul, a_ur]))),
                         shape=(L * M, 3 * L * M))
        e0 = np.zeros(L * M)
        e0[:M] = load.top(M)
        return E, e0

    def _walled(self, load: Load) -> ForcePolytope:
        L, M, k = self.layers, self.width, self.lateral
        p, w = load.pressure, load.gravity
        d = self.dim
        wall_total = AffineLayer.constant(np.full(M, sum(k * (p + (i + 0.5) * w) / SQRT3 for i in range(L))), d)
        deepest_even = (L - 1) // 2 * 2
        zero = AffineLayer.constant(np.zeros(M), d)
        rows = np.arange(M)

        def at(layer, src, dst):
            """Row ``src`` of ``layer`` in row ``dst``, zero elsewhere."""
            return layer.take(np.where(rows == dst, src, -1))

        per_grain, w_rows = [], []
        walls_above = [zero, zero]  # each wall's total over the even layers so far (rows 0 and M-1)
        a_up = b_up = None
        n = 0  # parameters numbered so far
        for i in range(L):
            even = i % 2 == 0
            inner = M - 1 if even else M - 2  # contacts between neighbours: h[i, 0..inner-1]
            free = [j for j in range(inner) if not (i == deepest_even and j in (0, inner - 1))]
            h = AffineLayer(sp.csr_array((np.ones(len(free)), (free, n + np.arange(len(free)))), shape=(M, d + 1)))
            n += len(free)
            if i == 0:
                W = AffineLayer.constant(load.top(M), d)
                aUR = bUL = zero
            elif even:  # upper-left (i-1, j-1), upper-right (i-1, j): none past the odd layer's ends
                bUL = b_up.take(np.arange(-1, M - 1))
                aUR = a_up.take(np.concatenate([np.arange(M - 1), [-1]]))
                W = (SQRT3 / 2) * (bUL + aUR)
            else:  # upper-left (i-1, j), upper-right (i-1, j+1)
                bUL = b_up.take(np.concatenate([np.arange(M - 1), [-1]]))
                aUR = a_up.take(np.concatenate([np.arange(1, M), [-1]]))
                W = (SQRT3 / 2) * (bUL + aUR)
            w_rows.append(W.mat)
            passed = W + AffineLayer.constant(np.full(M, w), d) if w else W
            wall = zero
            if even:
                # An edge grain rests on one lower contact, which carries its whole load 2 (W + w) / sqrt(3);
                # the wall closes its x-balance: left wall = h[i, 0] + (aUR + that) / 2 on grain 0, right
                # wall = h[i, M-2] + (that + bUL) / 2 on grain M-1.
                edge = passed * (2 / SQRT3)
                lean = [at(0.5 * (aUR + edge), 0, 0), at(0.5 * (edge + bUL), M - 1, M - 1)]
                if i == deepest_even:  # each wall's total fixes the h next to it
                    h = h + at(wall_total - walls_above[0] - lean[0], 0, 0)
                    h = h + at(wall_total - walls_above[1] - lean[1], M - 1, M - 2)
                pushes = [at(h, 0, 0) + lean[0], at(h, M - 2, M - 1) + lean[1]]
                walls_above = [walls_above[0] + pushes[0], walls_above[1] + pushes[1]]
                wall = pushes[0] + pushes[1]
            # Forces pushing each grain from its left (+x) and from its right (-x) side.
            left = h.take(np.arange(-1, M - 1)) + (pushes[0] if even else zero)
            right = h.take(np.concatenate([np.arange(M - 1), [-1]])) + (pushes[1] if even else zero)
            skew = 0.5 * (aUR - bUL) + (right - left)
            a = passed * (1 / SQRT3) + skew
            b = passed * (1 / SQRT3) - skew
            if even:  # an edge grain's missing lower contact is zero exactly, not by cancellation
                a = a.take(np.where(rows == 0, -1, rows))
                b = b.take(np.where(rows == M - 1, -1, rows))
            per_grain.append([h, a, b, wall])
            a_up, b_up = a, b
        assert n == d
        D, d0 = assemble(per_grain, d)
        exists = self.contacts().ravel()
        D = sp.csr_array(D.multiply(exists[:, None]))
        D.eliminate_zeros()
        d0 = np.where(exists, d0, np.nan)
        C, w0 = split_affine(sp.vstack(w_rows, format="csr"), d)
        w0 = np.where(self.grains().ravel(), w0, np.nan)
        A, b = sp.csc_array(D[exists]), d0[exists]
        t0, margin = deepest_interior_point(A, b)
        if not np.isfinite(margin):
            raise ParameterError("lateral", f"{{lateral}} = {k!r}: no interior force network could be computed for "
                                 "these walls (the linear programme failed: the walls' totals, k times the periodic "
                                 "mean, and the load differ by too many orders of magnitude for double precision); "
                                 "choose k nearer the load's scale, or periodic sides")
        if not margin > 1e-9 * (p + abs(load.overload) + w * L):
            raise ParameterError("lateral", f"{{lateral}} = {k!r} is too small for the walls to hold the edge grains "
                                 "of this box under this load: no force network lies strictly inside (each wall's "
                                 "total is k times the periodic mean summed over the layers; boxes of width 2L+1 "
                                 "need k > 1/2, narrow ones also a smaller overload; docs/boundaries.md)")
        return ForcePolytope(A=A, b=b, C=C, w0=w0, D=D, d0=d0, t0=t0, x=self.positions(), packing=self, load=load)

    def contacts(self) -> np.ndarray:
        """Which of each grain's forces exist, shape (L, M, len(force_names)).

        Periodic: all.  Walls (``docs/boundaries.md``): ``h`` but at a layer's
        right end; ``a`` but on the left end of an even layer; ``b`` but on
        its right end; ``wall`` on both ends of an even layer only; nothing in
        the empty slot of an odd layer.
        """
        L, M = self.layers, self.width
        out = np.ones((L, M, len(self.force_names)), bool)
        if not self.walls:
            return out
        out &= self.grains()[..., None]
        out[0::2, -1, 0] = False
        out[1::2, -2, 0] = False
        out[0::2, 0, 1] = False
        out[0::2, -1, 2] = False
        out[..., 3] = False
        out[0::2, 0, 3] = out[0::2, -1, 3] = True
        return out


def hexagonal_packing(layers: int, width: int | None = None, *, lateral: float = 1.0, pressure: float = 1.0,
                      overload: float = 10.0, gravity: float = 0.0, sides: str = "periodic",
                      lateral_sum: str | None = None) -> ForcePolytope:
    """Force network ensemble of a hexagonal frictionless packing.

    Shorthand for ``HexagonalPacking(layers, width, lateral, sides, lateral_sum).polytope(Load(overload,
    pressure, gravity))``; ``overload = 0`` gives the reference ensemble.
    """
    return HexagonalPacking(layers, width, lateral, sides, lateral_sum).polytope(Load(overload, pressure, gravity))
