"""The walled box of the hexagonal packing (docs/boundaries.md): its polytope, layer by layer.

Even layers (``i = 0, 2, ...``) hold ``M`` grains and touch both walls; odd
layers hold ``M - 1`` grains and touch neither.  Free parameters: the
contacts between neighbours in a layer, but for the two next to the walls in
the deepest even layer, which follow from the walls' fixed totals
(:meth:`~mpiforce.model.HexagonalPacking.lateral_force` summed over the
layers).  On a flat floor the last layer's side contacts follow from the
forces crossing vertical cuts (:func:`_walled_crossings`).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from .load import Load
from .polytope import AffineLayer, ForcePolytope, assemble, deepest_interior_point, split_affine

SQRT3 = math.sqrt(3.0)


def walled_polytope(self, load: Load) -> ForcePolytope:
    """The walled box's ensemble under ``load`` (``self``: a :class:`~mpiforce.model.HexagonalPacking` with walls).

    One row of ``A`` per contact, forces per grain ``(h, a, b, wall)`` (and
    ``floor`` on a flat floor), NaN in ``d0`` where a grain lacks that contact
    or the slot holds no grain (docs/boundaries.md).
    """
    L, M, k = self.layers, self.width, self.lateral
    p, w = load.pressure, load.gravity
    d = self.dim
    wall_total = AffineLayer.constant(np.full(M, sum(self.lateral_force(load).tolist())), d)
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
    a_up: AffineLayer | None = None  # the layer above's a and b (from layer 1 on)
    b_up: AffineLayer | None = None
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
            assert a_up is not None and b_up is not None
            bUL = b_up.take(np.arange(-1, M - 1))
            aUR = a_up.take(np.concatenate([np.arange(M - 1), [-1]]))
            W = (SQRT3 / 2) * (bUL + aUR)
        else:  # upper-left (i-1, j), upper-right (i-1, j+1)
            assert a_up is not None and b_up is not None
            bUL = b_up.take(np.concatenate([np.arange(M - 1), [-1]]))
            aUR = a_up.take(np.concatenate([np.arange(1, M), [-1]]))
            W = (SQRT3 / 2) * (bUL + aUR)
        w_rows.append(W.mat)
        passed = W + AffineLayer.constant(np.full(M, w), d) if w else W
        if bottom:
            per_grain.append(_walled_bottom(passed, cut, wall_total, walls_above, zero, even, M, d))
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
            cut = cut + _walled_crossings(self, i, h, a, b, bottom_parity)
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
            low = lower(u)
            if not 0 <= low < (M if (i + 1) % 2 == 0 else M - 1):
                continue
            crossing = (u <= J) != (low <= J_below)
            for j in cuts[crossing]:
                assert (x[i + 1, low] > x[i, u]) == (u <= J[j]), "a cut crossed the wrong way"
                rows.append(j)
                cols.append(u + q * M)
                vals.append(0.5)
    side = J <= inner - 1
    rows += list(cuts[side])
    cols += list(J[side])
    vals += [1.0] * int(side.sum())
    S = sp.csr_array((vals, (rows, cols)), shape=(M, 3 * M))
    return AffineLayer(S @ sp.vstack([h.mat, a.mat, b.mat], format="csr"))
