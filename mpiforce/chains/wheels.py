"""Seam and wheel moves as sparse fixed directions for the coordinate kernel (hexagonal, periodic, layer sums).

A wheel changes six contacts in three consecutive layers around one loop of grains and leaves every other
force as it is (a self-stress of that loop), so its chord is cut only by the constraints of those few forces
instead of a light cone down the packing.  A seam move is the one neighbour pair of a layer that the cut
sums leave without a coordinate.  The packing says which moves exist (``sparse_moves``); this module says how
many wheels a sampler uses by default (:func:`default_wheels`).  Layer: chains (reads the model's polytope,
feeds the kernels' arrays).
"""

from __future__ import annotations

import numpy as np

__all__ = ["default_wheels", "wheel_arrays"]


def default_wheels(packing) -> int:
    """``sampler.wheels`` when a scene leaves it unset: every layer's wheels where the packing has them in the
    cut sums (``basis = "pairs"``), else 0.

    Measured: hexagonal L = 20, F = 1-30, the cut sums with the seam and every layer's wheels against the
    contacts alone; in the contacts the wheels did not pay (studies/results/speed_hexagonal_seam_wheels.md).
    So a scene in ``basis = "closing"`` samples as before the wheels.
    """
    has = getattr(packing, "has_wheel_moves", False) and getattr(packing, "basis", None) == "pairs"
    return int(packing.layers) if has else 0


def wheel_arrays(polytope, depth: int) -> dict:
    """The packing's sparse moves for ``depth > 0`` (its seam moves, then the wheels of the top ``depth``
    layers) and their rows of ``A``, as CSC arrays under the names of :class:`~mpiforce.kernels.Move`'s fields
    (``v_ptr, v_idx, v_val`` for ``V``, shape (d, n); ``av_ptr, av_idx, av_val, av_neg_inv`` for ``A V``,
    shape (m, n)); ``{}`` for ``depth = 0`` or a packing without such moves; ValueError for wheels on a
    packing without them."""
    import scipy.sparse as sp
    if not depth:
        return {}
    make = getattr(polytope.packing, "sparse_moves", None)
    if make is None:
        raise ValueError("sampler.wheels applies to the hexagonal packing only")
    V = sp.csc_array(make(depth))
    if V.shape[1] == 0:
        return {}
    AV = sp.csc_array(polytope.A @ V)
    # Rounding left by exact cancellations (a wheel changes 18 forces; A V holds them and residues near 1e-16).
    AV.data[np.abs(AV.data) <= 1e-13 * np.abs(AV.data).max(initial=0.0)] = 0.0
    AV.eliminate_zeros()
    V.sort_indices(), AV.sort_indices()
    arrays = {"v_ptr": V.indptr, "v_idx": V.indices, "v_val": V.data, "av_ptr": AV.indptr, "av_idx": AV.indices,
              "av_val": AV.data, "av_neg_inv": -1.0 / AV.data}
    return {name: np.ascontiguousarray(a, dtype=np.float64 if a.dtype.kind == "f" else np.int64)
            for name, a in arrays.items()}
