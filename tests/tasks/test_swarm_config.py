"""A spec's world and controller tables are read with the types of WorldConfig and of the
controller kinds' options (pydantic over the dataclasses), each problem at its key."""

import math

import pytest

from hebbx.spec.errors import Problem
from hebbx.tasks.swarm_config import check_controller, check_world


def test_a_world_table_keeps_its_keys_with_the_values_worldconfig_reads():
    world = check_world({"arena": "linear", "trial_s": 20, "light_centre": [1, 2], "noise": False})
    assert world == {"arena": "linear", "trial_s": 20.0, "light_centre": [1.0, 2.0], "noise": False}
    # an int in a float field is that float, as before: the job config (and id) is unchanged
    assert isinstance(world["trial_s"], float)
    assert all(isinstance(x, float) for x in world["light_centre"])


@pytest.mark.parametrize(
    ("table", "key", "message"),
    [
        ({"trial_s": "20"}, ("trial_s",), "input should be a valid number (got '20')"),
        ({"collision_iterations": True}, ("collision_iterations",), "valid integer"),
        ({"light_radius": math.nan}, ("light_radius",), "finite number"),
        ({"light_centre": [1, 2, 3]}, ("light_centre",), "at most 2 items"),
        ({"gravity": 1}, ("gravity",), "not a WorldConfig field"),
        # WorldConfig.__post_init__'s own message, at the field it names first
        ({"spawn_box": 40, "fault_prob": 2}, ("spawn_box",), "40.0 m does not fit the arena"),
        ({"trial_s": 1e-9}, ("trial_s",), "shorter than one control step"),
    ],
)
def test_a_bad_world_value_is_a_problem_at_its_key(table, key, message):
    with pytest.raises(Problem) as info:
        check_world({"arena": "circular", **table})
    assert info.value.key == key
    assert message in info.value.message


@pytest.mark.parametrize(
    ("table", "key", "message"),
    [
        ({"kind": "hebbian", "mu": "0.1"}, ("mu",), "valid number"),
        ({"kind": "mlp", "depth": "3"}, ("depth",), "valid integer"),  # a factory's option
        ({"kind": "hebbian", "depth": 3}, ("depth",), "unknown option for controller kind"),
        ({"kind": "hebbian", "sizes": [9, 0, 2]}, ("sizes",), "need >= 2 positive layer sizes"),
        ({"kind": "hebbian", "preset": "nope"}, ("preset",), "unknown preset 'nope'"),
    ],
)
def test_a_bad_controller_option_is_a_problem_at_its_key(table, key, message):
    with pytest.raises(Problem) as info:
        check_controller(table, allow_ref=False)
    assert info.value.key == key
    assert message in info.value.message


def test_a_controller_table_keeps_its_options_typed_as_the_kind_takes_them():
    table = {"kind": "mlp", "depth": 1, "width": 3, "mu": 1, "switch_probs": [0, 1, 1, 1]}
    checked = check_controller(table, allow_ref=False)
    assert checked == {**table, "mu": 1.0, "switch_probs": [0.0, 1.0, 1.0, 1.0]}
    assert isinstance(checked["mu"], float) and isinstance(checked["depth"], int)


def test_a_named_start_is_stored_as_the_fields_it_sets_and_overrides_win():
    """Job identity rests on the world's fields, not on what a start's name means today."""
    from hebbx.sim.config import START_PRESETS

    checked = check_world({"arena": "circular", "start": "linear"})
    assert checked == {"arena": "circular", **START_PRESETS["linear"]}
    assert "start" not in checked
    own = check_world({"arena": "circular", "start": "linear", "spawn_min_separation": 0.3})
    assert own["spawn_min_separation"] == 0.3 and own["spawn_growth"] == 1.0
    assert check_world({"arena": "circular", "start": "fixed"}) == {"arena": "circular"}


def test_an_unknown_start_names_the_key():
    with pytest.raises(Problem) as info:
        check_world({"arena": "circular", "start": "wide"})
    assert info.value.key == ("start",) and "unknown start 'wide'" in info.value.message
