"""Any packing: a contact network given as arrays, read and validated (docs/networks.md, "File format").

A network is ``n`` grains (centres, radii, external forces), ``c`` contacts
between pairs of grains and ``s`` fixed supports (a wall, a floor, a peg)
each touching one grain.  This module checks the arrays (:class:`Network`);
the balance equations and their null space are in ``network_balance.py`` and
``network_basis.py``, the ensemble (the :class:`~mpiforce.model.Packing` a run
takes) in ``network_ensemble.py``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

# Arrays of a network file, and which are optional.
FIELDS = ("position", "radius", "contacts", "supports", "support_normal", "external", "periodic_x")
OPTIONAL = ("periodic_x",)


def bad(template: str) -> ParameterError:
    """A one-line refusal of the network file (``{file}`` is the scene's key)."""
    return ParameterError("file", "{file}: " + template)


@dataclass(frozen=True)
class Network:
    """A contact network, validated (docs/networks.md, "File format").

    Attributes
    ----------
    position : ndarray, shape (n, 2)
        Grain centres, ``y`` up.
    radius : ndarray, shape (n,)
        Radii (> 0): the lever arm of a tangential force.
    contacts : ndarray of int, shape (c, 2)
        Touching pairs ``(i, j)``, ``i != j``, each pair once; the normal runs from ``i`` to ``j``.
    supports : ndarray of int, shape (s,)
        The grain each fixed support touches.
    support_normal : ndarray, shape (s, 2)
        Unit normal of each support, pointing into its grain (normalised here).
    external : ndarray, shape (n, 2)
        The imposed force on each grain (the reference load).
    periodic_x : float or None
        Box width where ``x`` is periodic: contacts use the minimum image.
    """

    position: np.ndarray
    radius: np.ndarray
    contacts: np.ndarray
    supports: np.ndarray
    support_normal: np.ndarray
    external: np.ndarray
    periodic_x: float | None = None

    @classmethod
    def from_arrays(cls, arrays) -> Network:
        """Check a mapping of the file's arrays (names of :data:`FIELDS`) and build the network.

        Raises
        ------
        ParameterError
            One line naming the array and the fault: a missing array, a wrong
            shape, NaN or infinity, a contact of a grain with itself, a
            duplicate contact, a grain index out of range, a zero normal, a
            radius ``<= 0``, coincident centres.
        """
        missing = [k for k in FIELDS if k not in arrays and k not in OPTIONAL]
        if missing:
            raise bad(f"no array {missing[0]!r} (a network file holds {', '.join(FIELDS[:-1])} and "
                       "optionally periodic_x)")
        unknown = sorted(set(arrays) - set(FIELDS))
        if unknown:
            raise bad(f"unknown array {unknown[0]!r} (a network file holds {', '.join(FIELDS)})")

        def floats(name, shape):
            a = np.asarray(arrays[name])
            if a.dtype.kind not in "iuf":
                raise bad(f"{name} must be numbers, got dtype {a.dtype}")
            a = a.astype(float)
            if a.shape == (0,) and len(shape) == 2:
                a = a.reshape(0, shape[1])
            if a.ndim != len(shape) or any(want is not None and got != want
                                           for got, want in zip(a.shape, shape, strict=True)):
                raise bad(f"{name} must have shape ({', '.join('n' if w is None else str(w) for w in shape)}), "
                           f"got {a.shape}")
            if not np.isfinite(a).all():
                where = np.argwhere(~np.isfinite(a))[0]
                raise bad(f"{name}{list(where)} is {a[tuple(where)]!r}: every value must be finite")
            return a

        def indices(name, shape):
            a = np.asarray(arrays[name])
            if a.size == 0:
                a = a.astype(np.int64).reshape((0,) + tuple(shape[1:]))
            if a.dtype.kind == "f" and np.isfinite(a).all() and np.array_equal(a, np.round(a)):
                a = a.astype(np.int64)
            if a.dtype.kind not in "iu":
                raise bad(f"{name} must be integer grain indices, got dtype {a.dtype}")
            if a.ndim != len(shape) or (len(shape) == 2 and a.shape[1] != shape[1]):
                raise bad(f"{name} must have shape ({', '.join('c' if w is None else str(w) for w in shape)}), "
                           f"got {a.shape}")
            return a.astype(np.int64)

        position = floats("position", (None, 2))
        n = len(position)
        if n == 0:
            raise bad("position is empty: a network needs at least one grain")
        radius = floats("radius", (n,))
        if (radius <= 0).any():
            g = int(np.flatnonzero(radius <= 0)[0])
            raise bad(f"radius[{g}] = {radius[g]!r}: every radius must be > 0")
        external = floats("external", (n, 2))
        contacts = indices("contacts", (None, 2))
        supports = indices("supports", (None,))
        support_normal = floats("support_normal", (len(supports), 2))
        for name, a in (("contacts", contacts), ("supports", supports)):
            out = (a < 0) | (a >= n)
            if out.any():
                where = np.argwhere(out)[0]
                raise bad(f"{name}{list(where)} = {a[tuple(where)]}: a grain index out of range (0..{n - 1})")
        same = contacts[:, 0] == contacts[:, 1]
        if same.any():
            k = int(np.flatnonzero(same)[0])
            raise bad(f"contacts[{k}] = ({contacts[k, 0]}, {contacts[k, 1]}): a contact of a grain with itself")
        pairs = np.sort(contacts, axis=1)
        _, first, counts = np.unique(pairs, axis=0, return_index=True, return_counts=True)
        if (counts > 1).any():
            k = int(first[np.flatnonzero(counts > 1)[0]])
            raise bad(f"contacts[{k}] = ({contacts[k, 0]}, {contacts[k, 1]}) is listed twice")
        length = np.hypot(*support_normal.T)
        if (length == 0).any():
            raise bad(f"support_normal[{int(np.flatnonzero(length == 0)[0])}] is zero: a support needs a direction")
        periodic = None
        if "periodic_x" in arrays and np.size(arrays["periodic_x"]):
            periodic = floats("periodic_x", ())
            periodic = float(periodic)
            if not periodic > 0:
                raise bad(f"periodic_x = {periodic!r} must be > 0 (the box width)")
        net = cls(position, radius, contacts, supports, support_normal / length[:, None], external, periodic)
        dist = np.hypot(*net.branch().T)
        if (dist == 0).any():
            k = int(np.flatnonzero(dist == 0)[0])
            raise bad(f"contacts[{k}]: grains {contacts[k, 0]} and {contacts[k, 1]} have the same centre")
        return net

    @property
    def n_grains(self) -> int:
        return len(self.position)

    def branch(self) -> np.ndarray:
        """Centre-to-centre vector of every contact, from ``i`` to ``j`` (minimum image), shape (c,2)."""
        i, j = self.contacts.T
        r = self.position[j] - self.position[i]
        if self.periodic_x is not None:
            r[:, 0] -= self.periodic_x * np.round(r[:, 0] / self.periodic_x)
        return r

    def normals(self) -> np.ndarray:
        """Unit normal of every contact (from ``i`` to ``j``), then every support (into its grain); shape (c + s, 2)."""
        r = self.branch()
        return np.vstack([r / np.hypot(*r.T)[:, None], self.support_normal])

    def digest(self) -> str:
        """SHA-256 of the arrays: a checkpoint of another network is refused."""
        h = hashlib.sha256()
        for name in FIELDS:
            value = getattr(self, name)
            h.update(name.encode())
            h.update(np.ascontiguousarray(np.asarray(value if value is not None else np.nan, dtype=float)).tobytes())
        return h.hexdigest()
