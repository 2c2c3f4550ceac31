"""Property-based fuzzing of the scene parser and the command line (hypothesis).

Every input is either accepted or refused with a SceneError (one line, exit
status 2 on the command line); nothing else escapes, and no existing output
is touched.
"""

import hashlib
import math
import os
import stat
import subprocess

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from helpers import finished_run, mpiforce_cmd
from hypothesis import strategies as st

from mpiforce.cli import main
from mpiforce.errors import SceneError
from mpiforce.run import plan_scene
from mpiforce.scene import SCHEMA, toml_text, validate

KEYS = [f"{s}.{k}" if s else k for s, keys in SCHEMA.items() for k in keys] + ["packing.colour", "load.extra", "bogus"]
VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**6, max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.lists(st.integers(min_value=-3, max_value=30), max_size=4),
    st.sampled_from(["hexagonal", "rectangular", "ball-walk", "hit-and-run", "sampled", "auto", "mpio"]),
)
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
                derandomize=True)


@pytest.mark.slow
def test_validate_accepts_or_names_a_key():
    counts = {"accepted": 0, "refused": 0}

    @FUZZ
    @given(st.dictionaries(st.sampled_from(KEYS), VALUES, max_size=10))
    def check(flat):
        flat = {k: v for k, v in flat.items() if v is not None}
        flat.setdefault("packing.kind", "hexagonal")
        flat.setdefault("packing.layers", 2)
        flat.setdefault("load.overload", 1.0)
        try:
            scene = plan_scene(validate(flat)).scene
        except SceneError as exc:
            counts["refused"] += 1
            msg = str(exc)
            assert "\n" not in msg and len(msg) < 400
            return
        counts["accepted"] += 1
        # An accepted scene is physically possible and round-trips.
        v = scene.values
        assert v["packing.layers"] >= 1 and v["packing.width"] % 2 == 1 and v["load.overload"] != 0
        assert math.isfinite(v["load.pressure"]) and v["load.overload"] > -v["load.pressure"]
        if scene.kind == "rectangular":
            assert 0 <= v["packing.mu"] < math.tan(math.radians(v["packing.angle"]))

    check()
    # Both branches were reached, so the checks above ran on accepted scenes as well as on refused ones
    # (hypothesis is derandomized: the same examples every time).
    assert counts["accepted"] >= 10 and counts["refused"] >= 10, counts


