"""Hexagonal packing of frictionless grains (MODEL.md, "Hexagonal packing").

Free parameters: the horizontal contact forces ``h[i, 0..M-2]`` of every
layer; ``h[i, M-1]`` follows from the fixed lateral sum.  Dimension
``L (M - 1)``; constraints ``h, a, b >= 0``, so ``3 L M`` rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from .lattice import check_positive, grain_positions, lattice_width, translation_invariant_baseline
from .load import Load
from .polytope import AffineLayer, ForcePolytope, PolytopeSize, assemble, split_affine

SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class HexagonalPacking:
    """A periodic hexagonal packing of frictionless grains, validated.

    Attributes
    ----------
    layers : int
        ``L >= 1``.
    width : int
        ``M``, odd and ``>= 3``; ``None`` gives ``2 L + 1``.
    lateral : float
        ``k > 0``: fixes ``sum_j h[i, j] = M k (p + (i + 1/2) w) / sqrt(3)``
        in every layer (``k = 1`` is isotropic stress; at ``k = 0`` the
        ensemble would be a single point).
    """

    layers: int
    width: int | None = None
    lateral: float = 1.0

    kind: ClassVar[str] = "hexagonal"
    force_names: ClassVar[tuple] = ("h", "a", "b")

    def __post_init__(self):
        object.__setattr__(self, "width", lattice_width(self.layers, self.width))
        object.__setattr__(self, "lateral", check_positive(
            "lateral", self.lateral, "at k = 0 the ensemble is a single point"))

    def is_single_point(self) -> bool:
        """Never: ``k > 0`` leaves every ``h`` room to move."""
        return False

    def exact_baseline(self, load: Load) -> np.ndarray:
        """``<W[i, j]>_p = p + i w``: translation invariance of the periodic packing; shape (L, M)."""
        return translation_invariant_baseline(load, self.layers, self.width)

    def size(self) -> PolytopeSize:
        """``d = L (M - 1)``, ``m = 3 L M``; a change of ``h`` runs down a few lattice lines, so
        ``A`` has about ``4 L^2 M + 6 L M`` nonzeros (measured: ``(4.0 .. 5.2) L^2 M``), and ``C``, ``D`` no more."""
        L, M = self.layers, self.width
        nnz = 4 * L * L * M + 6 * L * M
        return PolytopeSize(dim=L * (M - 1), n_constraints=3 * L * M, n_grains=L * M, n_forces=3 * L * M,
                            nnz_A=nnz, nnz_C=nnz, nnz_D=nnz)

    def polytope(self, load: Load) -> ForcePolytope:
        """The ensemble under ``load``.

        Returns
        -------
        ForcePolytope
            ``A`` has shape ``(3 L M, L (M - 1))``; forces per grain are
            ``(h, a, b)``.

        Notes
        -----
        The forces are propagated layer by layer as sparse affine maps of
        ``t``, so no dense ``m x d`` matrix is ever formed.
        """
        L, M, k = self.layers, self.width, self.lateral
        p, w = load.pressure, load.gravity
        nfree = M - 1
        d = L * nfree
        per_grain, w_rows = [], []
        a_up = b_up = None
        for i in range(L):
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
        t0 = np.concatenate([np.full(nfree, k * (p + (i + 0.5) * w) / SQRT3) for i in range(L)])
        return ForcePolytope(A=sp.csc_array(D), b=d0.copy(), C=C, w0=w0, D=D, d0=d0, t0=t0,
                             x=grain_positions(L, M), packing=self, load=load)


def hexagonal_packing(layers: int, width: int | None = None, *, lateral: float = 1.0, pressure: float = 1.0,
                      overload: float = 10.0, gravity: float = 0.0) -> ForcePolytope:
    """Force network ensemble of a periodic hexagonal frictionless packing.

    Shorthand for ``HexagonalPacking(layers, width, lateral).polytope(Load(overload, pressure, gravity))``;
    ``overload = 0`` gives the reference ensemble.
    """
    return HexagonalPacking(layers, width, lateral).polytope(Load(overload, pressure, gravity))
