"""Checkpoint and resume, in process: bit-identical results, refusals."""

import json

import numpy as np
import pytest

from mpiforce import SceneError, load_scene, read_result, run_scene
from mpiforce.store import checkpoint_dir
from helpers import StopAfter

SAMPLER = dict(chains=3, sweeps=600, burn_in=40, seed=5, checkpoint_every=70, refresh_every=25, trace_draws=16,
               baseline="sampled")


def compared(result):
    """The arrays a resumed run must reproduce bit for bit."""
    return {"G": result.G, "G_err": result.G_err, "loaded mean_W": result.loaded.mean_W,
            "loaded rhat_W": result.loaded.rhat_W, "reference mcse_W": result.reference.mcse_W,
            "loaded trace": result.loaded.chains.trace, "loaded final_t": result.loaded.chains.final_t,
            "reference batch_mean": result.reference.chains.batch_mean}


@pytest.fixture
def scene_at(write_scene):
    def make(method="coordinate-hit-and-run", **extra):
        path = write_scene(name="ckpt", sampler={**SAMPLER, "method": method})
        return load_scene(path, [f"{k}={v}" for k, v in extra.items()])
    return make


def read(path):
    r = read_result(path)
    return compared(r), r


def finished_checkpoint(out) -> bool:
    """True if the output's checkpoint is kept and marked finished (what an extension continues from)."""
    meta = checkpoint_dir(out) / "meta.json"
    return meta.is_file() and json.loads(meta.read_text()).get("finished") is True and \
        len(list(checkpoint_dir(out).glob("*.npz"))) == 2 * SAMPLER["chains"]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["coordinate-hit-and-run", "ball-walk"])
@pytest.mark.parametrize("stops", [[3], [10, 1, 25]])
def test_stopped_and_resumed_run_is_bit_identical(tmp_path, comm, scene_at, method, stops):
    scene = scene_at(method)
    ref_out = tmp_path / "ref.h5"
    assert run_scene(scene, comm, out_path=ref_out).status == "complete"
    want, _ = read(ref_out)
    out = tmp_path / "out.h5"
    first = True
    for n in stops:
        res = run_scene(scene, comm, out_path=out, resume=not first, should_stop=StopAfter(n))
        first = False
        assert res.status == "stopped"
        partial = read_result(out)
        assert partial.stop_reason == "signal"
        assert any("stopped by a signal" in w for w in partial.warnings)
        assert checkpoint_dir(out).exists()
    res = run_scene(scene, comm, out_path=out, resume=True)
    assert res.status == "complete"
    got, result = read(out)
    assert result.stop_reason == "sweeps"
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    assert finished_checkpoint(out)  # kept, to extend the run


@pytest.mark.slow
@pytest.mark.parametrize("stops", [[4], [12, 30]])
def test_resume_across_the_slow_direction_pilot_is_bit_identical(tmp_path, comm, scene_at, stops):
    """Stops inside the pilot (burn-in sweeps 200-400) and after the directions are learned."""
    scene = scene_at(**{"sampler.burn_in": 400, "sampler.slow_directions": 3, "sampler.checkpoint_every": 37})
    ref = tmp_path / "ref.h5"
    run_scene(scene, comm, out_path=ref)
    want, _ = read(ref)
    out = tmp_path / "out.h5"
    for k, n in enumerate(stops):
        assert run_scene(scene, comm, out_path=out, resume=k > 0, should_stop=StopAfter(n)).status == "stopped"
    assert run_scene(scene, comm, out_path=out, resume=True).status == "complete"
    got, _ = read(out)
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)


def test_resume_of_a_finished_run_does_nothing(tmp_path, comm, scene_at):
    scene = scene_at()
    out = tmp_path / "o.h5"
    run_scene(scene, comm, out_path=out)
    before = out.read_bytes()
    assert run_scene(scene, comm, out_path=out, resume=True).status == "already-complete"
    assert out.read_bytes() == before


def test_checkpoint_of_another_scene_is_refused(tmp_path, comm, scene_at):
    out = tmp_path / "o.h5"
    run_scene(scene_at(), comm, out_path=out, should_stop=StopAfter(2))
    other = scene_at(**{"sampler.seed": 6})
    with pytest.raises(SceneError, match="another scene.*sampler.seed"):
        run_scene(other, comm, out_path=out, resume=True)
    # A fresh run does not silently discard the checkpoint either.
    with pytest.raises(SceneError, match="--resume"):
        run_scene(scene_at(), comm, out_path=out, force=False)


