"""Networks built in code: the lattices written as network files, and small piles (the tests' networks).

Each function returns the ``{name: array}`` mapping of a network file
(docs/networks.md), ready for :func:`~mpiforce.store.write_network_file`
or :func:`~mpiforce.model.network_packing` (:func:`hexagonal_walled_network`
also returns where each force and grain sits in the hexagonal kind).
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


def hexagonal_walled_network(layers: int, width: int, walls, pressure: float = 1.0):
    """The hexagonal box between walls (docs/boundaries.md) as a network, each wall contact's force fixed.

    The network file cannot fix a wall's total as the hexagonal kind does, only each wall contact's force:
    ``walls`` gives them, shape (L, 2), the left and the right wall's push on the end grains of layer ``i``
    (read for the even layers only, the ones touching the walls).  They become fixed external forces
    ``(+left, 0)`` and ``(-right, 0)``.  Grains are the kind's present slots in row-major order, at
    ``(x, -i sqrt(3)/2)``, radius 1/2; each contact the kind owns (``HexagonalPacking.contacts``) is listed
    as ``(grain, right neighbour)`` for ``h`` and ``(lower grain, grain)`` for ``a`` and ``b``; the last
    layer's ``a`` and ``b`` are floor pegs pushing along ``(1/2, sqrt(3)/2)`` and ``(-1/2, sqrt(3)/2)``.
    Every top grain carries ``(0, -pressure)``.

    Returns
    -------
    arrays : dict
        The network file's arrays.
    rows : ndarray of int, shape (n_f,)
        For every force of the network (contacts, then supports), its row of the kind's ``D`` (grain
        ``(i, j)``, force ``q`` of ``("h", "a", "b", "wall")`` at ``4 (i M + j) + q``).
    grains : ndarray of int, shape (n,)
        For every grain, its slot ``i M + j`` of the kind's ``(L, M)`` grid.
    """
    from ..model import HexagonalPacking
    L, M = layers, width
    kind = HexagonalPacking(L, M, sides="walls")
    x, has = kind.positions(), kind.contacts()
    slots = np.flatnonzero(kind.grains().ravel())
    index = -np.ones(L * M, int)
    index[slots] = np.arange(len(slots))
    i_of, j_of = np.divmod(slots, M)
    position = np.column_stack([x.ravel()[slots], -i_of * math.sqrt(3) / 2])
    walls = np.asarray(walls, float).reshape(L, 2)
    contacts, c_rows, supports, normals, s_rows = [], [], [], [], []
    for g, (i, j) in enumerate(zip(i_of, j_of, strict=False)):
        slot = i * M + j
        even = i % 2 == 0
        lower = {1: j - 1 if even else j, 2: j if even else j + 1}  # a: lower-left, b: lower-right
        if has[i, j, 0]:
            contacts.append((g, index[slot + 1]))
            c_rows.append(4 * slot)
        for q, peg in ((1, (0.5, math.sqrt(3) / 2)), (2, (-0.5, math.sqrt(3) / 2))):
            if not has[i, j, q]:
                continue
            if i == L - 1:
                supports.append(g)
                normals.append(peg)
                s_rows.append(4 * slot + q)
            else:
                contacts.append((index[(i + 1) * M + lower[q]], g))
                c_rows.append(4 * slot + q)
    external = np.zeros((len(slots), 2))
    external[(i_of == 0), 1] = -pressure
    for i in range(0, L, 2):
        external[index[i * M], 0] += walls[i, 0]
        external[index[i * M + M - 1], 0] -= walls[i, 1]
    arrays = dict(position=position, radius=np.full(len(slots), 0.5), contacts=np.array(contacts).reshape(-1, 2),
                  supports=np.array(supports, int), support_normal=np.array(normals).reshape(-1, 2), external=external)
    return arrays, np.array(c_rows + s_rows), slots
