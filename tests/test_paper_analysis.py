"""The paper analysis' definitions: the delta variables, and the crossover."""

import shutil

import numpy as np
import pytest
from conftest import interior_points

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.profile import SIGNIFICANCE, crossing, crossover
from mpiforce.harness.fluctuations import profiles
from mpiforce.model import horizontal_fluctuation as fluctuation_rows


@pytest.mark.parametrize("build, expected", [
    (lambda: hexagonal_packing(4, 7, overload=3.0),
     lambda f: f[..., 0] - np.roll(f[..., 0], 1, axis=1)),        # h[i, j] - h[i, j-1]
    (lambda: rectangular_packing(4, 7, overload=3.0, mu=0.4),
     lambda f: f[..., 1]),                                          # Ta[i, j]
])
def test_fluctuation_rows_are_the_papers_variables(build, expected):
    P = build()
    D, d0 = fluctuation_rows(P)
    for t in interior_points(P, 5, seed=3):
        want = expected(P.forces(t)).ravel()
        np.testing.assert_allclose(D @ t + d0, want, atol=1e-12 * (1 + np.abs(want).max()))
        # Negative control: the neighbour on the other side is a different variable.
        if P.force_names[0] == "h":
            h = P.forces(t)[..., 0]
            wrong = (h - np.roll(h, -1, axis=1)).ravel()
            assert np.abs(D @ t + d0 - wrong).max() > 1e-3


def test_crossing_is_the_first_depth_below_one():
    assert crossing(np.array([9.0, 3.0, 1.5, 0.9, 2.0, 0.5])) == 4.0
    assert np.isnan(crossing(np.array([0.5, 2.0, 1.1])))  # depth 1 does not count


def _two_peaks_then_flat(err, bump):
    """Lattice-line peaks down to z = 3, then flat but for ``bump`` at |x| = 2 or 2.5."""
    P = hexagonal_packing(6, 13, overload=1.0)
    x = P.x
    G = np.full(x.shape, 1.0 / x.shape[1])
    for i in range(3):
        G[i][np.isclose(np.abs(x[i]), i / 2)] += 0.3
    for i in range(3, 6):
        G[i][np.isclose(np.abs(x[i]), 2.0) | np.isclose(np.abs(x[i]), 2.5)] += bump
    return x, G


@pytest.mark.parametrize("seed", range(3))
def test_crossover_counts_only_significant_peaks(seed):
    err = 0.002
    rng = np.random.default_rng(seed)
    errors = np.full((6, 13), err)
    # The bump's margin over the centre, in standard errors of the difference: 1.22 err
    # (pair of grains against one) or 1 err (pair against pair) per standard error.
    below, above = 0.5 * SIGNIFICANCE * err, 2.0 * SIGNIFICANCE * err
    for bump, expected in ((below, 4.0), (above, np.nan)):
        x, G = _two_peaks_then_flat(err, bump)
        noisy = G + rng.uniform(-err / 8, err / 8, size=G.shape)
        got = crossover(noisy, x, errors)
        assert (np.isnan(got) and np.isnan(expected)) or got == expected, (bump, got)
    # Without errors, any off-centre maximum counts: the small bump goes down to the floor.
    x, G = _two_peaks_then_flat(err, below)
    assert np.isnan(crossover(G + rng.uniform(-err / 8, err / 8, size=G.shape), x))


def test_profiles_use_within_chain_variance_and_subtract_the_background():
    P = hexagonal_packing(3, 5, overload=2.0)
    k = P.layers * P.width
    # Two "chains" with the same spread but different means: delta must not see the gap.
    mean_a, mean_b = np.ones(2 * k), np.ones(2 * k)
    mean_a[k:], mean_b[k:] = 0.0, 10.0
    m2 = np.full(2 * k, 99 * 0.25)  # variance 0.25 over 100 draws
    value = profiles(P, [(100.0, mean_a, m2), (100.0, mean_b, m2)], np.full(P.layers, 1.0))
    np.testing.assert_allclose(value[1], 0.5)          # delta on the line
    np.testing.assert_allclose(value[4], 0.0)          # (W - background) / delta with W = 1


