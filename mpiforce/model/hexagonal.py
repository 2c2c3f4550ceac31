"""Hexagonal packing of frictionless grains (MODEL.md, "Hexagonal packing").

Free parameters: the horizontal contact forces ``h[i, 0..M-2]`` of every
layer; ``h[i, M-1]`` follows from the fixed lateral sum.  Dimension
``L (M - 1)``; constraints ``h, a, b >= 0``, so ``3 L M`` rows.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ._checks import check_lateral, check_lattice_and_load
from .polytope import AffineLayer, ForcePolytope, assemble, grain_positions, split_affine

SQRT3 = math.sqrt(3.0)


def hexagonal_packing(
    layers: int,
    width: int | None = None,
    *,
    lateral: float = 1.0,
    pressure: float = 1.0,
    overload: float = 10.0,
    gravity: float = 0.0,
) -> ForcePolytope:
    """Force network ensemble of a periodic hexagonal frictionless packing.

    Parameters
    ----------
    layers : int
        ``L >= 1``.
    width : int, optional
        ``M``, odd and ``>= 3``; default ``2 L + 1``.
    lateral : float
        ``k > 0``: the ratio of horizontal to vertical stress that fixes
        ``sum_j h[i, j] = M k (p + (i + 1/2) w) / sqrt(3)``.
    pressure, overload, gravity : float
        ``p``, ``F`` and ``w`` of MODEL.md.  ``F = 0`` gives the reference
        ensemble.

    Returns
    -------
    ForcePolytope
        ``A`` has shape ``(3 L M, L (M - 1))``; forces per grain are
        ``(h, a, b)``.

    Notes
    -----
    The forces are propagated layer by layer as sparse affine maps of ``t``,
    so no dense ``m x d`` matrix is ever formed.
    """
    width = 2 * layers + 1 if width is None else width
    check_lattice_and_load(layers, width, pressure, overload, gravity)
    check_lateral(lateral)
    L, M = layers, width
    nfree = M - 1
    d = L * nfree
    j0 = (M - 1) // 2

    per_grain = []
    a_up = b_up = None
    w_rows = []
    for i in range(L):
        lateral_sum = M * lateral * (pressure + (i + 0.5) * gravity) / SQRT3
        # h[i, j] for j < M-1 is parameter i*(M-1)+j; h[i, M-1] = sum - others.
        rows = np.concatenate([np.arange(nfree), np.full(nfree, M - 1), [M - 1]])
        cols = np.concatenate([i * nfree + np.arange(nfree), i * nfree + np.arange(nfree), [d]])
        vals = np.concatenate([np.ones(nfree), -np.ones(nfree), [lateral_sum]])
        h = AffineLayer(sp.csr_array((vals, (rows, cols)), shape=(M, d + 1)))
        if i == 0:
            load = np.full(M, pressure)
            load[j0] += overload
            W = AffineLayer.constant(load, d)
            aUR = bUL = AffineLayer.constant(np.zeros(M), d)
        else:
            aUR = a_up.shift(1)
            bUL = b_up
            W = (SQRT3 / 2) * (bUL + aUR)
        w_rows.append(W.mat)
        passed = W + AffineLayer.constant(np.full(M, gravity), d) if gravity else W
        dh = h - h.shift(-1)
        skew = 0.5 * (aUR - bUL) + dh
        a = passed * (1 / SQRT3) + skew
        b = passed * (1 / SQRT3) - skew
        per_grain.append([h, a, b])
        a_up, b_up = a, b

    D, d0 = assemble(per_grain, d)
    C, w0 = split_affine(sp.vstack(w_rows, format="csr"), d)
    t0 = np.concatenate(
        [np.full(nfree, lateral * (pressure + (i + 0.5) * gravity) / SQRT3) for i in range(L)]
    )
    return ForcePolytope(
        A=sp.csc_array(D),
        b=d0.copy(),
        C=C,
        w0=w0,
        D=D,
        d0=d0,
        t0=t0,
        layers=L,
        width=M,
        x=grain_positions(L, M),
        force_names=("h", "a", "b"),
        params=dict(kind="hexagonal", layers=L, width=M, lateral=lateral,
                    pressure=pressure, overload=overload, gravity=gravity),
    )