def test_checkpoint_of_another_model_version_is_refused(tmp_path, comm, scene_at):
    out = tmp_path / "o.h5"
    run_scene(scene_at(), comm, out_path=out, should_stop=StopAfter(2))
    meta = checkpoint_dir(out) / "meta.json"
    m = json.loads(meta.read_text())
    m["model_version"] = -1
    meta.write_text(json.dumps(m))
    with pytest.raises(SceneError, match="model_version"):
        run_scene(scene_at(), comm, out_path=out, resume=True)


def test_damaged_chain_checkpoint_is_a_clear_error(tmp_path, comm, scene_at):
    out = tmp_path / "o.h5"
    run_scene(scene_at(), comm, out_path=out, should_stop=StopAfter(5))
    victim = sorted(checkpoint_dir(out).glob("0-*.npz"))[0]
    victim.write_bytes(victim.read_bytes()[:100])
    with pytest.raises(SceneError, match="damaged"):
        run_scene(scene_at(), comm, out_path=out, resume=True)


def test_force_starts_over(tmp_path, comm, scene_at):
    scene = scene_at()
    out = tmp_path / "o.h5"
    run_scene(scene, comm, out_path=out, should_stop=StopAfter(2))
    assert run_scene(scene, comm, out_path=out, force=True).status == "complete"
    assert finished_checkpoint(out)


def test_chain_state_round_trips_through_arrays():
    from mpiforce import hexagonal_packing
    from mpiforce.chains import Chain, ChainRunner, ChainSettings
    P = hexagonal_packing(3, overload=10.0)
    runner = ChainRunner(P, ChainSettings("ball-walk", 50, 10, 3, trace_draws=8), 0, np.arange(21))
    chain = runner.new_chain(2)
    runner.advance(chain, until=37)
    copy = Chain.from_arrays(chain.to_arrays())
    runner.advance(chain)
    runner.advance(copy)
    np.testing.assert_array_equal(chain.state.t, copy.state.t)
    np.testing.assert_array_equal(chain.batches.mean, copy.batches.mean)
    np.testing.assert_array_equal(chain.trace.values, copy.trace.values)
    assert chain.state.radius == copy.state.radius and chain.steps == copy.steps


# --- A checkpoint is bound to its scene, ensemble and chain: tampering is refused or harmless. ---

TAMPER_SAMPLER = dict(chains=3, sweeps=240, burn_in=20, seed=21, checkpoint_every=30, refresh_every=20,
                      trace_draws=16, baseline="sampled")


class Tampered:
    """A stopped run's checkpoint directory, and the runs that check ``--resume`` on damaged copies of it."""

    def __init__(self, root, comm):
        from conftest import scene_text
        self.root, self.comm = root, comm
        self.scenes = {}
        for key, packing, load in (("own", {"layers": 3}, {"overload": 5.0}),
                                   ("foreign", {"layers": 3}, {"overload": 2.0}),
                                   ("shape", {"layers": 4}, {"overload": 5.0})):
            path = root / f"{key}.toml"
            path.write_text(scene_text("tamper", packing={"kind": "hexagonal", **packing}, load=load,
                                       sampler=TAMPER_SAMPLER))
            self.scenes[key] = path
        ref = root / "ref.h5"
        run_scene(load_scene(self.scenes["own"]), comm, out_path=ref)
        self.want = read_result(ref)
        self.snapshots = {key: self._stopped(key) for key in self.scenes}

    def _stopped(self, key):
        """The checkpoint of a run of scene ``key`` stopped partway (chains 0 and 1 saved, 2 not)."""
        out = self.root / f"stopped-{key}" / "o.h5"
        res = run_scene(load_scene(self.scenes[key]), self.comm, out_path=out, should_stop=StopAfter(180))
        assert res.status == "stopped"
        ckpt = checkpoint_dir(out)
        assert {p.name for p in ckpt.glob("*.npz")} == {"0-000000.npz", "0-000001.npz"}, sorted(ckpt.iterdir())
        return ckpt

    def resume(self, label, tamper, capsys):
        """Copy the own snapshot, ``tamper(ckpt_dir, snapshots)``, resume; returns ``(exit status, stderr lines)``."""
        import shutil
        from mpiforce.cli import main
        out = self.root / label / "o.h5"
        shutil.copytree(self.snapshots["own"], checkpoint_dir(out))
        tamper(checkpoint_dir(out), self.snapshots)
        capsys.readouterr()
        code = main(["run", str(self.scenes["own"]), "-o", str(out), "--resume"], comm=self.comm)
        err = capsys.readouterr().err.strip().splitlines()
        if code == 0:
            got = read_result(out)
            for name in ("G", "G_err"):
                np.testing.assert_array_equal(getattr(got, name), getattr(self.want, name), err_msg=label)
            np.testing.assert_array_equal(got.loaded.chains.trace, self.want.loaded.chains.trace, err_msg=label)
            assert got.steps == self.want.steps, label
        else:
            assert code == 2, (label, err)
            assert len(err) == 1 and err[0].startswith("mpiforce: error: ") and ".ckpt" in err[0], (label, err)
            assert "Traceback" not in "\n".join(err)
            assert not out.exists(), label
        return code, err


