"""The scenario: one typed, validated, immutable description of everything a run needs.

Every table is optional and its defaults are the report's seed scenario; a table that is
given overrides only the keys it names, and an array (``obstacles``, ``waypoints``) that
is given replaces the default whole. Every mistake is a ``ScenarioError`` naming the
field by its dotted path.
"""

from __future__ import annotations

import copy
import difflib
import json
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AllowInfNan,
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)

from .dynamics import rotor_positions
from .errors import ScenarioError
from .planning_config import PlanningConfig

MAX_STEPS = 10**8  # max_time / time_step above this is refused: no file can hang a run

Real = Annotated[float, Strict(), AllowInfNan(False)]
Pair = tuple[Real, Real]


def _pair_from_scalar(value: Any) -> Any:
    """A single number for a diagonal gain means both axes."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (value, value)
    return value


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class VehicleConfig(_Table):
    mass: Real = Field(1.0, gt=0, description="m, kg")
    arm_length: Real = Field(0.2, gt=0, description="l, m")
    inertia: Real = Field(0.02, gt=0, description="J, kg m^2")
    rotor_force_min: Real = Field(3.67875, gt=0, description="f_min per rotor, N (0.375 m g)")
    rotor_force_max: Real = Field(9.81, gt=0, description="f_max per rotor, N (m g)")
    max_tilt_deg: Real = Field(30.0, gt=0, lt=90, description="theta_max of eq 6, deg")


class EnvironmentConfig(_Table):
    gravity: Real = Field(9.81, gt=0, description="g, m/s^2")


class ControlConfig(_Table):
    attitude_kp: Real = Field(6.0, ge=0, description="K1")
    attitude_kd: Real = Field(3.0, ge=0, description="K2")
    position_kp: Pair = Field((0.2, 0.2), description="K3 diagonal")
    position_kd: Pair = Field((0.8, 0.8), description="K4 diagonal")
    guidance_gain: Pair = Field((1.5, 1.5), description="Kg diagonal")

    _diagonal = field_validator("position_kp", "position_kd", "guidance_gain", mode="before")(
        lambda value: _pair_from_scalar(value)
    )

    @field_validator("position_kp", "position_kd", "guidance_gain")
    @classmethod
    def _non_negative(cls, value: tuple[float, float]) -> tuple[float, float]:
        if min(value) < 0:
            raise ValueError(f"must be >= 0, got {list(value)}")
        return value


class SimulationConfig(_Table):
    time_step: Real = Field(0.01, gt=0, description="Ts, s")
    max_time: Real = Field(120.0, gt=0, description="s")
    integrator: Literal["rk4", "euler"] = "rk4"
    waypoint_radius: Real = Field(0.1, gt=0, description="m")
    on_collision: Literal["stop", "continue"] = "stop"


class ArenaConfig(_Table):
    bounds: tuple[Real, Real, Real, Real] = (0.0, 0.0, 4.0, 3.0)

    @field_validator("bounds")
    @classmethod
    def _ordered(cls, b: tuple[float, ...]) -> tuple[float, ...]:
        if not (b[0] < b[2] and b[1] < b[3]):
            raise ValueError(f"need xmin < xmax and ymin < ymax, got {list(b)}")
        return b


class ObstacleConfig(_Table):
    """A rectangle ``bounds = [xmin, ymin, xmax, ymax]`` or a simple ``polygon``."""

    bounds: tuple[Real, Real, Real, Real] | None = None
    polygon: tuple[Pair, ...] | None = None

    @field_validator("bounds")
    @classmethod
    def _ordered(cls, b: tuple[float, ...] | None) -> tuple[float, ...] | None:
        if b is not None and not (b[0] < b[2] and b[1] < b[3]):
            raise ValueError(f"need xmin < xmax and ymin < ymax, got {list(b)}")
        return b

    @field_validator("polygon")
    @classmethod
    def _simple(cls, points: tuple | None) -> tuple | None:
        if points is not None:
            _check_simple_polygon(points)
        return points

    @model_validator(mode="after")
    def _one_shape(self) -> ObstacleConfig:
        if (self.bounds is None) == (self.polygon is None):
            raise ValueError("give exactly one of 'bounds' or 'polygon'")
        return self

    def vertices(self) -> np.ndarray:
        """Counter-clockwise-or-not vertex ring, (k, 2)."""
        if self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
        return np.array(self.polygon, dtype=np.float64)


def _check_simple_polygon(points: tuple[tuple[float, float], ...]) -> None:
    from shapely.geometry import MultiPoint, Polygon
    from shapely.validation import explain_validity

    if len(points) < 3:
        raise ValueError(f"needs at least 3 vertices, got {len(points)}")
    if MultiPoint(points).convex_hull.area <= 0:
        raise ValueError("must have a non-zero area, got vertices that all lie on one line")
    shape = Polygon(points)
    if not shape.is_valid:
        where = re.search(r"\[([^\]]*)\]", explain_validity(shape))
        at = f" (at [{where.group(1).replace(' ', ', ')}])" if where else ""
        raise ValueError(f"must not intersect itself{at}")
    if shape.area <= 0:
        raise ValueError("must have a non-zero area")


class MissionConfig(_Table):
    start: Pair = (0.5, 1.5)
    goal: Pair = (3.5, 2.5)
    waypoints: tuple[Pair, ...] = ((0.5, 2.5), (2.0, 2.5), (2.0, 1.5), (3.5, 1.5))
    initial_velocity: Pair = (0.0, 0.0)
    initial_pitch_deg: Real = 0.0
    initial_rate_deg_s: Real = 0.0


_DEFAULT_OBSTACLES = (
    ObstacleConfig(bounds=(1.0, 1.0, 1.5, 2.0)),
    ObstacleConfig(bounds=(2.5, 2.0, 3.0, 3.0)),
)


class Scenario(_Table):
    """Everything one run needs. Build with ``load_scenario``, ``seed_scenario`` or
    ``Scenario.from_dict``; change with ``scenario.replace({"vehicle.mass": 1.2})``."""

    name: Annotated[str, Strict()] = "seed"
    description: Annotated[str, Strict()] = "The MP-282 report's flight around two obstacles."
    vehicle: VehicleConfig = VehicleConfig()
    environment: EnvironmentConfig = EnvironmentConfig()
    control: ControlConfig = ControlConfig()
    simulation: SimulationConfig = SimulationConfig()
    arena: ArenaConfig = ArenaConfig()
    obstacles: tuple[ObstacleConfig, ...] = _DEFAULT_OBSTACLES
    mission: MissionConfig = MissionConfig()
    planning: PlanningConfig = PlanningConfig()

    @field_validator("name")
    @classmethod
    def _folder_safe(cls, name: str) -> str:
        if not re.fullmatch(r"[A-Za-z0-9_-]{1,64}", name):
            raise ValueError(
                f"must be 1-64 letters, digits, '-' or '_' (it names a folder), got {_show(name)}"
            )
        return name

    # -- derived views -------------------------------------------------------------
    @property
    def route(self) -> np.ndarray:
        """The points flown to in order: the waypoints, then the goal (not repeated)."""
        points = [tuple(p) for p in self.mission.waypoints]
        if not points or points[-1] != tuple(self.mission.goal):
            points.append(tuple(self.mission.goal))
        return np.array(points, dtype=np.float64).reshape(-1, 2)

    @property
    def initial_state(self) -> np.ndarray:
        m = self.mission
        return np.array(
            [
                m.start[0],
                m.start[1],
                m.initial_velocity[0],
                m.initial_velocity[1],
                math.radians(m.initial_pitch_deg),
                math.radians(m.initial_rate_deg_s),
            ]
        )

    def world(self):
        from .world import World

        return World(
            arena=np.array(self.arena.bounds, dtype=np.float64),
            obstacles=tuple(o.vertices() for o in self.obstacles),
        )

    # -- building and changing -------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> Scenario:
        """Validate a nested dict (as read from TOML); every problem is a ScenarioError."""
        prefix = f"{source}: " if source else ""
        if not isinstance(data, dict):
            raise ScenarioError(f"{prefix}a scenario must be a table")
        try:
            scenario = cls.model_validate(data)
        except ValidationError as error:
            messages = [prefix + m for m in _describe(error, cls, data)]
            messages += [prefix + m for m in _problems_beside_typos(error, data)]
            raise ScenarioError(messages[0], messages) from None
        problems = [prefix + m for m in consistency_problems(scenario)]
        if problems:
            raise ScenarioError(problems[0], problems)
        return scenario

    def to_dict(self) -> dict[str, Any]:
        data = self.model_dump(mode="python")
        data["obstacles"] = [
            {"bounds": list(o.bounds)} if o.bounds is not None else {"polygon": o.polygon}
            for o in self.obstacles
        ]
        return _lists(data)

    def replace(self, changes: dict[str, Any]) -> Scenario:
        """A new scenario with dotted fields changed (``{"control.position_kp": [0.3, 0.3]}``,
        ``{"mission.start[0]": 0.6}``), validated like a file; a table value is merged into
        the table it replaces."""
        data = self.to_dict()
        for dotted, value in changes.items():
            set_path(data, parse_key(dotted), value)
        return Scenario.from_dict(data)

    def to_toml(self) -> str:
        return to_toml(self.to_dict())


def _lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_lists(v) for v in value]
    return value


_PART = re.compile(r"([A-Za-z0-9_-]+)((?:\[\d+\])*)")


def parse_key(key: str, label: str = "") -> list[str | int]:
    """``"obstacles[0].bounds"`` -> ``["obstacles", 0, "bounds"]``."""
    parts: list[str | int] = []
    for piece in key.split("."):
        match = _PART.fullmatch(piece)
        if match is None:
            raise ScenarioError(
                f"{label}{key!r}: not a field name like vehicle.mass or obstacles[0].bounds"
            )
        parts.append(match.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", match.group(2)))
    return parts


def _merge(old: Any, new: Any) -> Any:
    if isinstance(old, dict) and isinstance(new, dict):
        merged = dict(old)
        for k, v in new.items():
            merged[k] = _merge(old.get(k), v)
        return merged
    return new


def set_path(data: dict[str, Any], parts: list[str | int], value: Any, label: str = "") -> None:
    """Set the field at ``parts`` in a nested scenario dict (a table value is merged)."""
    node: Any = data
    for i, part in enumerate(parts):
        here = _dotted(tuple(parts[: i + 1]))
        last = i == len(parts) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ScenarioError(
                    f"{label}{here}: {_dotted(tuple(parts[:i]))} is {_kind(node)}, not an array"
                )
            if part > len(node) or (part == len(node) and not last):
                raise ScenarioError(f"{label}{here}: index out of range ({len(node)} entries)")
            if part == len(node):
                node.append(value)  # one past the end appends
                return
        elif not isinstance(node, dict):
            raise ScenarioError(
                f"{label}{here}: {_dotted(tuple(parts[:i]))} is {_kind(node)}, not a table"
            )
        elif not last and part not in node:
            node[part] = {}  # an unknown table: validation names it
        if last:
            node[part] = _merge(node[part] if _has(node, part) else None, value)
            return
        node = node[part]


def _has(node: Any, part: str | int) -> bool:
    return part in node if isinstance(node, dict) else part < len(node)


# -- error messages ----------------------------------------------------------------------
def _model_at(model: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The pydantic model class that owns the field at ``loc`` (for did-you-mean)."""
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(current, type) and issubclass(current, BaseModel)):
            return None
        field = current.model_fields.get(part)
        if field is None:
            return None
        annotation = field.annotation
        args = getattr(annotation, "__args__", None)
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            current = annotation
        elif args and isinstance(args[0], type) and issubclass(args[0], BaseModel):
            current = args[0]
        else:
            current = None
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key_text(key: Any, limit: int = 40) -> str:
    """A key as TOML would write it: bare if it can be, else quoted (so never a newline);
    a very long one is cut short."""
    text = str(key)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text if _BARE_KEY.fullmatch(text.removesuffix("...")) else json.dumps(text)


