"""Command-line overrides: ``--set KEY=VALUE`` on a resolved scenario.

``KEY`` is a dotted field (``vehicle.mass``, ``control.position_kp``), with ``[i]`` to
reach into an array (``obstacles[0].bounds``, ``mission.waypoints[1]``). ``VALUE`` is
read as a TOML value (``1.2``, ``[0.3, 0.3]``, ``"rk4"``, ``true``); anything that is
not one and does not start like an array, table or quoted string is a plain string, so
``--set simulation.integrator=euler`` works unquoted. A table value is merged into the
table it replaces. The result is validated exactly like a file; every mistake is a
ScenarioError labelled ``--set``.
"""

from __future__ import annotations

import tomllib
from typing import Any

from .errors import ScenarioError
from .scenario import Scenario, parse_key, set_path


def parse_value(text: str, key: str = "") -> Any:
    """A TOML value, or the text itself when it is a bare word."""
    try:
        data = tomllib.loads(f"value = {text}")
    except tomllib.TOMLDecodeError as error:
        if text[:1] in ("[", "{", '"', "'"):
            raise ScenarioError(f"--set {key}: {text!r} is not a TOML value ({error})") from None
        return text
    except RecursionError:
        raise ScenarioError(f"--set {key}: value nested too deeply") from None
    if set(data) != {"value"}:
        raise ScenarioError(f"--set {key}: {text!r} is more than one TOML value")
    return data["value"]


def parse_assignment(text: str) -> tuple[list[str | int], Any]:
    """``"vehicle.mass=1.2"`` -> ``(["vehicle", "mass"], 1.2)``."""
    key, equals, value = text.partition("=")
    key = key.strip()
    if not equals or not key:
        raise ScenarioError(f"--set {text!r}: expected KEY=VALUE, e.g. vehicle.mass=1.2")
    return parse_key(key, "--set "), parse_value(value.strip(), key)


def apply_overrides(scenario: Scenario, assignments: list[str]) -> Scenario:
    """The scenario with every ``KEY=VALUE`` applied in order, validated like a file."""
    if not assignments:
        return scenario
    data = scenario.to_dict()
    for text in assignments:
        parts, value = parse_assignment(text)
        set_path(data, parts, value, "--set ")
    return Scenario.from_dict(data, "--set")
