"""The stress response of a hexagonal packing: mean contact forces from the mean ``W``, grain stresses, a Laplacian.

Every contact force is an affine function of the free parameters,
``f = D t + d0``, and so is ``W = C t + w0`` (docs/model.md, "Why it is a
polytope").  A run file stores the chains' means of ``W`` (their Welford
batches), not of ``t`` or of the forces; but a mean is linear, so
``<f> = D <t> + d0`` and ``<W> = C <t> + w0``, and wherever a row of ``D`` lies
in the row space of ``C`` the mean force follows from the mean ``W`` exactly:
``<f> = D C^+ (<W> - w0) + d0`` (:class:`ForcesFromW`).  In the hexagonal
packing with one lateral sum per layer that is every force but those of the
bottom layer (its ``h`` moves only the floor's forces, which no ``W`` sees):
``W[i + 1]`` fixes the second difference of ``h[i]`` along the layer, and the
layer's sum fixes the rest.  With one global lateral sum the layer means of
``h`` are not fixed by ``W``, and those forces come out undetermined (NaN).

The grain stress is the Love-Weber average over a grain's contacts
(Christoffersen, Mehrabadi and Nemat-Nasser, J. Appl. Mech. 48, 339 (1981)):
``sigma = (1 / V) sum_c r_c (x) f_c`` with ``r_c`` from the grain's centre to
the contact (half the unit branch vector) and ``V = sqrt(3) / 2`` the area of a
grain's cell, so ``sigma = (1 / 2V) sum_c N_c n_c n_c`` for normal forces
``N_c`` along the unit normals ``n_c`` (:func:`grain_stress`).  The external
load on a top grain and a peg's force count as contacts of the grain.  At the
uniform state (``a = b = p / sqrt(3)``, ``h = k p / sqrt(3)``) this gives
``sigma_zz = p`` and ``sigma_xx = (2 k + 1) p / 3``, as docs/model.md states.

Isotropic elasticity without body force makes the trace harmonic,
``laplacian(sigma_xx + sigma_zz) = 0`` (the Beltrami-Michell compatibility
condition in two dimensions; Timoshenko and Goodier, "Theory of Elasticity",
1951, sec. 17).  :func:`smoothed_laplacian` tests it on the grains: the
Laplacian of the field coarse-grained with a Gaussian of width ``w``, which
is the field summed against the Laplacian of the Gaussian (so no noisy
finite difference is taken).

Signs and coordinates as :mod:`~mpiforce.analysis.elastic_slab`: ``x`` to the
right, ``z`` down, compression positive.  Grain ``(i, j)``'s centre is at depth
``(i + 1/2) h`` below the top cut (the line where the external load enters,
``h = sqrt(3) / 2``), so the cut above layer ``z = i + 1`` is at ``(z - 1) h``:
the depth ``s`` at which :mod:`~mpiforce.analysis.elasticity` reads ``G``.

Dependency rule: numpy, scipy; a :class:`~mpiforce.model.ForcePolytope` as input.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CELL_AREA", "ForcesFromW", "grain_depths", "grain_stress", "smoothed_laplacian", "uniform_forces"]

SQRT3 = math.sqrt(3.0)
CELL_AREA = SQRT3 / 2  # area of a grain's cell in the hexagonal packing, in grain spacings squared
_N = {  # unit normals (x, z down) from a grain to each of its contacts
    "right": (1.0, 0.0), "left": (-1.0, 0.0),
    "lower_left": (-0.5, SQRT3 / 2), "lower_right": (0.5, SQRT3 / 2),
    "upper_right": (0.5, -SQRT3 / 2), "upper_left": (-0.5, -SQRT3 / 2),
    "up": (0.0, -1.0), "down": (0.0, 1.0),
}


def _check_packing(polytope):
    pk = polytope.packing
    if pk.kind != "hexagonal" or pk.walls or pk.flat:
        raise ValueError("the stress response is written for the hexagonal packing with periodic sides on pegs; "
                         f"this one is {pk.kind}" + (", walls" if pk.kind == "hexagonal" and pk.walls else "")
                         + (", flat floor" if pk.kind == "hexagonal" and pk.flat else ""))


class ForcesFromW:
    """The mean contact forces implied by a mean ``W``: ``<f> = D C^+ (<W> - w0) + d0`` where determined.

    Parameters
    ----------
    polytope : ForcePolytope
        The (loaded) hexagonal ensemble, periodic sides, pegs (its ``C``, ``w0``, ``D``, ``d0``).
    tol : float
        A force counts as determined where its row of ``D`` leaves the row space of ``C`` by at most
        ``tol`` times the row's norm.

    Attributes
    ----------
    determined : ndarray of bool, shape (L, M, 3)
        Which forces ``(h, a, b)`` of every grain follow from ``W``.
    """

    def __init__(self, polytope, tol: float = 1e-8):
        _check_packing(polytope)
        self.L, self.M = polytope.x.shape
        C = polytope.C.toarray()
        D = polytope.D.toarray()
        self.w0, self.d0 = np.asarray(polytope.w0, dtype=float), np.asarray(polytope.d0, dtype=float)
        U, s, Vt = np.linalg.svd(C, full_matrices=False)
        rank = int(np.sum(s > s.max() * 1e-10)) if s.size else 0
        V = Vt[:rank].T                                      # (d, r): the row space of C
        off = D - (D @ V) @ V.T                              # the part of each force C cannot see
        norm = np.linalg.norm(D, axis=1)
        self.determined = (np.linalg.norm(off, axis=1) <= tol * np.maximum(norm, 1.0)).reshape(self.L, self.M, -1)
        # D C^+ = D V S^-1 U^T, restricted to rank r
        self._map = (D @ V) @ (U[:, :rank] / s[:rank]).T     # (n_forces, L M)

    def __call__(self, W):
        """Mean forces ``(h, a, b)`` of every grain from a mean ``W`` of shape (L, M); NaN where not determined.

        Returns
        -------
        ndarray, shape (L, M, 3)
        """
        W = np.asarray(W, dtype=float).ravel()
        f = self._map @ (W - self.w0) + self.d0
        f = f.reshape(self.L, self.M, -1)
        return np.where(self.determined, f, np.nan)


def uniform_forces(polytope):
    """The forces ``(h, a, b)`` at the polytope's strictly interior point ``t0``, shape (L, M, 3).

    For the reference ensemble (``F = 0``) with periodic sides this is the
    uniform state, which is also its exact mean (translation invariance makes
    every mean independent of ``j``; the layer's sum fixes ``<h>``, the mirror
    ``<a> = <b>``).  For a loaded ensemble it is the lattice-line response:
    the overload runs down the two lattice lines (docs/model.md).
    """
    _check_packing(polytope)
    L, M = polytope.x.shape
    return (polytope.D @ polytope.t0 + polytope.d0).reshape(L, M, -1)


def grain_stress(forces, top=None, cell_area: float = CELL_AREA):
    """Love-Weber stress ``(sigma_xx, sigma_xz, sigma_zz)`` of every grain from its contact forces.

    Parameters
    ----------
    forces : ndarray, shape (L, M, 3)
        ``(h, a, b)`` of every grain (docs/model.md): ``h`` to the right
        neighbour, ``a`` to the lower-left, ``b`` to the lower-right one (the
        last layer's to the pegs).  NaN propagates.
    top : ndarray, shape (M,), optional
        The external vertical load on each top grain (``p``, ``p + F`` on the
        loaded one); for a difference of two states, the difference of loads.
        Without it the top layer's stress leaves out the load.
    cell_area : float

    Returns
    -------
    ndarray, shape (3, L, M)
        ``sigma_xx, sigma_xz, sigma_zz``, compression positive, force per grain spacing.
    """
    f = np.asarray(forces, dtype=float)
    L, M, _ = f.shape
    h, a, b = f[..., 0], f[..., 1], f[..., 2]
    left = np.roll(h, 1, axis=1)                          # h[i, j-1]: the left neighbour's contact
    zeros = np.zeros((1, M))
    upper_right = np.vstack([zeros, np.roll(a, -1, axis=1)[:-1]])  # a[i-1, j+1]
    upper_left = np.vstack([zeros, b[:-1]])                        # b[i-1, j]
    parts = [(h, "right"), (left, "left"), (a, "lower_left"), (b, "lower_right"),
             (upper_right, "upper_right"), (upper_left, "upper_left")]
    if top is not None:
        parts.append((np.vstack([np.asarray(top, dtype=float)[None, :], np.zeros((L - 1, M))]), "up"))
    out = np.zeros((3, L, M))
    for N, where in parts:
        nx, nz = _N[where]
        out[0] += N * nx * nx
        out[1] += N * nx * nz
        out[2] += N * nz * nz
    return out / (2 * cell_area)


def grain_depths(layers: int, spacing: float = SQRT3 / 2) -> np.ndarray:
    """Depth of each layer's grain centres below the top cut, ``(i + 1/2) h``, shape (L,)."""
    return (np.arange(layers) + 0.5) * spacing


def smoothed_laplacian(values, x, z, centres, width: float, period: float | None = None,
                       cell_area: float = CELL_AREA):
    """Laplacian of ``values`` coarse-grained with a Gaussian of standard deviation ``width``, at ``centres``.

    ``lap(c) = sum_g A f_g lap K(r_g - c)``, ``K(r) = exp(-r^2 / 2 w^2) / (2 pi w^2)``,
    ``lap K = K (r^2 - 2 w^2) / w^4``, ``A`` the area of a grain's cell: the
    Laplacian of the coarse-grained field ``sum_g A f_g K(r - r_g)``.  It is
    zero for a harmonic field where the Gaussian lies inside the packing (up to
    the sum's discretisation, small for ``w`` of a few spacings).

    Parameters
    ----------
    values, x, z : ndarray, shape (n,)
        The field on the grains and their positions; NaN values are left out.
    centres : ndarray, shape (q, 2)
        ``(x, z)`` where the Laplacian is wanted.
    width : float
    period : float, optional
        Periodic in ``x`` with this period (minimum image).
    cell_area : float

    Returns
    -------
    ndarray, shape (q,)
    """
    v, x, z = (np.asarray(a, dtype=float).ravel() for a in (values, x, z))
    keep = np.isfinite(v) & np.isfinite(x)
    v, x, z = v[keep], x[keep], z[keep]
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    dx = x[None, :] - c[:, :1]
    if period is not None:
        dx = dx - period * np.round(dx / period)
    r2 = dx ** 2 + (z[None, :] - c[:, 1:]) ** 2
    w2 = width * width
    lap_k = np.exp(-r2 / (2 * w2)) / (2 * np.pi * w2) * (r2 - 2 * w2) / (w2 * w2)
    return cell_area * lap_k @ v