def _dotted(loc: tuple) -> str:
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + _key_text(part)
    return text or "scenario"


def _user_loc(loc: tuple, data: Any) -> tuple:
    """``loc`` without pydantic's own tags (union members, validator names): keep the parts
    that index into the input, and the last part (an unknown key or a missing item)."""
    kept = []
    node = data
    for i, part in enumerate(loc):
        in_dict = isinstance(node, dict) and part in node
        in_list = isinstance(node, list | tuple) and isinstance(part, int) and part < len(node)
        if in_dict or in_list:
            node = node[part]
        elif i < len(loc) - 1:
            continue
        kept.append(part)
    return tuple(kept)


def _kind(value: Any) -> str:
    """The TOML name of a value's type, with its article."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list | tuple):
        return "an array"
    return "a date or time"


def _show(value: Any, limit: int = 60) -> str:
    """A short one-line TOML-like rendering of a value, for messages."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{_key_text(k)} = {_show(v, limit)}" for k, v in value.items())
        text += "}"
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(_show(v, limit) for v in value) + "]"
    elif isinstance(value, int) and abs(value) > 10**15:
        text = f"{value:.3e}"
    elif not isinstance(value, int | float | str):
        text = str(value)  # dates and times, as TOML writes them
    else:
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _got(value: Any) -> str:
    return f"got {_kind(value)} {_show(value)}"


