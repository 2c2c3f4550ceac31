"""The contract every packing meets: :class:`Packing`.

A packing is the geometry and the physics of one granular packing: it
validates its own parameters, builds its force network ensemble under a
load (:meth:`Packing.polytope`) and answers the questions the run, the
store and the analysis ask of it.  The layers above ``model`` only ask
these members; none of them asks which kind a packing is.  A new packing
is a class in ``mpiforce/model/`` with these members, registered in
:data:`~mpiforce.model.PACKINGS` (CONTRIBUTING.md, "Add a packing").

Shapes: a packing records ``W`` on an ``(L, M)`` grid of grain slots
(``layers``, ``width``), flat in row-major order as the rows of ``C``.  A
lattice's grid is its layers; a contact network's is one row of every
grain (``L = 1``, ``M = n``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable
from collections.abc import Callable

import numpy as np

from .load import Load

if TYPE_CHECKING:
    from .polytope import ForcePolytope, PolytopeSize


@runtime_checkable
class Packing(Protocol):
    """What every packing answers (the lattices' :class:`~mpiforce.model.HexagonalPacking`,
    :class:`~mpiforce.model.RectangularPacking` and the contact network's
    :class:`~mpiforce.model.NetworkPacking`).

    Attributes
    ----------
    kind : str
        The scene's ``packing.kind`` (``"hexagonal"``, ...): a name for
        messages and files, never a switch (ask a member instead).
    load_class : type
        The load it is built under (:class:`~mpiforce.model.Load`, or
        :class:`~mpiforce.model.NetworkLoad`); built from the scene's
        ``[load]`` section by keyword.
    layers, width : int
        ``L`` and ``M`` of the grid of grain slots (a network: 1 and ``n``).
    force_names : tuple of str
        Names of the forces, in the order of the rows of ``D`` (per grain slot
        for a lattice; ``N`` then ``T`` of every contact for a network).
    dim : int
        ``d``, the number of free parameters.
    network : Network or None
        The contact network, for a packing given as one (its geometry is
        stored with the run); None for a lattice.
    """

    kind: ClassVar[str]
    load_class: ClassVar[type]

    @property
    def layers(self) -> int: ...

    @property
    def width(self) -> int: ...

    @property
    def force_names(self) -> tuple: ...

    @property
    def dim(self) -> int: ...

    @property
    def network(self) -> Any: ...

    @classmethod
    def from_parameters(cls, parameters: dict, read_file: Callable[[str], dict]) -> Packing:
        """The packing of the scene's ``[packing]`` values (``kind`` removed), validated.

        ``read_file`` reads a network file into its ``{name: array}`` mapping
        (the store's reader): the model opens no file itself.
        """
        ...

    def describe(self) -> str:
        """One line for messages: ``"hexagonal L = 6, M = 13"``."""
        ...

    def grains(self) -> np.ndarray:
        """Which slots of the grid hold a grain, bool, shape (L, M)."""
        ...

    def positions(self) -> np.ndarray:
        """``x`` of every grain relative to the loaded one, shape (L, M); NaN where no grain is."""
        ...

    def contacts(self) -> np.ndarray:
        """Which forces exist, bool: raveled, one entry per row of ``D`` (a lattice: shape (L, M, len(force_names)))."""
        ...

    def size(self) -> PolytopeSize:
        """The polytope's sizes, before anything large is built (for the memory check)."""
        ...

    def is_single_point(self) -> bool:
        """Whether the ensemble is one point (nothing to sample)."""
        ...

    def exact_baseline(self, load) -> np.ndarray | None:
        """``<W>`` of the reference ensemble where symmetry fixes it exactly, shape (L, M); else None (sampled)."""
        ...

    def polytope(self, load) -> ForcePolytope:
        """The force network ensemble under ``load``."""
        ...

    def recorded_rows(self, depths) -> np.ndarray:
        """Rows of ``C`` the chains record for the recorded depths ``depths`` (1-based), shape (n_obs,), int."""
        ...

    def response_rows(self, rows) -> np.ndarray:
        """Which of the recorded ``rows`` a target run judges ``G_err`` on, bool, shape (n_obs,)."""
        ...

    def identity(self) -> dict:
        """What a checkpoint must match besides the scene's values (a network: its file's digest); ``{}`` for none."""
        ...

    def horizontal_fluctuation(self, polytope) -> tuple | None:
        """The paper's horizontal-force fluctuation variable of every grain slot, ``(D_fl, d0_fl)``
        (shapes (L*M, d), (L*M,)); None where the packing defines none."""
        ...

    def horizontal_forces(self, polytope) -> tuple | None:
        """The horizontal contact force between neighbours in a layer of every grain slot, ``(D_h, d0_h)``;
        None where the packing has no such contact."""
        ...


class LatticeMembers:
    """The members the lattices (hexagonal, rectangular) share, mixed into their dataclasses.

    A lattice's grid is its layers: depth ``z`` is row ``z - 1``; it records the
    ``W`` of every grain of the recorded depths, and a target run judges
    ``G_err`` below depth 1 (depth 1 holds the load itself).
    """

    load_class: ClassVar[type] = Load
    network = None

    if TYPE_CHECKING:  # supplied by each lattice's dataclass
        kind: ClassVar[str]
        layers: int
        width: int

        def size(self) -> PolytopeSize: ...

        def grains(self) -> np.ndarray: ...

    @classmethod
    def from_parameters(cls, parameters: dict, read_file=None):
        return cls(**parameters)

    def describe(self) -> str:
        return f"{self.kind} L = {self.layers}, M = {self.width}"

    @property
    def dim(self) -> int:
        """Number of free parameters ``d``."""
        return self.size().dim

    def recorded_rows(self, depths) -> np.ndarray:
        """Flat grain indices ``(z - 1) M + j`` of the depths ``depths``, slots without a grain left out."""
        M, present = self.width, self.grains()
        return np.concatenate([(z - 1) * M + np.flatnonzero(present[z - 1]) for z in depths])

    def response_rows(self, rows) -> np.ndarray:
        """Every recorded row below depth 1."""
        return np.asarray(rows) >= self.width

    def identity(self) -> dict:
        """Nothing besides the scene's values."""
        return {}

    def horizontal_forces(self, polytope) -> tuple | None:
        """None: no contact between neighbours in a layer (a lattice that has one, ``h``, says so)."""
        return None


def protocol_members(protocol=Packing) -> tuple:
    """Names of the members a class must have to meet ``protocol`` (attributes, properties and methods)."""
    names = set(getattr(protocol, "__annotations__", {}))
    names |= {n for n, v in vars(protocol).items() if not n.startswith("_")
              and (callable(v) or isinstance(v, (property, classmethod, staticmethod)))}
    return tuple(sorted(names))


def missing_members(obj, protocol=Packing) -> tuple:
    """The members of ``protocol`` that ``obj`` (a class or an instance) lacks; empty when it meets it.

    A dataclass's fields count as members of the class.
    """
    import dataclasses
    fields = {f.name for f in dataclasses.fields(obj)} if dataclasses.is_dataclass(obj) else set()
    return tuple(n for n in protocol_members(protocol) if n not in fields and not hasattr(obj, n))
