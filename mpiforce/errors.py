"""Errors a user can cause, as opposed to bugs.

The command line turns a :class:`SceneError` into one line on stderr and exit
status 2, never a traceback.
"""


class SceneError(ValueError):
    """A scene, option or file that no ensemble or run can satisfy.

    ``collective`` is True when every MPI rank raises the same error at the
    same point (the decision was taken on rank 0 and broadcast), so each rank
    may simply exit; otherwise the command line aborts the whole job.
    """

    collective = False


class _Verbatim(dict):
    def __missing__(self, key):
        return key


class ParameterError(SceneError):
    """A physical parameter outside the range where its ensemble exists.

    Raised by the model, which names parameters as it spells them (``mu``,
    ``lateral``, ``overload``).  The message is a template in which every
    parameter name stands in braces, so a caller that knows other names for
    them (the scene's keys, ``packing.mu``) can say it in those:
    :meth:`render`.

    Parameters
    ----------
    parameter : str
        The parameter at fault.
    template : str
        The message, with parameter names in braces: ``"{mu} = 1.5 must be < tan({angle})"``.
    """

    def __init__(self, parameter: str, template: str):
        self.parameter = parameter
        self.template = template
        super().__init__(self.render({}))

    def render(self, names: dict) -> str:
        """The message with each ``{name}`` replaced by ``names[name]`` (or left as the name)."""
        return self.template.format_map(_Verbatim(names))
