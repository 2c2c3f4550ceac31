"""Any packing: the force network ensemble of a contact network (docs/networks.md).

The unknowns are every contact's and every support's normal force ``N`` and,
with friction (``mu > 0``), its tangential force ``T``.  Constraints: force
balance on every grain (and torque balance with friction); ``N >= 0``;
``|T| <= mu N``.  The measure is uniform on that polytope (Snoeijer, Vlugt,
van Hecke and van Saarloos, PRL 92, 054302 (2004); Tighe, van Eerd and Vlugt,
PRL 100, 238001 (2008) for frictional networks).  The arrays are checked in
``network.py``, the balance equations and the constraints built in
``network_balance.py``, their null space in ``network_basis.py``.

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

import math
import os
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from . import network_balance as balance
from .network import Network, bad
from .load import NetworkLoad
from .network_basis import DROP, Basis, null_space, ordered_null_space
from .polytope import ForcePolytope, PolytopeSize, split_affine

# Largest share of the available memory the dense factorisation may take.
MEMORY_SHARE = 0.5
# Parameters a LAMMPS dump needs from its scene (the reader checks them: mpiforce.store.lammps_dump).
DUMP_KEYS = ("contacts_file", "floor_y", "weight_per_area")
# The null-space bases (docs/networks.md, "Parametrisation"): ordered by height, or by a pivoted QR.
BASES = ("height", "qr")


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
    basis : str
        How the null space of the balance equations is chosen (:data:`BASES`):
        ``"height"`` (the default: the lowest independent forces are basic,
        a sparse basis) or ``"qr"`` (a dense QR with column pivoting picks
        them); docs/networks.md, "Parametrisation".  Not a scene key.
    contacts_file, floor_y, weight_per_area : str, float, float or None
        What a LAMMPS dump in ``file`` does not hold, handed to the reader
        (``mpiforce.store.lammps_dump``, which checks them): the dump of
        contact pairs, the floor's height, gravity per unit area.  None for
        another file.

    Raises
    ------
    ParameterError
        ``mu`` not a finite number ``>= 0``; an unknown ``basis``; a network whose external forces
        no contact forces balance, whose ensemble is unbounded, or whose
        factorisation would not fit in memory.
    """

    file: str
    mu: float
    network: Network = field(repr=False, compare=False, default=None)  # type: ignore[assignment]  # None: refused
    basis: str = "height"
    contacts_file: str | None = None
    floor_y: float | None = None
    weight_per_area: float | None = None
    _cache: dict = field(init=False, repr=False, compare=False, default_factory=dict)  # the basis, once solved

    kind: ClassVar[str] = "network"
    layers: ClassVar[int] = 1

    def __post_init__(self):
        mu = self.mu
        if isinstance(mu, bool) or not isinstance(mu, (int, float, np.floating)) or not math.isfinite(mu) or mu < 0:
            raise ParameterError("mu", f"{{mu}} must be a finite number >= 0, got {mu!r}")
        object.__setattr__(self, "mu", float(mu))
        if self.basis not in BASES:
            raise ParameterError("basis", f"{{basis}} must be one of {', '.join(BASES)}, got {self.basis!r}")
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
        """The network of ``parameters["file"]``, read by ``read_file`` (the store's reader), with its ``mu``.

        The parameters of :data:`DUMP_KEYS` that are given go to the reader by keyword.
        """
        path = str(parameters["file"])
        dump = {key: parameters[key] for key in DUMP_KEYS if parameters.get(key) is not None}
        return cls(file=path, mu=parameters["mu"], network=Network.from_arrays(read_file(path, **dump)), **dump)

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
        return {"network_sha256": self.network.digest(), "network_basis": self.basis}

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
        d = self._basis().Z.shape[1] if "basis" in self._cache else \
            max(self.n_forces - balance.active_equations(self.network, self.mu) + 3, 0)
        m = self.n_contacts * (2 if self.frictional else 1)
        n_obs = self.width + self.n_forces
        return PolytopeSize(dim=d, n_constraints=m, n_grains=self.width, n_forces=self.n_forces,
                            nnz_A=max(m * d, 1), nnz_C=n_obs * d, nnz_D=self.n_forces * d)

    # -- building ----------------------------------------------------------------------------------------
    def _per_grain(self) -> int:
        return balance.per_grain(self.mu)

    def _check_memory(self) -> None:
        need = 3 * 8 * self.network.n_grains * self._per_grain() * self.n_forces
        try:
            free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return
        if need > MEMORY_SHARE * free:
            raise bad(f"{self.width} grains and {self.n_forces} forces: the dense factorisation of the "
                      f"equilibrium equations would need about {need / 2 ** 30:.3g} GB, and "
                      f"{free / 2 ** 30:.3g} GB is free (this version factorises densely: docs/networks.md)")

    def equilibrium(self) -> sp.csr_array:
        """``E``, shape (n_eq, n_f): :func:`~mpiforce.model.network_balance.equilibrium_matrix`."""
        return balance.equilibrium_matrix(self.network, self.mu)

    def external_vector(self, load) -> np.ndarray:
        """``e`` of ``E f + e = 0``: the file's external forces, plus ``(0, -F)`` on the loaded grain."""
        return balance.external_vector(self.network, self.mu, load)

    def _basis(self) -> Basis:
        if "basis" not in self._cache:
            E = self.equilibrium()
            self._cache["basis"] = (null_space(E) if self.basis == "qr" else
                                    ordered_null_space(E, balance.height_order(self.network, self.mu)))
        return self._cache["basis"]

    def _check_bounded(self) -> None:
        """An LP: is there a nonzero ``t`` with ``A t >= 0`` (a self-stress of repulsive forces)?"""
        Z = self._basis().Z
        if Z.shape[1] == 0 or balance.surely_bounded(self.network, self.mu):
            return
        f = balance.self_stress(Z, self.n_contacts, self.mu)
        if f is not None:
            top = np.argsort(-f[:self.n_contacts])[:3]
            labels = self.force_labels()
            raise bad("the ensemble is unbounded: the contacts can carry a self-stress of repulsive forces "
                      f"without any load (a linear programme found one, largest on {', '.join(labels[t] for t in top)}"
                      "); fix a support or give a wall a fixed force instead")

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
            raise bad(f"the external forces cannot be balanced by the contacts: grain {row // k} is left with a net "
                      f"{what} of {res[row]:.6g} (a grain without enough contacts, or a load no support takes)")
        Z = basis.Z
        d = Z.shape[1]
        A, b = balance.constraints(Z, f0, self.n_contacts, self.mu)
        if d == 0:
            t0, margin = np.zeros(0), (float(b.min()) if b.size else 0.0)
        else:
            t0, margin = balance.deepest_point(A, b)
        if not margin > 1e-9 * scale:
            raise bad("the ensemble is empty or flat: no force network with every N > 0"
                      + (" and |T| < mu N" if self.frictional else "")
                      + f" balances these external forces (a linear programme found a best smallest slack of "
                      f"{margin:.3g}, F = {load.overload:g} on grain {load.grain}); a contact that must carry "
                      "zero force in every balanced network makes it flat: remove it")
        Wm, wext = balance.W_map(net, self.mu)
        wext = wext.copy()
        wext[load.grain] += load.overload
        WZ = sp.csr_array(Wm @ Z)
        # A coefficient far below the terms it sums is cancellation residue (a W fixed by balance alone).
        terms = sp.csr_array(abs(Wm) @ abs(Z))
        WZ.data[np.abs(WZ.data) <= DROP * balance.same_pattern(terms, WZ)] = 0.0
        WZ.eliminate_zeros()
        C_aff = sp.hstack([sp.vstack([WZ, Z]), sp.csr_array(
            np.concatenate([Wm @ f0 + wext, f0])[:, None])], format="csr")
        C, w0 = split_affine(C_aff, d)
        D_aff = sp.hstack([Z, sp.csr_array(f0[:, None])], format="csr")
        D, d0 = split_affine(D_aff, d)
        return NetworkPolytope(A=sp.csc_array(A), b=b, C=C, w0=w0, D=D, d0=d0, t0=t0, x=self.positions(),
                               packing=self, load=load, W_from_slack=balance.from_slack(
                                   self.n_contacts, self.mu, A, Wm, wext, C, w0))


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


def network_packing(network, *, mu: float = 0.0, file: str = "<arrays>", basis: str = "height") -> NetworkPacking:
    """A :class:`NetworkPacking` from a :class:`Network` or a mapping of its arrays."""
    if not isinstance(network, Network):
        network = Network.from_arrays(network)
    return NetworkPacking(file=file, mu=mu, network=network, basis=basis)
