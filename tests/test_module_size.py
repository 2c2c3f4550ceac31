"""No module of the package is over 350 lines (issue 23): a module that grows past it is split along a seam."""

from pathlib import Path

import mpiforce

ROOT = Path(mpiforce.__file__).parent
MAX_LINES = 350
# Modules allowed over the limit for now, each with its reason (none today).
EXCLUDED: set = set()


def too_long(root: Path, limit: int, excluded=frozenset()) -> dict:
    """``{module: lines}`` of the modules under ``root`` longer than ``limit`` lines (``excluded`` aside)."""
    found = {p.relative_to(root).as_posix(): len(p.read_text().splitlines()) for p in sorted(root.rglob("*.py"))}
    return {name: n for name, n in found.items() if n > limit and name not in excluded}


def test_no_module_is_over_350_lines():
    assert not too_long(ROOT, MAX_LINES, EXCLUDED)


def test_an_exclusion_is_still_needed():
    """An excluded module that has come under the limit (or gone) is no longer excluded: drop it from EXCLUDED."""
    assert set(too_long(ROOT, MAX_LINES)) >= EXCLUDED


def test_the_check_catches_a_long_module(tmp_path):
    """Negative control: a module of 351 lines, in a subpackage, is found; one of 350 is not."""
    (tmp_path / "layer").mkdir()
    (tmp_path / "layer" / "long.py").write_text("x = 1\n" * (MAX_LINES + 1))
    (tmp_path / "short.py").write_text("x = 1\n" * MAX_LINES)
    assert too_long(tmp_path, MAX_LINES) == {"layer/long.py": MAX_LINES + 1}
    assert too_long(tmp_path, MAX_LINES, {"layer/long.py"}) == {}
