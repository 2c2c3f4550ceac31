"""Validation shared by the two packings (MODEL.md, "Lattice" and "Top loads")."""

import math

from ..errors import SceneError


def check_lattice_and_load(layers, width, pressure, overload, gravity):
    """Raise :class:`SceneError` for a lattice or load no ensemble satisfies."""
    if not isinstance(layers, int) or isinstance(layers, bool) or layers < 1:
        raise SceneError(f"packing.layers must be an integer >= 1, got {layers!r}")
    if not isinstance(width, int) or isinstance(width, bool) or width < 3 or width % 2 == 0:
        raise SceneError(f"packing.width must be an odd integer >= 3, got {width!r}")
    for name, v in (("load.pressure", pressure), ("load.overload", overload), ("load.gravity", gravity)):
        if not math.isfinite(v):
            raise SceneError(f"{name} must be a finite number, got {v!r}")
    if pressure < 0:
        raise SceneError(f"load.pressure must be >= 0, got {pressure!r}")
    if gravity < 0:
        raise SceneError(f"load.gravity must be >= 0, got {gravity!r}")
    if pressure == 0 and gravity == 0:
        raise SceneError("load.pressure and load.gravity are both zero: nothing holds the packing together")
    if overload != 0 and overload <= -pressure:
        raise SceneError(
            f"load.overload = {overload!r} must be > -pressure = {-pressure!r}: "
            "the loaded grain would be pulled, and normal forces are repulsive"
        )


def check_lateral(lateral):
    """``k > 0`` (MODEL.md: at ``k = 0`` the ensemble is a single point)."""
    if not math.isfinite(lateral) or lateral <= 0:
        raise SceneError(f"packing.lateral must be > 0, got {lateral!r} (at k = 0 the ensemble is a single point)")


def check_friction(mu, angle):
    """``0 < angle < 90`` degrees and ``0 <= mu < tan(angle)``."""
    if not math.isfinite(angle) or not 0 < angle < 90:
        raise SceneError(f"packing.angle must lie strictly between 0 and 90 degrees, got {angle!r}")
    if not math.isfinite(mu) or mu < 0:
        raise SceneError(f"packing.mu must be >= 0, got {mu!r}")
    limit = math.tan(math.radians(angle))
    if mu >= limit:
        raise SceneError(f"packing.mu = {mu!r} must be < tan(angle) = {limit:.6g}: the ensemble would be unbounded")
