"""Networks built in code: the lattices written as network files, and small piles (the tests' networks).

Each function returns the ``{name: array}`` mapping of a network file
(docs/networks.md), ready for :func:`~mpiforce.store.write_network_file`
or :func:`~mpiforce.model.network_packing`.
"""

from __future__ import annotations

import math

import numpy as np


def rectangular_network(layers: int, width: int, angle: float = 45.0, pressure: float = 1.0) -> dict:
    """The rectangular lattice (docs/model.md's geometry) as a network.

    Periodic in ``x``, pegs below, the top load external.

    Grain ``(i, j)`` is grain ``i M + j`` at ``x = j - (M-1)/2 + i/2`` (wrapped),
    ``y = -i tan(angle) / 2``.  Each grain's two lower contacts are listed
    as ``(lower grain, upper grain)``, lower-left first, so that their
    ``N, T`` are the lattice's ``Na, Ta`` and ``Nb, Tb``; the bottom layer's
    are supports with normals ``(cos, sin)`` and ``(-cos, sin)``, in the same
    order.  Every grain of layer 0 has the external force ``(0, -p)``.
    """
    L, M = layers, width
    th = math.radians(angle)
    c, s = math.cos(th), math.sin(th)
    i, j = np.divmod(np.arange(L * M), M)
    x = (j - (M - 1) / 2 + i / 2 + M / 2) % M - M / 2
    position = np.column_stack([x, -i * math.tan(th) / 2])
    contacts, supports, normals = [], [], []
    for g in range(L * M):
        gi, gj = divmod(g, M)
        if gi < L - 1:
            contacts += [((gi + 1) * M + (gj - 1) % M, g), ((gi + 1) * M + gj, g)]
        else:
            supports += [g, g]
            normals += [(c, s), (-c, s)]
    external = np.zeros((L * M, 2))
    external[:M, 1] = -pressure
    return dict(position=position, radius=np.full(L * M, 1 / (4 * c)), contacts=np.array(contacts).reshape(-1, 2),
                supports=np.array(supports), support_normal=np.array(normals), external=external,
                periodic_x=np.float64(M))


def pile_network(rows, pressure: float = 1.0, gravity: float = 0.0, radii=None, side_contacts: bool = True) -> dict:
    """An open hexagonal pile: row ``k`` holds ``rows[k]`` grains, centred, the bottom row on two pegs each.

    Neighbouring grains (centres one spacing apart) touch; with
    ``side_contacts = False`` the horizontal contacts are left out.  The
    pegs push along ``(1/2, sqrt(3)/2)`` and ``(-1/2, sqrt(3)/2)``.  The top
    row carries ``pressure`` and every grain its weight ``gravity``.

    Parameters
    ----------
    rows : sequence of int
    radii : array_like, optional
        One radius per grain (default 1/2); only torques feel it.
    """
    pos = np.array([(j - (m - 1) / 2, -k * math.sqrt(3) / 2) for k, m in enumerate(rows) for j in range(m)])
    n = len(pos)
    gap = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
    a, b = np.nonzero(np.triu(np.abs(gap - 1) < 1e-9, 1))
    keep = side_contacts | (np.abs(pos[a, 1] - pos[b, 1]) > 1e-9)
    bottom = np.flatnonzero(np.abs(pos[:, 1] - pos[:, 1].min()) < 1e-9)
    normals = [(0.5, math.sqrt(3) / 2), (-0.5, math.sqrt(3) / 2)] * len(bottom)
    external = np.zeros((n, 2))
    external[:, 1] = -gravity
    external[:rows[0], 1] -= pressure
    return dict(position=pos, radius=np.full(n, 0.5) if radii is None else np.asarray(radii, float),
                contacts=np.column_stack([a[keep], b[keep]]), supports=np.repeat(bottom, 2),
                support_normal=np.array(normals), external=external)
