"""The rectangular packing's wheels (``mpiforce.model.rectangular_wheels``): local self-stresses, sampled right.

docs/model.md, "Wheel moves".  A wheel must change the forces of its window only (checked on the packing's
own ``D``, which the stencil is not built from), the window must be the smallest that holds one, and chains
with the wheels must sample the same ensemble as chains without.
"""

import numpy as np
import pytest

from mpiforce import SceneError, load_scene, read_result, rectangular_packing, run_scene
from mpiforce.chains import ChainRunner, ChainSettings
from mpiforce.model.rectangular_wheels import WHEEL_LAYERS, WHEEL_SLOTS, wheel_moves, wheel_stencil
from helpers import StopAfter, mean_W


def outside_window(P, V):
    """Per wheel (column of V): the number of forces it changes outside its own 4 x 3 window, and inside."""
    L, M, nf = P.layers, P.width, len(P.force_names)
    F = np.abs((P.D @ V).toarray()).reshape(L, M, nf, -1) > 1e-12
    out, inside = [], []
    for n in range(V.shape[1]):
        i0, j0 = divmod(n, M)  # the wheels of layer i0, top grain j0
        window = np.zeros((L, M), bool)
        window[np.ix_(range(i0, i0 + WHEEL_LAYERS), (j0 - np.arange(WHEEL_SLOTS)) % M)] = True
        out.append(int(F[..., n][~window].sum()))
        inside.append(int(F[..., n][window].sum()))
    return np.array(out), np.array(inside)


@pytest.mark.parametrize("layers,width,angle,free_variable", [
    (8, None, 45.0, "half-difference"), (8, None, 45.0, "Ta"), (8, None, 30.0, "half-difference"),
    (8, None, 60.0, "Ta"), (4, 3, 45.0, "half-difference"), (6, 5, 0.1, "Ta"), (6, 5, 89.9, "half-difference")])
def test_every_wheel_changes_its_window_only(layers, width, angle, free_variable):
    """On the packing's own D, which the stencil is not built from; a window as wide as the packing (M = 3), one
    layer of tops (L = 4) and angles within a tenth of a degree of 0 and 90 included."""
    P = rectangular_packing(layers, width, overload=3.0, mu=min(0.3, 0.5 * np.tan(np.radians(angle))), angle=angle,
                            free_variable=free_variable)
    V = wheel_moves(P.packing, layers)
    assert V.shape == (P.dim, (layers - WHEEL_LAYERS + 1) * P.width)
    assert set(np.diff(V.indptr)) == ({4} if free_variable == "Ta" else {7})  # the grains whose variable moves
    out, inside = outside_window(P, V)
    assert np.all(out == 0) and np.all(inside == 20), (out, inside)
    rows = (np.abs((P.A @ V).toarray()) > 1e-12).sum(axis=0)  # above the rounding of exact cancellations
    assert set(rows) == {24}  # 12 contacts, two Coulomb rows each
    assert np.linalg.matrix_rank(V.toarray()) == V.shape[1]
    # The control: the same stencil without one grain's entry is not a self-stress; it spreads down a cone.
    W = V.tolil()
    r = V[:, [0]].nonzero()[0][-1]
    W[r, 0] = 0.0
    out_bad, inside_bad = outside_window(P, W.tocsc())
    assert out_bad[0] + inside_bad[0] > 20 and np.all(out_bad[1:] == 0)


def test_the_window_is_the_smallest():
    for angle in (30.0, 45.0, 60.0):
        assert wheel_stencil(angle).shape == (WHEEL_LAYERS, WHEEL_SLOTS, 4)
        assert np.count_nonzero(wheel_stencil(angle)) == 20
    # Near 0 and 90 degrees the SVD's rounding (1e-12 of the largest entry) is not taken for the stencil's true
    # small entries (1e-8 of it at 0.01 degrees); with an absolute cut it was (23 and 26 forces).
    for angle in (0.01, 89.999):
        assert np.count_nonzero(wheel_stencil(angle)) == 20, angle
        for layers, slots in ((WHEEL_LAYERS - 1, 6), (8, WHEEL_SLOTS - 1)):
            with pytest.raises(ValueError, match="holds 0 self-stresses"):
                wheel_stencil(angle, layers, slots)


