"""A run whose burn-in is too short to learn its slow directions says so, in one note that is not a failed verdict."""

from mpi4py import MPI

from mpiforce import load_scene, read_result, run_scene
from mpiforce.analysis.criteria import LEARNING_NOTE, is_note, learning_note, verdict


def run(tmp_path, burn_in, slow_directions=None):
    from conftest import scene_text
    sampler = dict(chains=2, sweeps=200, burn_in=burn_in, seed=3, trace_draws=16)
    if slow_directions is not None:
        sampler["slow_directions"] = slow_directions
    path = tmp_path / f"s{burn_in}.toml"
    path.write_text(scene_text("note", packing={"kind": "rectangular", "layers": 4, "mu": 0.5},
                               load={"overload": 3.0}, sampler=sampler))
    out = tmp_path / f"s{burn_in}_{slow_directions}.h5"
    run_scene(load_scene(path), MPI.COMM_SELF, out_path=out)
    return [w for w in read_result(out).warnings if "slow directions" in w]


def test_too_short_a_burn_in_is_named(tmp_path):
    lines = run(tmp_path, 200)  # the rectangular default asks for 8 directions; a pilot of 100 sweeps is too short
    assert len(lines) == 1 and "2 of 2 chains" in lines[0] and "pilot of 100 sweeps" in lines[0]
    assert lines[0].startswith(LEARNING_NOTE) and is_note(lines[0])
    # Negative control: no directions asked, nothing said.
    assert run(tmp_path, 200, slow_directions=0) == []


def test_the_note_does_not_fail_the_verdict():
    note = learning_note("loaded", 8, [8, 3], 1000, 20, 64)
    assert len(note) == 1 and "1 of 2 chains" in note[0] and "as few as 3 of 8" in note[0]
    assert verdict(1.001, 1000, warnings=note).converged
    # Negative control: a warning that is not a note fails it.
    assert not verdict(1.001, 1000, warnings=note + ["loaded: points left the polytope"]).converged


def test_the_note_is_silent_when_every_chain_learned_them():
    assert learning_note("loaded", 8, [8, 8], 5000, 20, 64) == []
