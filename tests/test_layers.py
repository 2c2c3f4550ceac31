"""The package's layers: no import runs back up, and the version has one owner."""

import ast
import tomllib
from pathlib import Path

import pytest

import mpiforce

ROOT = Path(mpiforce.__file__).parent
# What each layer may import from mpiforce (besides itself); see the package docstring.
BASE = {"errors", "version", "ensembles", "agreement"}
ALLOWED = {
    "errors": set(), "version": set(), "ensembles": set(), "agreement": {"errors"},
    "model": BASE,
    "kernels": {"version"},  # the numba cache's key (kernels/cache.py)
    "chains": BASE | {"model", "kernels"},
    "store": BASE,
    "analysis": BASE | {"model", "kernels", "chains", "store"},
    "scene": BASE | {"model", "chains"},
    "run": BASE | {"model", "kernels", "chains", "store", "analysis", "scene"},
    "harness": BASE | {"model", "kernels", "chains", "store", "analysis", "scene", "run"},
    "slurm": BASE,
    "process": BASE, "cli_parser": BASE,
    "cli": BASE | {"model", "kernels", "chains", "store", "analysis", "scene", "run", "slurm", "process",
                   "cli_parser"},
    "__main__": {"cli"},
}


def layer_of(path: Path) -> str:
    rel = path.relative_to(ROOT)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported_layers(source: str, path: Path) -> set:
    """The mpiforce layers a module's source imports (relative or absolute)."""
    rel = path.relative_to(ROOT)
    package = list(rel.parts[:-1]) if rel.name != "__init__.py" else list(rel.parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
                parts = base + (node.module.split(".") if node.module else [])
                if not parts:  # "from . import x" at the top: the names are layers
                    out.update(alias.name for alias in node.names)
                else:
                    out.add(parts[0])
            elif node.module and node.module.split(".")[0] == "mpiforce":
                parts = node.module.split(".")
                out.add(parts[1] if len(parts) > 1 else "__init__")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "mpiforce":
                    out.add(parts[1] if len(parts) > 1 else "__init__")
    return out


def violations(path: Path, source: str) -> set:
    layer = layer_of(path)
    return {dep for dep in imported_layers(source, path) if dep != layer and dep not in ALLOWED[layer]}


@pytest.mark.parametrize("path", sorted(p for p in ROOT.rglob("*.py") if p.name != "__init__.py" or p.parent != ROOT),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_import_runs_back_up(path):
    found = violations(path, path.read_text())
    assert not found, f"{path.relative_to(ROOT)} imports {found}"


def test_the_layer_check_catches_a_back_import():
    """Negative control: a model module that imports the run layer is caught, relative or absolute."""
    fake = ROOT / "model" / "fake.py"
    assert violations(fake, "from ..run import run_scene\n") == {"run"}
    assert violations(fake, "import mpiforce.store.result\n") == {"store"}
    assert violations(ROOT / "store" / "fake.py", "from .. import __version__\n") == {"__version__"}


def test_version_has_one_owner():
    pyproject = tomllib.loads((ROOT.parent / "pyproject.toml").read_text())
    assert "version" not in pyproject["project"] and "version" in pyproject["project"]["dynamic"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "mpiforce.version.__version__"}
    assert mpiforce.__version__.count(".") == 2
    assert not [p for p in ROOT.rglob("*.py") if "__version__ = " in p.read_text() and p.name != "version.py"]
