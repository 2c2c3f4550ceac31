"""The rectangular packing's wheel moves: the smallest self-stress of its contact network, a few forces only.

A coordinate step of the rectangular packing changes one grain's free variable, and the grains below
absorb the change down a cone, so its chord is cut by every constraint of that cone (the column's
nonzeros of ``A``, which grow as ``L^2``).  A *wheel* is a change of the forces that keeps every grain
balanced and leaves every force outside a window of four layers and three neighbouring grain slots as it
is: the smallest self-stress of this lattice (as the hexagonal packing's wheel is the self-stress of one
loop).  The balance of forces and torque is homogeneous in the forces, so a wheel is a direction of the
polytope's affine hull.  It changes 20 forces of 12 contacts and the free variables of 7 grains (4 with
``Ta``), so a chord along it is cut by 24 rows, whatever ``L``.

The stencil is found for the packing's angle, as the null space of the balance equations of a window's grains with
every force outside it zero (:func:`wheel_stencil`), and placed at every top grain (:func:`wheel_moves`).
Layer: model (numpy and scipy only).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

# The window of a wheel: WHEEL_LAYERS layers from its top grain's down, WHEEL_SLOTS grain slots wide, the top grain
# in the window's last slot.  The smallest window with a self-stress: none of 3 layers or of 2 slots
# (tests/test_rectangular_wheels.py).
WHEEL_LAYERS, WHEEL_SLOTS = 4, 3


def wheel_stencil(angle: float, layers: int = WHEEL_LAYERS, slots: int = WHEEL_SLOTS) -> np.ndarray:
    """The wheel, a self-stress, as changes of the forces, shape (layers, slots, 4).

    Entry ``[di, dj, q]`` is the change of force ``q`` (``Na, Ta, Nb, Tb``) of the grain ``di`` layers below
    the top grain and ``WHEEL_SLOTS - 1 - dj`` slots to its left; scaled to unit norm, the top grain's ``Ta``
    positive.  Every grain of the window and the grains just below it stay balanced
    (docs/model.md, "Rectangular packing": for a grain with upper-left neighbour ``UL = (i-1, j)`` and
    upper-right ``UR = (i-1, j+1)``, ``Ta + Tb + tau = 0``, ``c (Na - Nb) + Ux + s tau = 0`` and ``s (Na +
    Nb) + c (Ta - Tb) - W = 0``, with ``Ux, W, tau`` the forces ``UL`` and ``UR`` pass down).

    Raises
    ------
    ValueError
        If the window holds no self-stress, or more than one (the default window holds exactly one at every
        angle tested).
    """
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    H, S = layers, slots

    def var(i, j, q):
        """Column of force q of window grain (i, j), or None outside the window."""
        return (i * S + j) * 4 + q if 0 <= i < H and 0 <= j < S else None

    rows = []
    for i in range(H + 1):  # the window's grains and the layer just below it
        for j in range(-1, S + 1):
            eqs = np.zeros((3, H * S * 4))
            touched = False
            for (ii, jj, q), coef in _balance(i, j, c, s):
                col = var(ii, jj, q)
                if col is not None:
                    touched = True
                    eqs[coef[0], col] += coef[1]
            if touched:
                rows.append(eqs)
    null = sla.null_space(np.vstack(rows))
    if null.shape[1] != 1:
        raise ValueError(f"a window of {H} x {S} grains holds {null.shape[1]} self-stresses, not one")
    v = null[:, 0].reshape(H, S, 4)
    # The SVD's rounding, ~1e-12 of the largest entry within a hundredth of a degree of 0 or 90, off the
    # stencil's structural zeros (its true entries there are ~1e-8 of the largest; at 45 degrees, half of it).
    v = np.where(np.abs(v) > 1e-10 * np.abs(v).max(), v, 0.0)
    return v * np.sign(v[0, S - 1, 1]) / np.linalg.norm(v)


def _balance(i, j, c, s):
    """The three balance equations of grain (i, j) as ``((grain, force), (equation, coefficient))`` terms."""
    Na, Ta, Nb, Tb = range(4)
    ul, ur = (i - 1, j), (i - 1, j + 1)
    terms = [((i, j, Ta), (0, 1.0)), ((i, j, Tb), (0, 1.0)), ((*ul, Tb), (0, 1.0)), ((*ur, Ta), (0, 1.0))]
    # c (Na - Nb) + Ux + s tau = 0, Ux = c Nb_UL + s Tb_UL - c Na_UR + s Ta_UR, tau = Tb_UL + Ta_UR
    terms += [((i, j, Na), (1, c)), ((i, j, Nb), (1, -c)), ((*ul, Nb), (1, c)), ((*ul, Tb), (1, 2 * s)),
              ((*ur, Na), (1, -c)), ((*ur, Ta), (1, 2 * s))]
    # s (Na + Nb) + c (Ta - Tb) - W = 0, W = s Nb_UL - c Tb_UL + s Na_UR + c Ta_UR
    terms += [((i, j, Na), (2, s)), ((i, j, Nb), (2, s)), ((i, j, Ta), (2, c)), ((i, j, Tb), (2, -c)),
              ((*ul, Nb), (2, -s)), ((*ul, Tb), (2, c)), ((*ur, Na), (2, -s)), ((*ur, Ta), (2, -c))]
    return terms


def wheel_moves(packing, depth: int) -> sp.csc_array:
    """The wheel moves with a top grain in the top ``depth`` layers, as directions in ``t``, shape (d, n).

    The stencil of :func:`wheel_stencil` at every top grain ``(i0, j0)``, ``i0 = 0 .. min(depth, L - 3) - 1``
    (the window's lowest layer may be the bottom one: its lower contacts rest on pegs), every ``j0``
    (columns modulo ``M``): ``n = M min(depth, L - 3)``.  A grain's entry is the change of its free
    variable: ``dTa`` (``free_variable = "Ta"``) or ``(dTa - dTb) / 2`` (the half-difference).
    """
    L, M = packing.layers, packing.width
    tops = max(0, min(int(depth), L - WHEEL_LAYERS + 1))
    if not tops:
        return sp.csc_array((L * M, 0))
    df = wheel_stencil(packing.angle)
    dt = df[..., 1] if packing.free_variable == "Ta" else (df[..., 1] - df[..., 3]) / 2
    di, dj = np.nonzero(dt)
    rows, cols, vals = [], [], []
    for n, (i0, j0) in enumerate((i0, j0) for i0 in range(tops) for j0 in range(M)):
        rows.append((i0 + di) * M + (j0 - (WHEEL_SLOTS - 1) + dj) % M)
        cols.append(np.full(di.size, n))
        vals.append(dt[di, dj])
    return sp.csc_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(L * M, tops * M))
