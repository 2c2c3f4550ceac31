"""Any packing: the force network ensemble of a contact network given as arrays (docs/networks.md).

A network is ``n`` grains (centres, radii, external forces), ``c`` contacts
between pairs of grains and ``s`` fixed supports (a wall, a floor, a peg)
each touching one grain.  The unknowns are every contact's and every
support's normal force ``N`` and, with friction (``mu > 0``), its tangential
force ``T``.  Constraints: force balance on every grain (and torque balance
with friction); ``N >= 0``; ``|T| <= mu N``.  The measure is uniform on that
polytope (Snoeijer, Vlugt, van Hecke and van Saarloos, PRL 92, 054302 (2004);
Tighe, van Eerd and Vlugt, PRL 100, 238001 (2008) for frictional networks).

Parametrisation
---------------
The equilibrium equations ``E f + e = 0`` (``E`` sparse, 2 or 3 rows per
grain, one column per force) are split into basic and non-basic forces by a
rank-revealing QR with column pivoting of ``E`` (LAPACK ``geqp3``, dense):
``E P = Q R``, ``rank rho``.  The ``d = n_forces - rho`` non-basic forces are
the free parameters ``t`` (as in the lattices, ``t`` is a set of contact
forces), and the basic forces follow from ``R11 f_B = -(Q1^T e + R12 t)``.
So ``f = D t + d0`` with ``D`` holding an identity block for the non-basic
forces.  A linear map with constant Jacobian, the uniform measure on ``t``
is the uniform measure on the polytope of forces.  Cost: ``8 r n_f`` bytes
and ``O(r n_f rho)`` time for ``r`` equations and ``n_f`` forces, once per
network (a 500-grain frictional network: about 1500 x 2400, 29 MB; build
times measured on the 300-grain example: studies/results/network_speed.md);
the model refuses a network whose factorisation would not fit in
the memory available.  ``D`` is sparse where the network is (a force that is
not in a grain's light cone has a zero coefficient); coefficients below
``1e-12`` of their column's largest are rounding and are dropped.

The packing interface
---------------------
:class:`NetworkPacking` meets the :class:`~mpiforce.model.Packing` protocol the
lattices meet, so the run, the store and the analysis take it unchanged:

- ``kind`` (``"network"``), ``force_names`` (``("N",)`` or ``("N", "T")``);
- ``layers`` (1) and ``width`` (``n``): the run's ``(L, M)`` grid of ``W`` is
  one row of every grain in file order; ``grains()`` says every slot holds one;
- ``positions()`` (``x`` of every grain, shape (1, n)), and
  ``network.position`` (n, 2);
- ``size()`` (:class:`~mpiforce.model.PolytopeSize`, before anything large is
  built), ``is_single_point()``, ``exact_baseline(load)`` (None: no
  symmetry fixes ``<W>``; the reference ensemble is sampled);
- ``polytope(load)`` -> :class:`NetworkPolytope`;
- ``recorded_rows(depths)``: every grain's ``W``, then every force, and
  ``response_rows()``: the ``W`` rows a target run's ``G_err`` is judged on;
- ``network`` (the arrays, stored with the run), ``identity()`` (the file's
  digest, which a checkpoint must match), ``from_parameters`` (the scene's
  ``file`` read by the store's reader), ``load_class`` (:class:`NetworkLoad`);
- ``horizontal_fluctuation`` and ``horizontal_forces``: None (the paper's
  variable is defined on its lattices).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from .polytope import ForcePolytope, PolytopeSize, slack_map, split_affine

# Arrays of a network file, and which are optional.
FIELDS = ("position", "radius", "contacts", "supports", "support_normal", "external", "periodic_x")
OPTIONAL = ("periodic_x",)
# A contact or support whose normal's vertical component is below this is horizontal: above no grain's centre.
HORIZONTAL = 1e-9
# Below this mu, N = (s0 + s1) / (2 mu) amplifies the slacks' rounding too much to read forces from them.
SLACK_MIN_MU = 0.01
# Coefficients of the null-space basis below this fraction of their column's largest are rounding residue.
DROP = 1e-12
# Largest share of the available memory the dense factorisation may take.
MEMORY_SHARE = 0.5


def _bad(template: str) -> ParameterError:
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
            raise _bad(f"no array {missing[0]!r} (a network file holds {', '.join(FIELDS[:-1])} and "
                       "optionally periodic_x)")
        unknown = sorted(set(arrays) - set(FIELDS))
        if unknown:
            raise _bad(f"unknown array {unknown[0]!r} (a network file holds {', '.join(FIELDS)})")

        def floats(name, shape):
            a = np.asarray(arrays[name])
            if a.dtype.kind not in "iuf":
                raise _bad(f"{name} must be numbers, got dtype {a.dtype}")
            a = a.astype(float)
            if a.shape == (0,) and len(shape) == 2:
                a = a.reshape(0, shape[1])
            if a.ndim != len(shape) or any(want is not None and got != want
                                           for got, want in zip(a.shape, shape, strict=True)):
                raise _bad(f"{name} must have shape ({', '.join('n' if w is None else str(w) for w in shape)}), "
                           f"got {a.shape}")
            if not np.isfinite(a).all():
                where = np.argwhere(~np.isfinite(a))[0]
                raise _bad(f"{name}{list(where)} is {a[tuple(where)]!r}: every value must be finite")
            return a

        def indices(name, shape):
            a = np.asarray(arrays[name])
            if a.size == 0:
                a = a.astype(np.int64).reshape((0,) + tuple(shape[1:]))
            if a.dtype.kind == "f" and np.isfinite(a).all() and np.array_equal(a, np.round(a)):
                a = a.astype(np.int64)
            if a.dtype.kind not in "iu":
                raise _bad(f"{name} must be integer grain indices, got dtype {a.dtype}")
            if a.ndim != len(shape) or (len(shape) == 2 and a.shape[1] != shape[1]):
                raise _bad(f"{name} must have shape ({', '.join('c' if w is None else str(w) for w in shape)}), "
                           f"got {a.shape}")
            return a.astype(np.int64)

        position = floats("position", (None, 2))
        n = len(position)
        if n == 0:
            raise _bad("position is empty: a network needs at least one grain")
        radius = floats("radius", (n,))
        if (radius <= 0).any():
            g = int(np.flatnonzero(radius <= 0)[0])
            raise _bad(f"radius[{g}] = {radius[g]!r}: every radius must be > 0")
        external = floats("external", (n, 2))
        contacts = indices("contacts", (None, 2))
        supports = indices("supports", (None,))
        support_normal = floats("support_normal", (len(supports), 2))
        for name, a in (("contacts", contacts), ("supports", supports)):
            out = (a < 0) | (a >= n)
            if out.any():
                where = np.argwhere(out)[0]
                raise _bad(f"{name}{list(where)} = {a[tuple(where)]}: a grain index out of range (0..{n - 1})")
        same = contacts[:, 0] == contacts[:, 1]
        if same.any():
            k = int(np.flatnonzero(same)[0])
            raise _bad(f"contacts[{k}] = ({contacts[k, 0]}, {contacts[k, 1]}): a contact of a grain with itself")
        pairs = np.sort(contacts, axis=1)
        _, first, counts = np.unique(pairs, axis=0, return_index=True, return_counts=True)
        if (counts > 1).any():
            k = int(first[np.flatnonzero(counts > 1)[0]])
            raise _bad(f"contacts[{k}] = ({contacts[k, 0]}, {contacts[k, 1]}) is listed twice")
        length = np.hypot(*support_normal.T)
        if (length == 0).any():
            raise _bad(f"support_normal[{int(np.flatnonzero(length == 0)[0])}] is zero: a support needs a direction")
        periodic = None
        if "periodic_x" in arrays and np.size(arrays["periodic_x"]):
            periodic = floats("periodic_x", ())
            periodic = float(periodic)
            if not periodic > 0:
                raise _bad(f"periodic_x = {periodic!r} must be > 0 (the box width)")
        net = cls(position, radius, contacts, supports, support_normal / length[:, None], external, periodic)
        dist = np.hypot(*net.branch().T)
        if (dist == 0).any():
            k = int(np.flatnonzero(dist == 0)[0])
            raise _bad(f"contacts[{k}]: grains {contacts[k, 0]} and {contacts[k, 1]} have the same centre")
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
        return dataclasses.replace(self, overload=0.0)


@dataclass(frozen=True)
class _Basis:
    """The equilibrium equations solved once: ``f = Z t + f_of(e)`` for external forces ``e``."""

    Z: sp.csr_array            # (n_f, d)
    solve: Callable[[np.ndarray], np.ndarray]  # e (n_eq,) -> particular forces (n_f,), non-basic zero
    residual: Callable[[np.ndarray, np.ndarray], np.ndarray]  # (f, e) -> balance residual per equation
    n_eq: int


@dataclass(frozen=True)
class NetworkPacking:
    """The force network ensemble of a contact network (docs/networks.md), validated.

    See the module docstring for the interface it shares with the lattices.

    Attributes
    ----------
    file : str
        Where the network was read from (for messages and the scene).
    mu : float
        Coulomb coefficient, ``>= 0``; 0 is frictionless (normal forces only,
        no torque balance).
    network : Network
        The arrays.

    Raises
    ------
    ParameterError
        ``mu`` not a finite number ``>= 0``; a network whose external forces
        no contact forces balance, whose ensemble is unbounded, or whose
        factorisation would not fit in memory.
    """

    file: str
    mu: float
    network: Network = field(repr=False, compare=False, default=None)  # type: ignore[assignment]  # None: refused
    _cache: dict = field(init=False, repr=False, compare=False, default_factory=dict)  # the basis, once solved

    kind: ClassVar[str] = "network"
    layers: ClassVar[int] = 1

    def __post_init__(self):
        mu = self.mu
        if isinstance(mu, bool) or not isinstance(mu, (int, float, np.floating)) or not math.isfinite(mu) or mu < 0:
            raise ParameterError("mu", f"{{mu}} must be a finite number >= 0, got {mu!r}")
        object.__setattr__(self, "mu", float(mu))
        if not isinstance(self.network, Network):
            raise ParameterError("file", "{file}: no network was read")
        self._check_memory()
        self._basis()
        self._check_bounded()

    # -- the interface the lattices share ------------------------------------------------------------
    @property
    def frictional(self) -> bool:
        return self.mu > 0

    @property
    def width(self) -> int:
        """``n``: the run's grid is one row of every grain."""
        return self.network.n_grains

    @property
    def force_names(self) -> tuple:
        """``("N",)``, or ``("N", "T")`` with friction: ``D`` holds every ``N``, then every ``T``."""
        return ("N", "T") if self.frictional else ("N",)

    @property
    def n_contacts(self) -> int:
        """Contacts and supports, ``c + s``."""
        return len(self.network.contacts) + len(self.network.supports)

    @property
    def n_forces(self) -> int:
        return self.n_contacts * len(self.force_names)

    def force_labels(self) -> list[str]:
        """``"N c3 (4-9)"``, ``"T s0 (grain 2)"``...: what each row of ``D`` is."""
        net = self.network
        names = [f"c{k} ({i}-{j})" for k, (i, j) in enumerate(net.contacts)]
        names += [f"s{k} (grain {g})" for k, g in enumerate(net.supports)]
        return [f"{q} {name}" for q in self.force_names for name in names]

    load_class: ClassVar[type] = NetworkLoad

    @classmethod
    def from_parameters(cls, parameters: dict, read_file) -> NetworkPacking:
        """The network of ``parameters["file"]``, read by ``read_file`` (the store's reader), with its ``mu``."""
        path = str(parameters["file"])
        return cls(file=path, mu=parameters["mu"], network=Network.from_arrays(read_file(path)))

    def describe(self) -> str:
        return f"network of {self.width} grains, {self.n_contacts} contacts and supports, mu = {self.mu:g}"

    @property
    def dim(self) -> int:
        """Number of free parameters ``d`` (the null space of the equilibrium equations)."""
        return self._basis().Z.shape[1]

    def grains(self) -> np.ndarray:
        return np.ones((1, self.width), bool)

    def contacts(self) -> np.ndarray:
        """Every force of ``D`` exists (every contact and support, a tangential one with friction), (n_forces,)."""
        return np.ones(self.n_forces, bool)

    def identity(self) -> dict:
        """The file's contents, not only its name: a checkpoint of another network is refused."""
        return {"network_sha256": self.network.digest()}

    def horizontal_fluctuation(self, polytope) -> None:
        """None: the paper's variable is defined on its lattices only."""
        return None

    def horizontal_forces(self, polytope) -> None:
        """None: a network's contacts are not arranged in layers."""
        return None

    def positions(self) -> np.ndarray:
        """``x`` of every grain, shape (1, n)."""
        return self.network.position[None, :, 0].copy()

    def is_single_point(self) -> bool:
        """True where the balance equations leave no free force (``d = 0``)."""
        return self._basis().Z.shape[1] == 0

    def exact_baseline(self, load) -> None:
        """None: no symmetry fixes ``<W>`` of a network; the reference ensemble is sampled."""
        return None

    def recorded_rows(self, depths=(1,)) -> np.ndarray:
        """Every grain's ``W`` (rows ``0..n-1``), then every force (rows ``n..n+n_f-1``); ``depths`` is (1,)."""
        return np.arange(self.width + self.n_forces)

    def response_rows(self, rows) -> np.ndarray:
        """Which recorded rows are a ``W`` (what a target run's ``G_err`` is judged on)."""
        return np.asarray(rows) < self.width

    def size(self) -> PolytopeSize:
        """Sizes before the polytope is built: ``d <= n_f - r_active + 3`` (dependent equations add to ``d``
        only at rattlers and periodic boxes), ``m`` = 1 or 2 rows per contact; ``A``, ``C`` and ``D`` counted dense.
        """
        d = self._basis().Z.shape[1] if "basis" in self._cache else max(self.n_forces - self._active_equations() + 3, 0)
        m = self.n_contacts * (2 if self.frictional else 1)
        n_obs = self.width + self.n_forces
        return PolytopeSize(dim=d, n_constraints=m, n_grains=self.width, n_forces=self.n_forces,
                            nnz_A=max(m * d, 1), nnz_C=n_obs * d, nnz_D=self.n_forces * d)

    # -- building ----------------------------------------------------------------------------------------
    def _per_grain(self) -> int:
        return 3 if self.frictional else 2

    def _active_equations(self) -> int:
        net = self.network
        touched = np.zeros(net.n_grains, bool)
        touched[net.contacts.ravel()] = True
        touched[net.supports] = True
        return int(touched.sum()) * self._per_grain()

    def _check_memory(self) -> None:
        need = 3 * 8 * self.network.n_grains * self._per_grain() * self.n_forces
        try:
            free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return
        if need > MEMORY_SHARE * free:
            raise _bad(f"{self.width} grains and {self.n_forces} forces: the dense factorisation of the "
                       f"equilibrium equations would need about {need / 2 ** 30:.3g} GB, and "
                       f"{free / 2 ** 30:.3g} GB is free (this version factorises densely: docs/networks.md)")

    def equilibrium(self) -> sp.csr_array:
        """``E``, shape (n_eq, n_f): ``E f`` is the net contact force (and torque / radius) on every grain.

        Rows ``k g + (0, 1[, 2])`` of grain ``g`` are its ``x``, ``y`` (and
        torque divided by its radius) balance, ``k`` = 2 or 3.
        """
        net, k = self.network, self._per_grain()
        c, s = len(net.contacts), len(net.supports)
        K = c + s
        nrm = net.normals()
        tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
        i, j = net.contacts.T
        rows, cols, vals = [], [], []

        def put(grain, col, vec, axis_rows=(0, 1)):
            for a in axis_rows:
                rows.append(k * grain + a)
                cols.append(col)
                vals.append(vec[:, a])

        cN = np.arange(c)
        put(i, cN, -nrm[:c])
        put(j, cN, nrm[:c])
        put(net.supports, c + np.arange(s), nrm[c:])
        if self.frictional:
            cT = K + np.arange(c)
            put(i, cT, -tan[:c])
            put(j, cT, tan[:c])
            put(net.supports, K + c + np.arange(s), tan[c:])
            # torque / radius: every tangential force turns both grains the same way, -T r
            for grain, col in ((i, cT), (j, cT), (net.supports, K + c + np.arange(s))):
                rows.append(k * grain + 2)
                cols.append(col)
                vals.append(-np.ones(len(col)))
        E = sp.coo_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(k * net.n_grains, self.n_forces))
        return sp.csr_array(E)

    def external_vector(self, load) -> np.ndarray:
        """``e`` of ``E f + e = 0``: the file's external forces, plus ``(0, -F)`` on the loaded grain."""
        net, k = self.network, self._per_grain()
        ext = net.external.copy()
        if load is not None and load.overload:
            ext[load.grain, 1] -= load.overload
        e = np.zeros(k * net.n_grains)
        e[0::k] = ext[:, 0]
        e[1::k] = ext[:, 1]
        return e

    def _basis(self) -> _Basis:
        if "basis" in self._cache:
            return self._cache["basis"]
        import scipy.linalg as la
        E = self.equilibrium()
        n_eq, n_f = E.shape
        if n_f == 0:
            Z = sp.csr_array((0, 0))
            basis = _Basis(Z, lambda e: np.zeros(0), lambda f, e: e, n_eq)
            self._cache["basis"] = basis
            return basis
        Q, R, P = la.qr(E.toarray(), mode="economic", pivoting=True)
        diag = np.abs(np.diag(R))
        tol = max(E.shape) * np.finfo(float).eps * (diag[0] if diag.size else 0.0)
        rho = int(np.count_nonzero(diag > tol))
        basic, free = P[:rho], P[rho:]
        X = -la.solve_triangular(R[:rho, :rho], R[:rho, rho:]) if rho else np.zeros((0, n_f))
        d = n_f - rho
        Zd = np.zeros((n_f, d))
        Zd[basic] = X
        Zd[free, np.arange(d)] = 1.0
        col_max = np.abs(Zd).max(axis=0) if d else np.zeros(0)
        Zd[np.abs(Zd) < DROP * col_max] = 0.0
        Z = sp.csr_array(Zd)
        Q1, R11 = Q[:, :rho], R[:rho, :rho]

        def solve(e):
            f = np.zeros(n_f)
            if rho:
                f[basic] = la.solve_triangular(R11, -(Q1.T @ e))
            return f

        basis = _Basis(Z, solve, lambda f, e: E @ f + e, n_eq)
        self._cache["basis"] = basis
        return basis

    def _constraints(self, Z, f0):
        """``(A, b)`` of ``A t + b >= 0``: ``N`` per contact, or ``mu N -/+ T`` with friction."""
        K = self.n_contacts
        if not self.frictional:
            return sp.csr_array(Z), f0.copy()
        mu = self.mu
        ZN, ZT = Z[:K], Z[K:]
        order = (np.arange(2)[None, :] * K + np.arange(K)[:, None]).ravel()
        A = sp.vstack([mu * ZN - ZT, mu * ZN + ZT], format="csr")[order]
        b = np.concatenate([mu * f0[:K] - f0[K:], mu * f0[:K] + f0[K:]])[order]
        A.eliminate_zeros()
        return sp.csr_array(A), b

    def _surely_bounded(self) -> bool:
        """The virial argument, without an LP: bounded if not periodic and every support pushes along one side of
        some direction ``u``, by more than friction can turn it (``nu.u > mu |tau.u|``).

        A self-stress (no external force) then has zero total force along ``u``, which only supports give, and
        they all push the same way: every support force is zero; the trace of the virial, ``sum_c N_c l_c =
        sum_i r_i . F_i`` with no force from outside, then makes every contact force zero too.
        """
        net = self.network
        if net.periodic_x is not None:
            return False
        nu = net.support_normal
        if len(nu) == 0:
            return True
        u = nu.sum(axis=0)
        if not np.hypot(*u) > 0:
            return False
        u = u / np.hypot(*u)
        tangent_u = np.abs(-nu[:, 1] * u[0] + nu[:, 0] * u[1])
        return bool(np.all(nu @ u > self.mu * tangent_u + 1e-12))

    def _check_bounded(self) -> None:
        """An LP: is there a nonzero ``t`` with ``A t >= 0`` (a self-stress of repulsive forces)?"""
        Z = self._basis().Z
        d = Z.shape[1]
        if d == 0 or self._surely_bounded():
            return
        A, _ = self._constraints(Z, np.zeros(Z.shape[0]))
        from scipy.optimize import linprog
        res = linprog(-np.asarray(A.sum(axis=0)).ravel(), A_ub=sp.vstack([-A, A], format="csr"),
                      b_ub=np.concatenate([np.zeros(A.shape[0]), np.ones(A.shape[0])]),
                      bounds=[(None, None)] * d, method="highs-ds")
        if res.status == 0 and -res.fun > 1e-9:
            f = Z @ res.x
            K = self.n_contacts
            top = np.argsort(-f[:K])[:3]
            labels = self.force_labels()
            raise _bad("the ensemble is unbounded: the contacts can carry a self-stress of repulsive forces "
                       f"without any load (a linear programme found one, largest on {', '.join(labels[t] for t in top)}"
                       "); fix a support or give a wall a fixed force instead")

    def _W_map(self):
        """``(Wm, wext)``: ``W = Wm f + wext``.

        The vertical load from contacts above each centre plus its external load.
        """
        net = self.network
        c, K = len(net.contacts), self.n_contacts
        nrm = net.normals()
        tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
        rows, cols, vals = [], [], []
        i, j = net.contacts.T
        up = nrm[:c, 1] > HORIZONTAL    # above i: the load on i is N n_y + T t_y
        down = nrm[:c, 1] < -HORIZONTAL  # above j: the load on j is -(N n_y + T t_y)
        lid = nrm[c:, 1] < -HORIZONTAL  # a support pushing down: its load is -(N nu_y + T t_y)
        sup = np.arange(len(net.supports))
        for sel, grain, cidx, sign in ((up, i, np.arange(c), 1.0), (down, j, np.arange(c), -1.0),
                                       (lid, net.supports, c + sup, -1.0)):
            rows.append(grain[sel])
            cols.append(cidx[sel])
            vals.append(sign * nrm[cidx[sel], 1])
            if self.frictional:
                rows.append(grain[sel])
                cols.append(K + cidx[sel])
                vals.append(sign * tan[cidx[sel], 1])
        Wm = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(net.n_grains, self.n_forces))
        return Wm, -net.external[:, 1]

    def polytope(self, load: NetworkLoad) -> NetworkPolytope:
        """The ensemble under ``load``.

        Returns
        -------
        NetworkPolytope
            ``A`` has one row per contact and support (``N >= 0``), or two
            (``mu N - T``, ``mu N + T``); ``D`` and ``d0`` give every force,
            normal ones first; ``C``, ``w0`` record every grain's ``W``, then every force.

        Raises
        ------
        ParameterError
            ``load.grain`` out of range; external forces that no contact
            forces balance; an empty ensemble (no strictly interior point).
        """
        net = self.network
        if load.grain >= net.n_grains:
            raise ParameterError("grain", f"{{grain}} = {load.grain} is out of range: the network has "
                                 f"{net.n_grains} grains (0..{net.n_grains - 1})")
        basis = self._basis()
        e = self.external_vector(load)
        f0 = basis.solve(e)
        res = basis.residual(f0, e)
        scale = max(float(np.abs(e).max()), 1e-300)
        k = self._per_grain()
        if np.abs(res).max() > 1e-8 * scale * max(1.0, math.sqrt(len(e))):
            row = int(np.argmax(np.abs(res)))
            what = ("x force", "y force", "torque")[row % k]
            raise _bad(f"the external forces cannot be balanced by the contacts: grain {row // k} is left with a net "
                       f"{what} of {res[row]:.6g} (a grain without enough contacts, or a load no support takes)")
        Z = basis.Z
        d = Z.shape[1]
        A, b = self._constraints(Z, f0)
        if d == 0:
            t0, margin = np.zeros(0), (float(b.min()) if b.size else 0.0)
        else:
            t0, margin = _deepest_point(A, b)
        if not margin > 1e-9 * scale:
            raise _bad("the ensemble is empty or flat: no force network with every N > 0"
                       + (" and |T| < mu N" if self.frictional else "")
                       + f" balances these external forces (a linear programme found a best smallest slack of "
                       f"{margin:.3g}, F = {load.overload:g} on grain {load.grain}); a contact that must carry "
                       "zero force in every balanced network makes it flat: remove it")
        Wm, wext = self._W_map()
        wext = wext.copy()
        wext[load.grain] += load.overload
        WZ = sp.csr_array(Wm @ Z)
        # A coefficient far below the terms it sums is cancellation residue (a W fixed by balance alone).
        terms = sp.csr_array(abs(Wm) @ abs(Z))
        WZ.data[np.abs(WZ.data) <= DROP * _same_pattern(terms, WZ)] = 0.0
        WZ.eliminate_zeros()
        C_aff = sp.hstack([sp.vstack([WZ, Z]), sp.csr_array(
            np.concatenate([Wm @ f0 + wext, f0])[:, None])], format="csr")
        C, w0 = split_affine(C_aff, d)
        D_aff = sp.hstack([Z, sp.csr_array(f0[:, None])], format="csr")
        D, d0 = split_affine(D_aff, d)
        return NetworkPolytope(A=sp.csc_array(A), b=b, C=C, w0=w0, D=D, d0=d0, t0=t0, x=self.positions(),
                               packing=self, load=load, W_from_slack=self._from_slack(A, Wm, wext, C, w0))

    def _from_slack(self, A, Wm, wext, C, w0):
        """``(E, e0)`` with ``[W; f] = E (A t + b) + e0``: the slacks are the forces (or ``mu N -/+ T``)."""
        K, m = self.n_contacts, A.shape[0]
        if not self.frictional:
            F = sp.identity(m, format="csr")
        elif self.mu >= SLACK_MIN_MU:
            k = np.arange(K)
            rows = np.concatenate([k, k, K + k, K + k])
            cols = np.concatenate([2 * k, 2 * k + 1, 2 * k, 2 * k + 1])
            vals = np.concatenate([np.full(K, 0.5 / self.mu), np.full(K, 0.5 / self.mu), np.full(K, -0.5),
                                   np.full(K, 0.5)])
            F = sp.csr_array((vals, (rows, cols)), shape=(2 * K, m))
        else:
            return None
        E = sp.vstack([Wm @ F, F], format="csr")
        e0 = np.concatenate([wext, np.zeros(F.shape[0])])
        return slack_map(E, e0, C, w0)


