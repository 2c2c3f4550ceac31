"""Observables of a force network beyond ``W``, as affine maps of ``t`` (rows like those of ``C``)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def horizontal_fluctuation(polytope):
    """The paper's horizontal-force fluctuation variable of every grain, ``(D_fl, d0_fl)``.

    Ostojic and Panja parametrise the fluctuations of the horizontal forces
    on a grain by ``N4 - N3`` (frictionless) and ``T4`` (frictional); in
    MODEL.md's names, per grain ``(i, j)``:

    - hexagonal: ``h[i, j] - h[i, j-1]``, the net horizontal force of its two side contacts;
    - rectangular: ``Ta[i, j]``, the tangential force of its lower-left contact.

    Returns
    -------
    D_fl : scipy.sparse.csr_array, shape (L*M, d)
    d0_fl : ndarray, shape (L*M,)
        The variable is ``D_fl t + d0_fl``, flat over ``(i, j)``.
    """
    P = polytope
    n = P.layers * P.width
    per = len(P.force_names)
    if P.packing.kind == "hexagonal":
        h = P.D[np.arange(n) * per]
        h0 = P.d0[np.arange(n) * per]
        left = ((np.arange(n).reshape(P.layers, P.width) - 1) % P.width + np.arange(P.layers)[:, None] * P.width)
        left = left.ravel()
        return sp.csr_array(h - h[left]), h0 - h0[left]
    ta = P.force_names.index("Ta")
    return sp.csr_array(P.D[np.arange(n) * per + ta]), P.d0[np.arange(n) * per + ta]
