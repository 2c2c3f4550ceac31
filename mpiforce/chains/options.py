"""A sampler's scene options, declared once: :class:`Option` (``sampler.<name>``) and the check of a value.

Each sampler (:mod:`~mpiforce.chains.samplers`) lists its options as a tuple
of :class:`Option`: name, scene types, default, range or choices, and what
it means.  The scene's schema and validation (:mod:`mpiforce.scene`), the
plan (:mod:`mpiforce.run.plan`), the chains' settings
(:class:`~mpiforce.chains.ChainSettings`) and the report read the
declaration; :func:`check_options` holds a sampler's keyword arguments to
it.

Dependency rule: the standard library only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class Option(Generic[T]):
    """One scene option of a sampler, ``sampler.<name>``: its types, default and allowed values.

    Attributes
    ----------
    name : str
        The key in the scene's ``[sampler]`` section, and the sampler's keyword argument.
    types : tuple of type
        What the scene may give (``(int, float)`` is read as a float).
    default : T
        The value when the scene gives none: a ``T`` (an ``Option[str]``
        has a str default).  An ``Option[int | None]`` may have None, which
        means what ``doc`` says (filled in by the plan from the packing, or
        computed by the chains).
    doc : str
        What it means, for the reference and the messages.
    choices : tuple
        The allowed values of a string option (empty: any).
    low : float or None
        Smallest allowed value.
    below : float or None
        The allowed values are ``< below``.
    later : bool
        Added after the first scene format: a run's identity and its scene's
        text leave it out at :attr:`earlier`, so older checkpoints and outputs still match.
    earlier : T or None
        With ``later``, the value runs written before the key had (what its
        absence from a run's identity means); None: the default.
    """

    name: str
    types: tuple[type, ...]
    default: T
    doc: str
    choices: tuple = ()
    low: float | None = None
    below: float | None = None
    later: bool = False
    earlier: T | None = None

    @property
    def before(self):
        """The value of a later option in a run written before it: :attr:`earlier`, or the default."""
        return self.default if self.earlier is None else self.earlier

    def problem(self, value) -> str | None:
        """Why ``value`` is not allowed (the end of a sentence that starts with the key), or None."""
        if value is None:
            return None if self.default is None else "must be given"
        if self.choices and value not in self.choices:
            return f"must be one of {', '.join(self.choices)}"
        if isinstance(value, float) and not math.isfinite(value):
            return self._range()
        if (self.low is not None and value < self.low) or (self.below is not None and not value < self.below):
            return self._range()
        return None

    def _range(self) -> str:
        if self.below is not None:
            return f"must lie in [{self.low:g}, {self.below:g}) ({self.doc})"
        return f"must be >= {self.low:g}"


def check_options(options: tuple, **values) -> None:
    """Each value against its declaration among ``options`` (:meth:`Option.problem`); ValueError naming the
    option for a bad one."""
    for option in options:
        if option.name in values:
            problem = option.problem(values[option.name])
            if problem is not None:
                raise ValueError(f"{option.name} {problem}, got {values[option.name]!r}")
