"""The scene schema: every key, its types and default, which packings have it, and :class:`Scene`.

:data:`SCHEMA` maps each section to its keys, ``(types, default)``; a
default of :data:`REQUIRED` must be given.  The physical defaults are the
model's (:class:`~mpiforce.model.HexagonalPacking`, ...), the sampler's
options and their defaults the samplers' own declarations
(``mpiforce.chains.samplers``), read from there.  Which kinds have each
packing and load key (:data:`KIND_KEYS`, :data:`REQUIRED_FOR`) is read from
the packings' and their loads' dataclass fields.  :data:`LATER_KEYS` and
:data:`QUIET_KEYS` are the keys added after the first scene format, at the
values that leave older runs' identity and text as they were.

Dependency rule: the model's packing and load classes, the chains' method
names and option declarations; nothing that runs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..chains import DEFAULT_METHOD, ChainSettings, all_options
from ..model import PACKINGS, HexagonalPacking, Load, RectangularPacking
from .text import toml_text


def _model_default(cls, name):
    """The default of a dataclass field: the model owns the physical defaults, the chains the sampler's."""
    return next(f.default for f in dataclasses.fields(cls) if f.name == name)


# section -> key -> (types, default); a default of REQUIRED must be given.
REQUIRED = object()
_NUM = (int, float)
SCHEMA: dict[str, dict[str, tuple]] = {
    "": {"name": ((str,), None)},
    "packing": {
        "kind": ((str,), REQUIRED),
        "layers": ((int,), REQUIRED),
        "width": ((int,), None),  # the packing's default, 2L + 1, filled in by the plan
        "lateral": (_NUM, _model_default(HexagonalPacking, "lateral")),
        "sides": ((str,), _model_default(HexagonalPacking, "sides")),
        # the packing's default for its sides ("layer" if periodic), filled in by the plan
        "lateral_sum": ((str,), None),
        "mu": (_NUM, _model_default(RectangularPacking, "mu")),
        "angle": (_NUM, _model_default(RectangularPacking, "angle")),
        "floor": ((str,), _model_default(HexagonalPacking, "floor")),
        "free_variable": ((str,), _model_default(RectangularPacking, "free_variable")),
        # hexagonal: "closing" (the default) or "pairs" (periodic sides, layer sums), filled in by the plan
        "basis": ((str,), None),
        "file": ((str,), REQUIRED),  # network: the network file (docs/networks.md)
        # network read from a LAMMPS dump: the pairs' dump, the floor's height, gravity per unit area
        "contacts_file": ((str,), None),
        "floor_y": (_NUM, None),
        "weight_per_area": (_NUM, None),
    },
    "load": {
        "pressure": (_NUM, _model_default(Load, "pressure")),
        "overload": (_NUM, REQUIRED),
        "gravity": (_NUM, _model_default(Load, "gravity")),
        "grain": ((int,), REQUIRED),  # network: the loaded grain
    },
    "sampler": {
        "method": ((str,), DEFAULT_METHOD),
        "chains": ((int,), 4),
        "sweeps": ((int,), 2000),
        "burn_in": ((int,), 200),
        "seed": ((int,), 1),
        "baseline": ((str,), "auto"),
        "layers": ((list,), None),
        "batches": ((int,), _model_default(ChainSettings, "n_batches")),
        "refresh_every": ((int,), _model_default(ChainSettings, "refresh_every")),
        "trace_draws": ((int,), _model_default(ChainSettings, "trace_draws")),
        "checkpoint_every": ((int,), 1000),
        "start": ((str,), _model_default(ChainSettings, "start")),
        # Then every sampler's own options, as it declares them (mpiforce.chains.samplers), and:
        "target_G_err": (_NUM, None),
        "max_sweeps": ((int,), None),
    },
    "output": {"path": ((str,), None), "writer": ((str,), "auto")},
}
# The samplers' options (a None default is filled in by the plan: slow_directions by packing), by dotted key.
SAMPLER_OPTIONS = {f"sampler.{name}": (option, methods) for name, (option, methods) in all_options().items()}
_generic = list(SCHEMA["sampler"].items())
SCHEMA["sampler"] = dict(_generic[:-2] + [(k[8:], (o.types, o.default)) for k, (o, _) in SAMPLER_OPTIONS.items()]
                         + _generic[-2:])