@pytest.fixture(scope="module")
def tampered(tmp_path_factory):
    from mpi4py import MPI
    return Tampered(tmp_path_factory.mktemp("tamper"), MPI.COMM_SELF)


def _copy(src, dst):
    def tamper(d, snaps):
        (d / dst).write_bytes((d / src).read_bytes())
    return tamper


def _swap(a, b):
    def tamper(d, snaps):
        x, y = (d / a).read_bytes(), (d / b).read_bytes()
        (d / a).write_bytes(y)
        (d / b).write_bytes(x)
    return tamper


def _move(src, dst):
    return lambda d, snaps: (d / src).rename(d / dst)


def _foreign(key, name, files=("0-000000.npz",)):
    def tamper(d, snaps):
        for f in files:
            (d / f).write_bytes((snaps[key] / f).read_bytes())
    return tamper


def _truncate(name, keep):
    """Keep the first ``keep`` bytes (a negative ``keep``: cut that many; a float: that fraction)."""
    def tamper(d, snaps):
        data = (d / name).read_bytes()
        n = int(len(data) * keep) if isinstance(keep, float) else (keep if keep >= 0 else len(data) + keep)
        assert n < len(data)
        (d / name).write_bytes(data[:n])
    return tamper


def _flip(name, position):
    def tamper(d, snaps):
        data = bytearray((d / name).read_bytes())
        data[position % len(data)] ^= 0xFF
        (d / name).write_bytes(bytes(data))
    return tamper


def _delete(*names):
    def tamper(d, snaps):
        for n in names:
            (d / n).unlink()
    return tamper


A, B, C = "0-000000.npz", "0-000001.npz", "0-000002.npz"
REFUSED = {  # each must exit 2 naming the file and what it belongs to
    "copy 1 over 0": (_copy(B, A), ["0-000000.npz", "chain 1"]),
    "copy 0 over 1": (_copy(A, B), ["0-000001.npz", "chain 0"]),
    "swap 0 and 1": (_swap(A, B), ["chain 1"]),
    "copy 1 into the missing slot 2": (_copy(B, C), ["0-000002.npz", "chain 1"]),
    "move 1 to slot 2": (_move(B, C), ["0-000002.npz", "chain 1"]),
    "loaded chain 0 as reference chain 0": (_move(A, "1-000000.npz"), ["1-000000.npz", "loaded"]),
    "foreign scene, same shape": (_foreign("foreign", A), ["0-000000.npz", "belongs to", "scene 'tamper'",
                                                           "differs in load.overload"]),
    "foreign shape": (_foreign("shape", A), ["0-000000.npz", "belongs to", "differs in packing.layers"]),
    "foreign scene's meta.json": (_foreign("foreign", "meta.json", ("meta.json",)), ["another scene",
                                                                                     "load.overload"]),
    "zero-length chain file": (_truncate(A, 0), ["0-000000.npz", "damaged"]),
    "truncated to half": (_truncate(A, 0.5), ["0-000000.npz", "damaged"]),
    "last byte cut": (_truncate(B, -1), ["0-000001.npz", "damaged"]),
}
IDENTICAL = {  # each must give the bit-identical uninterrupted result
    "delete chain 0": _delete(A),
    "delete every chain file": _delete(A, B),
    "delete segments.json": _delete("segments.json"),
}


@pytest.mark.parametrize("label", sorted(REFUSED))
def test_tampered_checkpoint_is_refused_naming_the_file(tampered, capsys, label):
    tamper, words = REFUSED[label]
    code, err = tampered.resume(label, tamper, capsys)
    assert code == 2, f"{label}: resumed with exit 0"
    for w in words:
        assert w in err[0], (label, err[0])


@pytest.mark.parametrize("label", sorted(IDENTICAL))
def test_missing_chain_files_restart_from_their_seeds(tampered, capsys, label):
    assert tampered.resume(label, IDENTICAL[label], capsys)[0] == 0


