"""The hexagonal packing's basis (``packing.basis``): one ensemble in two coordinates.

docs/model.md, "The free parameters of a layer".  Here: the map between the
two (the same forces at matching points, the same slacks, a triangular
change), the same means from both, the scene key's identity and refusals,
and a checkpoint that belongs to one choice.  Both bases at the hard case of
a nearly empty loaded grain: ``tests/test_hard_cases.py``.
"""

import numpy as np
import pytest

from mpiforce import SceneError, hexagonal_packing, load_scene, read_result, run_scene
from mpiforce.chains.wheels import LAYER_MODES, default_layer_modes
from mpiforce.model.hexagonal_periodic import mode_moves, seam_moves
from helpers import StopAfter, mean_W

HEX = {"kind": "hexagonal", "layers": 3}


def cut_sums(h_free, L, M):
    """The cut sums ``u[i, j] = h[i, 0] + ... + h[i, j]`` of the free contacts ``h[i, j < M-1]``, shape (L (M-1),)."""
    return np.cumsum(h_free.reshape(L, M - 1), axis=1).ravel()


def test_the_two_bases_are_one_polytope():
    """At ``u = cut_sums(t)`` the pairs' forces are the contacts' at ``t``; a step in ``u[i, j]`` moves two
    neighbouring contacts only; a wrong map (the contacts' ``t`` read as cut sums) gives other forces."""
    L = 4
    for kw in ({}, {"gravity": 0.3, "lateral": 2.0}, {"floor": "flat"}):
        closing = hexagonal_packing(L, overload=3.0, basis="closing", **kw)
        pairs = hexagonal_packing(L, overload=3.0, basis="pairs", **kw)
        assert pairs.packing.basis == "pairs" and pairs.dim == closing.dim
        M = closing.width
        rng = np.random.default_rng(5)
        for _ in range(3):
            t = closing.t0 + 0.05 * rng.standard_normal(closing.dim)
            u = cut_sums(t, closing.dim // (M - 1), M)
            np.testing.assert_allclose(pairs.D @ u + np.nan_to_num(pairs.d0), closing.D @ t + np.nan_to_num(closing.d0),
                                       atol=1e-12)
            assert np.abs(pairs.D @ t - closing.D @ t).max() > 1e-3  # the negative control
        if "floor" not in kw:  # on a flat floor t0 is an LP's deepest point, one of many, not the same forces
            np.testing.assert_allclose(pairs.slack(pairs.t0), closing.slack(closing.t0), atol=1e-12)
    P = hexagonal_packing(L, overload=3.0, basis="pairs")
    h_rows = np.arange(L * P.width) * 3  # the rows of D that are h
    col = P.D[h_rows][:, [(P.width - 1) + 2]].toarray().ravel()  # layer 1, u[1, 2]
    assert sorted(np.flatnonzero(col)) == [P.width + 2, P.width + 3] and col[P.width + 2] == -col[P.width + 3] == 1


def test_both_bases_sample_the_same_means():
    """Mean W from the cut sums and from the contacts agree within 4 sigma; another ensemble (k = 1.3) does not."""
    m1, e1 = mean_W(hexagonal_packing(4, overload=3.0, basis="pairs"), 11)
    m2, e2 = mean_W(hexagonal_packing(4, overload=3.0, basis="closing"), 12)
    z = (m1 - m2) / np.hypot(e1, e2)
    assert z.size >= 18 and np.all(np.abs(z) < 4), z
    m3, e3 = mean_W(hexagonal_packing(4, overload=3.0, basis="closing", lateral=1.3), 13)
    assert np.max(np.abs((m1 - m3) / np.hypot(e1, e3))) > 4


def test_basis_scene_key(write_scene):
    """``"closing"`` leaves the identity as before the key (and as before the wheels); ``"pairs"``, the default
    on pegs, is recorded; refusals are one line."""
    old = load_scene(write_scene("closing.toml", packing={**HEX, "basis": "closing"}))
    default = load_scene(write_scene("default.toml", packing=HEX))
    new = load_scene(write_scene("new.toml", packing={**HEX, "basis": "pairs"}))
    assert "packing.basis" not in old.identity()["scene"] and "sampler.wheels" not in old.identity()["scene"]
    unnamed = [{k: v for k, v in plan.identity()["scene"].items() if k != "name"} for plan in (default, new)]
    assert default.packing.basis == "pairs" and unnamed[0] == unnamed[1]
    assert new.identity()["scene"]["packing.basis"] == "pairs"
    assert 'basis = "pairs"' in new.scene.to_toml()
    walls = load_scene(write_scene("walls.toml", packing={**HEX, "sides": "walls", "lateral": 2.0}))
    assert walls.packing.basis == "closing" and "packing.basis" not in walls.identity()["scene"]
    with pytest.raises(SceneError, match=r"^packing.basis must be one of 'pairs', 'closing', got 'ring'$"):
        load_scene(write_scene("bad.toml", packing={**HEX, "basis": "ring"}))
    with pytest.raises(SceneError, match=r"^packing.basis = 'pairs' applies to periodic sides with one lateral "
                                         r"sum per layer only \(with one global sum\)"):
        load_scene(write_scene("global.toml", packing={**HEX, "lateral_sum": "global", "basis": "pairs"}))
    with pytest.raises(SceneError, match="packing.basis"):
        load_scene(write_scene("rect.toml", packing={"kind": "rectangular", "layers": 3, "basis": "pairs"}))


def test_checkpoint_in_closing_resumes_only_in_closing(write_scene, tmp_path, comm):
    """A checkpoint's chain state is in one basis' coordinates: the other refuses it, naming the key."""
    sampler = {"chains": 2, "sweeps": 400, "burn_in": 20, "checkpoint_every": 50}
    old = load_scene(write_scene("old.toml", name="hb", packing={**HEX, "basis": "closing"}, sampler=sampler))
    new = load_scene(write_scene("new.toml", name="hb", packing={**HEX, "basis": "pairs"}, sampler=sampler))

    out = tmp_path / "o.h5"
    assert run_scene(old, comm, out_path=out, should_stop=StopAfter(2)).status == "stopped"
    with pytest.raises(SceneError, match="packing.basis"):
        run_scene(new, comm, out_path=out, resume=True)
    assert run_scene(old, comm, out_path=out, resume=True).status == "complete"


@pytest.mark.parametrize("basis", ["pairs", "closing"])
def test_wheel_moves_change_three_layers_only(basis):
    """Each wheel keeps every grain's balance and changes the 18 forces of its three layers, no other."""
    P = hexagonal_packing(6, overload=10.0, basis=basis)
    V = P.packing.wheel_moves(3)
    assert V.shape == (P.dim, 3 * P.width)
    layer = np.arange(P.D.shape[0]) // (3 * P.width)
    for k in range(V.shape[1]):
        changed = np.flatnonzero(np.abs(P.D @ V[:, [k]].toarray().ravel()) > 1e-12)
        assert len(changed) == 18 and set(layer[changed]) == {k // P.width + q for q in range(3)}
    with pytest.raises(ValueError, match="periodic sides"):
        hexagonal_packing(4, overload=1.0, sides="walls").packing.wheel_moves(2)


def test_seam_moves_move_the_seam_pair_only():
    """In the cut sums each layer's seam move raises h[i, M-1] and lowers h[i, 0] and no other contact; in the
    contacts basis there are none (its coordinate h[i, 0] is that move); with wheels the sampler ends a sweep
    with them, without wheels not."""
    P = hexagonal_packing(5, overload=3.0, basis="pairs")
    L, M = P.packing.layers, P.width
    V = seam_moves(P.packing)
    assert V.shape == (P.dim, L)
    h_rows = np.arange(L * M) * 3  # the forces per grain are (h, a, b)
    for i in range(L):
        dh = (P.D @ V[:, [i]].toarray().ravel())[h_rows].reshape(L, M)
        expected = np.zeros((L, M))
        expected[i, M - 1], expected[i, 0] = 1.0, -1.0
        np.testing.assert_allclose(dh, expected, atol=1e-12)
    assert seam_moves(hexagonal_packing(5, overload=3.0, basis="closing").packing).shape == (P.dim, 0)
    assert P.packing.sparse_moves(0).shape == (P.dim, 0)
    assert P.packing.sparse_moves(2).shape == (P.dim, L + 2 * M)


@pytest.mark.parametrize("basis", ["pairs", "closing"])
def test_layer_modes_move_one_layer_by_a_wave(basis):
    """Each layer mode changes its own layer's contacts by cos or sin(2 pi m j / M), and no contact of another
    layer (the layer's sum holds), in either basis; the modes stop at (M - 1) // 2."""
    P = hexagonal_packing(4, overload=3.0, basis=basis, width=7)
    L, M = P.packing.layers, P.width
    V = mode_moves(P.packing, 2)
    assert V.shape == (P.dim, 2 * L * 2)
    h_rows = np.arange(L * M) * 3
    j = np.arange(M)
    for i in range(L):
        for q, wave in enumerate([np.cos(2 * np.pi * j / M), np.cos(4 * np.pi * j / M),
                                  np.sin(2 * np.pi * j / M), np.sin(4 * np.pi * j / M)]):
            dh = (P.D @ V[:, [4 * i + q]].toarray().ravel())[h_rows].reshape(L, M)
            expected = np.zeros((L, M))
            expected[i] = wave
            np.testing.assert_allclose(dh, expected, atol=1e-12)
    assert mode_moves(P.packing, 10).shape == (P.dim, 2 * L * 3)
    assert P.packing.sparse_moves(0, 2).shape == (P.dim, 4 * L)
    assert P.packing.sparse_moves(2, 2).shape[1] == P.packing.sparse_moves(2).shape[1] + 4 * L


def test_layer_modes_sample_the_same_means():
    """With the layer modes (and no wheels) the mean W agree with the contacts basis within 4 sigma; another
    ensemble does not."""
    m1, e1 = mean_W(hexagonal_packing(4, overload=3.0, basis="pairs"), 23, wheels=0, layer_modes=3)
    m2, e2 = mean_W(hexagonal_packing(4, overload=3.0, basis="closing"), 12)
    z = (m1 - m2) / np.hypot(e1, e2)
    assert z.size >= 18 and np.all(np.abs(z) < 4), z
    m3, e3 = mean_W(hexagonal_packing(4, overload=3.0, basis="closing", lateral=1.3), 13)
    assert np.max(np.abs((m1 - m3) / np.hypot(e1, e3))) > 4


def test_the_default_is_the_cut_sums_with_seam_and_wheels_on_pegs_only(write_scene):
    """Periodic sides with layer sums on pegs: the cut sums, every layer's wheels and its longest waves, written
    in the scene's text; walls, one global sum and a flat floor keep the contacts and none of those moves."""
    plan = load_scene(write_scene("d.toml", packing=dict(HEX, layers=5)))
    assert plan.packing.basis == "pairs" and plan.sampler.options["wheels"] == 5
    assert plan.sampler.options["layer_modes"] == LAYER_MODES > 0  # M = 11
    assert default_layer_modes(hexagonal_packing(40, overload=1.0).packing) == 81 // 20
    text = plan.scene.to_toml()
    assert 'basis = "pairs"' in text and "wheels = 5" in text and f"layer_modes = {LAYER_MODES}" in text
    assert plan.identity()["scene"]["sampler.layer_modes"] == LAYER_MODES
    for other in ({"sides": "walls", "lateral": 2.0}, {"lateral_sum": "global"}, {"floor": "flat"}):
        plan = load_scene(write_scene("e.toml", packing=dict(HEX, layers=5, **other)))
        assert plan.packing.basis == "closing" and plan.sampler.options["wheels"] == 0
        assert plan.sampler.options["layer_modes"] == 0
        text = plan.scene.to_toml()
        assert "basis" not in text and "wheels" not in text and "layer_modes" not in text
        assert "sampler.layer_modes" not in plan.identity()["scene"]


ELSEWHERE = [{**HEX, "sides": "walls", "lateral": 2.0}, {**HEX, "lateral_sum": "global"}, {**HEX, "floor": "flat"}]


# The rectangular packing has wheels of its own (tests/test_rectangular_wheels.py), but no layer waves.
@pytest.mark.parametrize("packing,key", [(p, k) for p in ELSEWHERE for k in ("wheels", "layer_modes")]
                         + [({"kind": "rectangular", "layers": 3}, "layer_modes")])
def test_wheels_elsewhere_are_one_line(write_scene, packing, key):
    with pytest.raises(SceneError, match=rf"^sampler.{key} = 2 applies to the hexagonal packing with periodic sides"):
        load_scene(write_scene("w.toml", packing=packing, sampler={key: 2}))
    load_scene(write_scene("z.toml", packing=packing, sampler={key: 0}))  # the control: 0 is accepted


def test_wheels_sample_the_same_means():
    """With wheel moves the mean W agree with the plain contacts basis within 4 sigma; another ensemble does not."""
    m1, e1 = mean_W(hexagonal_packing(4, overload=3.0, basis="pairs"), 21, wheels=2)
    m2, e2 = mean_W(hexagonal_packing(4, overload=3.0, basis="closing"), 12)
    z = (m1 - m2) / np.hypot(e1, e2)
    assert z.size >= 18 and np.all(np.abs(z) < 4), z
    m3, e3 = mean_W(hexagonal_packing(4, overload=3.0, basis="closing", lateral=1.3), 13)
    assert np.max(np.abs((m1 - m3) / np.hypot(e1, e3))) > 4


def test_wheels_resume_bit_identical_and_keep_the_identity_at_0(write_scene, tmp_path, comm):
    """A run with wheel moves stopped and resumed gives the uninterrupted run's G bit for bit; ``wheels = 0``
    leaves the identity as before the option, another value enters it."""
    sampler = {"chains": 2, "sweeps": 300, "burn_in": 20, "checkpoint_every": 40, "wheels": 2}
    scene = load_scene(write_scene("w.toml", name="wh", packing=HEX, sampler=sampler))
    assert scene.identity()["scene"]["sampler.wheels"] == 2
    none = load_scene(write_scene("n.toml", packing=HEX, sampler={"wheels": 0}))
    assert "sampler.wheels" not in none.identity()["scene"]
    run_scene(scene, comm, out_path=tmp_path / "ref.h5")
    run_scene(load_scene(write_scene("p.toml", name="wh", packing=HEX, sampler={**sampler, "wheels": 0})),
              comm, out_path=tmp_path / "plain.h5")
    ref, plain = read_result(tmp_path / "ref.h5"), read_result(tmp_path / "plain.h5")
    assert not np.array_equal(ref.G, plain.G)  # the control: the wheels change the chains

    out = tmp_path / "o.h5"
    assert run_scene(scene, comm, out_path=out, should_stop=StopAfter(3)).status == "stopped"
    assert run_scene(scene, comm, out_path=out, resume=True).status == "complete"
    got = read_result(out)
    np.testing.assert_array_equal(got.G, ref.G)
    np.testing.assert_array_equal(got.G_err, ref.G_err)
