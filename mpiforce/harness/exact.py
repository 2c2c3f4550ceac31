"""Exact answers computed independently of the samplers: the centroid of a small polytope."""

from __future__ import annotations

from math import factorial

import numpy as np


def exact_centroid(A, b, t0):
    """Centroid and volume of ``{t : A t + b >= 0}`` by exact cone decomposition.

    The vertices come from qhull's halfspace intersection; the hull's
    triangulated facets, each coned to the interior point ``t0``, tile the
    polytope, so the volume-weighted simplex centroids give the exact
    centroid (no Delaunay of degenerate vertex sets).  Practical up to
    ``d`` of about 6-8.

    Parameters
    ----------
    A : array_like, shape (m, d)
        Dense.
    b : array_like, shape (m,)
    t0 : array_like, shape (d,)
        A strictly interior point.

    Returns
    -------
    centroid : ndarray, shape (d,)
    volume : float
    """
    from scipy.spatial import ConvexHull, HalfspaceIntersection
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    d = A.shape[1]
    hs = np.hstack([-A, -b[:, None]])  # qhull wants H x + h <= 0
    V = HalfspaceIntersection(hs, np.asarray(t0, float)).intersections
    V = np.unique(np.round(V, 11), axis=0)
    hull = ConvexHull(V, qhull_options="QJ")  # joggle: vertices of these polytopes are degenerate
    total, moment = 0.0, np.zeros(d)
    for simplex in hull.simplices:
        P = V[simplex]
        vol = abs(np.linalg.det(P - t0)) / factorial(d)
        total += vol
        moment += vol * (t0 + P.sum(axis=0)) / (d + 1)
    return moment / total, total


def exact_mean_W(polytope):
    """``<W>`` of every grain of a small ensemble, exactly (from its centroid); shape (L, M)."""
    c, _ = exact_centroid(polytope.A.toarray(), polytope.b, polytope.t0)
    return polytope.W(c)
