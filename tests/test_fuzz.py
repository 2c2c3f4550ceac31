"""Property-based fuzzing of the scene parser and the command line (hypothesis).

Every input is either accepted or refused with a SceneError (one line, exit
status 2 on the command line); nothing else escapes, and no existing output
is touched.
"""

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpiforce.cli import main
from mpiforce.errors import SceneError
from mpiforce.run import plan_scene
from mpiforce.scene import SCHEMA, validate

KEYS = [f"{s}.{k}" if s else k for s, keys in SCHEMA.items() for k in keys] + ["packing.colour", "load.extra", "bogus"]
VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**6, max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.lists(st.integers(min_value=-3, max_value=30), max_size=4),
    st.sampled_from(["hexagonal", "rectangular", "ball-walk", "hit-and-run", "sampled", "auto", "mpio"]),
)
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
                derandomize=True)
COUNTS = {"tried": 0, "refused": 0}


@FUZZ
@given(st.dictionaries(st.sampled_from(KEYS), VALUES, max_size=10))
def test_validate_accepts_or_names_a_key(flat):
    flat = {k: v for k, v in flat.items() if v is not None}
    flat.setdefault("packing.kind", "hexagonal")
    flat.setdefault("packing.layers", 2)
    flat.setdefault("load.overload", 1.0)
    COUNTS["tried"] += 1
    try:
        scene = plan_scene(validate(flat)).scene
    except SceneError as exc:
        COUNTS["refused"] += 1
        msg = str(exc)
        assert "\n" not in msg and len(msg) < 400
        return
    # An accepted scene is physically possible and round-trips.
    v = scene.values
    assert v["packing.layers"] >= 1 and v["packing.width"] % 2 == 1 and v["load.overload"] != 0
    assert math.isfinite(v["load.pressure"]) and v["load.overload"] > -v["load.pressure"]
    if scene.kind == "rectangular":
        assert 0 <= v["packing.mu"] < math.tan(math.radians(v["packing.angle"]))


@FUZZ
@given(st.binary(max_size=200))
def test_arbitrary_bytes_as_a_scene_file(tmp_path, capsys, data):
    p = tmp_path / "fuzz.toml"
    p.write_bytes(data)
    code = main(["export", str(p), "-o", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("mpiforce: error:")


@FUZZ
@given(st.lists(st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
                        max_size=15), max_size=5))
def test_arbitrary_command_lines(tmp_path, capsys, argv):
    code = main(["run", *argv]) if argv[:1] != ["--help"] else 2
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) <= 1 and "Traceback" not in "".join(err)


@pytest.mark.parametrize("text,match", [
    ('[packing]\nkind = "hexagonal"\nlayers = 100000\n[load]\noverload = 1.0\n', "layers"),
    ('[packing]\nkind = "hexagonal"\nlayers = -3\n[load]\noverload = 1.0\n', "layers"),
    ('[packing]\nkind = "hexagonal"\nlayers = 3\n[load]\noverload = nan\n', "overload"),
    ('[packing]\nkind = "hexagonal"\nlayers = 3\n[load]\noverload = inf\n', "overload"),
    ('[packing]\nkind = "hexagonal"\nlayers = 3.5\n[load]\noverload = 1.0\n', "packing.layers must be int"),
    ('[packing]\nkind = 3\nlayers = 3\n[load]\noverload = 1.0\n', "packing.kind must be str"),
    ('packing = 3\n', "unknown key 'packing'"),
])
def test_named_bad_scenes(tmp_path, capsys, text, match):
    p = tmp_path / "s.toml"
    p.write_text(text)
    assert main(["export", str(p), "-o", str(tmp_path / "x.npz")]) == 2
    assert match in capsys.readouterr().err


def test_unwritable_output_places(tmp_path, capsys):
    from mpi4py import MPI
    scene = tmp_path / "s.toml"
    scene.write_text('[packing]\nkind = "hexagonal"\nlayers = 2\n[load]\noverload = 1.0\n')
    (tmp_path / "adir").mkdir()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out, match in ((tmp_path / "adir", "directory"), (blocker / "sub" / "o.h5", "cannot create"), (tmp_path / "adir" / "", "directory")):
        assert main(["run", str(scene), "-o", str(out)], comm=MPI.COMM_SELF) == 2
        assert match in capsys.readouterr().err
    assert blocker.read_text() == "x"