def test_byte_flips_are_refused_or_harmless(tampered, capsys):
    """Flip one byte at seeded random places of a chain file: exit 2 naming it, or the identical result."""
    rng = np.random.default_rng(14)
    size = (tampered.snapshots["own"] / A).stat().st_size
    codes = []
    for k, position in enumerate(rng.integers(0, size, 10).tolist() + [0, size - 1, size // 2]):
        codes.append(tampered.resume(f"flip-{k}", _flip(A if k % 2 == 0 else B, position), capsys)[0])
    assert 2 in codes  # the flips did reach the data


def test_chain_file_of_the_right_identity_but_other_shapes_is_refused(tmp_path):
    from mpiforce.store import Checkpoint, CheckpointError
    ck = Checkpoint(tmp_path / "c.ckpt", {"format": 1, "model_version": 1, "scene": {"name": "x"}})
    ck.create()
    ck.save(0, 0, {"t": np.zeros(5), "meta": np.zeros(3, np.uint8)})
    assert ck.load(0, 0, {"t": (5,)})["t"].shape == (5,)
    with pytest.raises(CheckpointError, match=r"its t has shape \(5,\), this run's chains have \(6,\)"):
        ck.load(0, 0, {"t": (6,)})
    # Negative control: the same file under another identity is refused before its shapes are looked at.
    other = Checkpoint(ck.directory, {"format": 1, "model_version": 1, "scene": {"name": "y"}})
    with pytest.raises(CheckpointError, match="belongs to chain 0 of the loaded ensemble of scene 'x'"):
        other.load(0, 0, {"t": (5,)})


def test_chain_file_without_identity_record_is_refused(tmp_path):
    """A chain file as mpiforce wrote it before chain files named their run (or any other npz)."""
    from mpiforce.store import Checkpoint, CheckpointError
    ck = Checkpoint(tmp_path / "c.ckpt", {"format": 1, "model_version": 1, "scene": {"name": "x"}})
    ck.create()
    np.savez(ck.chain_path(0, 0), t=np.zeros(5))
    with pytest.raises(CheckpointError, match="0-000000.npz: checkpoint file is damaged .no identity record"):
        ck.load(0, 0)
    assert ck.load(0, 1) is None  # negative control: no file, no error (the chain restarts from its seed)


# -- extending a run: more sweeps, a smaller target, a larger cap -------------------------------------------

OFF_GRID = {"sampler.sweeps": 613}  # burn-in 40 + 613 is no multiple of refresh_every = 25: the end cuts a block


@pytest.mark.slow
def test_finished_run_extended_with_more_sweeps_is_bit_identical(tmp_path, comm, scene_at):
    """--resume with a larger sampler.sweeps continues the finished run's chains.

    G is that of a run of that many sweeps from the start.
    """
    out, ref = tmp_path / "o.h5", tmp_path / "ref.h5"
    assert run_scene(scene_at(**OFF_GRID), comm, out_path=out).status == "complete"
    longer = scene_at(**{"sampler.sweeps": 1000})
    assert run_scene(longer, comm, out_path=out, resume=True).status == "complete"
    run_scene(longer, comm, out_path=ref)
    got, result = read(out)
    want, reference = read(ref)
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    assert result.steps == reference.steps and result.segments == 2 and finished_checkpoint(out)
    # Once extended, the output is the longer run's: resuming it again does nothing.
    assert run_scene(longer, comm, out_path=out, resume=True).status == "already-complete"


@pytest.mark.slow
def test_the_extension_check_can_fail(tmp_path, comm, scene_at, monkeypatch):
    """Negative control: continuing from the chains' end states (not from the cut block's start) changes G."""
    from mpiforce.run.ensemble import RankChains
    out, ref = tmp_path / "o.h5", tmp_path / "ref.h5"
    run_scene(scene_at(**OFF_GRID), comm, out_path=out)
    longer = scene_at(**{"sampler.sweeps": 1000})
    run_scene(longer, comm, out_path=ref)
    save = RankChains.save

    def save_end_state(self, chain):
        chain.resume_point = None
        save(self, chain)
    monkeypatch.setattr(RankChains, "save", save_end_state)
    run_scene(scene_at(**OFF_GRID), comm, out_path=out, force=True)
    run_scene(longer, comm, out_path=out, resume=True)
    assert not np.array_equal(read_result(out).G, read_result(ref).G)


@pytest.mark.slow
def test_stopped_run_extended_is_bit_identical(tmp_path, comm, scene_at):
    """Ctrl-C in a run, then --resume asking for more sweeps: the same chains, the same result as asked at first."""
    out, ref = tmp_path / "o.h5", tmp_path / "ref.h5"
    assert run_scene(scene_at(**OFF_GRID), comm, out_path=out, should_stop=StopAfter(6)).status == "stopped"
    longer = scene_at(**{"sampler.sweeps": 900})
    assert run_scene(longer, comm, out_path=out, resume=True).status == "complete"
    run_scene(longer, comm, out_path=ref)
    np.testing.assert_array_equal(read_result(out).G, read_result(ref).G)


@pytest.mark.slow
@pytest.mark.parametrize("change", [{"sampler.target_G_err": 0.004}, {"sampler.max_sweeps": 1500}])
def test_target_run_extended_is_bit_identical(tmp_path, comm, scene_at, change):
    """A smaller target, or a larger cap, continues a target run's rounds: G as asked from the start."""
    first = {"sampler.sweeps": 163, "sampler.target_G_err": 0.05, "sampler.max_sweeps": 700}
    out, ref = tmp_path / "o.h5", tmp_path / "ref.h5"
    run_scene(scene_at(**first), comm, out_path=out)
    if "sampler.max_sweeps" in change:  # the first run must have hit its cap
        first["sampler.target_G_err"] = 0.004
        run_scene(scene_at(**first), comm, out_path=out, force=True)
        assert read_result(out).stop_reason == "max_sweeps"
    later = scene_at(**{**first, **change})
    assert run_scene(later, comm, out_path=out, resume=True).status == "complete"
    run_scene(later, comm, out_path=ref)
    got, want = read_result(out), read_result(ref)
    np.testing.assert_array_equal(got.G, want.G)
    np.testing.assert_array_equal(got.G_err, want.G_err)
    assert got.stop_reason == want.stop_reason and got.steps == want.steps


@pytest.mark.parametrize("change, words", [
    ({"sampler.sweeps": 300}, ["sampler.sweeps = 600 there, 300 here", "only more sampler.sweeps"]),
    ({"sampler.seed": 9}, ["sampler.seed = 5 there, 9 here"]),
    ({"sampler.sweeps": 900, "load.overload": 2.0}, ["load.overload = 5.0 there, 2.0 here",
                                                    "sampler.sweeps = 600 there, 900 here"]),
])
def test_other_changes_are_refused_naming_every_key(tmp_path, comm, scene_at, change, words):
    """Fewer sweeps, another seed or another load: refused, every differing key old against new; nothing lost."""
    out = tmp_path / "o.h5"
    run_scene(scene_at(), comm, out_path=out)
    before = out.read_bytes()
    with pytest.raises(SceneError) as err:
        run_scene(scene_at(**change), comm, out_path=out, resume=True)
    for w in words + ["another scene", "--force in place of --resume"]:
        assert w in str(err.value), (w, str(err.value))
    assert out.read_bytes() == before and finished_checkpoint(out)


def test_a_finished_run_without_its_checkpoint_says_it_cannot_be_extended(tmp_path, comm, scene_at):
    import shutil
    out = tmp_path / "o.h5"
    run_scene(scene_at(), comm, out_path=out)
    shutil.rmtree(checkpoint_dir(out))
    with pytest.raises(SceneError, match="cannot be extended.*checkpoint o.h5.ckpt is gone.*--force"):
        run_scene(scene_at(**{"sampler.sweeps": 900}), comm, out_path=out, resume=True)


def test_shared_checkpoint_is_joined_not_replaced_and_refuses_another_identity(tmp_path):
    """Processes that share a checkpoint join it: nothing of another's is removed; another identity is refused."""
    from mpiforce.store import CheckpointError
    from mpiforce.store.shared_checkpoint import SharedCheckpoint
    identity = {"format": 1, "model_version": "m", "scene": {"name": "s", "sweeps": 10}}
    first = SharedCheckpoint(tmp_path / "ck", identity)
    first.join()
    first.save(0, 3, {"t": np.arange(3.0)})
    second = SharedCheckpoint(tmp_path / "ck", identity)
    second.join()                                              # joins: chain 3 of the first is still there
    np.testing.assert_array_equal(second.load(0, 3)["t"], np.arange(3.0))
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == ["0-000003.npz", "meta.json"]  # no temporaries
    with pytest.raises(CheckpointError, match=r"another scene \(differs in sweeps\)"):
        SharedCheckpoint(tmp_path / "ck", {**identity, "scene": {"name": "s", "sweeps": 20}}).join()
    with pytest.raises(CheckpointError, match="written with model_version 'm', this is 'n'"):
        SharedCheckpoint(tmp_path / "ck", {**identity, "model_version": "n"}).join()
    (tmp_path / "ck" / "notes.txt").write_text("x")
    with pytest.raises(CheckpointError, match="holds 'notes.txt'"):
        SharedCheckpoint(tmp_path / "ck", identity).join()
