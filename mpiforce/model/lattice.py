"""The lattice both packings share (docs/model.md, "Lattice, indices and positions")."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError


def lattice_width(layers, width) -> int:
    """Check ``L >= 1`` and ``M`` odd ``>= 3``; returns ``M`` (default ``2 L + 1``)."""
    if not isinstance(layers, (int, np.integer)) or isinstance(layers, bool) or layers < 1:
        raise ParameterError("layers", f"{{layers}} must be an integer >= 1, got {layers!r}")
    width = 2 * int(layers) + 1 if width is None else width
    if not isinstance(width, (int, np.integer)) or isinstance(width, bool) or width < 3 or width % 2 == 0:
        raise ParameterError("width", f"{{width}} must be an odd integer >= 3, got {width!r}")
    return int(width)


def grain_positions(layers: int, width: int) -> np.ndarray:
    """``x`` of grain ``(i, j)``, wrapped into ``[-M/2, M/2)``; shape (L, M)."""
    i = np.arange(layers)[:, None]
    j = np.arange(width)[None, :]
    x = j - (width - 1) / 2 + i / 2
    return (x + width / 2) % width - width / 2


def check_positive(name: str, value, what: str) -> float:
    """A finite number ``> 0``, as a float; ``what`` says why (for the message)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not np.isfinite(value) \
            or value <= 0:
        raise ParameterError(name, f"{{{name}}} must be > 0, got {value!r} ({what})")
    return float(value)


# Magnitudes a force (or the ratio k) may have: the chains square forces and sum the squares over up to
# ~1e15 draws, which stays finite (and away from subnormals) for magnitudes within 1e-100 .. 1e100.
MAGNITUDE_LIMITS = (1e-100, 1e100)


def check_magnitude(name: str, value: float) -> float:
    """``value`` unless it is non-zero and outside :data:`MAGNITUDE_LIMITS` (its squares would overflow or vanish)."""
    low, high = MAGNITUDE_LIMITS
    if value != 0 and not low <= abs(value) <= high:
        raise ParameterError(name, f"{{{name}}} = {value!r} is outside {low:g} .. {high:g} in magnitude: the "
                             "sampler's sums of squared forces would overflow or vanish in double precision "
                             "(choose the unit of force so that it is nearer 1)")
    return value


def check_choice(name: str, value, choices) -> str:
    """One of ``choices`` (strings), as given."""
    if value not in choices:
        raise ParameterError(name, f"{{{name}}} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def translation_invariant_baseline(load, layers: int, width: int) -> np.ndarray:
    """``<W[i, j]>_p = p + i w`` on every grain, shape (L, M): exact where the packing is periodic.

    Without the overload the ensemble is invariant under ``j -> j + 1``, and
    the sum rule ``sum_j W[i, j] = M p + i M w`` then fixes each mean (docs/model.md).
    """
    return np.repeat(load.background(layers)[:, None], width, axis=1)
