"""The rectangular packing's free variable (``packing.free_variable``): one ensemble in two coordinates.

docs/model.md, "The free variable".  The map between the two systems is
checked in ``tests/test_model.py``; here: the same means from both, the
scene key's identity and refusals, and a checkpoint that belongs to one choice.  The chains take the
packing's default wheels (``sampler.wheels``), which exist in both coordinates.
"""

import numpy as np
import pytest

from mpiforce import SceneError, load_scene, rectangular_packing, run_scene
from helpers import StopAfter, mean_W

RECT = {"kind": "rectangular", "layers": 3, "mu": 0.5}


def test_both_free_variables_sample_the_same_means():
    """Mean W in ``u = (Ta - Tb)/2`` and in ``Ta`` agree within 4 sigma; a wrong ensemble (mu = 0.4) does not."""
    new = rectangular_packing(4, mu=0.5, overload=3.0)
    old = rectangular_packing(4, mu=0.5, overload=3.0, free_variable="Ta")
    m1, e1 = mean_W(new, 11, slow_directions=0)
    m2, e2 = mean_W(old, 12, slow_directions=0)
    z = (m1 - m2) / np.hypot(e1, e2)
    assert z.size >= 18 and np.all(np.abs(z) < 4), z
    # Negative control: the same comparison against another ensemble must fail somewhere.
    m3, e3 = mean_W(rectangular_packing(4, mu=0.3, overload=3.0, free_variable="Ta"), 13, slow_directions=0)
    assert np.max(np.abs((m1 - m3) / np.hypot(e1, e3))) > 4


def test_free_variable_scene_key(write_scene):
    """``"Ta"`` leaves the identity as before the key; the default is recorded; a bad value is one line."""
    ta = load_scene(write_scene("ta.toml", packing={**RECT, "free_variable": "Ta"}))
    new = load_scene(write_scene("new.toml", packing=RECT))
    assert "packing.free_variable" not in ta.identity()["scene"]
    assert new.identity()["scene"]["packing.free_variable"] == "half-difference"
    assert 'free_variable = "half-difference"' in new.scene.to_toml()
    assert new.packing.free_variable == "half-difference" and ta.packing.free_variable == "Ta"
    with pytest.raises(SceneError, match=r"^packing.free_variable = 'Tc': must be one of 'half-difference', 'Ta'$"):
        load_scene(write_scene("bad.toml", packing={**RECT, "free_variable": "Tc"}))
    with pytest.raises(SceneError, match="packing.free_variable"):
        load_scene(write_scene("hex.toml", packing={"free_variable": "Ta"}))  # hexagonal has no such key


def test_checkpoint_in_Ta_resumes_only_in_Ta(write_scene, tmp_path, comm):
    """A checkpoint's chain state is in one system's coordinates: the other system refuses it, naming the key."""
    sampler = {"chains": 2, "sweeps": 400, "burn_in": 20, "checkpoint_every": 50}
    ta = load_scene(write_scene("ta.toml", name="fv", packing={**RECT, "free_variable": "Ta"}, sampler=sampler))
    new = load_scene(write_scene("new.toml", name="fv", packing=RECT, sampler=sampler))

    out = tmp_path / "o.h5"
    assert run_scene(ta, comm, out_path=out, should_stop=StopAfter(2)).status == "stopped"
    with pytest.raises(SceneError, match="packing.free_variable"):
        run_scene(new, comm, out_path=out, resume=True)
    assert run_scene(ta, comm, out_path=out, resume=True).status == "complete"
