"""Checkpoint and resume, in process: bit-identical results, refusals."""

import json

import numpy as np
import pytest

from mpiforce import SceneError, load_scene, read_result, run_scene
from mpiforce.store import checkpoint_dir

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


class StopAfter:
    """A should_stop that turns true after ``n`` polls: a signal at a known moment."""

    def __init__(self, n):
        self.n = n

    def __call__(self):
        self.n -= 1
        return self.n < 0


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
    assert not checkpoint_dir(out).exists()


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
    assert not checkpoint_dir(out).exists()


def test_chain_state_round_trips_through_arrays():
    from mpiforce import hexagonal_packing
    from mpiforce.chains import Chain, ChainRunner, ChainSettings
    P = hexagonal_packing(3)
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
