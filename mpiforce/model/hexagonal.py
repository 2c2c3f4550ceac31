"""Hexagonal packing of frictionless grains (docs/model.md, "Hexagonal packing" and "Boundaries").

The packing's parameters, sizes, grains and contacts are here; its polytope
is built by :mod:`~mpiforce.model.hexagonal_periodic` (periodic sides) and
:mod:`~mpiforce.model.hexagonal_walls` (the walled box).

Three boundaries (``sides``, ``lateral_sum``):

- periodic sides, one lateral sum per layer (the default): ``M - 1`` free
  parameters a layer, ``d = L (M - 1)``, ``3 L M`` rows; by default
  (``basis = "closing"``) the contacts ``h[i, 0..M-2]`` themselves,
  ``h[i, M-1]`` from the layer's sum; with ``basis = "pairs"`` the layer's cut
  sums ``u[i, j] = h[i, 0] + ... + h[i, j]``, ``j = 0 .. M-2``, so that one
  coordinate moves two neighbouring contacts;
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

from ..errors import ParameterError
from .lattice import (check_choice, check_magnitude, check_positive, grain_positions, lattice_width,
                      translation_invariant_baseline)
from .load import Load
from .observables import force_rows, side_force_difference, walled_side_forces
from .packing import LatticeMembers
from .polytope import ForcePolytope, PolytopeSize

SQRT3 = math.sqrt(3.0)
SIDES = ("periodic", "walls")
LATERAL_SUMS = ("layer", "global")
BASES = ("pairs", "closing")
FLOORS = ("pegs", "flat")


@dataclass(frozen=True)
class HexagonalPacking(LatticeMembers):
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
    basis : str or None
        The free parameters of a layer (docs/model.md, "The free parameters
        of a layer"): ``"pairs"``, the cut sums ``u[i, j] = h[i, 0] + ... +
        h[i, j]`` (``j < M - 1``; a step in ``u[i, j]`` moves ``h[i, j]`` and
        ``h[i, j+1]`` in opposite directions), or ``"closing"``, the contacts
        ``h[i, j < M-1]`` (a step moves ``h[i, j]`` and the closing contact
        ``h[i, M-1]``).  The same polytope and uniform measure (a triangular
        linear map, constant Jacobian); different mixing.  ``"pairs"`` applies
        to periodic sides with one lateral sum per layer, where the sampler
        adds the seam pair's move (``h[i, M-1]`` against ``h[i, 0]``,
        :meth:`sparse_moves`) on pegs; ``None`` gives ``"pairs"`` there on
        pegs (with the seam moves and the wheels, the fastest measured:
        ``studies/results/speed_hexagonal_seam_wheels.md``) and ``"closing"``
        elsewhere, the only choice with walls or one global sum.
    """

    layers: int
    width: int = None  # type: ignore[assignment]  # None gives 2 L + 1 (__post_init__): an int after it
    lateral: float = 1.0
    sides: str = "periodic"
    lateral_sum: str | None = None
    floor: str = "pegs"
    basis: str | None = None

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
        layer_sums = not self.walls and self.lateral_sum == "layer"
        # The cut sums by default exactly where their seam and wheel moves are built.
        basis = check_choice("basis", self.basis or ("pairs" if self.has_wheel_moves else "closing"), BASES)
        if basis == "pairs" and not layer_sums:
            raise ParameterError("basis", "{basis} = 'pairs' applies to periodic sides with one lateral sum per "
                                 "layer only (%s): there the contacts themselves are the parameters, 'closing'"
                                 % ("between walls" if self.walls else "with one global sum"))
        object.__setattr__(self, "basis", basis)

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

    def lateral_force(self, load: Load, grains: int = 1) -> np.ndarray:
        """The mean horizontal contact force of every layer, ``h_i = k (p + (i + 1/2) w) / sqrt(3)``, shape (L,).

        The uniform ``h`` of a periodic packing under ``p`` and gravity ``w``
        scaled by ``k`` (docs/model.md): what the lateral sums and the walls'
        totals fix, and the chains' start.  ``grains``: the sum over that
        many grains, ``grains h_i`` (computed in one order, so that results
        stay bit for bit).
        """
        i = np.arange(self.layers)
        return grains * self.lateral * (load.pressure + (i + 0.5) * load.gravity) / SQRT3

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
        down a few lattice lines, so ``A`` has about ``4 L^2 M + 6 L M`` nonzeros with layer
        sums in the ``"closing"`` basis, and about ``3 L^2 M + 6 L M`` (a bound, within 1.3x from
        L = 3) in ``"pairs"``, whose two neighbouring contacts' cones overlap; with a global sum or
        walls that is an upper bound, and ``C``, ``D`` no more (the estimate against the built counts:
        studies/results/model_size.md, measured in the ``"closing"`` basis).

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
        nnz = (3 if self.basis == "pairs" else 4) * L * L * M + 6 * L * M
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
        from .hexagonal_periodic import periodic_polytope
        return periodic_polytope(self, load)

    def _no_flat_network(self, load: Load) -> ParameterError:
        """The error for a flat-floor scene with no force network strictly inside."""
        return ParameterError("overload", "on a flat {floor} no force network lies strictly inside under "
                              "{overload} = %r at {lateral} = %r: the bottom layer's side contacts%s cannot "
                              "take the load's thrust (docs/boundaries.md, 'Flat floor')"
                              % (load.overload, self.lateral, " and the walls" if self.walls else ""))

    def _walled(self, load: Load) -> ForcePolytope:
        from .hexagonal_walls import walled_polytope
        return walled_polytope(self, load)

    @property
    def has_wheel_moves(self) -> bool:
        """True where :meth:`wheel_moves` is built: periodic sides, one lateral sum per layer, pegs."""
        return not self.walls and self.lateral_sum == "layer" and not self.flat

    @property
    def has_layer_modes(self) -> bool:
        """True where :meth:`sparse_moves` builds layer waves: where it builds wheels."""
        return self.has_wheel_moves

    def wheel_moves(self, depth: int):
        """Sparse directions in ``t`` that change three layers' forces only, shape (d, n)
        (:func:`~mpiforce.model.hexagonal_periodic.wheel_moves`)."""
        from .hexagonal_periodic import wheel_moves
        return wheel_moves(self, depth)

    def sparse_moves(self, wheels: int, modes: int = 0):
        """The fixed moves a coordinate sweep ends with, sparse directions in ``t``, shape (d, n)
        (:func:`~mpiforce.model.hexagonal_periodic.sparse_moves`)."""
        from .hexagonal_periodic import sparse_moves
        return sparse_moves(self, wheels, modes)

    def horizontal_fluctuation(self, polytope) -> tuple:
        """``h[i, j] - h[i, j-1]`` of every grain; between walls, ``right - left`` with a wall's force standing in
        for an edge grain's missing neighbour (:func:`~mpiforce.model.horizontal_fluctuation`)."""
        return walled_side_forces(polytope) if self.walls else side_force_difference(polytope)

    def horizontal_forces(self, polytope) -> tuple:
        """``h``, the contact of every grain with its right-hand neighbour in its layer (NaN where none)."""
        return force_rows(polytope, "h")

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


def hexagonal_packing(layers: int, width: int | None = None, *, overload: float, lateral: float = 1.0,
                      pressure: float = 1.0, gravity: float = 0.0, sides: str = "periodic",
                      lateral_sum: str | None = None, floor: str = "pegs", basis: str | None = None) -> ForcePolytope:
    """Force network ensemble of a hexagonal frictionless packing.

    Shorthand for ``HexagonalPacking(layers, width, lateral, sides, lateral_sum, floor, basis).polytope(
    Load(overload, pressure, gravity))``; ``overload = 0`` gives the reference ensemble.  ``overload`` has no
    default, as in a scene (``load.overload``); the other defaults are the dataclasses'.
    """
    return HexagonalPacking(layers, width, lateral, sides, lateral_sum, floor, basis).polytope(  # type: ignore[arg-type]
        Load(overload, pressure, gravity))