@pytest.mark.slow
@FUZZ
@given(st.binary(max_size=200))
def test_arbitrary_bytes_as_a_scene_file(tmp_path, capsys, data):
    p = tmp_path / "fuzz.toml"
    p.write_bytes(data)
    code = main(["export", str(p), "-o", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("mpiforce: error:")


@pytest.mark.slow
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
    for out, match in ((tmp_path / "adir", "directory"), (blocker / "sub" / "o.h5", "cannot create"),
                       (tmp_path / "adir" / "", "directory")):
        assert main(["run", str(scene), "-o", str(out)], comm=MPI.COMM_SELF) == 2
        assert match in capsys.readouterr().err
    assert blocker.read_text() == "x"


# --- Issue 21: planted links, FIFOs and devices, nesting, absurd magnitudes, crafted run files ---

SMALL = toml_text({"": {"name": "small"}, "packing": {"kind": "hexagonal", "layers": 3}, "load": {"overload": 5.0},
                   "sampler": {"chains": 2, "sweeps": 60, "burn_in": 10, "trace_draws": 8}})
PRECIOUS = b"precious: never to be written by mpiforce"


def snapshot(root):
    """Every entry under ``root`` (not following links): ``{relative path: (kind, content digest or link target)}``."""
    out = {}
    for base, dirs, files in os.walk(root):
        for name in dirs + files:
            p = os.path.join(base, name)
            mode = os.lstat(p).st_mode
            if stat.S_ISLNK(mode):
                out[os.path.relpath(p, root)] = ("link", os.readlink(p))
            elif stat.S_ISREG(mode):
                out[os.path.relpath(p, root)] = ("file", hashlib.sha256(open(p, "rb").read()).hexdigest())
            else:
                out[os.path.relpath(p, root)] = ("other", stat.S_IFMT(mode))
    return out


def changed(before, after):
    return {k for k in set(before) | set(after) if before.get(k) != after.get(k)}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A finished run file of the small scene (read-only for the tests)."""
    return finished_run(tmp_path_factory.mktemp("small_run"), SMALL)


def _commands(tmp_path, run_file):
    """``{command: (argv, {names it may write, relative to tmp_path})}`` for one working directory."""
    scene = tmp_path / "s.toml"
    return {
        "run": (["run", str(scene), "-o", str(tmp_path / "out.h5")], {"out.h5"}),
        "run-resume": (["run", str(scene), "-o", str(tmp_path / "out.h5"), "--resume"], {"out.h5"}),
        "export": (["export", str(scene), "-o", str(tmp_path / "p.npz")], {"p.npz"}),
        "export-arviz": (["export-arviz", str(run_file), "-o", str(tmp_path / "t.nc")], {"t.nc"}),
        "report": (["report", str(run_file), "-o", str(tmp_path / "rep")],
                   {"rep"} | {f"rep/{n}" for n in __import__("mpiforce.analysis.report", fromlist=["x"]).REPORT_FILES}),
    }


# Every name a command writes (the output, its lock, its temporary files, a checkpoint's files and theirs).
PLANTED = [("run", "out.h5.lock"), ("run", "out.h5.partial"), ("run", "out.h5"), ("run", "out.h5.ckpt/meta.json"),
           ("run", "out.h5.ckpt/meta.json.tmp"), ("run", "out.h5.ckpt/0-000000.npz"),
           ("run", "out.h5.ckpt/0-000000.npz.tmp"), ("run-resume", "out.h5.ckpt/0-000000.npz"),
           ("run-resume", "out.h5.ckpt/segments.json"), ("run-resume", "out.h5"),
           ("export", "p.npz.lock"), ("export", "p.npz.partial"), ("export", "p.npz"),
           ("export-arviz", "t.nc.lock"), ("export-arviz", "t.nc.partial"), ("export-arviz", "t.nc"),
           *(pytest.param("report", name, marks=pytest.mark.slow)  # each renders a report
             for name in ("rep/summary.txt", "rep/report.html.partial", "rep/report.lock", "rep/report.pdf"))]


def _one_line_or_done(code, err):
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("mpiforce: ") or "error" in ln]
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        errors = [ln for ln in err.strip().splitlines() if ln.startswith("mpiforce: error:")]
        assert len(errors) == 1, err
    return lines


@pytest.mark.parametrize("command,name", PLANTED)
@pytest.mark.parametrize("force", [False, True])
def test_a_link_planted_at_a_written_name_is_never_followed(tmp_path, capsys, small_run, command, name, force):
    from mpi4py import MPI
    if force and command == "run-resume":
        pytest.skip("--resume and --force contradict each other")
    (tmp_path / "s.toml").write_text(SMALL)
    victim = tmp_path / "victim.txt"
    victim.write_bytes(PRECIOUS)
    link = tmp_path / name
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(victim)
    argv, allowed = _commands(tmp_path, small_run)[command]
    before = snapshot(tmp_path)
    code = main(argv + (["--force"] if force else []), comm=MPI.COMM_SELF)
    _one_line_or_done(code, capsys.readouterr().err)
    assert code in (0, 2, 3)
    assert victim.read_bytes() == PRECIOUS
    assert os.path.islink(link) or code == 0 and force and name.startswith("out.h5.ckpt")  # --force clears its ckpt
    extra = changed(before, snapshot(tmp_path)) - allowed - {"rep"}
    assert not {e for e in extra if not e.startswith("out.h5.ckpt")}, extra  # nothing outside its own names


def test_the_planted_link_check_catches_a_writer_that_follows_links(tmp_path):
    """Negative control of the test above: a writer that opens a planted name plainly is caught by it."""
    victim = tmp_path / "victim.txt"
    victim.write_bytes(PRECIOUS)
    (tmp_path / "p.npz.partial").symlink_to(victim)
    before = snapshot(tmp_path)
    with open(tmp_path / "p.npz.partial", "wb") as fh:  # what mpiforce's writers did before
        fh.write(b"x")
    assert victim.read_bytes() != PRECIOUS and "victim.txt" in changed(before, snapshot(tmp_path))


def _device(path):
    os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 5))  # /dev/zero's numbers: reads never end


READ_NAMES = [("run-resume", "out.h5.ckpt/0-000000.npz"), ("run-resume", "out.h5.ckpt/meta.json"),
              ("run-resume", "out.h5.ckpt/segments.json"), ("run-resume", "out.h5"), ("run", "out.h5.lock"),
              ("export", "s.toml"), ("run", "s.toml"), ("report", "run.h5"), ("export-arviz", "run.h5")]


@pytest.mark.e2e
@pytest.mark.parametrize("command,name", READ_NAMES)
@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_fifo_or_device_at_a_read_name_is_refused_not_waited_on(tmp_path, small_run, command, name, kind):
    if kind == "device" and os.geteuid() != 0:
        pytest.skip("mknod needs root")
    (tmp_path / "s.toml").write_text(SMALL)
    run_file = tmp_path / "run.h5"
    if name != "run.h5":
        run_file.write_bytes(small_run.read_bytes())
    if name.startswith("out.h5.ckpt/"):
        # A stopped run's checkpoint, then one of its names replaced.
        from mpi4py import MPI

        from mpiforce import load_scene, run_scene
        run_scene(load_scene(tmp_path / "s.toml"), MPI.COMM_SELF, out_path=tmp_path / "out.h5",
                  should_stop=lambda: True, stream=open(os.devnull, "w"))
    target = tmp_path / name
    if target.exists():
        target.unlink()
    target.parent.mkdir(parents=True, exist_ok=True)
    os.mkfifo(target) if kind == "fifo" else _device(target)
    argv, _ = _commands(tmp_path, run_file)[command]
    proc = subprocess.run(mpiforce_cmd(*argv), capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    _one_line_or_done(proc.returncode, proc.stderr)
    assert stat.S_IFMT(os.lstat(target).st_mode) == (stat.S_IFIFO if kind == "fifo" else stat.S_IFCHR)


@pytest.mark.slow
@FUZZ
@given(st.integers(min_value=2, max_value=20000), st.sampled_from(["[", "{a = ", "[{b = "]),
       st.sampled_from(["scene", "set", "slurm"]))
def test_nesting_of_any_depth_is_one_line(tmp_path, capsys, depth, opener, where):
    """Arrays and inline tables nested 2..20000 deep: no RecursionError, one line (depth 1 would be a value)."""
    closer = {"[": "]", "{a = ": "}", "[{b = ": "}]"}[opener]
    value = opener * depth + "1" + closer * depth
    scene = tmp_path / "n.toml"
    if where == "set":
        scene.write_text(SMALL)
        argv = ["export", str(scene), "-o", str(tmp_path / "x.npz"), "--set", f"sampler.layers={value}"]
    else:
        scene.write_text(SMALL.replace("[sampler]", f"[sampler]\nlayers = {value}"))
        argv = (["slurm", str(scene)] if where == "slurm" else ["export", str(scene), "-o", str(tmp_path / "x.npz")])
    code = main(argv)
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("mpiforce: error:"), (depth, err)
    assert len(err[0]) < 500


NUMERIC_KEYS = [f"{s}.{k}" for s, keys in SCHEMA.items() for k, (types, _) in keys.items()
                if s and (int in types or float in types)]
ABSURD = ["0", "-1", "2147483647", "1000000000000001", "9223372036854775807", "9223372036854775808",
          "100000000000000000000000000000", "1e300", "-1e300", "1e-300", "5e-324", "inf", "-inf", "nan"]


@pytest.mark.parametrize("key", NUMERIC_KEYS)
def test_absurd_magnitudes_of_every_numeric_key(tmp_path, capsys, monkeypatch, key):
    """Each absurd value is refused with one line, or runs (stopped at its first block) with honest warnings."""
    import resource

    from mpiforce import cli, read_result
    monkeypatch.setattr(cli.StopFlag, "__call__", lambda self: True)  # every accepted run stops at once
    # A guard for the shared machine: an allocation the memory checks missed fails here, it does not swap.
    limit = resource.getrlimit(resource.RLIMIT_DATA)
    resource.setrlimit(resource.RLIMIT_DATA, (6 * 2 ** 30, limit[1]))
    try:
        _absurd_values(tmp_path, capsys, key, read_result)
    finally:
        resource.setrlimit(resource.RLIMIT_DATA, limit)


def _absurd_values(tmp_path, capsys, key, read_result):
    from mpi4py import MPI
    scene = tmp_path / "s.toml"
    base = SMALL if key not in ("packing.mu", "packing.angle") else SMALL.replace('"hexagonal"', '"rectangular"')
    scene.write_text(base)
    if key == "sampler.max_sweeps":
        scene.write_text(base.replace("[sampler]", "[sampler]\ntarget_G_err = 0.01"))
    for value in ABSURD:
        out = tmp_path / "o.h5"
        code = main(["run", str(scene), "-o", str(out), "--force", "--set", f"{key}={value}"], comm=MPI.COMM_SELF)
        err = capsys.readouterr().err
        assert code in (0, 2, 3), (key, value, code, err[-500:])  # 0: nothing to sample (mu = 0)
        _one_line_or_done(code, err)
        if code == 2:
            continue
        r = read_result(out)  # a stopped run: its warnings say it is partial, and any NaN error is said
        assert (r.stop_reason == "signal") == (code == 3) and r.warnings, (key, value)
        if not (np.isfinite(r.G) & np.isfinite(r.G_err))[r.recorded].all():
            assert any("not a finite number" in w for w in r.warnings), (key, value, r.warnings)
        code = main(["export", str(scene), "-o", str(tmp_path / "x.npz"), "--force", "--set", f"{key}={value}"])
        assert code in (0, 2), (key, value)
        _one_line_or_done(code, capsys.readouterr().err)


def _copy_run(src, dst, drop=(), replace=None, attrs=None, digest=False):
    """A copy of a run file with datasets dropped or replaced and attributes changed (no digest unless asked)."""
    with h5py.File(src) as a, h5py.File(dst, "w") as b:
        names = []
        a.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        for n in names:
            if n in drop:
                continue
            value = (replace or {}).get(n, a[n][()])
            b[n] = value
        for g in ("ensembles/loaded", "ensembles/reference"):
            if g in a and g in b:
                for k, v in a[g].attrs.items():
                    b[g].attrs[k] = v
        for k, v in a.attrs.items():
            if k == "content_sha256" and not digest:
                continue
            b.attrs[k] = v
        for k, v in (attrs or {}).items():
            if v is None:
                del b.attrs[k]
            else:
                b.attrs[k] = v


def _crafted(run_file):
    """``{label: kwargs of _copy_run}``: hand-made files that look like a run's."""
    with h5py.File(run_file) as f:
        names = []
        f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        shapes = {n: f[n].shape for n in names}
    cases = {"as written, no digest": {}, "digest kept, G changed": {"replace": {"response/G": np.zeros(shapes[
        "response/G"])}, "digest": True}}
    for n in names:
        cases[f"{n} dropped"] = {"drop": (n,)}
        cases[f"{n} wrong shape"] = {"replace": {n: np.zeros((2,) * (len(shapes[n]) % 3 + 1))}}
        cases[f"{n} text"] = {"replace": {n: np.array([b"x"] * max(1, int(np.prod(shapes[n][:1]))))}}
    for n in ("response/G", "response/G_err", "ensembles/loaded/mean_W", "chains/loaded/trace",
              "chains/loaded/batch_mean"):
        cases[f"{n} NaN"] = {"replace": {n: np.full(shapes[n], np.nan)}}
    for key in ("scene", "version", "ranks", "wall_seconds", "steps", "stop_reason", "warnings", "identity"):
        cases[f"attribute {key} dropped"] = {"attrs": {key: None}}
        cases[f"attribute {key} wrong type"] = {"attrs": {key: 7 if key in ("scene", "version", "stop_reason")
                                                          else "seven"}}
    cases["scene not TOML"] = {"attrs": {"scene": "this = is = not toml"}}
    cases["scene without [load]"] = {"attrs": {"scene": '[packing]\nkind = "hexagonal"\nlayers = 3\n'}}
    cases["scene with overload 0"] = {"attrs": {"scene": SMALL.replace("overload = 5.0", "overload = 0.0")}}
    cases["scene nested deeply"] = {"attrs": {"scene": "a = " + "[" * 5000 + "]" * 5000}}
    return cases


@pytest.mark.slow
def test_crafted_run_files_for_report_and_export_arviz(tmp_path, capsys, small_run):
    """Every hand-made look-alike: refused with one line, or read with the data's own verdict; never a traceback."""
    from mpiforce import read_result
    from mpiforce.analysis.report import verdict_warnings
    refused = 0
    for i, (label, kw) in enumerate(_crafted(small_run).items()):
        crafted = tmp_path / f"c{i}.h5"
        _copy_run(small_run, crafted, **kw)
        try:
            run = read_result(crafted)
        except SceneError as exc:
            assert "\n" not in str(exc), label
            refused += 1
            run = None
        commands = [["export-arviz", str(crafted), "-o", str(tmp_path / f"c{i}.nc")]]
        if run is not None and ("NaN" in label or "no digest" in label):
            commands.append(["report", str(crafted), "-o", str(tmp_path / f"r{i}")])
        for argv in commands:
            code = main(argv)
            err = capsys.readouterr().err
            assert code in (0, 2), (label, argv[0], err)
            _one_line_or_done(code, err)
            assert (code == 2) == (run is None) or argv[0] == "export-arviz", (label, argv[0], err)
        if run is not None and "NaN" in label and label.split()[0].startswith("response"):
            assert any("not a finite number" in w for w in verdict_warnings(run)), label
    assert refused > 40  # negative control of the refusals: the unaltered copy is read (the loop would fail else)
    assert read_result(small_run) is not None
