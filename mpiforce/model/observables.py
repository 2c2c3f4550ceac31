"""Observables of a force network beyond ``W``, as affine maps of ``t`` (rows like those of ``C``)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def horizontal_fluctuation(polytope):
    """The paper's horizontal-force fluctuation variable of every grain, ``(D_fl, d0_fl)``.

    Ostojic and Panja parametrise the fluctuations of the horizontal forces
    on a grain by ``N4 - N3`` (frictionless) and ``T4`` (frictional); in
    docs/model.md's names, per grain ``(i, j)``:

    - hexagonal: ``h[i, j] - h[i, j-1]``, the net horizontal force of its two side contacts;
      between walls a wall's force stands in for the missing neighbour of an
      even layer's edge grain, and an odd layer's edge grain has one side contact only;
    - rectangular: ``Ta[i, j]``, the tangential force of its lower-left contact.

    The packing defines it (:meth:`~mpiforce.model.Packing.horizontal_fluctuation`);
    a packing that defines none (a contact network) gives None.

    Returns
    -------
    D_fl : scipy.sparse.csr_array, shape (L*M, d)
    d0_fl : ndarray, shape (L*M,)
        The variable is ``D_fl t + d0_fl``, flat over ``(i, j)``; NaN in
        ``d0_fl`` where a slot holds no grain.
    """
    return polytope.packing.horizontal_fluctuation(polytope)


def force_rows(P, name: str):
    """``(D_q, d0_q)``: the force ``name`` of every grain slot, flat over ``(i, j)``; shapes (L*M, d), (L*M,).

    For a packing whose rows of ``D`` are its grain slots' forces in the order of ``force_names``
    (the lattices); NaN in ``d0_q`` where the slot has no such force.
    """
    rows = np.arange(P.layers * P.width) * len(P.force_names) + P.force_names.index(name)
    return sp.csr_array(P.D[rows]), P.d0[rows]


def side_force_difference(P):
    """``h[i, j] - h[i, j-1]`` of every grain of a periodic hexagonal packing (docs/model.md)."""
    n = P.layers * P.width
    per = len(P.force_names)
    h = P.D[np.arange(n) * per]
    h0 = P.d0[np.arange(n) * per]
    left = ((np.arange(n).reshape(P.layers, P.width) - 1) % P.width + np.arange(P.layers)[:, None] * P.width)
    left = left.ravel()
    return sp.csr_array(h - h[left]), h0 - h0[left]


def walled_side_forces(P):
    """``right - left`` side force of every grain of a walled box (docs/boundaries.md)."""
    L, M, per = P.layers, P.width, len(P.force_names)
    row = np.arange(L * M * per).reshape(L, M, per)
    exists = np.isfinite(P.d0).reshape(L, M, per)
    h, wall = P.force_names.index("h"), P.force_names.index("wall")
    right = np.where(exists[..., h], row[..., h], np.where(exists[..., wall], row[..., wall], -1))
    left = np.full((L, M), -1)
    left[:, 1:] = np.where(exists[:, :-1, h], row[:, :-1, h], -1)
    left[:, 0] = np.where(exists[:, 0, wall], row[:, 0, wall], -1)
    D = sp.csr_array(P.D)
    d0 = np.nan_to_num(P.d0)

    def pick(rows):
        rows = rows.ravel()
        keep = np.flatnonzero(rows >= 0)
        S = sp.csr_array((np.ones(keep.size), (keep, rows[keep])), shape=(L * M, D.shape[0]))
        return S @ D, S @ d0

    (Dr, dr), (Dl, dl) = pick(right), pick(left)
    present = P.packing.grains().ravel()
    return sp.csr_array(Dr - Dl), np.where(present, dr - dl, np.nan)
