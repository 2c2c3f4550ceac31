"""Wheel moves as sparse fixed directions for the coordinate kernel (hexagonal packing, periodic, layer sums).

A wheel changes six contacts in three consecutive layers around one loop of grains and leaves every other
force as it is (a self-stress of that loop), so its chord is cut only by the constraints of those few forces
instead of a light cone down the packing; the packing says which wheels exist (``wheel_moves``). Layer:
chains (reads the model's polytope, feeds the kernels' arrays).
"""

from __future__ import annotations

import numpy as np

__all__ = ["wheel_arrays"]


def wheel_arrays(polytope, depth: int) -> dict:
    """The wheel moves of the top ``depth`` layers and their rows of ``A``, as CSC arrays under the names of
    :class:`~mpiforce.kernels.Move`'s fields (``v_ptr, v_idx, v_val`` for ``V``, shape (d, n); ``av_ptr,
    av_idx, av_val, av_neg_inv`` for ``A V``, shape (m, n)); ValueError for a packing without them."""
    import scipy.sparse as sp
    make = getattr(polytope.packing, "wheel_moves", None)
    if make is None:
        raise ValueError("sampler.wheels applies to the hexagonal packing only")
    V = sp.csc_array(make(depth))
    AV = sp.csc_array(polytope.A @ V)
    # Rounding left by exact cancellations (a wheel changes 18 forces; A V holds them and residues near 1e-16).
    AV.data[np.abs(AV.data) <= 1e-13 * np.abs(AV.data).max(initial=0.0)] = 0.0
    AV.eliminate_zeros()
    V.sort_indices(), AV.sort_indices()
    arrays = {"v_ptr": V.indptr, "v_idx": V.indices, "v_val": V.data, "av_ptr": AV.indptr, "av_idx": AV.indices,
              "av_val": AV.data, "av_neg_inv": -1.0 / AV.data}
    return {name: np.ascontiguousarray(a, dtype=np.float64 if a.dtype.kind == "f" else np.int64)
            for name, a in arrays.items()}