# What an array-valued field must look like, by its name (every other array is a pair).
_SHAPES = {
    "bounds": (4, "an array of 4 numbers [xmin, ymin, xmax, ymax]"),
    "polygon": (None, "an array of [x, y] vertices"),
    "waypoints": (None, "an array of [x, y] points"),
    "obstacles": (None, "an array of tables ([[obstacles]])"),
}
_PAIR = (2, "an array of 2 numbers [x, y]")


def _shape(loc: tuple) -> tuple[int | None, str]:
    """(length, description) of the array expected at ``loc``."""
    if loc and isinstance(loc[-1], int) and len(loc) > 1 and loc[-2] in _SHAPES:
        return _PAIR if loc[-2] != "obstacles" else (None, "a table")
    if loc and loc[-1] in _SHAPES:
        return _SHAPES[loc[-1]]
    return _PAIR


def _extra_key(model: type[BaseModel], loc: tuple) -> str:
    owner = _model_at(model, loc[:-1])
    if owner is None:
        return "unknown key"
    if len(loc) == 2 and loc[-1] in model.model_fields:
        return (
            f"unknown key; '{loc[-1]}' is a top-level key, so it goes above the first "
            f"[table] header (below [{loc[0]}] it belongs to {loc[0]})"
        )
    known = list(owner.model_fields)
    close = difflib.get_close_matches(str(loc[-1]), known, n=1)
    if close:
        return f"unknown key; did you mean '{close[0]}'?"
    return "unknown key; expected one of " + ", ".join(known)