def test_depth_counts_top_layers_and_a_short_packing_has_none():
    P = rectangular_packing(6, overload=3.0)
    assert wheel_moves(P.packing, 2).shape[1] == 2 * P.width
    assert wheel_moves(P.packing, 99).shape[1] == 3 * P.width
    assert wheel_moves(rectangular_packing(3, overload=3.0).packing, 5).shape[1] == 0
    with pytest.raises(ValueError, match="layer waves"):
        P.packing.sparse_moves(2, 1)


def test_wheels_sample_the_same_means():
    """With every wheel the mean W agree with the coordinate steps alone within 4 sigma; another mu does not."""
    P = rectangular_packing(5, overload=3.0)
    runner = ChainRunner(P, ChainSettings("coordinate-hit-and-run", 10, 0, 0, wheels=5), 0, np.arange(P.width))
    assert runner.sampler.n_wheels == 2 * P.width  # the chains below do take the wheels' chords
    m1, e1 = mean_W(P, 31, slow_directions=0, wheels=5)
    m2, e2 = mean_W(rectangular_packing(5, overload=3.0), 32, slow_directions=0, wheels=0)
    z = (m1 - m2) / np.hypot(e1, e2)
    assert z.size >= 30 and np.all(np.abs(z) < 4), z
    m3, e3 = mean_W(rectangular_packing(5, overload=3.0, mu=0.4), 33, slow_directions=0, wheels=0)
    assert np.max(np.abs((m1 - m3) / np.hypot(e1, e3))) > 4


def test_a_rectangular_scene_takes_wheels_and_refuses_layer_waves(write_scene):
    packing = {"kind": "rectangular", "layers": 5}
    plan = load_scene(write_scene("w.toml", packing=packing, sampler={"wheels": 2}))
    assert plan.sampler.options["wheels"] == 2
    with pytest.raises(SceneError, match=r"^sampler.layer_modes = 2 applies to the hexagonal packing"):
        load_scene(write_scene("m.toml", packing=packing, sampler={"layer_modes": 2}))
    # Below 4 layers no wheel fits: the default is none (the identity as before the wheels), and asking is refused.
    short = {"kind": "rectangular", "layers": 3}
    plan = load_scene(write_scene("s.toml", packing=short))
    assert plan.sampler.options["wheels"] == 0 and "sampler.wheels" not in plan.identity()["scene"]
    with pytest.raises(SceneError, match=r"^sampler.wheels = 2 applies to .* the rectangular packing of 4 layers"):
        load_scene(write_scene("t.toml", packing=short, sampler={"wheels": 2}))


def test_a_checkpoint_from_before_the_wheels_resumes_with_wheels_0_and_a_stopped_run_resumes_bit_identical(
        write_scene, tmp_path, comm):
    """A rectangular run written before the wheels (``wheels = 0``, which leaves the identity as it was) is
    refused by the default, naming the key, and resumes with ``wheels = 0``; a default run stopped and resumed
    gives the uninterrupted run's G bit for bit."""
    packing = {"kind": "rectangular", "layers": 5, "mu": 0.5}
    sampler = {"chains": 2, "sweeps": 300, "burn_in": 20, "checkpoint_every": 40}
    old = load_scene(write_scene("old.toml", name="rw", packing=packing, sampler={**sampler, "wheels": 0}))
    new = load_scene(write_scene("new.toml", name="rw", packing=packing, sampler=sampler))
    assert "sampler.wheels" not in old.identity()["scene"] and new.identity()["scene"]["sampler.wheels"] == 5
    out = tmp_path / "o.h5"
    assert run_scene(old, comm, out_path=out, should_stop=StopAfter(2)).status == "stopped"
    with pytest.raises(SceneError, match="sampler.wheels"):
        run_scene(new, comm, out_path=out, resume=True)
    assert run_scene(old, comm, out_path=out, resume=True).status == "complete"

    run_scene(new, comm, out_path=tmp_path / "ref.h5")
    ref, before = read_result(tmp_path / "ref.h5"), read_result(out)
    assert not np.array_equal(ref.G, before.G)  # the control: the wheels change the chains
    out = tmp_path / "n.h5"
    assert run_scene(new, comm, out_path=out, should_stop=StopAfter(3)).status == "stopped"
    assert run_scene(new, comm, out_path=out, resume=True).status == "complete"
    np.testing.assert_array_equal(read_result(out).G, ref.G)
