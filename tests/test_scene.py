"""Scene parsing and validation (docs/reference.md, "Scene file")."""

import pytest

from mpiforce import SceneError, load_scene
from mpiforce.scene import parse_override, validate

BASE = """
[packing]
kind = "{kind}"
layers = 3
{extra}
[load]
overload = 2.0
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_defaults_are_filled_and_round_trip(tmp_path):
    plan = load_scene(write(tmp_path, BASE.format(kind="hexagonal", extra="")))
    s = plan.scene
    assert s["packing.width"] == 7 and s["packing.lateral"] == 1.0 and s["name"] == "s"
    assert plan.packing.width == 7 and plan.packing.lateral == 1.0 and plan.name == "s"
    assert "packing.mu" not in s.values
    again = load_scene(write(tmp_path, s.to_toml(), "again.toml"))
    assert again.scene.values == s.values and again == plan


def test_override_sets_one_key(tmp_path):
    plan = load_scene(write(tmp_path, BASE.format(kind="rectangular", extra="mu = 0.3")),
                      ["sampler.sweeps=500", "sampler.method=ball-walk", "packing.mu=0.7"])
    assert plan.sampler.sweeps == 500 and plan.sampler.method == "ball-walk" and plan.packing.mu == 0.7


def test_model_errors_name_the_scene_key(tmp_path):
    """The model names its parameters its own way; the scene says them as keys."""
    from mpiforce import ParameterError, rectangular_packing
    with pytest.raises(ParameterError, match=r"^mu = 1.0 must be < tan\(angle\)") as caught:
        rectangular_packing(3, mu=1.0, overload=3.0)
    assert caught.value.parameter == "mu"
    with pytest.raises(SceneError, match=r"^packing.mu = 1.0 must be < tan\(packing.angle\)"):
        load_scene(write(tmp_path, BASE.format(kind="rectangular", extra="mu = 1.0")))
    with pytest.raises(SceneError, match=r"^load.overload = -2.0 must be > -load.pressure"):
        load_scene(write(tmp_path, BASE.format(kind="hexagonal", extra="")), ["load.overload=-2.0"])


def test_defaults_have_one_owner():
    """The physical defaults of the schema are the model classes' own."""
    from mpiforce.model import HexagonalPacking, Load, RectangularPacking
    from mpiforce.scene import SCHEMA
    assert SCHEMA["packing"]["lateral"][1] == HexagonalPacking(1).lateral
    assert SCHEMA["packing"]["mu"][1] == RectangularPacking(1).mu
    assert SCHEMA["packing"]["angle"][1] == RectangularPacking(1).angle
    assert SCHEMA["load"]["pressure"][1] == Load(1.0).pressure and SCHEMA["load"]["gravity"][1] == Load(1.0).gravity


@pytest.mark.parametrize("kind,extra,match", [
    ("hexagonal", "mu = 0.5", "packing.mu does not apply to a hexagonal"),
    ("hexagonal", "angle = 40.0", "packing.angle does not apply"),
    ("rectangular", "lateral = 1.0", "packing.lateral does not apply to a rectangular"),
    ("hexagonal", "colour = 1", "unknown key 'packing.colour'"),
    ("hexagonal", "width = 4", "odd"),
    ("hexagonal", "width = 1", "odd"),
    ("hexagonal", "layers = 0\n", "layers"),
    ("rectangular", "mu = 1.0", "tan"),
    ("rectangular", "angle = 0.0", "angle"),
    ("hexagonal", "lateral = -1.0", "lateral"),
    ("hexagonal", 'width = "wide"', "packing.width must be int"),
    ("hexagonal", "width = true", "packing.width must be int"),
    ("hexagonal", "lateral = nan", "lateral"),
    ("circular", "", "packing.kind must be one of"),
])
def test_bad_packing_keys_name_the_key(tmp_path, kind, extra, match):
    text = BASE.format(kind=kind, extra=extra)
    if "layers = 0" in extra:
        text = text.replace("layers = 3\n", "")
    with pytest.raises(SceneError, match=match):
        load_scene(write(tmp_path, text))


@pytest.mark.parametrize("override,match", [
    ("sampler.sweep=5", "unknown key 'sampler.sweep'; did you mean 'sampler.sweeps'?"),
    ("sampler.kind=x", "did you mean 'packing.kind'?"),
    ("load.overlaod=2.0", "did you mean 'load.overload'?"),
    ("sampler.method=ball_walk", "got 'ball_walk'; did you mean 'ball-walk'?"),
    ("output.writer=mpi", "did you mean 'mpio'?"),
    ("load.overload=0", "must not be 0"),
    ("load.overload=-1.0", "overload"),
    ("load.pressure=-1.0", "pressure"),
    ("load.pressure=0.0", "both zero"),
    ("sampler.chains=0", "sampler.chains must be >= 1"),
    ("sampler.sweeps=0", "sampler.sweeps must be >= 1"),
    ("sampler.burn_in=-1", "sampler.burn_in"),
    ("sampler.method=gibbs", "sampler.method must be one of"),
    ("sampler.baseline=exact", "sampler.baseline"),
    ("sampler.layers=[0, 2]", "sampler.layers"),
    ("sampler.layers=[]", "sampler.layers"),
    ("sampler.target_G_err=-0.01", "target_G_err must be a positive"),
    ("sampler.max_sweeps=100", "needs sampler.target_G_err"),
    ("sampler.checkpoint_every=0", "sampler.checkpoint_every must be >= 1"),
    ("sampler.trace_draws=3", "must be even"),
    ("output.writer=fast", "output.writer must be one of"),
    ("banana=1", r"unknown key 'banana'$"),  # nothing close: no suggestion
    ("sampler", "expected KEY=VALUE"),
])
def test_bad_values_name_the_key(tmp_path, override, match):
    with pytest.raises(SceneError, match=match):
        load_scene(write(tmp_path, BASE.format(kind="hexagonal", extra="")), [override])


def test_missing_required_key():
    with pytest.raises(SceneError, match="missing required key 'load.overload'"):
        validate({"packing.kind": "hexagonal", "packing.layers": 2})


@pytest.mark.parametrize("content,match", [(b"", "missing required key"), (b"\x00\xff\xfe", "not a text file"),
                                           (b"[packing\n", "not valid TOML"), (b"[weird]\nx = 1\n", "unknown section")])
def test_unusable_files(tmp_path, content, match):
    p = tmp_path / "bad.toml"
    p.write_bytes(content)
    with pytest.raises(SceneError, match=match):
        load_scene(p)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path / "nope.toml")
    with pytest.raises(SceneError, match="directory"):
        load_scene(tmp_path)


def test_parse_override_types():
    assert parse_override("a.b=3") == ("a.b", 3)
    assert parse_override("a.b=3.5") == ("a.b", 3.5)
    assert parse_override("a.b=[1, 2]") == ("a.b", [1, 2])
    assert parse_override("a.b=hello") == ("a.b", "hello")


def test_every_committed_scene_file_loads():
    """The scene files a user runs or submits (scenes/, studies/) pass the schema and the packings' parameter checks
    (the polytope is not built: a walled scene whose walls cannot hold its edges would pass here)."""
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    files = sorted(root.glob("scenes/*.toml")) + sorted(root.glob("studies/**/*.toml"))
    assert len(files) > 40
    for f in files:
        plan = load_scene(f)
        if f.parent.name == "paper" and plan.packing.__class__.__name__ == "RectangularPacking":
            # The README's promise: the frictional paper scenes are target runs that can reach convergence.
            assert plan.sampler.target_run and plan.sampler.max_sweeps >= 10 ** 6, f.name