_COMPARE = {
    "greater_than": ">",
    "greater_than_equal": ">=",
    "less_than": "<",
    "less_than_equal": "<=",
}
_SCALAR = {
    "float_type": "a number",
    "int_type": "an integer",
    "string_type": "a string",
    "bool_type": "true or false",
}


def _message(item: dict[str, Any], model: type[BaseModel], data: Any) -> str:
    loc = _user_loc(tuple(item["loc"]), data)
    kind = item["type"]
    value = item.get("input")
    if kind == "missing" and loc and isinstance(loc[-1], int):
        # a fixed-length array with too few items: report the array, not the hole
        length, _ = _shape(loc[:-1])
        return f"{_dotted(loc[:-1])}: must have exactly {length} numbers, got {len(value)}"
    where = _dotted(loc)
    if kind == "extra_forbidden":
        return f"{where}: {_extra_key(model, loc)}"
    if kind == "finite_number":
        return f"{where}: must be a finite number, got {_show(value)}"
    if kind in _COMPARE:
        limit = next(iter(item["ctx"].values()))
        return f"{where}: must be {_COMPARE[kind]} {limit:g}, got {_show(value)}"
    if kind in _SCALAR:
        if kind == "float_type" and isinstance(value, int) and not isinstance(value, bool):
            return f"{where}: must be a finite number, got an integer too large for one"
        return f"{where}: must be {_SCALAR[kind]}, {_got(value)}"
    if kind in ("too_short", "too_long"):
        length, text = _shape(loc)
        if length is None:
            return f"{where}: must be {text}, got {len(value)} items"
        return f"{where}: must have exactly {length} numbers, got {len(value)}"
    if kind in ("tuple_type", "list_type"):
        return f"{where}: must be {_shape(loc)[1]}, {_got(value)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"{where}: must be a table, {_got(value)}"
    if kind == "literal_error":
        return f"{where}: must be one of {item['ctx']['expected']}, got {_show(value)}"
    return f"{where}: " + item["msg"].removeprefix("Value error, ")