@pytest.mark.parametrize("lateral_sum", ["layer", "global"])
def test_measure_records_the_mean_horizontal_force_and_its_sum_rule(write_scene, lateral_sum):
    from mpiforce.harness.fluctuations import measure
    from mpiforce.run import load_scene
    plan = load_scene(write_scene(packing={"lateral_sum": lateral_sum}, sampler={"chains": 2, "sweeps": 400}))
    f = measure(plan, 2, 400, 5, np.random.default_rng(3))
    L, M = plan.packing.layers, plan.packing.width
    assert f.mean_h.shape == f.delta.shape == (L, M)
    k, p, w = plan.packing.lateral, plan.load.pressure, plan.load.gravity
    target = np.array([M * k * (p + (i + 0.5) * w) / np.sqrt(3) for i in range(L)])
    # One pinned sum per layer holds in every sample, so in the mean; one global sum only over the packing.
    if lateral_sum == "layer":
        assert np.allclose(f.mean_h.sum(axis=1), target, rtol=1e-9)
    else:
        assert np.isclose(f.mean_h.sum(), target.sum(), rtol=1e-9)
        assert not np.allclose(f.mean_h.sum(axis=1), target, rtol=1e-6)   # the layers' sums are free
    rect = load_scene(write_scene("r.toml", packing={"kind": "rectangular", "mu": 0.5},
                                  sampler={"chains": 2, "sweeps": 50}))
    assert measure(rect, 2, 50, 3, np.random.default_rng(3)).mean_h is None


def test_checkpointed_chains_shared_by_two_processes_are_the_uninterrupted_ones(write_scene, tmp_path, monkeypatch):
    """Chains split between two callers and resumed from a mid-run checkpoint give the one-call stats bit for bit."""
    from mpiforce.chains import Chain
    from mpiforce.errors import SceneError
    from mpiforce.harness import fluctuations
    from mpiforce.run import load_scene
    plan = load_scene(write_scene(packing={"kind": "rectangular", "mu": 0.5}, sampler={"chains": 2, "sweeps": 300}))
    _, whole, _ = fluctuations.scene_chains(plan, 3, 300)
    box = tmp_path / "ck"
    with pytest.raises(fluctuations.ChainsPending):                  # chain 2 is another process's, not yet run
        fluctuations.scene_chains(plan, 3, 300, checkpoints=box, mine=range(0, 2))
    # Chain 2 checkpoints after every block, and is killed at 100 of its 330 sweeps ...
    monkeypatch.setattr(fluctuations, "CHECKPOINT_EVERY", 0.0)

    class Killed(Exception):
        pass

    def kill(chain, done, total):
        if done >= 100:
            raise Killed
    with pytest.raises(Killed):
        fluctuations.scene_chains(plan, 3, 300, checkpoints=box, mine=[2], progress=kill)
    saved = Chain.from_arrays(dict(np.load(box / "0-000002.npz"))).done
    assert 0 < saved < 100      # the block before the kill
    # ... and is resumed from there; chains 0 and 1 are read, not rerun.
    before = (box / "0-000000.npz").stat().st_mtime_ns
    seen = []
    _, shared, _ = fluctuations.scene_chains(plan, 3, 300, checkpoints=box, mine=[2],
                                             progress=lambda chain, done, total: seen.append(done))
    assert seen[0] > saved                                          # it went on from the checkpoint
    assert (box / "0-000000.npz").stat().st_mtime_ns == before
    for a, b in zip(whole, shared, strict=True):
        assert a[0] == b[0]
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])
    with pytest.raises(SceneError, match="another scene .differs in fluctuations.sweeps."):
        fluctuations.scene_chains(plan, 3, 400, checkpoints=box)
    other = load_scene(write_scene("other.toml", packing={"kind": "rectangular", "mu": 0.4},
                                   sampler={"chains": 2, "sweeps": 300}))
    with pytest.raises(SceneError, match="differs in name, packing.mu"):
        fluctuations.scene_chains(other, 3, 300, checkpoints=box)
    # A chain file copied over another's, or damaged in one byte, is refused in one line, never resumed.
    shutil.copy(box / "0-000000.npz", box / "0-000001.npz")
    with pytest.raises(SceneError, match="belongs to chain 0 .*not to chain 1"):
        fluctuations.scene_chains(plan, 3, 300, checkpoints=box, mine=[1])
    blob = bytearray((box / "0-000000.npz").read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    (box / "0-000000.npz").write_bytes(bytes(blob))
    with pytest.raises(SceneError, match="0-000000.npz: checkpoint file is damaged"):
        fluctuations.scene_chains(plan, 3, 300, checkpoints=box, mine=[0])
    with pytest.raises(ValueError, match="needs checkpoints"):              # the others would be nowhere
        fluctuations.scene_chains(plan, 3, 300, mine=[0])
    with pytest.raises(ValueError, match="not within the chains"):
        fluctuations.scene_chains(plan, 3, 300, checkpoints=box, mine=[5])