def _deepest_point(A, b):
    """:func:`~mpiforce.model.polytope.deepest_interior_point` by HiGHS's dual simplex.

    It is faster than HiGHS's interior point method on a network's dense constraints (measured on the
    300-grain frictional example: studies/results/network_lp.md).
    """
    from scipy.optimize import linprog
    m, d = A.shape
    cost = np.zeros(d + 1)
    cost[-1] = -1.0
    lhs = sp.hstack([-sp.csr_array(A), sp.csr_array(np.ones((m, 1)))], format="csr")
    res = linprog(cost, A_ub=lhs, b_ub=b, bounds=[(None, None)] * d + [(None, float(np.abs(b).max()))],
                  method="highs-ds")
    if res.status != 0:
        return np.zeros(d), float("nan")
    t = res.x[:d]
    return t, float(np.min(A @ t + b))


def _same_pattern(big, small) -> np.ndarray:
    """``big``'s values at ``small``'s nonzeros, aligned with ``small.data``.

    ``small``'s pattern is a subset of ``big``'s.
    """
    small = sp.csr_array(small)
    rows = np.repeat(np.arange(small.shape[0]), np.diff(small.indptr))
    return np.asarray(sp.csr_array(big)[rows, small.indices]).ravel()


@dataclass(frozen=True)
class NetworkPolytope(ForcePolytope):
    """A :class:`~mpiforce.model.ForcePolytope` of a network: ``C`` records every ``W``, then every force.

    ``layers = 1``, ``width = n``; :meth:`W` is the first ``n`` rows of
    ``C t + w0``, :meth:`forces` the rows of ``D t + d0`` (every ``N``, then every ``T``).
    """

    def W(self, t: np.ndarray) -> np.ndarray:
        n = self.width
        return (self.C[:n] @ t + self.w0[:n]).reshape(1, n)

    def forces(self, t: np.ndarray) -> np.ndarray:
        return self.D @ t + self.d0

    @property
    def is_single_point(self) -> bool:
        return self.dim == 0


def network_packing(network, *, mu: float = 0.0, file: str = "<arrays>") -> NetworkPacking:
    """A :class:`NetworkPacking` from a :class:`Network` or a mapping of its arrays."""
    if not isinstance(network, Network):
        network = Network.from_arrays(network)
    return NetworkPacking(file=file, mu=mu, network=network)