def _problems_beside_typos(error: ValidationError, data: Any) -> list[str]:
    """When every field problem is an unknown key, the cross-field rules can still be
    judged on the rest (an unknown key feeds no rule), so ``check`` reports them too."""
    if any(item["type"] != "extra_forbidden" for item in error.errors()):
        return []
    rest = copy.deepcopy(data)
    for item in error.errors():
        node = rest
        *path, key = _user_loc(tuple(item["loc"]), data)
        for part in path:
            node = node[part]
        node.pop(key, None)
    try:
        return consistency_problems(Scenario.model_validate(rest))
    except ValidationError:
        return []


def _file_order(loc: tuple, data: Any) -> tuple[int, ...]:
    """Where ``loc`` sits in the input (dicts keep the file's key order), for sorting."""
    order = []
    node = data
    for part in loc:
        if isinstance(node, dict) and part in node:
            order.append(list(node).index(part))
            node = node[part]
        elif isinstance(node, list | tuple) and isinstance(part, int) and part < len(node):
            order.append(part)
            node = node[part]
        else:
            break
    return tuple(order)


def _describe(error: ValidationError, model: type[BaseModel], data: Any = None) -> list[str]:
    """One line per problem, each naming the field by its dotted path, in file order."""
    items = sorted(error.errors(), key=lambda item: _file_order(tuple(item["loc"]), data))
    messages = [_message(item, model, data) for item in items]
    return list(dict.fromkeys(messages))  # a short array can report the same hole twice


# -- rules that relate several fields ----------------------------------------------------
def consistency_problems(s: Scenario) -> list[str]:
    """Every cross-field rule that ``s`` breaks, as one-line messages."""
    from shapely.geometry import LineString, Point, Polygon, box

    problems: list[str] = []
    v = s.vehicle
    if not v.rotor_force_min < v.rotor_force_max:
        problems.append(
            f"vehicle.rotor_force_min: must be < rotor_force_max ({v.rotor_force_max}), "
            f"got {v.rotor_force_min}"
        )
    weight = v.mass * s.environment.gravity
    if not 2 * v.rotor_force_max > weight:
        problems.append(
            f"vehicle.rotor_force_max: must be > m g / 2 = {weight / 2:g} N so that two "
            f"rotors can lift the vehicle, got {v.rotor_force_max:g}"
        )
    steps = s.simulation.max_time / s.simulation.time_step
    if steps > MAX_STEPS:
        problems.append(
            f"simulation.max_time: max_time / time_step must be at most {MAX_STEPS:.0e} "
            f"steps, got {steps:.3g} (max_time {s.simulation.max_time:g}, "
            f"time_step {s.simulation.time_step:g})"
        )
    arena = box(*s.arena.bounds)
    shapes = []
    for i, obstacle in enumerate(s.obstacles):
        shape = Polygon(obstacle.vertices())
        shapes.append(shape)
        if not arena.covers(shape):
            problems.append(
                f"obstacles[{i}]: must lie inside the arena {list(s.arena.bounds)}, "
                f"got one spanning {[round(c, 6) for c in shape.bounds]}"
            )

    def place_problem(name: str, point: tuple[float, float]) -> None:
        p = Point(point)
        if not arena.contains(p):
            problems.append(
                f"{name}: must be inside the arena {list(s.arena.bounds)}, got {list(point)}"
            )
            return
        for i, shape in enumerate(shapes):
            if shape.intersects(p):
                problems.append(
                    f"{name}: must be outside every obstacle, got {list(point)} (in obstacles[{i}])"
                )
                return

    m = s.mission
    place_problem("mission.start", m.start)
    place_problem("mission.goal", m.goal)
    for j, point in enumerate(m.waypoints):
        place_problem(f"mission.waypoints[{j}]", point)
    theta = math.radians(m.initial_pitch_deg)
    ax, ay, bx, by = rotor_positions(m.start[0], m.start[1], theta, v.arm_length)
    rotors = [(ax, ay), (bx, by)]
    footprint = LineString(rotors)
    shown = [[round(c, 6) for c in r] for r in rotors]
    if arena.contains(Point(m.start)):
        if not arena.contains(footprint):
            problems.append(
                f"mission.start: the vehicle's footprint (rotors at {shown[0]} and {shown[1]}) "
                f"must be inside the arena, got one touching its border"
            )
        for i, shape in enumerate(shapes):
            if shape.intersects(footprint) and not shape.intersects(Point(m.start)):
                problems.append(
                    f"mission.start: the vehicle's footprint (rotors at {shown[0]} and "
                    f"{shown[1]}) must clear every obstacle, got one touching obstacles[{i}]"
                )
    return problems


