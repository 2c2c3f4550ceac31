"""Reading and checking a scene: its file, its ``--set`` overrides, and the schema's types, choices and ranges.

Unknown keys, keys of another packing, wrong types, the sampler's and the
output's choices and ranges are :class:`~mpiforce.errors.SceneError`
naming the key, with the closest known key or choice
(:func:`did_you_mean`).  The physics (``mu < tan(angle)``, ``F > -p``, an
odd width...) is the model's own to check, with its own parameter names
(:data:`~mpiforce.scene.schema.PARAMETER_KEYS` says which key each is).

Dependency rule: the schema (:mod:`~mpiforce.scene.schema`), the chains'
method and start names, ``mpiforce.errors``; nothing that runs.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from ..chains import METHODS, STARTS
from ..errors import SceneError
from .schema import (_NUM, BASELINES, INT_LIMIT, KIND_KEYS, KINDS, MAX_ROUNDS, REQUIRED, REQUIRED_FOR,
                     SAMPLER_OPTIONS, SCHEMA, SWEEP_LIMIT, WRITERS, Scene)
from .text import parse_override, short_repr


def read_scene(path, overrides=(), allow_reference=False) -> Scene:
    """Read, override and check a scene file against the schema.

    Parameters
    ----------
    path : str or Path
    overrides : iterable of str
        ``KEY=VALUE`` strings, as given to ``--set``.
    allow_reference : bool
        Accept ``load.overload = 0``, the reference ensemble (for ``export``;
        a run needs ``F != 0``).
    """
    path = Path(path)
    try:
        if path.exists() and not path.is_dir() and not path.is_file():
            raise SceneError(f"{path}: not a regular file, not a scene file")  # a FIFO would block forever
        raw = path.read_bytes()
    except IsADirectoryError:
        raise SceneError(f"{path}: is a directory, not a scene file") from None
    except OSError as exc:
        raise SceneError(f"{path}: cannot read scene file: {exc.strerror}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise SceneError(f"{path}: not a text file (scene files are TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise SceneError(f"{path}: not a scene file: arrays or tables nested too deeply to be read") from None
    flat = _flatten(data)
    for key in ("packing.file", "packing.contacts_file"):  # a network file is found beside its scene
        if isinstance(flat.get(key), str):
            flat[key] = str((path.parent / flat[key]).absolute())
    for text in overrides:
        key, value = parse_override(text)
        flat[key] = str(Path(value).absolute()) if key in ("packing.file", "packing.contacts_file") \
            and isinstance(value, str) else value
    return validate(flat, default_name=path.stem, allow_reference=allow_reference)


# The model's symbols (docs/model.md: F, p, L, ...), and the keys that set them: ``load.F`` is ``load.overload``.
SYMBOLS = {"F": "load.overload", "p": "load.pressure", "g": "load.gravity", "w": "load.gravity",
           "L": "packing.layers", "M": "packing.width", "k": "packing.lateral", "theta": "packing.angle"}


def did_you_mean(word: str, candidates) -> str:
    """``"; did you mean 'x'?"`` for the closest candidate (difflib's ratio of at least 0.6), else ``""``.

    A key in the wrong section (``sampler.kind``) finds ``packing.kind``
    first: the same last part in another section.  A symbol of the model
    (``load.F``) finds the key that sets it (:data:`SYMBOLS`).
    """
    import difflib
    candidates = list(candidates)
    tail = word.rsplit(".", 1)[-1]
    if tail in SYMBOLS and SYMBOLS[tail] in candidates and word != SYMBOLS[tail]:
        return f"; did you mean {SYMBOLS[tail]!r}? ({tail} is {SYMBOLS[tail].split('.')[1]})"
    close = [c for c in candidates if "." in word and c != word and c.rsplit(".", 1)[-1] == tail][:2]
    close = close or difflib.get_close_matches(word, candidates, n=1)
    return "; did you mean " + " or ".join(repr(c) for c in close) + "?" if close else ""


def _flatten(data: dict) -> dict:
    flat = {}
    for key, value in data.items():
        if isinstance(value, dict):
            if key not in SCHEMA or not key:
                raise SceneError(f"unknown section [{key}]{did_you_mean(key, [s for s in SCHEMA if s])}; known: "
                                 + ", ".join(s for s in SCHEMA if s))
            for sub, v in value.items():
                if isinstance(v, dict):
                    raise SceneError(f"unknown section [{key}.{sub}]")
                flat[f"{key}.{sub}"] = v
        else:
            flat[key] = value
    return flat


def _kind_has(kind, key: str) -> bool:
    """Whether a packing of ``kind`` has the key (an unknown kind has none but the common ones: its error follows)."""
    owners = KIND_KEYS.get(key)
    return owners is None or kind in owners


def _check_choice(key: str, value: str, choices) -> None:
    if value not in choices:
        raise SceneError(f"{key} must be one of {', '.join(choices)}, got {short_repr(value)}"
                         f"{did_you_mean(value, choices)}")


def _check_sampler_options(flat: dict, values: dict) -> None:
    """Each sampler option as its sampler declares it: given only to a method that has it, and in its range."""
    method = values["sampler.method"]
    for key, (option, methods) in SAMPLER_OPTIONS.items():
        if key in flat and method not in methods:
            raise SceneError(f"{key} applies to {', '.join(methods)} only")
        problem = option.problem(values[key])
        if problem is not None:
            did = did_you_mean(values[key], option.choices) if option.choices else ""
            raise SceneError(f"{key} {problem}, got {short_repr(values[key])}{did}")


def validate(flat: dict, default_name: str = "scene", allow_reference: bool = False) -> Scene:
    """Check a flat ``{dotted key: value}`` mapping and fill in defaults."""
    known = {(f"{s}.{k}" if s else k): spec for s, keys in SCHEMA.items() for k, spec in keys.items()}
    for key in flat:
        if key not in known:
            raise SceneError(f"unknown key {short_repr(key)}{did_you_mean(key, known)}")
    values = {}
    for key, (types, default) in known.items():
        if key in flat:
            v = flat[key]
            if types == (int,) and isinstance(v, float) and math.isfinite(v) and v.is_integer():
                v = int(v)  # sweeps = 1e4 is 10000
            if types == (int,) and isinstance(v, float):
                near = f"; a whole number, such as {round(v)}" if math.isfinite(v) else ""
                raise SceneError(f"{key} must be int, got {v!r}{near}")
            if isinstance(v, bool) or not isinstance(v, types):
                want = " or ".join(t.__name__ for t in types)
                raise SceneError(f"{key} must be {want}, got {short_repr(v)}")
            if isinstance(v, str) and any(ord(ch) < 32 or ord(ch) == 127 for ch in v):
                raise SceneError(f"{key} must not contain control characters, got {short_repr(v)}")
            if isinstance(v, int) and not -INT_LIMIT <= v <= INT_LIMIT:
                raise SceneError(f"{key} = {short_repr(v)} is beyond {INT_LIMIT} in magnitude (counts and seeds "
                                 "are kept exactly as 64-bit integers and doubles)")
            if types == _NUM:
                v = float(v)  # one spelling of each number: 10 and 10.0 are the same scene (a run's identity)
            values[key] = v
        elif default is REQUIRED and _kind_has(flat.get("packing.kind"), key):
            raise SceneError(f"missing required key {key!r}")
        else:
            values[key] = default
    kind = values["packing.kind"]
    _check_choice("packing.kind", kind, KINDS)
    for key in REQUIRED_FOR.get(kind, ()):
        if key not in flat:
            raise SceneError(f"missing required key {key!r} (a {kind} packing has no default for it)")
    for key, kinds in KIND_KEYS.items():
        if kind not in kinds:
            if key in flat:
                raise SceneError(f"{key} does not apply to a {kind} packing")
            values.pop(key)
    L = values.get("packing.layers", 1)
    if L > 2000:
        raise SceneError(f"packing.layers = {L} is beyond what this version can hold in memory (at most 2000)")
    M = values.get("packing.width")
    if M is not None and (M > 100001 or L * M > 2000 * 4001):
        raise SceneError(f"packing.width = {M} is beyond what this version can hold in memory (at most 100001, "
                         "and layers x width at most 2000 x 4001)")
    for key, low in (("packing.floor_y", -math.inf), ("packing.weight_per_area", 0.0)):  # a LAMMPS dump's
        v = values.get(key)
        if v is not None and not (math.isfinite(v) and v >= low):
            raise SceneError(f"{key} must be a finite number" + (f" >= {low:g}" if low > -math.inf else "")
                             + f", got {v!r}")
    if values["load.overload"] == 0 and not allow_reference:
        raise SceneError("load.overload must not be 0: the response G needs F != 0")
    for key, low in (("sampler.chains", 1), ("sampler.sweeps", 1), ("sampler.burn_in", 0),
                     ("sampler.batches", 2), ("sampler.refresh_every", 1), ("sampler.seed", 0),
                     ("sampler.trace_draws", 2), ("sampler.checkpoint_every", 1)):
        if values[key] is not None and values[key] < low:
            raise SceneError(f"{key} must be >= {low}, got {values[key]}")
    _check_choice("sampler.method", values["sampler.method"], METHODS)
    _check_sampler_options(flat, values)
    _check_choice("sampler.start", values["sampler.start"], STARTS)
    _check_choice("sampler.baseline", values["sampler.baseline"], BASELINES)
    _check_choice("output.writer", values["output.writer"], WRITERS)
    for key in ("sampler.trace_draws",):
        if values[key] % 2:
            raise SceneError(f"{key} must be even, got {values[key]}")
    target = values["sampler.target_G_err"]
    if target is not None:
        if not math.isfinite(target) or target <= 0:
            raise SceneError(f"sampler.target_G_err must be a positive number, got {target!r}")
        if values["sampler.max_sweeps"] is None:
            values["sampler.max_sweeps"] = 20 * values["sampler.sweeps"]
        rounds = -(-values["sampler.max_sweeps"] // values["sampler.sweeps"])
        if rounds > MAX_ROUNDS:
            raise SceneError(f"sampler.max_sweeps / sampler.sweeps = {rounds} rounds, more than {MAX_ROUNDS} (each "
                             "round pools every chain): raise sampler.sweeps or lower sampler.max_sweeps")
        if values["sampler.max_sweeps"] < values["sampler.sweeps"]:
            raise SceneError(f"sampler.max_sweeps = {values['sampler.max_sweeps']} must be >= sampler.sweeps = "
                             f"{values['sampler.sweeps']} (a target run checks every sweeps)")
    elif values["sampler.max_sweeps"] is not None:
        raise SceneError("sampler.max_sweeps needs sampler.target_G_err (it caps a target run)")
    depths = values.get("sampler.layers")
    if depths is not None:
        if not depths or not all(isinstance(z, int) and not isinstance(z, bool) and 1 <= z <= L for z in depths):
            raise SceneError(f"sampler.layers must be a non-empty list of depths between 1 and {L}, "
                             f"got {short_repr(depths)}")
        values["sampler.layers"] = sorted(set(depths))
    if values["name"] is None:
        values["name"] = default_name  # a file stem: it may hold any character but NUL
        if any(ord(ch) < 32 or ord(ch) == 127 for ch in default_name):
            raise SceneError(f"name: the scene file's name {default_name!r} has control characters; set name")
    name = values["name"]
    if values["output.path"] is None and ("/" in name or "\\" in name or name in ("", ".", "..")):
        # The default output is runs/NAME.h5: a name that is a path would write outside runs/.
        raise SceneError(f"name = {short_repr(name)} is not a plain file name (it gives the default output "
                         "runs/NAME.h5); drop the '/' (or set output.path)")
    for key in ("sampler.burn_in", "sampler.sweeps", "sampler.max_sweeps"):
        if values[key] is not None and values[key] > SWEEP_LIMIT:
            raise SceneError(f"{key} = {values[key]} is beyond {SWEEP_LIMIT} sweeps (2**53, counted exactly)")
    if values["output.path"] is None:
        values["output.path"] = f"runs/{values['name']}.h5"
    return Scene(values)
