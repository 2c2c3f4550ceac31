"""The two ensembles of every run, by name: the single owner of ``("loaded", "reference")``.

Ensemble ``0`` is the loaded one (the scene's load with the overload on
its grain), ensemble ``1`` the reference one (the same load without it),
whose mean is the baseline of the response ``G`` (docs/model.md).  The run
file's groups (``/ensembles/<name>``, ``/chains/<name>``), the checkpoints'
file names and the messages all use these names.

Dependency rule: nothing (it sits under every layer, beside
``mpiforce.errors``).
"""

ENSEMBLES = ("loaded", "reference")
LOADED, REFERENCE = 0, 1


def ensemble_name(ensemble) -> str:
    """The name of ensemble ``0`` or ``1``; anything else as its ``repr`` (for a message about a bad file)."""
    return ENSEMBLES[ensemble] if ensemble in (0, 1) else repr(ensemble)
