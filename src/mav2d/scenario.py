"""The scenario: one typed, validated, immutable description of everything a run needs.

Every table is optional and its defaults are the report's seed scenario; a table that is
given overrides only the keys it names, and an array (``obstacles``, ``waypoints``) that
is given replaces the default whole. Every mistake is a ``ScenarioError`` naming the
field by its dotted path.
"""

from __future__ import annotations

import difflib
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
            raise ValueError(f"gains must be >= 0, got {list(value)}")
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

    @model_validator(mode="after")
    def _one_shape(self) -> ObstacleConfig:
        if (self.bounds is None) == (self.polygon is None):
            raise ValueError("give exactly one of 'bounds' or 'polygon'")
        if self.bounds is not None:
            b = self.bounds
            if not (b[0] < b[2] and b[1] < b[3]):
                raise ValueError(f"bounds: need xmin < xmax and ymin < ymax, got {list(b)}")
        else:
            _check_simple_polygon(self.polygon)
        return self

    def vertices(self) -> np.ndarray:
        """Counter-clockwise-or-not vertex ring, (k, 2)."""
        if self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
        return np.array(self.polygon, dtype=np.float64)


def _check_simple_polygon(points: tuple[tuple[float, float], ...]) -> None:
    from shapely.geometry import Polygon

    if len(points) < 3:
        raise ValueError(f"polygon: needs at least 3 vertices, got {len(points)}")
    shape = Polygon(points)
    if not shape.is_valid:
        raise ValueError("polygon: must not intersect itself")
    if shape.area <= 0:
        raise ValueError("polygon: must have a non-zero area")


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
                f"must be 1-64 letters, digits, '-' or '_' (it names a folder), got {name!r}"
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
            messages = [prefix + m for m in _describe(error, cls)]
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
        """A new scenario with dotted fields changed (``{"control.position_kp": [0.3, 0.3]}``),
        validated like a file."""
        data = self.to_dict()
        for dotted, value in changes.items():
            set_dotted(data, dotted, value)
        return Scenario.from_dict(data)

    def to_toml(self) -> str:
        return to_toml(self.to_dict())


def _lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_lists(v) for v in value]
    return value


def set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``data["a"]["b"] = value`` for ``dotted == "a.b"``, creating tables as needed."""
    keys = dotted.split(".")
    node = data
    for key in keys[:-1]:
        child = node.setdefault(key, {})
        if not isinstance(child, dict):
            raise ScenarioError(f"{dotted}: '{key}' is not a table")
        node = child
    node[keys[-1]] = value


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


def _dotted(loc: tuple) -> str:
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        elif part in ("function-after", "function-before", "tagged-union"):
            continue
        else:
            text += ("." if text else "") + str(part)
    return text or "scenario"


def _describe(error: ValidationError, model: type[BaseModel]) -> list[str]:
    messages = []
    for item in error.errors():
        loc = tuple(p for p in item["loc"] if not (isinstance(p, str) and "[" in p))
        where = _dotted(loc)
        kind = item["type"]
        value = item.get("input")
        if kind == "extra_forbidden":
            owner = _model_at(model, loc[:-1])
            hint = ""
            if owner is not None:
                close = difflib.get_close_matches(str(loc[-1]), list(owner.model_fields), n=1)
                if close:
                    hint = f"; did you mean '{close[0]}'?"
            messages.append(f"{where}: unknown key{hint}")
        elif kind in ("finite_number",):
            messages.append(f"{where}: must be a finite number, got {value!r}")
        elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            op = {
                "greater_than": ">",
                "greater_than_equal": ">=",
                "less_than": "<",
                "less_than_equal": "<=",
            }[kind]
            limit = next(iter(item["ctx"].values()))
            messages.append(f"{where}: must be {op} {limit}, got {value!r}")
        elif kind in ("float_type", "int_type", "string_type", "bool_type"):
            wanted = {
                "float_type": "a number",
                "int_type": "an integer",
                "string_type": "a string",
                "bool_type": "true or false",
            }[kind]
            messages.append(f"{where}: must be {wanted}, got {type(value).__name__} {value!r}")
        elif kind in ("too_short", "too_long") and isinstance(value, list | tuple):
            wanted = item.get("ctx", {}).get("max_length") or item.get("ctx", {}).get("min_length")
            messages.append(f"{where}: must have exactly {wanted} numbers, got {len(value)}")
        elif kind == "literal_error":
            messages.append(f"{where}: must be one of {item['ctx']['expected']}, got {value!r}")
        else:
            text = item["msg"].removeprefix("Value error, ")
            messages.append(f"{where}: {text}")
    return messages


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
            f"vehicle.rotor_force_max: two rotors ({2 * v.rotor_force_max:g} N) cannot lift "
            f"the weight m g = {weight:g} N"
        )
    steps = s.simulation.max_time / s.simulation.time_step
    if steps > MAX_STEPS:
        problems.append(
            f"simulation.max_time: max_time / time_step = {steps:.3g} steps, more than "
            f"{MAX_STEPS:.0e}"
        )
    arena = box(*s.arena.bounds)
    shapes = []
    for i, obstacle in enumerate(s.obstacles):
        shape = Polygon(obstacle.vertices())
        shapes.append(shape)
        if not arena.covers(shape):
            problems.append(f"obstacles[{i}]: must lie inside the arena {list(s.arena.bounds)}")

    def place_problem(name: str, point: tuple[float, float]) -> None:
        p = Point(point)
        if not arena.contains(p):
            problems.append(f"{name}: {list(point)} is not inside the arena")
            return
        for i, shape in enumerate(shapes):
            if shape.intersects(p):
                problems.append(f"{name}: {list(point)} is inside obstacles[{i}]")
                return

    m = s.mission
    place_problem("mission.start", m.start)
    place_problem("mission.goal", m.goal)
    for j, point in enumerate(m.waypoints):
        place_problem(f"mission.waypoints[{j}]", point)
    theta = math.radians(m.initial_pitch_deg)
    cx, cy = v.arm_length * math.cos(theta), -v.arm_length * math.sin(theta)
    footprint = LineString([(m.start[0] - cx, m.start[1] - cy), (m.start[0] + cx, m.start[1] + cy)])
    if arena.contains(Point(m.start)):
        if not arena.contains(footprint):
            problems.append("mission.start: the vehicle's footprint touches the arena border")
        for i, shape in enumerate(shapes):
            if shape.intersects(footprint) and not shape.intersects(Point(m.start)):
                problems.append(f"mission.start: the vehicle's footprint touches obstacles[{i}]")
    return problems


# -- files ------------------------------------------------------------------------------
def builtin_names() -> list[str]:
    folder = resources.files("mav2d") / "scenarios"
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def load_scenario(source: str | Path) -> Scenario:
    """Read a scenario from a TOML file, or a built-in one by name (``"seed"``)."""
    path = Path(source)
    if not path.exists() and not path.suffix and str(source) in builtin_names():
        text = (resources.files("mav2d") / "scenarios" / f"{source}.toml").read_text("utf-8")
        return parse_scenario(text, str(source))
    label = str(source)
    if not path.exists():
        raise ScenarioError(f"{label}: no such file")
    if path.is_dir():
        raise ScenarioError(f"{label}: is a directory, not a scenario file")
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise ScenarioError(f"{label}: cannot read ({error.strerror})") from None
    if b"\x00" in raw:
        raise ScenarioError(f"{label}: is a binary file, not TOML")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(f"{label}: not UTF-8 text (byte {error.start})") from None
    return parse_scenario(text, label)


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{source}: TOML syntax error: {error}") from None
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
            continue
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
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
