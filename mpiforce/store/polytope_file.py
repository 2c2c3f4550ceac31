"""The ``.npz`` file of ``mpiforce export``: one ensemble's polytope, readable without mpiforce or the run file.

Arrays (numpy's ``.npz``; ``np.load(path)``):

- ``b`` (m,), ``w0`` (L M,), ``d0`` (n_f,), ``t0`` (d,): the polytope is
  ``{t : A t + b >= 0}``, the vertical forces ``W = C t + w0`` and every
  contact force ``D t + d0``; ``t0`` a point inside;
- ``A`` (m, d), ``C`` (L M, d), ``D`` (n_f, d) dense, or with ``--sparse``
  their CSR parts ``A_data``, ``A_indices``, ``A_indptr``, ``A_shape`` (and
  ``C`` dense beside them where it is small enough, as before CSR parts of
  ``C`` existed);
- ``L``, ``M``; ``x`` (L, M) and ``z`` (L,), the grains' positions and
  depths (``W`` is flat over them, row-major); ``force_names``, the forces of
  ``D`` per grain in order; ``scene``, the scene's TOML text with every
  default filled in.

Dependency rule: numpy and this layer's files; the polytope is duck-typed
(``A``, ``C``, ``D`` sparse, ``b``, ``w0``, ``d0``, ``t0``, ``x``, ``layers``,
``width``, ``force_names``).
"""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from .files import check_writable, written_new
from .lock import OutputLock

DENSE_LIMIT = 5e7  # entries of a dense matrix that export writes without --sparse


def check_dense(size) -> None:
    """Refuse, before anything is built, dense matrices larger than :data:`DENSE_LIMIT` (``size``: a PolytopeSize)."""
    for name, rows in (("A", size.n_constraints), ("C", size.n_grains), ("D", size.n_forces)):
        if rows * size.dim > DENSE_LIMIT:
            raise SceneError(f"export: {name} would be dense {rows} x {size.dim} = {rows * size.dim:.3g} "
                             f"entries > {DENSE_LIMIT:.0e}; use --sparse")


def polytope_arrays(polytope, scene_toml: str, sparse: bool) -> dict:
    """The file's arrays (the module's docstring) of ``polytope``, with the scene's text."""
    P = polytope
    arrays = dict(b=P.b, w0=P.w0, d0=P.d0, t0=P.t0)
    if sparse:
        for name, mat in (("A", P.A.tocsr()), ("C", P.C.tocsr()), ("D", P.D.tocsr())):
            arrays.update({f"{name}_data": mat.data, f"{name}_indices": mat.indices,
                           f"{name}_indptr": mat.indptr, f"{name}_shape": np.array(mat.shape)})
        if P.C.shape[0] * P.C.shape[1] <= DENSE_LIMIT:
            arrays["C"] = P.C.toarray()
    else:
        arrays.update(A=P.A.toarray(), C=P.C.toarray(), D=P.D.toarray())
    arrays.update(npz_description(P, scene_toml))
    return arrays


def npz_description(polytope, scene_toml: str) -> dict:
    """What makes the file readable without the run file: ``L``, ``M``, ``x``, ``z``, ``force_names``, ``scene``."""
    L, M = polytope.layers, polytope.width
    return dict(L=np.int64(L), M=np.int64(M), x=polytope.x, z=np.arange(1, L + 1),
                force_names=np.array(polytope.force_names), scene=np.array(scene_toml))


def write_polytope_file(path, arrays: dict, force: bool, inputs=()) -> None:
    """Write ``arrays`` to ``path`` (checked again under ``PATH.lock``, written to a temporary name and renamed)."""
    with OutputLock(path):  # one writer per output: a second export to it is refused, not interleaved
        check_writable(path, force=force, inputs=list(inputs))  # again, under the lock
        with written_new(path, force) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
