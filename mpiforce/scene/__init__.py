"""Scene files (TOML): the schema, its defaults, and the canonical text (docs/reference.md).

A scene is one packing under one load with one sampler set-up.  This
package checks the schema: unknown keys, keys of the other packing, wrong
types, the sampler's and the output's choices and ranges are
:class:`~mpiforce.errors.SceneError` naming the key.  The physics (``mu <
tan(angle)``, ``F > -p``, an odd width...) is the model's own to check,
with its own parameter names; :data:`PARAMETER_KEYS` says which key each of
those names is, so that its messages can name the key
(``mpiforce.run.plan``).  The physical defaults are the model's too
(:class:`~mpiforce.model.HexagonalPacking`, ...); the schema reads them from
there.

The sampler's options (their types, defaults, ranges and the methods they
apply to) are the samplers' own declarations (``mpiforce.chains.samplers``);
which kinds have each packing and load key is read from the packings' and
their loads' dataclass fields.

- :mod:`~mpiforce.scene.schema`: every key, its types and default, which kinds have it, the later keys,
  and :class:`Scene`, a validated scene;
- :mod:`~mpiforce.scene.validation`: reading a scene file and its ``--set`` overrides, and checking them
  against the schema (:func:`read_scene`, :func:`validate`);
- :mod:`~mpiforce.scene.text`: the canonical TOML text (:func:`toml_text`) and ``--set`` values.

Dependency rule: the model's packing and load classes, the chains' method
names and option declarations, ``mpiforce.errors``; nothing that runs.
"""

from .schema import (BASELINES, INT_LIMIT, KIND_KEYS, KINDS, LATER_KEYS, MAX_ROUNDS, PARAMETER_KEYS, QUIET_KEYS,
                     REQUIRED, REQUIRED_FOR, SAMPLER_OPTIONS, SCHEMA, SWEEP_LIMIT, WRITERS, Scene)
from .text import parse_override, short_repr, toml_text, toml_value
from .validation import SYMBOLS, did_you_mean, read_scene, validate

__all__ = [
    "BASELINES", "INT_LIMIT", "KINDS", "KIND_KEYS", "LATER_KEYS", "MAX_ROUNDS", "PARAMETER_KEYS", "QUIET_KEYS",
    "REQUIRED", "REQUIRED_FOR", "SAMPLER_OPTIONS", "SCHEMA", "SWEEP_LIMIT", "SYMBOLS", "WRITERS", "Scene",
    "did_you_mean", "parse_override", "read_scene", "short_repr", "toml_text", "toml_value", "validate",
]
