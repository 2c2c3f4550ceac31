"""The hexagonal packing with periodic sides (docs/model.md): its polytope, layer by layer.

One lateral sum per layer (the default: ``M - 1`` free parameters a layer,
``d = L (M - 1)``: with ``basis = "pairs"`` the layer's cut sums ``u[i, j] =
h[i, 0] + ... + h[i, j]``, so ``h[i, j] = u[i, j] - u[i, j-1]`` and ``h[i,
M-1] = S_i - u[i, M-2]``; with ``"closing"`` the contacts ``h[i, 0..M-2]``,
``h[i, M-1]`` from the layer's sum ``S_i``) or one global sum (every ``h`` but
the last, ``d = L M - 1``); ``3 L M`` rows.  The
sums are :meth:`~mpiforce.model.HexagonalPacking.lateral_force` over a
layer's grains.  On a flat floor the bottom layer's side contacts follow
from the forces crossing a vertical cut (docs/boundaries.md, "Flat floor").
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from .load import Load
from .polytope import AffineLayer, ForcePolytope, LiftedForm, assemble, deepest_interior_point, slack_map, split_affine

SQRT3 = math.sqrt(3.0)


def periodic_polytope(self, load: Load) -> ForcePolytope:
    """The periodic packing's ensemble under ``load`` (``self``: a :class:`~mpiforce.model.HexagonalPacking`).

    ``A`` has shape ``(3 L M, d)``, forces per grain ``(h, a, b)`` (and
    ``floor`` on a flat floor); the forces are propagated layer by layer as
    sparse affine maps of ``t``.
    """
    L, M = self.layers, self.width
    flat = self.flat
    nfree = M if self.lateral_sum == "global" else M - 1
    d = self.dim
    per_grain, w_rows = _propagate(self, load, d)
    D, d0 = assemble(per_grain, d)
    C, w0 = split_affine(sp.vstack(w_rows, format="csr"), d)
    exists = self.contacts().ravel()
    # The slacks are the forces that exist (all of them with periodic sides on pegs).
    lifted = LiftedForm.from_layers(_propagate(self, load, d, lifted=True)[0], d,
                                    lambda F, f0: (F[exists], f0[exists]))
    if not flat:
        t0 = np.repeat(self.lateral_force(load), nfree)[:d]
        if self.basis == "pairs":  # the cut sums of the uniform h: (j + 1) h_i
            t0 = t0 * np.tile(np.arange(1.0, nfree + 1), self.layers)
        return ForcePolytope(A=sp.csc_array(D), b=d0.copy(), C=C, w0=w0, D=D, d0=d0, t0=t0,
                             x=self.positions(), packing=self, load=load,
                             W_from_slack=slack_map(*_W_from_forces(self, load), C, w0),  # type: ignore[call-arg]
                             lifted=lifted)
    d0 = np.where(exists, d0, np.nan)
    A, b = sp.csc_array(D[exists]), d0[exists]
    t0 = _flat_interior_point(self, A, b, load)
    E, e0 = _W_from_forces(self, load)
    row_of = np.cumsum(exists) - 1  # slack row of each existing force
    E = sp.csr_array(E)
    E = sp.csr_array((E.data, row_of[E.indices], E.indptr), shape=(L * M, int(exists.sum())))
    return ForcePolytope(A=A, b=b, C=C, w0=w0, D=D, d0=d0, t0=t0, x=self.positions(), packing=self,
                         load=load, W_from_slack=slack_map(E, e0, C, w0), lifted=lifted)


def _propagate(self, load: Load, d: int, lifted: bool = False) -> tuple:
    """Every grain's forces and ``W``, layer by layer: ``(per_grain, w_rows)``.

    As affine functions of ``t`` (``AffineLayer`` objects of ``d + 1`` columns), or with ``lifted`` of
    :class:`~mpiforce.model.polytope.LiftedForm`'s ``z = (t, f)``: each layer's forces in its own
    parameters and the force variables of the layer above (``w_rows`` then unused).
    """
    L, M = self.layers, self.width
    w = load.gravity
    per = len(self.force_names)
    n = d + per * L * M if lifted else d  # lifted: t, then every grain's forces
    one_sum = self.lateral_sum == "global"
    flat = self.flat
    nfree = M if one_sum else M - 1
    sums = self.lateral_force(load, grains=M)
    total = sum(sums.tolist())
    per_grain, w_rows = [], []
    a_up: AffineLayer | None = None  # the layer above's a and b (from layer 1 on)
    b_up: AffineLayer | None = None
    zero = AffineLayer.constant(np.zeros(M), n)
    cut = zero  # flat floor: sum over the layers above of h[i, j] + a[i, j+1] / 2, the forces crossing cut j
    for i in range(L):
        bottom = flat and i == L - 1
        if i == 0:
            W = AffineLayer.constant(load.top(M), n)
            aUR = bUL = zero
        else:
            assert a_up is not None and b_up is not None
            aUR = a_up.shift(1)
            bUL = b_up
            W = (SQRT3 / 2) * (bUL + aUR)
        w_rows.append(W.mat)
        passed = W + AffineLayer.constant(np.full(M, w), n) if w else W
        if bottom:
            # No force reaches the floor sideways, so each bottom grain's x-balance fixes
            # h[j] - h[j-1] = -(aUR - bUL) / 2; summed over the grains left of a cut (and by the balance
            # of everything above), h[L-1, j] = c - cut[j], with c from the lateral sum (a constant:
            # every layer passes sum_j a = (sum_j W + M w) / sqrt(3) down, whatever t is).
            a_sums = sum((float(np.sum(load.top(M))) + i2 * M * w + M * w) / SQRT3 for i2 in range(L - 1))
            c = (total + 0.5 * a_sums) / M  # the same with layer sums: their total
            h = AffineLayer.constant(np.full(M, c), n) - cut
            per_grain.append([h, zero, zero, passed])
            break
        if one_sum and (flat or i < L - 1):
            # Every h of the layer is a parameter.
            h = AffineLayer(sp.csr_array((np.ones(M), (np.arange(M), i * M + np.arange(M))), shape=(M, n + 1)))
        elif one_sum:
            # The very last h closes the global sum: total minus every other parameter.
            rows = np.concatenate([np.arange(M - 1), np.full(d, M - 1), [M - 1]])
            cols = np.concatenate([i * M + np.arange(M - 1), np.arange(d), [n]])
            vals = np.concatenate([np.ones(M - 1), -np.ones(d), [total]])
            h = AffineLayer(sp.csr_array((vals, (rows, cols)), shape=(M, n + 1)))
        elif self.basis == "pairs":
            # Parameter i*(M-1)+j is the cut sum u[j] = h[0] + ... + h[j]: h[j] = u[j] - u[j-1], h[M-1] = sum - u[M-2].
            k = i * nfree + np.arange(nfree)
            rows = np.concatenate([np.arange(nfree), np.arange(1, M), [M - 1]])
            cols = np.concatenate([k, k, [n]])
            vals = np.concatenate([np.ones(nfree), -np.ones(nfree), [sums[i]]])
            h = AffineLayer(sp.csr_array((vals, (rows, cols)), shape=(M, n + 1)))
        else:
            lateral_sum = sums[i]
            # h[i, j] for j < M-1 is parameter i*(M-1)+j; h[i, M-1] = sum - others.
            rows = np.concatenate([np.arange(nfree), np.full(nfree, M - 1), [M - 1]])
            cols = np.concatenate([i * nfree + np.arange(nfree), i * nfree + np.arange(nfree), [n]])
            vals = np.concatenate([np.ones(nfree), -np.ones(nfree), [lateral_sum]])
            h = AffineLayer(sp.csr_array((vals, (rows, cols)), shape=(M, n + 1)))
        dh = h - h.shift(-1)
        skew = 0.5 * (aUR - bUL) + dh
        a = passed * (1 / SQRT3) + skew
        b = passed * (1 / SQRT3) - skew
        per_grain.append([h, a, b, zero] if flat else [h, a, b])
        if flat:
            cut = cut + h + 0.5 * a.shift(1)
        if lifted:  # the layer's a and b as variables: the next layer's forces are local in them
            a_up, b_up = (LiftedForm.force_variables(d + per * i * M + q, M, per, n) for q in (1, 2))
        else:
            a_up, b_up = a, b
    return per_grain, w_rows


def _flat_interior_point(self, A, b, load: Load) -> np.ndarray:
    """The deepest point of a flat-floor ensemble (one LP), or a one-line error where there is none.

    On a flat floor the uniform ``h`` is not inside for a large overload: the two lattice lines
    push their feet apart, and the bottom layer's side contacts between them would have to pull.
    """
    t0, margin = deepest_interior_point(A, b)
    if not margin > 1e-9 * (load.pressure + abs(load.overload) + load.gravity * self.layers):
        raise self._no_flat_network(load)
    return t0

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


# A wheel: the self-stress of one loop, (layer, column, sign) offsets in the contacts h from its corner (i0, j0).
WHEEL = ((0, 1, -1), (0, 2, 1), (1, 0, 1), (1, 2, -1), (2, 0, -1), (2, 1, 1))


def wheel_moves(self, depth: int) -> sp.csc_array:
    """The wheel moves with a corner in the top ``depth`` layers, as directions in ``t``, shape (d, n).

    A wheel at corner ``(i0, j0)`` adds ``-1, +1`` to ``h[i0, j0+1], h[i0, j0+2]``, ``+1, -1`` to
    ``h[i0+1, j0], h[i0+1, j0+2]`` and ``-1, +1`` to ``h[i0+2, j0], h[i0+2, j0+1]`` (columns modulo
    ``M``): every layer's sum and every grain's balance hold, and only the 18 forces of those three layers
    change (the self-stress of one loop of the contact network), so a chord along it is cut by 18 rows.
    Corners ``i0 = 0 .. min(depth, L - 2) - 1``, every ``j0``: ``n = M min(depth, L - 2)``.  Periodic sides,
    one lateral sum per layer, pegs (``ValueError`` otherwise).
    """
    if not self.has_wheel_moves:
        raise ValueError("wheel moves are built for the hexagonal packing with periodic sides, one lateral sum "
                         "per layer and pegs")
    L, M = self.layers, self.width
    corners = max(0, min(int(depth), L - 2))
    dh = np.zeros((corners * M, L, M))
    for i0 in range(corners):
        for j0 in range(M):
            for di, dj, sign in WHEEL:
                dh[i0 * M + j0, i0 + di, (j0 + dj) % M] += sign
    return _in_t(self, dh)


def sparse_moves(self, wheels: int, modes: int = 0) -> sp.csc_array:
    """The fixed moves a coordinate sweep ends with, as directions in ``t``, shape (d, n).

    For ``wheels > 0``: every layer's seam pair in the cut sums (:func:`seam_moves`), then the wheels with a
    corner in the top ``wheels`` layers (:func:`wheel_moves`); then, for ``modes > 0``, every layer's
    ``modes`` longest waves (:func:`mode_moves`).  None (``n = 0``) for zeros; ``ValueError`` for a packing
    without them.
    """
    parts = [sp.csc_array((self.dim, 0))]
    if wheels:
        wheel = wheel_moves(self, wheels)  # first: its ValueError is the one for a packing without them
        parts += [seam_moves(self), wheel]
    if modes:
        parts.append(mode_moves(self, modes))
    return sp.hstack(parts, format="csc")


def seam_moves(self) -> sp.csc_array:
    """The seam pair's move of every layer, as directions in ``t``, shape (d, n).

    In the cut sums (``basis = "pairs"``) a coordinate step moves ``h[i, j]`` against ``h[i, j+1]`` for ``j <
    M - 1``; the pair across the seam, ``h[i, M-1]`` against ``h[i, 0]``, has no coordinate of its own (a step
    along it moves every ``u[i, j]`` of the layer at once).  This adds it: ``+1`` to ``h[i, M-1]``, ``-1`` to
    ``h[i, 0]``, so that every neighbour pair of a layer has its move and the layer has no seam.  ``n = L`` in
    the cut sums; none (``n = 0``) in the contacts basis, whose coordinate ``h[i, 0]`` is that move already.
    Periodic sides, one lateral sum per layer, pegs (``ValueError`` otherwise).
    """
    if not self.has_wheel_moves:
        raise ValueError("seam moves are built for the hexagonal packing with periodic sides, one lateral sum "
                         "per layer and pegs")
    L, M = self.layers, self.width
    if self.basis != "pairs":
        return sp.csc_array((L * (M - 1), 0))
    dh = np.zeros((L, L, M))
    dh[np.arange(L), np.arange(L), M - 1] = 1.0
    dh[np.arange(L), np.arange(L), 0] = -1.0
    return _in_t(self, dh)


def mode_moves(self, modes: int) -> sp.csc_array:
    """The longest waves of every layer's contacts, as directions in ``t``, shape (d, n).

    Mode ``m = 1 .. modes`` of layer ``i`` adds ``cos(2 pi m j / M)``, and another ``sin(2 pi m j / M)``, to
    ``h[i, j]`` for every ``j``: the layer's sum holds (``h[i, M-1]`` absorbs the rounding), and the chord is
    cut by the layer's forces and every force below it.  A neighbour pair or a wheel moves a contact by one
    grain, so a wave of wavelength ``M / m`` along a layer relaxes by diffusion under those moves alone, in
    about ``(M / (2 pi m))^2`` of their times; a chord along the wave moves it at once (the long-wavelength
    moves of multigrid Monte Carlo, Goodman and Sokal 1989).  ``n = 2 L min(modes, (M - 1) // 2)``.
    Periodic sides, one lateral sum per layer, pegs (``ValueError`` otherwise).
    """
    if not self.has_wheel_moves:
        raise ValueError("layer modes are built for the hexagonal packing with periodic sides, one lateral sum "
                         "per layer and pegs")
    L, M = self.layers, self.width
    K = max(0, min(int(modes), (M - 1) // 2))
    phase = 2 * np.pi * np.outer(np.arange(1, K + 1), np.arange(M)) / M  # (K, M)
    waves = np.concatenate([np.cos(phase), np.sin(phase)])  # (2K, M)
    dh = np.zeros((L, 2 * K, L, M))
    dh[np.arange(L), :, np.arange(L), :] = waves
    return _in_t(self, dh.reshape(L * 2 * K, L, M))


def _in_t(self, dh) -> sp.csc_array:
    """Moves given as changes of the contacts, ``dh`` of shape (n, L, M) with zero layer sums, as directions in
    ``t``, shape (d, n): the contacts ``h[i, j < M-1]`` ("closing"), or their cut sums ("pairs")."""
    n, L, M = dh.shape
    dt = np.cumsum(dh, axis=2) if self.basis == "pairs" else dh
    return sp.csc_array(dt[:, :, :M - 1].reshape(n, L * (M - 1)).T)
