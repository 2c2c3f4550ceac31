"""A command line that helps: --version, help on every option with examples, "did you mean",
conflicting flags refused, path errors that name the cause, no lock file left, an npz that stands alone."""

import os
import subprocess

import numpy as np
import pytest
from helpers import mpiforce_cmd

from mpiforce.cli import EXAMPLES, _parser, main
from mpiforce.run.output import OutputLock
from mpiforce.version import __version__


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.e2e
def test_version_is_printed_and_exits_0():
    proc = subprocess.run(mpiforce_cmd("--version"), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == f"mpiforce {__version__}"


def test_every_option_and_positional_of_every_command_has_help_and_each_command_examples():
    import argparse
    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == set(EXAMPLES)
    for name, command in sub.choices.items():
        for action in command._actions:
            assert action.help, f"{name} {action.dest} has no help"
        text = command.format_help()
        assert "examples:" in text and all(line in text for line in EXAMPLES[name]), name
        assert all(line.startswith("mpi") for line in EXAMPLES[name])
    assert "examples:" in parser.format_help() and all(action.help for action in parser._actions)


def test_an_unknown_key_gets_a_suggestion_on_one_line(tmp_path, comm, capsys, write_scene):
    scene = write_scene()
    assert main(["run", str(scene), "--set", "sampler.sweep=10"], comm=comm) == 2
    assert one_error_line(capsys).endswith("unknown key 'sampler.sweep'; did you mean 'sampler.sweeps'?")


@pytest.mark.parametrize("command", ["run"])
def test_resume_with_force_is_refused(tmp_path, comm, capsys, write_scene, command):
    scene = write_scene()
    assert main([command, str(scene), "-o", str(tmp_path / "o.h5"), "--resume", "--force"], comm=comm) == 2
    assert "--resume and --force contradict each other" in one_error_line(capsys)
    assert not (tmp_path / "o.h5").exists() and not (tmp_path / "o.h5.ckpt").exists()


@pytest.mark.parametrize("argv", [["run", "SCENE", "-o", "{d}/a/file/out.h5"],
                                  ["export", "SCENE", "-o", "{d}/a/file/p.npz"],
                                  ["report", "RUN", "-o", "{d}/a/file/rep"],
                                  ["export-arviz", "RUN", "-o", "{d}/a/file/t.nc"]])
def test_an_output_under_a_file_names_the_file(tmp_path, comm, capsys, write_scene, argv):
    scene = write_scene(sampler={"sweeps": 20, "burn_in": 5, "chains": 1})
    run_file = tmp_path / "r.h5"
    if "RUN" in argv:
        assert main(["run", str(scene), "-o", str(run_file)], comm=comm) == 0
        capsys.readouterr()
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "file").write_text("not a folder")
    argv = [{"SCENE": str(scene), "RUN": str(run_file)}.get(a, a.format(d=tmp_path)) for a in argv]
    assert main(argv, comm=comm) == 2
    line = one_error_line(capsys)
    assert f"{tmp_path / 'a' / 'file'} is a file, not a directory" in line, line
    assert (tmp_path / "a" / "file").read_text() == "not a folder"


def test_no_lock_file_is_left_after_a_clean_exit_or_a_user_error(tmp_path, comm, capsys, write_scene):
    scene = write_scene(sampler={"sweeps": 20, "burn_in": 5, "chains": 1})
    out = tmp_path / "o.h5"
    assert main(["run", str(scene), "-o", str(out)], comm=comm) == 0
    assert out.exists() and not (tmp_path / "o.h5.lock").exists()
    assert main(["run", str(scene), "-o", str(out)], comm=comm) == 2  # exists, no --force
    assert not (tmp_path / "o.h5.lock").exists()


def test_the_lock_excludes_a_second_holder_and_survives_its_own_removal(tmp_path):
    """Removal on release is safe: a lock taken on the removed file is noticed, and the new file locked instead."""
    from mpiforce.errors import SceneError
    out = tmp_path / "o.h5"
    first = OutputLock(out).acquire()
    with pytest.raises(SceneError, match=f"pid {os.getpid()}"):
        OutputLock(out).acquire()
    stale = open(first.path, "a+")  # a second run that opened the file just before the first removed it
    first.release()
    assert not first.path.exists()
    second = OutputLock(out)
    assert not second._still_at_path(stale)  # negative control: locking ``stale`` would lock nothing
    opened = iter([stale])
    real_open = second._open
    second._open = lambda: next(opened, None) or real_open()
    second.acquire()
    assert os.fstat(second.fh.fileno()).st_ino == os.stat(second.path).st_ino
    with pytest.raises(SceneError, match="another mpiforce run"):
        OutputLock(out).acquire()
    second.release()


@pytest.mark.parametrize("sparse", [False, True])
def test_the_npz_export_carries_its_geometry_and_scene_and_says_what_it_wrote(tmp_path, comm, capsys, write_scene,
                                                                             sparse):
    from mpiforce import load_scene
    scene = write_scene(packing={"kind": "rectangular", "layers": 3, "mu": 0.4}, load={"overload": 2.0})
    out = tmp_path / "p.npz"
    assert main(["export", str(scene), "-o", str(out)] + (["--sparse"] if sparse else []), comm=comm) == 0
    line = one_error_line(capsys)
    assert line.startswith(f"mpiforce: wrote {out}: rectangular L = 3, M = 7") and "nonzeros" in line
    d = np.load(out)  # no pickles: every array is plain
    L, M = int(d["L"]), int(d["M"])
    assert (L, M) == (3, 7) and d["z"].tolist() == [1, 2, 3] and d["x"].shape == (L, M)
    assert d["force_names"].tolist() == ["Na", "Ta", "Nb", "Tb"]
    plan = load_scene(scene)
    assert str(d["scene"]) == plan.scene.to_toml()
    W = (d["C"] @ d["t0"] + d["w0"]).reshape(L, M)  # reshaped with the file's own L and M
    np.testing.assert_allclose(W.sum(axis=1), M * 1.0 + 2.0)
    np.testing.assert_array_equal(d["x"], plan.polytope().x)
