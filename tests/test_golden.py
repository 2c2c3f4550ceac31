"""A small run pinned to a golden file, bit for bit: a refactor that changes no result passes.

The golden file holds ``G`` and ``G_err`` as exact hex floats, every root
and group attribute but the wall time, and digests of the chains' tables.
A change that is meant to change results regenerates it::

    MPIFORCE_REGENERATE_GOLDEN=1 .venv/bin/python -m pytest tests/test_golden.py

and says so in its commit.
"""

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from mpiforce import load_scene, read_result, run_scene

GOLDEN = Path(__file__).parent / "golden" / "small-runs.json"
SCENES = {
    "hex-sampled": dict(packing={"kind": "hexagonal", "layers": 4}, load={"overload": 5.0},
                        sampler=dict(chains=3, sweeps=300, burn_in=30, seed=11, baseline="sampled", trace_draws=16)),
    "rect-exact": dict(packing={"kind": "rectangular", "layers": 4, "mu": 0.4}, load={"overload": 3.0},
                       sampler=dict(chains=2, sweeps=300, burn_in=30, seed=12, trace_draws=16)),
    "hex-ball-walk": dict(packing={"kind": "hexagonal", "layers": 3}, load={"overload": 2.0, "gravity": 0.5},
                          sampler=dict(method="ball-walk", chains=2, sweeps=100, burn_in=20, seed=13, trace_draws=8)),
}


def digest(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:20]


def fingerprint(r) -> dict:
    out = {"G": [float(v).hex() for v in r.G.ravel()], "G_err": [float(v).hex() for v in r.G_err.ravel()]}
    for f in dataclasses.fields(r):
        value = getattr(r, f.name)
        if f.name in ("wall_seconds", "version") or isinstance(value, np.ndarray) or f.name in ("loaded", "reference"):
            continue
        out[f.name] = value
    for name, ens in r.ensembles.items():
        for f in dataclasses.fields(ens):
            value = getattr(ens, f.name)
            if isinstance(value, np.ndarray):
                out[f"{name}.{f.name}"] = digest(value)
            elif dataclasses.is_dataclass(value):
                for g in dataclasses.fields(value):
                    v = getattr(value, g.name)
                    out[f"{name}.{f.name}.{g.name}"] = digest(v) if isinstance(v, np.ndarray) else v
            else:
                out[f"{name}.{f.name}"] = value
    return json.loads(json.dumps(out, default=str))


@pytest.fixture(scope="module")
def prints(tmp_path_factory):
    from mpi4py import MPI

    from conftest import scene_text
    tmp = tmp_path_factory.mktemp("golden")
    got = {}
    for name, sections in SCENES.items():
        path = tmp / f"{name}.toml"
        path.write_text(scene_text(name, **sections))
        out = tmp / f"{name}.h5"
        run_scene(load_scene(path), MPI.COMM_SELF, out_path=out)
        got[name] = fingerprint(read_result(out))
    return got


def test_small_runs_match_the_golden_file(prints):
    if os.environ.get("MPIFORCE_REGENERATE_GOLDEN"):
        GOLDEN.write_text(json.dumps(prints, indent=1, sort_keys=True) + "\n")
    want = json.loads(GOLDEN.read_text())
    assert sorted(want) == sorted(prints)
    for name in want:
        differ = sorted(k for k in set(want[name]) | set(prints[name]) if want[name].get(k) != prints[name].get(k))
        assert not differ, f"{name}: {differ}"


def test_the_golden_check_can_fail(prints, tmp_path):
    """Negative control: another seed is caught."""
    from mpi4py import MPI

    from conftest import scene_text
    sections = SCENES["hex-sampled"]
    path = tmp_path / "s.toml"
    path.write_text(scene_text("hex-sampled", **{**sections, "sampler": {**sections["sampler"], "seed": 99}}))
    run_scene(load_scene(path), MPI.COMM_SELF, out_path=tmp_path / "o.h5")
    other = fingerprint(read_result(tmp_path / "o.h5"))
    want = json.loads(GOLDEN.read_text())["hex-sampled"]
    assert other["G"] != want["G"] and other["identity"] != want["identity"]
