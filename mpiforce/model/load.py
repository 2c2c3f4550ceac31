"""The loads on a packing (docs/model.md, "Loads and units" and "Gravity"; a network's: docs/networks.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ParameterError
from .lattice import check_magnitude


@dataclass(frozen=True)
class Load:
    """Pressure ``p`` on every top grain, the overload ``F`` on the centre one, weight ``w`` per grain.

    ``F = 0`` is the reference ensemble (:meth:`reference`).  Forces are
    in the units of ``p``; ``F > -p`` so that the loaded grain is pushed,
    not pulled.

    Attributes
    ----------
    overload, pressure, gravity : float
        ``F``, ``p`` and ``w`` of docs/model.md.
    """

    overload: float
    pressure: float = 1.0
    gravity: float = 0.0

    def __post_init__(self):
        for name in ("overload", "pressure", "gravity"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(name, f"{{{name}}} must be a finite number, got {value!r}")
            object.__setattr__(self, name, check_magnitude(name, float(value)))
        p, F, w = self.pressure, self.overload, self.gravity
        if p < 0:
            raise ParameterError("pressure", f"{{pressure}} must be >= 0, got {p!r}")
        if w < 0:
            raise ParameterError("gravity", f"{{gravity}} must be >= 0, got {w!r}")
        if p == 0 and w == 0:
            raise ParameterError("pressure",
                                 "{pressure} and {gravity} are both zero: nothing holds the packing together")
        if F != 0 and F <= -p:
            raise ParameterError("overload", f"{{overload}} = {F!r} must be > -{{pressure}} = {-p!r}: the loaded "
                                 "grain would be pulled, and normal forces are repulsive")

    def reference(self) -> Load:
        """The same load without the overload: the reference ensemble of ``G``."""
        return replace(self, overload=0.0)

    def top(self, width: int) -> np.ndarray:
        """External vertical load on each grain of the top layer, shape (width,)."""
        load = np.full(width, self.pressure)
        load[(width - 1) // 2] += self.overload
        return load

    def background(self, layers: int) -> np.ndarray:
        """Mean load from above on a grain of each layer without the overload, ``p + i w``; shape (layers,)."""
        return self.pressure + np.arange(layers) * self.gravity


@dataclass(frozen=True)
class NetworkLoad:
    """The network's external forces, plus a downward overload ``F`` on grain ``grain``.

    ``F = 0`` is the reference ensemble (:meth:`reference`).

    Attributes
    ----------
    overload : float
        ``F``, downward (a negative ``F`` pulls the grain up).
    grain : int
        The loaded grain's index (checked against the network by the packing).
    """

    overload: float
    grain: int = 0

    def __post_init__(self):
        F = self.overload
        if isinstance(F, bool) or not isinstance(F, (int, float)) or not math.isfinite(F):
            raise ParameterError("overload", f"{{overload}} must be a finite number, got {F!r}")
        object.__setattr__(self, "overload", float(F))
        g = self.grain
        if isinstance(g, bool) or not isinstance(g, (int, np.integer)) or g < 0:
            raise ParameterError("grain", f"{{grain}} must be a grain index >= 0, got {g!r}")
        object.__setattr__(self, "grain", int(g))

    def reference(self) -> NetworkLoad:
        return replace(self, overload=0.0)
