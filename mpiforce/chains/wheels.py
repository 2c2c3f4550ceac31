"""Seam, wheel and layer-wave moves as sparse fixed directions for the coordinate kernel.

A wheel is a self-stress of a few contacts: in the hexagonal packing (periodic sides, layer sums, pegs) it
changes six contacts in three consecutive layers around one loop of grains; in the rectangular packing the
twelve contacts of a 3 x 3 block of grains (``mpiforce.model.rectangular_wheels``).  It leaves every other
force as it is, so its chord is cut only by the constraints of those few forces instead of a light cone
down the packing.  A seam move is the one neighbour pair of a hexagonal layer that the cut sums leave
without a coordinate.  A layer wave moves every contact of one hexagonal layer at once along one of the
layer's longest waves, which the local moves relax only by diffusion.  The packing says which moves exist
(``sparse_moves``, ``has_wheel_moves``, ``has_layer_modes``); this module says how many a sampler uses by
default (:func:`default_wheels`, :func:`default_layer_modes`).  Layer: chains (reads the model's polytope,
feeds the kernels' arrays).
"""

from __future__ import annotations

import numpy as np

__all__ = ["default_layer_modes", "default_wheels", "wheel_arrays"]

# Every layer's longest waves chorded by default (mode_moves), where the packing has them in the cut sums: at
# least LAYER_MODES, and one per GRAINS_PER_MODE grains of a layer. Measured:
# studies/results/speed_hexagonal_layer_modes.md (2 best at L = 10 and 20, 4 better than 2 at L = 40).
LAYER_MODES = 2
GRAINS_PER_MODE = 20


def default_wheels(packing) -> int:
    """``sampler.wheels`` when a scene leaves it unset: every layer's wheels where the packing has them, except
    in the hexagonal contacts basis (``basis = "closing"``); else 0.

    Measured: hexagonal L = 20, F = 1-30, the cut sums with the seam and every layer's wheels against the
    contacts alone; in the contacts the wheels did not pay (studies/results/speed_hexagonal_seam_wheels.md).
    So a hexagonal scene in ``basis = "closing"`` samples as before the wheels.  Rectangular L = 10, 14 and
    20: every layer's wheels against none, and against the top few layers' only
    (studies/results/speed_rectangular_wheels.md).
    """
    has = bool(getattr(packing, "has_wheel_moves", False)) and getattr(packing, "basis", None) != "closing"
    return int(packing.layers) if has else 0


def default_layer_modes(packing) -> int:
    """``sampler.layer_modes`` when a scene leaves it unset: ``max(LAYER_MODES, M // GRAINS_PER_MODE)`` waves
    where the packing has layer waves, in the cut sums; else 0.

    Under local moves alone (neighbour pairs, wheels) a wave of wavelength ``M / m`` along a layer relaxes by
    diffusion, in a time growing as ``(M / m)^2``, so a wider layer needs more of its longest waves chorded.
    """
    return max(LAYER_MODES, int(packing.width) // GRAINS_PER_MODE) if _cut_sums_with_layer_modes(packing) else 0


def _cut_sums_with_layer_modes(packing) -> bool:
    """Where the defaults turn the layer waves on: a packing with them, in the cut sums."""
    return bool(getattr(packing, "has_layer_modes", False)) and getattr(packing, "basis", None) == "pairs"


def wheel_arrays(polytope, depth: int, modes: int = 0) -> dict:
    """The packing's sparse moves (for ``depth > 0`` its seam moves and the wheels of the top ``depth`` layers,
    then every layer's ``modes`` longest waves) and their rows of ``A``, as CSC arrays under the names of
    :class:`~mpiforce.kernels.Move`'s fields (``v_ptr, v_idx, v_val`` for ``V``, shape (d, n); ``av_ptr,
    av_idx, av_val, av_neg_inv`` for ``A V``, shape (m, n)); ``{}`` for ``depth = modes = 0`` or a packing
    without such moves; ValueError for them on a packing without them."""
    import scipy.sparse as sp
    if not depth and not modes:
        return {}
    make = getattr(polytope.packing, "sparse_moves", None)
    if make is None:
        raise ValueError("sampler.wheels applies to the hexagonal and rectangular packings only")
    V = sp.csc_array(make(depth, modes))
    if V.shape[1] == 0:
        return {}
    AV = sp.csc_array(polytope.A @ V)
    # Rounding left by exact cancellations (a wheel changes 18 forces, 20 in the rectangular packing; A V holds
    # their rows and residues near 1e-16).
    AV.data[np.abs(AV.data) <= 1e-13 * np.abs(AV.data).max(initial=0.0)] = 0.0
    AV.eliminate_zeros()
    V.sort_indices(), AV.sort_indices()
    arrays = {"v_ptr": V.indptr, "v_idx": V.indices, "v_val": V.data, "av_ptr": AV.indptr, "av_idx": AV.indices,
              "av_val": AV.data, "av_neg_inv": -1.0 / AV.data}
    return {name: np.ascontiguousarray(a, dtype=np.float64 if a.dtype.kind == "f" else np.int64)
            for name, a in arrays.items()}
