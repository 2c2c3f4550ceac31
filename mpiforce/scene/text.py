"""The scene's TOML text: values and sections out (the canonical text), ``--set KEY=VALUE`` in.

:func:`toml_text` writes ``{section: {key: value}}`` as TOML, one spelling
of each value (:func:`toml_value`), so that a scene's text, stored in its
run file, reads back as the same scene; :func:`parse_override` reads one
``--set`` value as TOML (a bare word as a string); :func:`short_repr`
says any input in a message of readable length.

Dependency rule: ``mpiforce.errors``; nothing about the schema.
"""

from __future__ import annotations

import math
import tomllib

from ..errors import SceneError


def toml_text(sections: dict) -> str:
    """TOML text of ``{section: {key: value}}`` (section ``""`` for top-level keys; None values left out)."""
    lines = []
    for section, items in sections.items():
        items = [(k, v) for k, v in items.items() if v is not None]
        if not items:
            continue
        if section:
            lines.append(f"\n[{section}]")
        lines.extend(f"{k} = {toml_value(v)}" for k, v in items)
    return "\n".join(lines).lstrip("\n") + "\n"


def toml_value(v) -> str:
    """One value as TOML (a float by its repr, so it reads back exactly; NaN and infinities as TOML spells them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return str(v)


def parse_override(text: str) -> tuple[str, object]:
    """``"sampler.sweeps=500"`` -> ``("sampler.sweeps", 500)``; the value is TOML."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SceneError(f"--set {short_repr(text)}: expected KEY=VALUE, for example sampler.sweeps=500")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word is a string: --set sampler.method=ball-walk
    except RecursionError:
        raise SceneError(f"--set {key}: the value is nested too deeply to be read") from None
    return key, value


def short_repr(value) -> str:
    """``repr(value)`` cut to a readable length and nesting depth (for messages about any input)."""
    import reprlib
    r = reprlib.Repr()
    r.maxlevel, r.maxstring, r.maxother, r.maxlist, r.maxdict = 3, 60, 60, 6, 6
    try:
        return r.repr(value)
    except (RecursionError, ValueError):
        return f"a {type(value).__name__}"
