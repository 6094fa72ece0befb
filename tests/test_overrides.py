"""``--set KEY=VALUE``: parsing, reaching into arrays, merging tables, and its errors."""

from __future__ import annotations

import datetime
import math

import pytest

from mav2d import ScenarioError, parse_scenario, seed_scenario
from mav2d.overrides import apply_overrides, parse_assignment, parse_key, parse_value


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("1.2", 1.2),
        ("3", 3),
        ("-1e-3", -0.001),
        ("[0.3,0.3]", [0.3, 0.3]),
        ("[[1, 2], [3, 4]]", [[1, 2], [3, 4]]),
        ('"rk4"', "rk4"),
        ("'euler'", "euler"),
        ("rk4", "rk4"),  # a bare word is a string
        ("my-run_2", "my-run_2"),
        ("1.2.3", "1.2.3"),  # not a TOML value, not bracketed: the text, for validation to judge
        ("true", True),
        ("nan", math.nan),  # TOML's nan: refused later, by validation, as not finite
        ("{mass = 1.2}", {"mass": 1.2}),
        ("1979-05-27", datetime.date(1979, 5, 27)),
        ("", ""),
    ],
)
def test_values_are_read_as_toml(text, value):
    got = parse_value(text, "k")
    assert type(got) is type(value)
    assert math.isnan(got) if text == "nan" else got == value


def test_keys_reach_into_arrays():
    assert parse_key("vehicle.mass") == ["vehicle", "mass"]
    assert parse_key("obstacles[1].bounds") == ["obstacles", 1, "bounds"]
    assert parse_key("mission.waypoints[2]") == ["mission", "waypoints", 2]
    assert parse_key("obstacles[0].polygon[1]") == ["obstacles", 0, "polygon", 1]
    assert parse_assignment(" vehicle.mass = 1.5 ") == (["vehicle", "mass"], 1.5)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("vehicle.mass", "--set 'vehicle.mass': expected KEY=VALUE"),
        ("=1", "--set '=1': expected KEY=VALUE"),
        ("vehicle..mass=1", "--set 'vehicle..mass': not a field name"),
        ("vehicle.mass x=1", "--set 'vehicle.mass x': not a field name"),
        ("obstacles[-1].bounds=[1,1,2,2]", "not a field name"),
        ("control.position_kp=[0.3,", "--set control.position_kp: '[0.3,' is not a TOML value"),
        ('name="unterminated', "is not a TOML value"),
        ("vehicle.mass=1\nname=2", "is more than one TOML value"),
    ],
)
def test_malformed_assignments(text, message):
    with pytest.raises(ScenarioError) as caught:
        apply_overrides(seed_scenario(), [text])
    assert message in str(caught.value)
    assert "\n" not in str(caught.value).replace("\\n", "")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("vehicle.mas=1.0", "--set: vehicle.mas: unknown key; did you mean 'mass'?"),
        ("vehicl.mass=1.0", "--set: vehicl: unknown key; did you mean 'vehicle'?"),
        ("vehicle.mass=-1", "--set: vehicle.mass: must be > 0, got -1"),
        ("vehicle.mass=heavy", "--set: vehicle.mass: must be a number, got a string 'heavy'"),
        ("vehicle.mass=nan", "--set: vehicle.mass: must be a finite number, got nan"),
        ("vehicle.mass=3", "--set: vehicle.rotor_force_max: must be > m g / 2"),
        ("simulation.integrator=rk5", "--set: simulation.integrator: must be one of"),
        ("name=a b", "--set: name: must be 1-64 letters"),
        ("mission.start=[1.2, 1.5]", "--set: mission.start: must be outside every obstacle"),
        ("mission.waypoints[0]=[1, 2, 3]", "--set: mission.waypoints[0]: must have exactly 2"),
        ("obstacles[1].bounds=[2.5, 2, 4.5, 3]", "--set: obstacles[1]: must lie inside the arena"),
        ("vehicle.mass.value=1", "--set vehicle.mass.value: vehicle.mass is a number, not a table"),
        ("obstacles[2].bounds=[1, 1, 2, 2]", "--set obstacles[2]: index out of range (2 entries)"),
        ("vehicle[0]=1", "--set vehicle[0]: vehicle is a table, not an array"),
        ("vehicle=3", "--set: vehicle: must be a table, got an integer 3"),
    ],
)
def test_overrides_are_validated_like_a_file(text, message):
    with pytest.raises(ScenarioError) as caught:
        apply_overrides(seed_scenario(), [text])
    assert str(caught.value).startswith(message), str(caught.value)


def test_overrides_apply_in_order_and_equal_the_file():
    s = apply_overrides(
        seed_scenario(),
        [
            "vehicle.mass=1.2",
            "vehicle.mass=1.3",  # the last one wins
            "control.position_kp=[0.3,0.3]",
            "control.position_kd=0.9",  # a single number for a diagonal gain
            "simulation.integrator=euler",
            "obstacles[0].bounds=[1.0, 0.5, 1.5, 2.0]",
            "mission.waypoints[4]=[3.5, 2.5]",  # one past the end appends
        ],
    )
    same = parse_scenario(
        """
        [vehicle]
        mass = 1.3
        [control]
        position_kp = [0.3, 0.3]
        position_kd = 0.9
        [simulation]
        integrator = "euler"
        [[obstacles]]
        bounds = [1.0, 0.5, 1.5, 2.0]
        [[obstacles]]
        bounds = [2.5, 2.0, 3.0, 3.0]
        [mission]
        waypoints = [[0.5, 2.5], [2.0, 2.5], [2.0, 1.5], [3.5, 1.5], [3.5, 2.5]]
        """
    )
    assert s == same


def test_a_table_value_is_merged_into_the_loaded_table():
    base = parse_scenario("[vehicle]\ninertia = 0.03\n")
    s = apply_overrides(base, ["vehicle={mass = 1.2}"])
    assert s.vehicle.mass == 1.2 and s.vehicle.inertia == 0.03


def test_no_overrides_is_the_same_object():
    seed = seed_scenario()
    assert apply_overrides(seed, []) is seed


def test_replace_shares_the_override_paths():
    from mav2d import seed_scenario

    seed = seed_scenario()
    moved = seed.replace({"mission.start[0]": 0.6, "vehicle": {"mass": 1.1}})
    assert moved.mission.start == (0.6, 1.5)
    assert moved.vehicle.mass == 1.1 and moved.vehicle.arm_length == seed.vehicle.arm_length
    with pytest.raises(ScenarioError, match=r"^mission\.start: must have exactly 2 numbers"):
        seed.replace({"mission.start[2]": 0.6})  # one past the end appends
    with pytest.raises(ScenarioError, match=r"^mission\.start\[3\]: index out of range"):
        seed.replace({"mission.start[3]": 0.6})
