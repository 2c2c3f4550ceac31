"""The package's version (its one owner: pyproject.toml reads it as a dynamic version)."""

__version__ = "0.3.0"
