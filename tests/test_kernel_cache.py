"""The numba cache cannot be stale: an edit to a kernel that another kernel calls is used at once.

numba checks a cached function against its own file only; ``direction_chords``
(``directions.py``) calls ``chord`` (``linalg.py``).  On a copy of the package
the caller is compiled and cached, then ``chord`` is edited, and a fresh
process must run the new ``chord``.  The negative control does the same with
a cache directory that ignores the sources (numba's own policy), and must see
the stale result.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import mpiforce

# One chord along u = (1,) in the box -1 <= t <= 1 from t = 0: (lo, hi) = (-1, 1); with the uniform 0.9 and
# q = 0.5 the point moves to lo + 0.8 (hi - lo) = 0.6.  Halving hi (the edit) moves it to 0.2 instead.
PROBE = """
import json, numpy as np
import mpiforce.kernels as k
t = np.zeros(1); slack = np.ones(2)
k.direction_chords(t, slack, np.ones((1, 1)), np.array([[1.0, -1.0]]), np.array([0.9]), 0.5)
stats = k.direction_chords.stats
print(json.dumps({"t": t[0], "dir": str(k.CACHE_DIR), "file": k.__file__, "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""


def probe(root: Path, cache: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(cache))
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, cwd=root,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).is_relative_to(root)  # the copy, not the installed package
    return out


def copy_package(root: Path, fixed_key: bool = False) -> Path:
    shutil.copytree(Path(mpiforce.__file__).parent, root / "mpiforce",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    if fixed_key:  # numba's own policy: one directory whatever the sources say
        cache_py = root / "mpiforce" / "kernels" / "cache.py"
        text = cache_py.read_text()
        assert 'f"mpiforce-{__version__}-{source_hash()}"' in text
        cache_py.write_text(text.replace('f"mpiforce-{__version__}-{source_hash()}"', '"fixed"'))
    return root


def edit_chord(root: Path) -> None:
    linalg = root / "mpiforce" / "kernels" / "linalg.py"
    text = linalg.read_text()
    assert text.count("    return lo, hi\n") == 1
    linalg.write_text(text.replace("    return lo, hi\n", "    return lo, 0.5 * hi\n"))


@pytest.mark.e2e
@pytest.mark.parametrize("fixed_key", [False, True], ids=["keyed", "negative-control-fixed-dir"])
def test_an_edited_callee_in_another_file_is_used(tmp_path, fixed_key):
    root = copy_package(tmp_path / "pkg", fixed_key)
    cache = tmp_path / "cache"
    first = probe(root, cache)
    assert first["t"] == pytest.approx(0.6) and first["misses"] == 1
    assert Path(first["dir"]).parent == cache
    if not fixed_key:
        again = probe(root, cache)
        assert again["t"] == pytest.approx(0.6) and again["hits"] == 1 and again["misses"] == 0  # it is a cache
    edit_chord(root)
    after = probe(root, cache)
    if fixed_key:
        assert after["t"] == pytest.approx(0.6) and after["hits"] == 1  # stale: the old chord ran
    else:
        assert after["t"] == pytest.approx(0.2) and after["misses"] == 1  # the edit is used
        assert after["dir"] != first["dir"]


def test_the_key_follows_every_kernel_source(tmp_path):
    from mpiforce.kernels.cache import source_hash
    src = Path(mpiforce.__file__).parent / "kernels"
    for path in src.glob("*.py"):
        shutil.copy2(path, tmp_path / path.name)
    before = source_hash(tmp_path)
    assert before == source_hash(src)
    with open(tmp_path / "record.py", "a") as fh:
        fh.write("\n# an edit\n")
    assert source_hash(tmp_path) != before
