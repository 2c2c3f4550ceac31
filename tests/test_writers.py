"""Every writer of the run file (store.writers.WRITERS), in this process: the same file, the same failures.

Like emcee's ``get_test_backends``: each test runs over every backend this
installation has (``mpio`` needs h5py built with MPI), on COMM_SELF.  The
multi-rank behaviour (each rank its own rows, a failure on one rank) is
test_e2e's and test_mpi_inprocess's, under mpirun.
"""

import dataclasses
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import scene_text

from mpiforce import load_scene, read_result, run_scene
from mpiforce.store import WRITERS, OutputFileError, PerRank, write_result

SCENE = scene_text(packing={"kind": "hexagonal", "layers": 3}, load={"overload": 2.0},
                   sampler=dict(chains=3, sweeps=60, burn_in=10, seed=5, baseline="sampled", trace_draws=8))


def backends():
    """The writers this installation can use (emcee's ``get_test_backends``)."""
    return [name for name, writer in WRITERS.items() if writer.available()]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """A small run's result, read back (full per-chain arrays)."""
    from mpi4py import MPI
    tmp = tmp_path_factory.mktemp("writers")
    scene = tmp / "s.toml"
    scene.write_text(SCENE)
    run_scene(load_scene(scene, ["output.writer=gather"]), MPI.COMM_SELF, out_path=tmp / "run.h5")
    return read_result(tmp / "run.h5")


def _per_rank(r):
    """``r`` with its per-chain rows as one rank holding them all (as a run hands them to the writer)."""
    out = dataclasses.replace(r)
    for name, ens in r.ensembles.items():
        if ens.chains is not None:
            c = ens.chains
            tables = dataclasses.replace(c, trace=PerRank(c.trace.shape, dict(enumerate(c.trace))),
                                         final_t=PerRank(c.final_t.shape, dict(enumerate(c.final_t))))
            setattr(out, name, dataclasses.replace(ens, chains=tables))
    return out


def _contents(path) -> dict:
    """Every dataset's values and every attribute of a file, but the writer's name and the digest."""
    out = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            out[name] = obj[()]
        for key, value in obj.attrs.items():
            if key not in ("writer", "content_sha256", "DIMENSION_LIST", "REFERENCE_LIST"):
                out[f"{name}@{key}"] = value
    with h5py.File(path, "r") as f:
        visit("/", f)
        f.visititems(visit)
    return out


def _differences(a: dict, b: dict) -> list:
    if set(a) != set(b):
        return sorted(set(a) ^ set(b))
    return [k for k in a
            if not np.array_equal(np.asarray(a[k]), np.asarray(b[k]), equal_nan=np.asarray(a[k]).dtype.kind == "f")]


@pytest.mark.parametrize("writer", backends())
def test_every_writer_writes_the_same_file(result, tmp_path, writer):
    """Per-rank rows in, the same datasets and attributes out as the gather writer's, and a result that reads back."""
    from mpi4py import MPI
    reference = tmp_path / "gather.h5"
    write_result(reference, dataclasses.replace(result, writer="gather"))
    out = tmp_path / f"{writer}.h5"
    write_result(out, _per_rank(dataclasses.replace(result, writer=writer)), MPI.COMM_SELF)
    assert _differences(_contents(out), _contents(reference)) == []
    back = read_result(out)
    assert back.writer == writer
    np.testing.assert_array_equal(back.loaded.chains.trace, result.loaded.chains.trace)
    np.testing.assert_array_equal(back.reference.chains.final_t, result.reference.chains.final_t)
    assert not list(tmp_path.glob("*.partial"))


def test_the_comparison_sees_a_changed_row(result, tmp_path):
    """Negative control: a file with one trace value changed is not the same file."""
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    write_result(a, dataclasses.replace(result, writer="gather"))
    changed = dataclasses.replace(result.loaded, chains=dataclasses.replace(
        result.loaded.chains, trace=result.loaded.chains.trace.copy()))
    changed.chains.trace[1, 0, 0] += 1e-12
    write_result(b, dataclasses.replace(result, writer="gather", loaded=changed))
    assert _differences(_contents(a), _contents(b)) == ["chains/loaded/trace"]


@pytest.mark.parametrize("writer", backends())
def test_every_writer_keeps_the_old_file_when_a_write_fails(result, tmp_path, writer, monkeypatch):
    """A write that fails half way (a full disk, as HDF5 says it) leaves the old file and no partial one."""
    from mpi4py import MPI
    out = tmp_path / "run.h5"
    out.write_bytes(b"the old file")
    real = h5py.Group.create_dataset
    made = []

    def full_disk(self, name, *args, **kwargs):
        made.append(name)
        if len(made) > 3:
            raise OSError(28, "No space left on device")
        return real(self, name, *args, **kwargs)
    monkeypatch.setattr(h5py.Group, "create_dataset", full_disk)
    with pytest.raises(OutputFileError, match="writing failed") as caught:
        write_result(out, _per_rank(dataclasses.replace(result, writer=writer)), MPI.COMM_SELF)
    assert caught.value.collective
    assert len(made) == 4  # it failed where it was made to, not before
    assert out.read_bytes() == b"the old file"
    assert [p.name for p in Path(tmp_path).iterdir()] == ["run.h5"]


@pytest.mark.parametrize("writer", backends())
def test_every_writer_checks_the_room_first(result, tmp_path, writer, monkeypatch):
    """No room for the file (as the file system says it): refused before anything is created, on every rank alike."""
    import shutil
    from collections import namedtuple

    from mpi4py import MPI
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10 ** 9, 10 ** 9 - 40_000, 40_000))
    out = tmp_path / "run.h5"
    with pytest.raises(OutputFileError, match="MB free; nothing was written") as caught:
        write_result(out, _per_rank(dataclasses.replace(result, writer=writer)), MPI.COMM_SELF)
    assert caught.value.collective
    assert list(tmp_path.iterdir()) == []
