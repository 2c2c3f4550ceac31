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
