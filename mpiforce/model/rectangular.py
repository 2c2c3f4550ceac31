"""Rectangular packing of frictional grains (MODEL.md, "Rectangular packing").

Free parameter: the tangential force ``Ta`` of every grain's lower-left
contact (the paper's ``T_4``).  Dimension ``L M``; two Coulomb rows per
contact, so ``4 L M`` rows.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ._checks import check_friction, check_lattice_and_load
from .polytope import AffineLayer, ForcePolytope, assemble, grain_positions, split_affine


def rectangular_packing(
    layers: int,
    width: int | None = None,
    *,
    mu: float = 0.5,
    angle: float = 45.0,
    pressure: float = 1.0,
    overload: float = 3.0,
    gravity: float = 0.0,
) -> ForcePolytope:
    """Force network ensemble of a periodic rectangular frictional packing.

    Parameters
    ----------
    layers : int
        ``L >= 1``.
    width : int, optional
        ``M``, odd and ``>= 3``; default ``2 L + 1``.
    mu : float
        Coulomb coefficient, ``0 <= mu < tan(angle)``.  At ``mu = 0`` the
        ensemble is the single point ``t = 0``.
    angle : float
        Contact angle from the horizontal, in degrees, strictly in (0, 90).
    pressure, overload, gravity : float
        ``p``, ``F`` and ``w`` of MODEL.md.

    Returns
    -------
    ForcePolytope
        ``A`` has shape ``(4 L M, L M)``; forces per grain are
        ``(Na, Ta, Nb, Tb)``; constraint rows per grain are
        ``mu Na - Ta, mu Na + Ta, mu Nb - Tb, mu Nb + Tb``.
    """
    width = 2 * layers + 1 if width is None else width
    check_lattice_and_load(layers, width, pressure, overload, gravity)
    check_friction(mu, angle)
    theta = math.radians(angle)
    c, s = math.cos(theta), math.sin(theta)
    L, M = layers, width
    d = L * M
    j0 = (M - 1) // 2

    per_grain = []
    w_rows = []
    up = None
    for i in range(L):
        Ta = AffineLayer(sp.csr_array((np.ones(M), (np.arange(M), i * M + np.arange(M))), shape=(M, d + 1)))
        if i == 0:
            load = np.full(M, pressure)
            load[j0] += overload
            W = AffineLayer.constant(load, d)
            zero = AffineLayer.constant(np.zeros(M), d)
            Ux = tau = zero
        else:
            Na_u, Ta_u, Nb_u, Tb_u = up
            NbUL, TbUL = Nb_u, Tb_u
            NaUR, TaUR = Na_u.shift(1), Ta_u.shift(1)
            Ux = c * NbUL + s * TbUL - c * NaUR + s * TaUR
            W = s * NbUL - c * TbUL + s * NaUR + c * TaUR
            tau = TbUL + TaUR
        w_rows.append(W.mat)
        passed = W + AffineLayer.constant(np.full(M, gravity), d) if gravity else W
        Tb = -tau - Ta
        diff = (-Ux - s * tau) * (1 / c)
        total = (passed - c * (Ta - Tb)) * (1 / s)
        Na = 0.5 * (total + diff)
        Nb = 0.5 * (total - diff)
        up = (Na, Ta, Nb, Tb)
        per_grain.append([Na, Ta, Nb, Tb])

    D, d0 = assemble(per_grain, d)
    # Coulomb rows: mu N -/+ T for each contact, grain by grain.
    n = D.shape[0] // 4
    Dr = [D[np.arange(n) * 4 + q] for q in range(4)]
    dr = [d0[np.arange(n) * 4 + q] for q in range(4)]
    blocks = [mu * Dr[0] - Dr[1], mu * Dr[0] + Dr[1], mu * Dr[2] - Dr[3], mu * Dr[2] + Dr[3]]
    consts = [mu * dr[0] - dr[1], mu * dr[0] + dr[1], mu * dr[2] - dr[3], mu * dr[2] + dr[3]]
    order = (np.arange(4)[None, :] * n + np.arange(n)[:, None]).ravel()
    A = sp.vstack(blocks, format="csr")[order]
    A.eliminate_zeros()
    b = np.concatenate(consts)[order]
    C, w0 = split_affine(sp.vstack(w_rows, format="csr"), d)
    return ForcePolytope(
        A=sp.csc_array(A),
        b=b,
        C=C,
        w0=w0,
        D=D,
        d0=d0,
        t0=np.zeros(d),
        layers=L,
        width=M,
        x=grain_positions(L, M),
        force_names=("Na", "Ta", "Nb", "Tb"),
        params=dict(kind="rectangular", layers=L, width=M, mu=mu, angle=angle,
                    pressure=pressure, overload=overload, gravity=gravity),
        exact_point=(mu == 0),
    )
