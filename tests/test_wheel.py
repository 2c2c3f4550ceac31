"""A wheel built from a clean copy of the sources carries the package data, and works when installed."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent


def clean_copy(dest: Path) -> Path:
    """What a fresh checkout has for building: the package and its metadata, without build leftovers.

    Symlinks are kept as symlinks (a link out of the package dangles here, as it would in an sdist).
    """
    dest.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dest / name)
    shutil.copytree(ROOT / "mpiforce", dest / "mpiforce", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc"))
    return dest


@pytest.mark.wheel
@pytest.mark.e2e
def test_a_wheel_from_a_clean_copy_carries_the_template_and_renders_a_job(tmp_path):
    src = clean_copy(tmp_path / "src")
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "-w", str(wheels), str(src)], check=True, capture_output=True, timeout=300)
    (wheel,) = wheels.glob("mpiforce-*.whl")
    template = ROOT / "mpiforce" / "templates" / "single.sbatch"
    assert template.is_file() and not template.is_symlink() and not template.parent.is_symlink()
    with zipfile.ZipFile(wheel) as zf:
        assert zf.read("mpiforce/templates/single.sbatch") == template.read_bytes()

    # Installed as a plain (non-editable) package, `mpiforce slurm` finds it through importlib.resources.
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--target", str(target),
                    str(wheel)], check=True, capture_output=True, timeout=300)
    scene = tmp_path / "s.toml"
    scene.write_text('[packing]\nkind = "hexagonal"\nlayers = 2\n[load]\noverload = 1.0\n')
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    code = "import mpiforce, sys; print(mpiforce.__file__); sys.exit(mpiforce.cli.main(sys.argv[1:]))"
    proc = subprocess.run([sys.executable, "-c", "import mpiforce.cli; " + code, "slurm", str(scene)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    first, text = proc.stdout.split("\n", 1)
    assert Path(first).is_relative_to(target), first
    assert "#SBATCH --signal=B:USR1@120" in text and "--resume" in text
