"""Hexagonal packing of frictionless grains (docs/model.md, "Hexagonal packing" and "Boundaries").

Three boundaries (``sides``, ``lateral_sum``):

- periodic sides, one lateral sum per layer (the default): free parameters
  the cut sums ``u[i, j] = h[i, 0] + ... + h[i, j]``, ``j = 0..M-2``, of every
  layer (so ``h[i, j] = u[i, j] - u[i, j-1]`` and ``h[i, M-1] = S_i - u[i, M-2]``:
  a coordinate step moves two neighbouring contacts, one up, one down, and
  keeps the layer's sum; no contact closes the sum for the whole layer);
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

Two floors (``floor``): pegs at lattice sites (the default; the last layer's
``a``, ``b`` end on them), or a flat frictionless floor, on which every
bottom grain rests by one vertical contact ``floor``; its side contacts then
follow from the forces crossing a vertical cut, so the bottom layer has no
free parameter (docs/boundaries.md, "Flat floor").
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
FLOORS = ("pegs", "flat")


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
    floor : str
        ``"pegs"`` (supports at lattice sites, which take any force ``>= 0``)
        or ``"flat"`` (a flat frictionless floor: one vertical reaction per
        bottom grain, no horizontal force; ``L >= 2``; docs/boundaries.md).
    """

    layers: int
    width: int | None = None
    lateral: float = 1.0
    sides: str = "periodic"
    lateral_sum: str | None = None
    floor: str = "pegs"

    kind: ClassVar[str] = "hexagonal"

    def __post_init__(self):
        object.__setattr__(self, "width", lattice_width(self.layers, self.width))
        object.__setattr__(self, "lateral", check_magnitude("lateral", check_positive(
            "lateral", self.lateral, "at k = 0 the ensemble is a single point")))
        check_choice("sides", self.sides, SIDES)
        check_choice("floor", self.floor, FLOORS)
        if self.floor == "flat" and (self.layers == 1 or (self.sides == "walls" and self.layers == 2
                                                          and self.width == 3)):
            raise ParameterError("layers", "{layers} = %d on a flat {floor} leaves no free force: the bottom "
                                 "layer's side contacts follow from its balance" % self.layers)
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
    def flat(self) -> bool:
        """True on a flat frictionless floor."""
        return self.floor == "flat"

    @property
    def force_names(self) -> tuple:
        """Forces owned by one grain: ``h, a, b``; between walls ``wall`` (the wall's push on an edge grain);
        on a flat floor ``floor`` (its vertical reaction on a bottom grain)."""
        return ("h", "a", "b") + (("wall",) if self.walls else ()) + (("floor",) if self.flat else ())

    @property
    def dim(self) -> int:
        """Number of free parameters ``d``."""
        return self.size().dim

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

        On a flat floor (docs/boundaries.md, "Flat floor") the bottom layer has no free
        force: periodic, ``d = (L - 1) (M - 1)`` with layer sums and ``(L - 1) M`` with a
        global sum, ``m = (3 L - 1) M`` (the bottom layer's ``M`` side contacts and ``M``
        floor contacts); between walls, ``d`` counts the neighbour contacts of the upper
        ``L - 1`` layers, less two for an even ``L`` (the deepest even layer is then above
        the bottom, as with pegs), and ``m`` is the pegs' count less ``M - 2`` (odd ``L``)
        or ``M - 1`` (even ``L``).  The bottom layer's ``M`` side contacts each depend on
        every force crossing a vertical cut, about ``L^2`` parameters, so the same
        ``4 L^2 M + 6 L M`` stays a bound.
        """
        L, M = self.layers, self.width
        nnz = 4 * L * L * M + 6 * L * M
        if self.walls:
            upper = L - 1 if self.flat else L
            dim = (upper + 1) // 2 * (M - 1) + upper // 2 * (M - 2) - (2 if not self.flat or L % 2 == 0 else 0)
            m = 3 * L * M - 5 * (L // 2) - L % 2
            if self.flat:
                m -= M - 2 if L % 2 else M - 1
        else:
            upper = L - 1 if self.flat else L
            if self.lateral_sum == "global":
                dim = upper * M - (0 if self.flat else 1)
            else:
                dim = upper * (M - 1)
            m = 3 * L * M - (M if self.flat else 0)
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
        flat = self.flat
        nfree = M if one_sum else M - 1
        d = self.dim
        sums = [M * k * (p + (i + 0.5) * w) / SQRT3 for i in range(L)]
        total = sum(sums)
        per_grain, w_rows = [], []
        a_up = b_up = None
        zero = AffineLayer.constant(np.zeros(M), d)
        cut = zero  # flat floor: sum over the layers above of h[i, j] + a[i, j+1] / 2, the forces crossing cut j
        for i in range(L):
            bottom = flat and i == L - 1
            if i == 0:
                W = AffineLayer.constant(load.top(M), d)
                aUR = bUL = zero
            else:
                aUR = a_up.shift(1)
                bUL = b_up
                W = (SQRT3 / 2) * (bUL + aUR)
            w_rows.append(W.mat)
            passed = W + AffineLayer.constant(np.full(M, w), d) if w else W
            if bottom:
                # No force reaches the floor sideways, so each bottom grain's x-balance fixes
                # h[j] - h[j-1] = -(aUR - bUL) / 2; summed over the grains left of a cut (and by the balance
                # of everything above), h[L-1, j] = c - cut[j], with c from the lateral sum (a constant:
                # every layer passes sum_j a = (sum_j W + M w) / sqrt(3) down, whatever t is).
                a_sums = sum((float(np.sum(load.top(M))) + i2 * M * w + M * w) / SQRT3 for i2 in range(L - 1))
                c = (total + 0.5 * a_sums) / M  # the same with layer sums: their total
                h = AffineLayer.constant(np.full(M, c), d) - cut
                per_grain.append([h, zero, zero, passed])
                break
            if one_sum and (flat or i < L - 1):
                # Every h of the layer is a parameter.
                h = AffineLayer(sp.csr_array((np.ones(M), (np.arange(M), i * M + np.arange(M))), shape=(M, d + 1)))
            elif one_sum:
                # The very last h closes the global sum: total minus every other parameter.
                rows = np.concatenate([np.arange(M - 1), np.full(d, M - 1), [M - 1]])
                cols = np.concatenate([i * M + np.arange(M - 1), np.arange(d), [d]])
                vals = np.concatenate([np.ones(M - 1), -np.ones(d), [total]])
                h = AffineLayer(sp.csr_array((vals, (rows, cols)), shape=(M, d + 1)))
            else:
                lateral_sum = sums[i]
                # Parameter u = i*(M-1)+j is the cut sum h[i, 0] + ... + h[i, j]: h[i, j] = u_j - u_{j-1},
                # h[i, M-1] = sum - u_{M-2}.  A step in u_j moves h[i, j] up and h[i, j+1] down.  (With
                # h[i, j] itself as the parameter, every step moved the closing h[i, M-1] too, whose slack then cut
                # every chord of the layer: 2.2x the tau of the slowest W at L = 20,
                # studies/results/speed_hexagonal_basis.md.)
                rows = np.concatenate([np.arange(nfree), np.arange(1, nfree + 1), [M - 1]])
                cols = np.concatenate([i * nfree + np.arange(nfree), i * nfree + np.arange(nfree), [d]])
                vals = np.concatenate([np.ones(nfree), -np.ones(nfree), [lateral_sum]])
                h = AffineLayer(sp.csr_array((vals, (rows, cols)), shape=(M, d + 1)))
            dh = h - h.shift(-1)
            skew = 0.5 * (aUR - bUL) + dh
            a = passed * (1 / SQRT3) + skew
            b = passed * (1 / SQRT3) - skew
            per_grain.append([h, a, b, zero] if flat else [h, a, b])
            if flat:
                cut = cut + h + 0.5 * a.shift(1)
            a_up, b_up = a, b

        D, d0 = assemble(per_grain, d)
        C, w0 = split_affine(sp.vstack(w_rows, format="csr"), d)
        if not flat:
            # Every h[i, j] = k (p + (i + 1/2) w) / sqrt(3): the parameters themselves with a global sum, their cut
            # sums j + 1 times that with layer sums.
            scale = np.ones(nfree) if one_sum else np.arange(1.0, nfree + 1)
            t0 = np.concatenate([scale * (k * (p + (i + 0.5) * w) / SQRT3) for i in range(L)])[:d]
            return ForcePolytope(A=sp.csc_array(D), b=d0.copy(), C=C, w0=w0, D=D, d0=d0, t0=t0,
                                 x=self.positions(), packing=self, load=load,
                                 W_from_slack=slack_map(*self._W_from_forces(load), C, w0))
        exists = self.contacts().ravel()
        d0 = np.where(exists, d0, np.nan)
        A, b = sp.csc_array(D[exists]), d0[exists]
        t0 = self._flat_interior_point(A, b, load)
        E, e0 = self._W_from_forces(load)
        row_of = np.cumsum(exists) - 1  # slack row of each existing force
        E = sp.csr_array(E)
        E = sp.csr_array((E.data, row_of[E.indices], E.indptr), shape=(L * M, int(exists.sum())))
        return ForcePolytope(A=A, b=b, C=C, w0=w0, D=D, d0=d0, t0=t0, x=self.positions(), packing=self,
                             load=load, W_from_slack=slack_map(E, e0, C, w0))

    def _flat_interior_point(self, A, b, load: Load) -> np.ndarray:
        """The deepest point of a flat-floor ensemble (one LP), or a one-line error where there is none.

        On a flat floor the uniform ``h`` is not inside for a large overload: the two lattice lines
        push their feet apart, and the bottom layer's side contacts between them would have to pull.
        """
        t0, margin = deepest_interior_point(A, b)
        if not margin > 1e-9 * (load.pressure + abs(load.overload) + load.gravity * self.layers):
            raise self._no_flat_network(load)
        return t0

    def _no_flat_network(self, load: Load) -> ParameterError:
        """The error for a flat-floor scene with no force network strictly inside."""
        return ParameterError("overload", "on a flat {floor} no force network lies strictly inside under "
                              "{overload} = %r at {lateral} = %r: the bottom layer's side contacts%s cannot "
                              "take the load's thrust (docs/boundaries.md, 'Flat floor')"
                              % (load.overload, self.lateral, " and the walls" if self.walls else ""))

    def _W_from_forces(self, load: Load):
        """``W[i, j] = (sqrt(3)/2) (b[i-1, j] + a[i-1, j+1])``; the slacks are the forces ``(h, a, b)``."""
        L, M, per = self.layers, self.width, len(self.force_names)
        i, j = np.meshgrid(np.arange(1, L), np.arange(M), indexing="ij")
        row = (i * M + j).ravel()
        b_ul = (((i - 1) * M + j) * per + 2).ravel()
        a_ur = (((i - 1) * M + (j + 1) % M) * per + 1).ravel()
        E = sp.csr_array((np.full(2 * row.size, SQRT3 / 2), (np.concatenate([row, row]), np.concatenate([b_ul, a_ur]))),
                         shape=(L * M, per * L * M))
        e0 = np.zeros(L * M)
        e0[:M] = load.top(M)
        return E, e0

    def _walled(self, load: Load) -> ForcePolytope:
        L, M, k = self.layers, self.width, self.lateral
        p, w = load.pressure, load.gravity
        d = self.dim
        wall_total = AffineLayer.constant(np.full(M, sum(k * (p + (i + 0.5) * w) / SQRT3 for i in range(L))), d)
        flat = self.flat
        deepest_even = (L - 1) // 2 * 2
        # On a flat floor with an even last layer, that layer's walls take up the totals (below).
        eliminate = None if flat and deepest_even == L - 1 else deepest_even
        zero = AffineLayer.constant(np.zeros(M), d)
        rows = np.arange(M)
        cut = zero  # flat floor: the forces crossing cut j (between bottom grains j and j+1) in the layers above
        bottom_parity = (L - 1) % 2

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
            bottom = flat and i == L - 1
            free = [] if bottom else [j for j in range(inner) if not (i == eliminate and j in (0, inner - 1))]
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
            if bottom:
                per_grain.append(self._walled_bottom(passed, cut, wall_total, walls_above, zero, even, M, d))
                break
            wall = zero
            if even:
                # An edge grain rests on one lower contact, which carries its whole load 2 (W + w) / sqrt(3);
                # the wall closes its x-balance: left wall = h[i, 0] + (aUR + that) / 2 on grain 0, right
                # wall = h[i, M-2] + (that + bUL) / 2 on grain M-1.
                edge = passed * (2 / SQRT3)
                lean = [at(0.5 * (aUR + edge), 0, 0), at(0.5 * (edge + bUL), M - 1, M - 1)]
                if i == eliminate:  # each wall's total fixes the h next to it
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
            per_grain.append([h, a, b, wall] + ([zero] if flat else []))
            if flat:
                cut = cut + self._walled_crossings(i, h, a, b, bottom_parity)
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
        if flat and not margin > 1e-9 * (p + abs(load.overload) + w * L):
            raise self._no_flat_network(load)
        if not margin > 1e-9 * (p + abs(load.overload) + w * L):
            raise ParameterError("lateral", f"{{lateral}} = {k!r} is too small for the walls to hold the edge grains "
                                 "of this box under this load: no force network lies strictly inside (each wall's "
                                 "total is k times the periodic mean summed over the layers; boxes of width 2L+1 "
                                 "need k > 1/2, narrow ones also a smaller overload; docs/boundaries.md)")
        return ForcePolytope(A=A, b=b, C=C, w0=w0, D=D, d0=d0, t0=t0, x=self.positions(), packing=self, load=load)

    @staticmethod
    def _walled_bottom(passed, cut, wall_total, walls_above, zero, even, M, d):
        """The last layer of a walled box on a flat floor: ``[h, a, b, wall, floor]``.

        The floor's reaction carries each grain's load.  Each wall's total fixes
        its push on an even last layer; the x-balance of everything left of the
        cut between grains ``j`` and ``j + 1`` then gives ``h[j] = wall_total -
        cut[j]`` (the left wall's total is all the force that crosses the cut).
        """
        rows = np.arange(M)
        inner = M - 1 if even else M - 2
        h = (wall_total - cut).take(np.where(rows < inner, rows, -1))
        wall = zero
        if even:
            wall = ((wall_total - walls_above[0]).take(np.where(rows == 0, 0, -1))
                    + (wall_total - walls_above[1]).take(np.where(rows == M - 1, M - 1, -1)))
        return [h, zero, zero, wall, passed.take(np.where(rows < (M if even else M - 1), rows, -1))]

    def _walled_crossings(self, i, h, a, b, bottom_parity):
        """What layer ``i`` adds to the horizontal force across each cut of a walled box, by row ``j`` of the cut.

        Cut ``j`` runs up from between grains ``j`` and ``j + 1`` of the last layer; a grain
        it meets at its centre counts as left of it.  Layer ``i`` adds its side contact
        across the cut and half of each contact to layer ``i + 1`` with one end on either side.
        """
        M = self.width
        even = i % 2 == 0
        n_here = M if even else M - 1
        last = lambda layer: np.arange(M) + (1 if bottom_parity == 1 and layer % 2 == 0 else 0)  # noqa: E731
        cuts = np.arange(M - 1 if bottom_parity == 0 else M - 2)  # cuts between grains of the last layer
        J, J_below = last(i)[cuts], last(i + 1)[cuts]
        x = self.positions()
        inner = M - 1 if even else M - 2
        rows, cols, vals = [], [], []
        for q, lower in ((1, lambda u: u - 1 if even else u), (2, lambda u: u if even else u + 1)):
            for u in range(n_here):
                l = lower(u)
                if not 0 <= l < (M if (i + 1) % 2 == 0 else M - 1):
                    continue
                crossing = (u <= J) != (l <= J_below)
                for j in cuts[crossing]:
                    assert (x[i + 1, l] > x[i, u]) == (u <= J[j]), "a cut crossed the wrong way"
                    rows.append(j)
                    cols.append(u + q * M)
                    vals.append(0.5)
        side = J <= inner - 1
        rows += list(cuts[side])
        cols += list(J[side])
        vals += [1.0] * int(side.sum())
        S = sp.csr_array((vals, (rows, cols)), shape=(M, 3 * M))
        return AffineLayer(S @ sp.vstack([h.mat, a.mat, b.mat], format="csr"))

    def contacts(self) -> np.ndarray:
        """Which of each grain's forces exist, shape (L, M, len(force_names)).

        Periodic on pegs: all.  Walls (``docs/boundaries.md``): ``h`` but at a layer's
        right end; ``a`` but on the left end of an even layer; ``b`` but on
        its right end; ``wall`` on both ends of an even layer only; nothing in
        the empty slot of an odd layer.  Flat floor: no ``a`` or ``b`` in the
        bottom layer, whose grains have ``floor`` instead (and nothing else has it).
        """
        L, M = self.layers, self.width
        out = np.ones((L, M, len(self.force_names)), bool)
        if self.walls:
            out &= self.grains()[..., None]
            out[0::2, -1, 0] = False
            out[1::2, -2, 0] = False
            out[0::2, 0, 1] = False
            out[0::2, -1, 2] = False
            out[..., 3] = False
            out[0::2, 0, 3] = out[0::2, -1, 3] = True
        if self.flat:
            floor = self.force_names.index("floor")
            out[:-1, :, floor] = False
            out[-1, :, 1:3] = False
            out[-1, :, floor] &= self.grains()[-1]
        return out


def hexagonal_packing(layers: int, width: int | None = None, *, lateral: float = 1.0, pressure: float = 1.0,
                      overload: float = 10.0, gravity: float = 0.0, sides: str = "periodic",
                      lateral_sum: str | None = None, floor: str = "pegs") -> ForcePolytope:
    """Force network ensemble of a hexagonal frictionless packing.

    Shorthand for ``HexagonalPacking(layers, width, lateral, sides, lateral_sum, floor).polytope(Load(overload,
    pressure, gravity))``; ``overload = 0`` gives the reference ensemble.
    """
    return HexagonalPacking(layers, width, lateral, sides, lateral_sum, floor).polytope(
        Load(overload, pressure, gravity))
