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

import re
import tomllib
from typing import Any

from .errors import ScenarioError
from .scenario import Scenario, _dotted, _kind

_PART = re.compile(r"([A-Za-z0-9_-]+)((?:\[\d+\])*)")


def parse_key(key: str) -> list[str | int]:
    """``"obstacles[0].bounds"`` -> ``["obstacles", 0, "bounds"]``."""
    parts: list[str | int] = []
    for piece in key.split("."):
        match = _PART.fullmatch(piece)
        if match is None:
            raise ScenarioError(
                f"--set {key!r}: not a field name like vehicle.mass or obstacles[0].bounds"
            )
        parts.append(match.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", match.group(2)))
    return parts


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
    return parse_key(key), parse_value(value.strip(), key)


def _merge(old: Any, new: Any) -> Any:
    if isinstance(old, dict) and isinstance(new, dict):
        merged = dict(old)
        for k, v in new.items():
            merged[k] = _merge(old.get(k), v)
        return merged
    return new


def set_path(data: dict[str, Any], parts: list[str | int], value: Any) -> None:
    """Set the field at ``parts`` in a nested scenario dict (a table value is merged)."""
    node: Any = data
    for i, part in enumerate(parts):
        here = _dotted(tuple(parts[: i + 1]))
        last = i == len(parts) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ScenarioError(
                    f"--set {here}: {_dotted(tuple(parts[:i]))} is {_kind(node)}, not an array"
                )
            if part > len(node) or (part == len(node) and not last):
                raise ScenarioError(f"--set {here}: index out of range ({len(node)} entries)")
            if part == len(node):
                node.append(value)  # one past the end appends
                return
        elif not isinstance(node, dict):
            raise ScenarioError(
                f"--set {here}: {_dotted(tuple(parts[:i]))} is {_kind(node)}, not a table"
            )
        elif not last and part not in node:
            node[part] = {}  # an unknown table: validation names it
        if last:
            node[part] = _merge(node[part] if _has(node, part) else None, value)
            return
        node = node[part]


def _has(node: Any, part: str | int) -> bool:
    return part in node if isinstance(node, dict) else part < len(node)


def apply_overrides(scenario: Scenario, assignments: list[str]) -> Scenario:
    """The scenario with every ``KEY=VALUE`` applied in order, validated like a file."""
    if not assignments:
        return scenario
    data = scenario.to_dict()
    for text in assignments:
        parts, value = parse_assignment(text)
        set_path(data, parts, value)
    return Scenario.from_dict(data, "--set")
