"""The samplers' declarations of their options (mpiforce/chains/samplers.py) are what the scene, the plan and the
chains use: one default, one range, one list of methods each option applies to."""

import pytest

from mpiforce import SceneError, hexagonal_packing, load_scene
from mpiforce.chains import SAMPLERS, ChainRunner, ChainSettings, all_options, make_sampler
from mpiforce.scene import LATER_KEYS, SCHEMA

P = hexagonal_packing(3, overload=4.0)


def test_every_option_is_a_scene_key_with_its_declared_default():
    for name, (option, methods) in all_options().items():
        assert SCHEMA["sampler"][name] == (option.types, option.default)
        assert all(option in SAMPLERS[m].options for m in methods)
        assert (f"sampler.{name}" in LATER_KEYS) == option.later


def test_one_default_of_overrelaxation(write_scene):
    """The scene, the plan, ChainSettings, make_sampler and the sampler's constructor agree (they were 0.95 and 0.0)."""
    declared = all_options()["overrelaxation"][0].default
    plan = load_scene(write_scene(packing={"kind": "hexagonal", "layers": 3}, load={"overload": 2.0}))
    assert plan.scene["sampler.overrelaxation"] == plan.sampler.options["overrelaxation"] == declared
    assert plan.sampler.chain_settings().options["overrelaxation"] == declared
    assert ChainSettings("coordinate-hit-and-run", 10, 0, 1).options["overrelaxation"] == declared
    assert make_sampler("coordinate-hit-and-run", P).overrelaxation == declared
    assert ChainRunner(P, ChainSettings("coordinate-hit-and-run", 10, 0, 1), 0, [0]).sampler.overrelaxation == declared


@pytest.mark.parametrize("method", sorted(SAMPLERS))
def test_the_plan_carries_exactly_the_methods_options(write_scene, method):
    plan = load_scene(write_scene(packing={"kind": "rectangular", "layers": 3}, load={"overload": 2.0},
                                  sampler={"method": method}))
    assert set(plan.sampler.options) == {o.name for o in SAMPLERS[method].options}
    settings = plan.sampler.chain_settings()
    assert settings.options == plan.sampler.options
    runner = ChainRunner(P, settings, 0, [0])
    runner.warm_up()  # compiles with the run's options, not a list of its own
    move = runner.sampler.move(runner.sampler.init(P.t0, None))
    expect = plan.sampler.options.get("overrelaxation", 0.0)
    assert move.overrelaxation == expect


@pytest.mark.parametrize("key,value,match", [
    ("overrelaxation", 1.0, r"sampler.overrelaxation must lie in \[0, 1\) \(the probability of a reflected step\), "
                            r"got 1.0"),
    ("overrelaxation", float("nan"), "must lie in"),
    ("scan", "diagonal", "sampler.scan must be one of random, systematic"),
    ("slow_directions", -1, "sampler.slow_directions must be >= 0, got -1"),
    ("slow_lag", 0, "sampler.slow_lag must be >= 1, got 0"),
    ("wheels", -1, "sampler.wheels must be >= 0, got -1"),
    ("layer_modes", -1, "sampler.layer_modes must be >= 0, got -1"),
])
def test_the_declared_range_is_checked_once_for_the_scene_and_for_the_chains(write_scene, key, value, match):
    path = write_scene(packing={"kind": "hexagonal", "layers": 3}, load={"overload": 2.0}, sampler={key: value})
    with pytest.raises(SceneError, match=match):
        load_scene(path)
    with pytest.raises(ValueError, match=f"{key} must"):
        ChainSettings("coordinate-hit-and-run", 10, 0, 1, **{key: value})


def test_in_range_values_pass():
    """The control of the test above: values inside the declared ranges are accepted."""
    s = ChainSettings("coordinate-hit-and-run", 10, 0, 1, overrelaxation=0.0, scan="random", slow_directions=0,
                      slow_lag=1)
    assert s.options == {"scan": "random", "overrelaxation": 0.0, "slow_directions": 0, "slow_lag": 1, "wheels": None,
                         "layer_modes": None}


@pytest.mark.parametrize("method", ["hit-and-run", "ball-walk"])
def test_an_option_of_another_method_is_refused(write_scene, method):
    path = write_scene(packing={"kind": "hexagonal", "layers": 3}, load={"overload": 2.0},
                       sampler={"method": method, "overrelaxation": 0.5})
    with pytest.raises(SceneError, match="sampler.overrelaxation applies to coordinate-hit-and-run only"):
        load_scene(path)
    with pytest.raises(ValueError, match=f"{method} has no option 'overrelaxation'"):
        ChainSettings(method, 10, 0, 1, overrelaxation=0.5)
    with pytest.raises(ValueError, match="has no option"):
        make_sampler(method, P, scan="random")
