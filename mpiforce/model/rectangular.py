"""Rectangular packing of frictional grains (docs/model.md, "Rectangular packing").

Free parameter of every grain, by default, the half-difference
``u = (Ta - Tb) / 2`` of its two tangential forces (``free_variable =
"half-difference"``), or the tangential force ``Ta`` of its lower-left contact
(the paper's ``T_4``; ``free_variable = "Ta"``).  Both describe the same
polytope and the same uniform measure; they differ in which forces a
coordinate step moves (docs/model.md, "The free variable").  Dimension
``L M``; two Coulomb rows per contact, so ``4 L M`` rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from .lattice import check_magnitude, grain_positions, lattice_width, translation_invariant_baseline
from .load import Load
from .observables import force_rows
from .packing import LatticeMembers
from .polytope import AffineLayer, ForcePolytope, LiftedForm, PolytopeSize, assemble, slack_map, split_affine
from .rectangular_wheels import WHEEL_LAYERS, wheel_moves


@dataclass(frozen=True)
class RectangularPacking(LatticeMembers):
    """A periodic rectangular packing of frictional grains, validated.

    Attributes
    ----------
    layers : int
        ``L >= 1``.
    width : int
        ``M``, odd and ``>= 3``; ``None`` gives ``2 L + 1``.
    mu : float
        Coulomb coefficient, ``0 <= mu < tan(angle)`` (bounded only below
        ``tan(angle)``).  At ``mu = 0`` the ensemble is the single point ``t = 0``.
    angle : float
        Contact angle from the horizontal, in degrees, strictly in (0, 90).
    floor : str
        ``"pegs"`` only: a flat frictionless floor is refused, because it is
        not well-posed for this packing (docs/boundaries.md, "Flat floor").
    free_variable : str
        Each grain's coordinate: ``"half-difference"`` (``u = (Ta - Tb)/2``, the
        default) or ``"Ta"``.  With ``u`` a coordinate step changes one grain's
        two tangential forces in opposite directions and leaves their sum, the
        tangential thrust the grains below feel, unchanged; with ``Ta`` the sum
        changes too and the step spreads down a cone of grains, so its chord is
        cut by every constraint in that cone.  ``studies/results/`` holds the
        measured autocorrelation times of both.
    """

    layers: int
    width: int = None  # type: ignore[assignment]  # None gives 2 L + 1 (__post_init__): an int after it
    mu: float = 0.5
    angle: float = 45.0
    floor: str = "pegs"
    free_variable: str = "half-difference"

    kind: ClassVar[str] = "rectangular"
    force_names: ClassVar[tuple] = ("Na", "Ta", "Nb", "Tb")
    FREE_VARIABLES: ClassVar[tuple] = ("half-difference", "Ta")
    # It has no layer waves (its wheels: has_wheel_moves).
    has_layer_modes: ClassVar[bool] = False

    def __post_init__(self):
        object.__setattr__(self, "width", lattice_width(self.layers, self.width))
        for name in ("mu", "angle"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not math.isfinite(value):
                raise ParameterError(name, f"{{{name}}} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        check_magnitude("mu", self.mu)
        if self.floor != "pegs":
            raise ParameterError("floor", "{floor} = %r: a flat floor is not well-posed for the rectangular packing "
                                 "(a bottom grain has 3 balance equations and one vertical reaction, and no side "
                                 "contacts; docs/boundaries.md, 'Flat floor'); only 'pegs'" % (self.floor,))
        if self.free_variable not in self.FREE_VARIABLES:
            raise ParameterError("free_variable", "{free_variable} = %r: must be one of %s"
                                 % (self.free_variable, ", ".join(map(repr, self.FREE_VARIABLES))))
        if not 0 < self.angle < 90:
            raise ParameterError("angle", f"{{angle}} must lie strictly between 0 and 90 degrees, got {self.angle!r}")
        if self.mu < 0:
            raise ParameterError("mu", f"{{mu}} must be >= 0, got {self.mu!r}")
        limit = math.tan(math.radians(self.angle))
        if self.mu >= limit:
            raise ParameterError("mu", f"{{mu}} = {self.mu!r} must be < tan({{angle}}) = {limit:.6g}: "
                                 "the ensemble would be unbounded")

    def is_single_point(self) -> bool:
        """At ``mu = 0`` every tangential force is zero: the ensemble is one point."""
        return self.mu == 0

    def grains(self) -> np.ndarray:
        """Every slot of the ``(L, M)`` grid holds a grain (periodic sides), shape (L, M)."""
        return np.ones((self.layers, self.width), bool)

    def positions(self) -> np.ndarray:
        """``x`` of every grain relative to the loaded one, shape (L, M)."""
        return grain_positions(self.layers, self.width)

    def contacts(self) -> np.ndarray:
        """Every grain has its four forces ``(Na, Ta, Nb, Tb)``, shape (L, M, 4)."""
        return np.ones((self.layers, self.width, len(self.force_names)), bool)

    @property
    def has_wheel_moves(self) -> bool:
        """True where a wheel fits (:mod:`~mpiforce.model.rectangular_wheels`): 4 layers or more, any other
        parameter."""
        return self.layers >= WHEEL_LAYERS

    def sparse_moves(self, wheels: int, modes: int = 0) -> sp.csc_array:
        """The fixed moves a coordinate sweep ends with: the wheels with a top grain in the top ``wheels`` layers,
        sparse directions in ``t``, shape (d, n) (:func:`~mpiforce.model.rectangular_wheels.wheel_moves`).
        ``ValueError`` for ``modes > 0``: the layer waves are the hexagonal packing's."""
        if modes:
            raise ValueError("layer waves (sampler.layer_modes) are built for the hexagonal packing only")
        return wheel_moves(self, wheels)

    def horizontal_fluctuation(self, polytope) -> tuple:
        """``Ta[i, j]``, the tangential force of every grain's lower-left contact (the paper's ``T_4``)."""
        return force_rows(polytope, "Ta")

    def exact_baseline(self, load: Load) -> np.ndarray:
        """``<W[i, j]>_p = p + i w``: translation invariance of the periodic packing; shape (L, M)."""
        return translation_invariant_baseline(load, self.layers, self.width)

    @property
    def layer_spacing(self) -> float:
        """Vertical distance between layers, in grain spacings: ``tan(angle) / 2`` (a contact spans half a spacing)."""
        return math.tan(math.radians(self.angle)) / 2

    def size(self) -> PolytopeSize:
        """``d = L M``, ``m = 4 L M``; a change of a grain's free variable spreads in a cone below it, so ``A``
        has about ``(3.3 L^2 + 0.33 L^3) M`` nonzeros with ``Ta`` and ``(2.5 L^2 + 0.66 L^3) M`` with the
        half-difference (fitted to the counts at L = 10 and 20; at most ``m d``); ``C`` and ``D`` have fewer."""
        L, M = self.layers, self.width
        d, m = L * M, 4 * L * M
        a, b = (3.3, 0.33) if self.free_variable == "Ta" else (2.5, 0.66)
        nnz = min(round((a * L * L + b * L ** 3) * M), m * d)
        return PolytopeSize(dim=d, n_constraints=m, n_grains=L * M, n_forces=m, nnz_A=nnz, nnz_C=nnz, nnz_D=nnz)

    def polytope(self, load: Load) -> ForcePolytope:
        """The ensemble under ``load``.

        Returns
        -------
        ForcePolytope
            ``A`` has shape ``(4 L M, L M)``; forces per grain are
            ``(Na, Ta, Nb, Tb)``; constraint rows per grain are
            ``mu Na - Ta, mu Na + Ta, mu Nb - Tb, mu Nb + Tb``.
        """
        L, M = self.layers, self.width
        d = L * M
        per_grain, w_rows = self._propagate(load, d)
        D, d0 = assemble(per_grain, d)
        A, b = self._coulomb_rows(D, d0)
        C, w0 = split_affine(sp.vstack(w_rows, format="csr"), d)
        lifted = LiftedForm.from_layers(self._propagate(load, d, lifted=True)[0], d, self._coulomb_rows)
        return ForcePolytope(A=sp.csc_array(A), b=b, C=C, w0=w0, D=D, d0=d0, t0=np.zeros(d),
                             x=grain_positions(L, M), packing=self, load=load,
                             W_from_slack=self._W_from_coulomb_rows(load, C, w0), lifted=lifted)

    def _propagate(self, load: Load, d: int, lifted: bool = False) -> tuple:
        """Every grain's ``(Na, Ta, Nb, Tb)`` and ``W``, layer by layer: ``(per_grain, w_rows)``.

        As affine functions of ``t`` (``AffineLayer`` objects of ``d + 1`` columns), or with ``lifted`` of
        :class:`~mpiforce.model.polytope.LiftedForm`'s ``z = (t, f)``: each layer's forces in its own
        parameters and the force variables of the layer above (``w_rows`` then unused).
        """
        theta = math.radians(self.angle)
        c, s = math.cos(theta), math.sin(theta)
        L, M, w = self.layers, self.width, load.gravity
        n = 5 * d if lifted else d  # lifted: t, then (Na, Ta, Nb, Tb) of every grain
        per_grain, w_rows = [], []
        up: tuple = ()  # the layer above's (Na, Ta, Nb, Tb), from layer 1 on
        for i in range(L):
            free = AffineLayer(sp.csr_array((np.ones(M), (np.arange(M), i * M + np.arange(M))), shape=(M, n + 1)))
            if i == 0:
                W = AffineLayer.constant(load.top(M), n)
                Ux = tau = AffineLayer.constant(np.zeros(M), n)
            else:
                Na_u, Ta_u, Nb_u, Tb_u = up
                NbUL, TbUL = Nb_u, Tb_u
                NaUR, TaUR = Na_u.shift(1), Ta_u.shift(1)
                Ux = c * NbUL + s * TbUL - c * NaUR + s * TaUR
                W = s * NbUL - c * TbUL + s * NaUR + c * TaUR
                tau = TbUL + TaUR
            w_rows.append(W.mat)
            passed = W + AffineLayer.constant(np.full(M, w), n) if w else W
            # Torque balance fixes Ta + Tb = -tau; the free variable sets the rest.
            if self.free_variable == "Ta":
                Ta = free
            else:  # u = (Ta - Tb) / 2
                Ta = free - 0.5 * tau
            Tb = -tau - Ta
            diff = (-Ux - s * tau) * (1 / c)
            total = (passed - c * (Ta - Tb)) * (1 / s)
            Na = 0.5 * (total + diff)
            Nb = 0.5 * (total - diff)
            per_grain.append([Na, Ta, Nb, Tb])
            if lifted:
                up = tuple(LiftedForm.force_variables(d + 4 * i * M + q, M, 4, n) for q in range(4))
            else:
                up = (Na, Ta, Nb, Tb)
        return per_grain, w_rows

    def _coulomb_rows(self, D, d0) -> tuple:
        """``(A, b)``: the Coulomb rows ``mu N -/+ T`` of each contact, grain by grain, from forces ``D t + d0``."""
        mu = self.mu
        n = D.shape[0] // 4
        Dr = [D[np.arange(n) * 4 + q] for q in range(4)]
        dr = [d0[np.arange(n) * 4 + q] for q in range(4)]
        blocks = [mu * Dr[0] - Dr[1], mu * Dr[0] + Dr[1], mu * Dr[2] - Dr[3], mu * Dr[2] + Dr[3]]
        consts = [mu * dr[0] - dr[1], mu * dr[0] + dr[1], mu * dr[2] - dr[3], mu * dr[2] + dr[3]]
        order = (np.arange(4)[None, :] * n + np.arange(n)[:, None]).ravel()
        A = sp.vstack(blocks, format="csr")[order]
        A.eliminate_zeros()
        return A, np.concatenate(consts)[order]

    # Below this mu, N = (s0 + s1) / (2 mu) would amplify the slacks' rounding too much to read W from them.
    SLACK_W_MIN_MU = 0.01

    def _W_from_coulomb_rows(self, load: Load, C, w0):
        """``W`` from the Coulomb rows ``mu N -/+ T`` of the two contacts above each grain (None for small mu).

        ``N = (s0 + s1) / (2 mu)`` and ``T = (s1 - s0) / 2`` for a contact's
        rows ``s0 = mu N - T``, ``s1 = mu N + T``; then ``W = s Nb_UL - c Tb_UL
        + s Na_UR + c Ta_UR`` (docs/model.md).
        """
        if self.mu < self.SLACK_W_MIN_MU:
            return None
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        L, M, mu = self.layers, self.width, self.mu
        i, j = np.meshgrid(np.arange(1, L), np.arange(M), indexing="ij")
        row = (i * M + j).ravel()
        ul = (((i - 1) * M + j) * 4).ravel()            # its Nb, Tb: rows 2, 3
        ur = (((i - 1) * M + (j + 1) % M) * 4).ravel()  # its Na, Ta: rows 0, 1
        plus, minus = s / (2 * mu) + c / 2, s / (2 * mu) - c / 2
        cols = np.concatenate([ul + 2, ul + 3, ur, ur + 1])
        vals = np.concatenate([np.full(row.size, plus), np.full(row.size, minus), np.full(row.size, minus),
                               np.full(row.size, plus)])
        E = sp.csr_array((vals, (np.tile(row, 4), cols)), shape=(L * M, 4 * L * M))
        e0 = np.zeros(L * M)
        e0[:M] = load.top(M)
        return slack_map(E, e0, C, w0)


def rectangular_packing(layers: int, width: int | None = None, *, overload: float, mu: float = 0.5,
                        angle: float = 45.0, pressure: float = 1.0, gravity: float = 0.0,
                        floor: str = "pegs", free_variable: str = "half-difference") -> ForcePolytope:
    """Force network ensemble of a periodic rectangular frictional packing.

    Shorthand for ``RectangularPacking(layers, width, mu, angle, floor, free_variable).polytope(Load(overload,
    pressure, gravity))``.  ``overload`` has no default, as in a scene (``load.overload``).
    """
    return RectangularPacking(layers, width, mu, angle, floor, free_variable).polytope(  # type: ignore[arg-type]
        Load(overload, pressure, gravity))
