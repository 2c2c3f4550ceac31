"""Errors a user can cause, as opposed to bugs.

The command line turns a :class:`SceneError` into one line on stderr and exit
status 2, never a traceback.
"""


class SceneError(ValueError):
    """A scene, option or file that no ensemble or run can satisfy."""
