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


def vertex_centroid(A, b, tol=1e-9):
    """Centroid and volume of a small ``{t : A t + b >= 0}`` from its vertices, by brute force.

    A second exact route, independent of :func:`exact_centroid`'s halfspace
    intersection and facet coning: every choice of ``d`` rows whose
    equalities meet in one point is solved, the points that satisfy all rows
    are the vertices, and a Delaunay triangulation of the vertices tiles the
    polytope into simplices whose centroids are averaged by volume.  The cost
    grows as ``C(m, d)``; meant for ``d <= 4`` and ``m`` of a few dozen.

    Parameters
    ----------
    A : array_like, shape (m, d)
    b : array_like, shape (m,)
    tol : float
        A point is feasible where ``A t + b >= -tol (|b| + |A| |t|)``.

    Returns
    -------
    centroid : ndarray, shape (d,)
    volume : float
    """
    from itertools import combinations

    from scipy.spatial import Delaunay
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    m, d = A.shape
    vertices = []
    for rows in combinations(range(m), d):
        sub = A[list(rows)]
        if abs(np.linalg.det(sub)) < 1e-12:
            continue
        t = np.linalg.solve(sub, -b[list(rows)])
        if np.all(A @ t + b >= -tol * (np.abs(b) + np.abs(A) @ np.abs(t))):
            vertices.append(t)
    V = np.unique(np.round(np.array(vertices), 10), axis=0)
    if d == 1:
        lo, hi = V.min(), V.max()
        return np.array([(lo + hi) / 2]), float(hi - lo)
    tri = Delaunay(V)
    total, moment = 0.0, np.zeros(d)
    for simplex in tri.simplices:
        P = V[simplex]
        vol = abs(np.linalg.det(P[1:] - P[0])) / factorial(d)
        total += vol
        moment += vol * P.mean(axis=0)
    return moment / total, total