KINDS = tuple(PACKINGS)
# Integers of a scene fit in 63 bits (numpy, numba and HDF5 hold them as int64); sweep counts, summed, in 2**53.
INT_LIMIT = 2 ** 63 - 1
SWEEP_LIMIT = 2 ** 53
MAX_ROUNDS = 10000  # rounds of a target run (sampler.max_sweeps / sampler.sweeps)


def _fields(cls) -> dict:
    """``{name: dataclasses.Field}`` of a model dataclass."""
    return {f.name: f for f in dataclasses.fields(cls)}


# Which kinds have each packing and load key, read from the packings' and their loads' dataclass fields: the
# other kinds refuse the key, and a REQUIRED one is required of these kinds only.  (A network's grid is one row:
# it has no layers, width or floor; its load is its file's external forces plus F on load.grain.)  The recorded
# depths (sampler.layers) are for packings with layers.
_OWNERS = {"packing": lambda cls: cls, "load": lambda cls: cls.load_class}
KIND_KEYS = {f"{section}.{key}": kinds for section, owner in _OWNERS.items() for key in SCHEMA[section] if key != "kind"
             for kinds in [tuple(kind for kind, cls in PACKINGS.items() if key in _fields(owner(cls)))]
             if kinds != tuple(PACKINGS)}
KIND_KEYS["sampler.layers"] = KIND_KEYS["packing.layers"]
# Keys with a default in the schema that a kind's dataclass has no default for: that kind must give them
# (a network's mu).
REQUIRED_FOR = {kind: tuple(f"packing.{key}" for key, f in _fields(cls).items()
                            if key in SCHEMA["packing"] and SCHEMA["packing"][key][1] is not REQUIRED
                            and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING)
                for kind, cls in PACKINGS.items()}
BASELINES = ("auto", "sampled")
WRITERS = ("auto", "gather", "mpio")
# Keys added after the first scene format, at the values that leave a scene as it was before them: a run's
# identity leaves them out at these values, so checkpoints and outputs written before them still match.
LATER_KEYS = {"packing.sides": "periodic", "packing.lateral_sum": "layer", "packing.floor": "pegs",
              "packing.free_variable": "Ta", "sampler.start": "interior", "packing.contacts_file": None,
              "packing.basis": "closing", "packing.floor_y": None, "packing.weight_per_area": None,
              **{k: o.before for k, (o, _) in SAMPLER_OPTIONS.items() if o.later}}
# Later keys the scene's text leaves out at these values too, so that the text stored in a run file (and pinned
# in tests/golden) stays what it was before them; reading the text back gives the same value.
QUIET_KEYS = {"packing.floor": "pegs", "packing.basis": "closing",
              **{k: o.before for k, (o, _) in SAMPLER_OPTIONS.items() if o.later}}
# The model's parameter names, and the scene keys that set them.
PARAMETER_KEYS = {key: f"{section}.{key}" for section in ("packing", "load") for key in SCHEMA[section]}


@dataclass(frozen=True)
class Scene:
    """A validated scene with every default filled in.

    ``values`` maps dotted keys (``"packing.layers"``) to values; top-level
    keys have no section (``"name"``).
    """

    values: dict

    def __getitem__(self, key):
        return self.values[key]

    @property
    def kind(self) -> str:
        return self.values["packing.kind"]

    def section(self, name: str) -> dict:
        """``{key: value}`` of one section (``"packing"``, ``"load"``, ``"sampler"``, ``"output"``)."""
        prefix = name + "."
        return {k[len(prefix):]: v for k, v in self.values.items() if k.startswith(prefix)}

    def with_values(self, **changes) -> Scene:
        """A copy with some dotted keys set (``**{"packing.width": 9}``)."""
        return Scene({**self.values, **changes})

    def to_toml(self) -> str:
        """The scene as TOML text, with every default filled in (but :data:`QUIET_KEYS` at their values)."""
        def value(key):
            v = self.values.get(key)
            return None if key in QUIET_KEYS and v == QUIET_KEYS[key] else v
        return toml_text({section: {k: value(f"{section}.{k}" if section else k) for k in keys}
                          for section, keys in SCHEMA.items()})