# -- files ------------------------------------------------------------------------------
def builtin_names() -> list[str]:
    folder = resources.files("mav2d") / "scenarios"
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


MAX_FILE_BYTES = 16 * 2**20  # a scenario file is text of a few kB; refuse anything huge


def load_scenario(source: str | Path) -> Scenario:
    """Read a scenario from a TOML file, or a built-in one by name (``"seed"``); a file
    of that name takes precedence over a built-in."""
    path = Path(source)
    label = str(source)
    if not path.is_file() and not path.suffix and label in builtin_names():
        text = (resources.files("mav2d") / "scenarios" / f"{label}.toml").read_text("utf-8")
        return parse_scenario(text, label)
    if not path.exists():
        hint = ""
        if not path.suffix:
            close = difflib.get_close_matches(label, builtin_names(), n=1)
            hint = f"; did you mean the built-in '{close[0]}'?" if close else ""
        raise ScenarioError(f"{label}: no such file or built-in scenario{hint}")
    if path.is_dir():
        raise ScenarioError(f"{label}: is a directory, not a scenario file")
    if not path.is_file():
        raise ScenarioError(f"{label}: is not a regular file")
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ScenarioError(
                f"{label}: is {path.stat().st_size} bytes, too large for a scenario file "
                f"(at most {MAX_FILE_BYTES})"
            )
        raw = path.read_bytes()
    except OSError as error:
        raise ScenarioError(f"{label}: cannot read ({error.strerror})") from None
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise ScenarioError(f"{label}: is UTF-16 text; TOML must be UTF-8 (save it as UTF-8)")
    if b"\x00" in raw:
        raise ScenarioError(f"{label}: is a binary file, not TOML")
    try:
        text = raw.decode("utf-8-sig")  # a byte-order mark, as some editors write, is fine
    except UnicodeDecodeError as error:
        raise ScenarioError(f"{label}: not UTF-8 text (byte {error.start})") from None
    return parse_scenario(text, label)


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{source}: TOML syntax error: {error}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: TOML nested too deeply") from None
    return Scenario.from_dict(data, source)


def seed_scenario() -> Scenario:
    """The report's scenario (Table 1, its waypoints and obstacles)."""
    return load_scenario("seed")


def to_toml(data: dict[str, Any]) -> str:
    """Serialise a scenario dict as TOML (floats written so they read back exactly)."""
    lines: list[str] = []
    tables = []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif key == "obstacles":
            if not value:
                lines.append("obstacles = []")  # none, rather than the default ones
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    for key, table in tables:
        lines.append("")
        lines.append(f"[{key}]")
        for k, v in table.items():
            if v is not None:
                lines.append(f"{k} = {_toml_value(v)}")
        if key == "arena":
            for obstacle in data.get("obstacles", []):
                lines.append("")
                lines.append("[[obstacles]]")
                for k, v in obstacle.items():
                    if v is not None:
                        lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines).lstrip("\n") + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _toml_string(text: str) -> str:
    """A TOML basic string: quote, backslash and control characters escaped."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'
