"""Many flights at once: the batch engine, its validated variations and its result table.

``simulate_batch(scenario, {"vehicle.mass": masses, "mission.start[0]": xs})`` flies one
vehicle per row of the variation arrays. The world and the route are shared; everything
numeric about the vehicle, its environment, its controller, its loop settings and its
initial state can differ per vehicle.

The compiled batch loop (``fly_batch``) is ``numba.prange`` over vehicles around the very
same compiled ``engine.fly`` that ``simulate`` runs: each vehicle builds its own Vehicle,
Gains and Settings records from one row of parameters and flies, so every vehicle of a
batch is bit-for-bit the flight ``simulate`` gives for the same scenario.

The parameter row (``PARAMETERS``) holds the numbers exactly as the records take them:
angles are converted to radians before the kernel with ``x * (pi / 180)``, which is the
expression of ``math.radians`` (so the bits agree with ``engine.model_records``).
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import math
import re
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from . import engine as _engine
from .control import Gains
from .dynamics import Vehicle, rotor_positions
from .engine import Settings, fly
from .errors import ScenarioError
from .flight import STATE_COLUMNS, Flight
from .scenario import MAX_STEPS, ControlConfig, Scenario, seed_scenario
from .world import footprint_clearance

# -- the per-vehicle parameter row ---------------------------------------------------------
# (column name, scenario field, component of a pair or None, degrees -> radians)
PARAMETERS: tuple[tuple[str, str, int | None, bool], ...] = (
    ("vehicle.mass", "vehicle.mass", None, False),
    ("vehicle.arm_length", "vehicle.arm_length", None, False),
    ("vehicle.inertia", "vehicle.inertia", None, False),
    ("environment.gravity", "environment.gravity", None, False),
    ("vehicle.rotor_force_min", "vehicle.rotor_force_min", None, False),
    ("vehicle.rotor_force_max", "vehicle.rotor_force_max", None, False),
    ("vehicle.max_tilt_deg", "vehicle.max_tilt_deg", None, True),
    ("control.attitude_kp", "control.attitude_kp", None, False),
    ("control.attitude_kd", "control.attitude_kd", None, False),
    ("control.position_kp[0]", "control.position_kp", 0, False),
    ("control.position_kp[1]", "control.position_kp", 1, False),
    ("control.position_kd[0]", "control.position_kd", 0, False),
    ("control.position_kd[1]", "control.position_kd", 1, False),
    ("control.guidance_gain[0]", "control.guidance_gain", 0, False),
    ("control.guidance_gain[1]", "control.guidance_gain", 1, False),
    ("simulation.time_step", "simulation.time_step", None, False),
    ("simulation.max_time", "simulation.max_time", None, False),
    ("simulation.waypoint_radius", "simulation.waypoint_radius", None, False),
    ("mission.start[0]", "mission.start", 0, False),
    ("mission.start[1]", "mission.start", 1, False),
    ("mission.initial_velocity[0]", "mission.initial_velocity", 0, False),
    ("mission.initial_velocity[1]", "mission.initial_velocity", 1, False),
    ("mission.initial_pitch_deg", "mission.initial_pitch_deg", None, True),
    ("mission.initial_rate_deg_s", "mission.initial_rate_deg_s", None, True),
)
COLUMN = {name: i for i, (name, *_rest) in enumerate(PARAMETERS)}
_STATE0 = COLUMN["mission.start[0]"]  # the initial state is the last six columns
# Diagonal gains: one number means both axes, as in a scenario file.
DIAGONAL_PAIRS = ("control.position_kp", "control.position_kd", "control.guidance_gain")
# Fields every vehicle of a batch shares, and why they cannot vary.
SHARED = {
    "mission.goal": "the route is shared by every vehicle of a batch",
    "mission.waypoints": "the route is shared by every vehicle of a batch",
    "arena.bounds": "the world is shared by every vehicle of a batch",
    "obstacles": "the world is shared by every vehicle of a batch",
    "simulation.integrator": "not a number; run one batch per integrator",
    "simulation.on_collision": "not a number; run one batch per setting",
    "name": "not a number",
    "description": "not a number",
}
DEG = math.pi / 180.0  # math.radians(x) is x * (pi / 180), bit for bit
TELEMETRY_BUDGET = 2 * 2**30  # bytes, default limit for keep="telemetry"
_ROW_BYTES = 6 * 8 + 5 * 8 + 4  # one telemetry row: state, commands, tracked waypoint


def base_row(scenario: Scenario) -> np.ndarray:
    """The scenario's numbers in PARAMETERS order, converted as model_records does."""
    vehicle, gains, settings = _engine.model_records(scenario)
    initial = scenario.initial_state
    return np.array(
        [
            vehicle.mass,
            vehicle.arm_length,
            vehicle.inertia,
            vehicle.gravity,
            vehicle.rotor_force_min,
            vehicle.rotor_force_max,
            vehicle.max_tilt,
            gains.attitude_kp,
            gains.attitude_kd,
            gains.position_kp_x,
            gains.position_kp_y,
            gains.position_kd_x,
            gains.position_kd_y,
            gains.guidance_gain_x,
            gains.guidance_gain_y,
            settings.time_step,
            settings.max_time,
            settings.waypoint_radius,
            *initial,
        ],
        dtype=np.float64,
    )


# -- the compiled batch loop -----------------------------------------------------------------
@njit(cache=True)
def vehicle_records(row: np.ndarray, integrator: int, continue_on_collision: bool):
    """Vehicle, Gains, Settings and initial state from one parameter row."""
    vehicle = Vehicle(row[0], row[1], row[2], row[3], row[4], row[5], row[6])
    gains = Gains(row[7], row[8], row[9], row[10], row[11], row[12], row[13], row[14])
    settings = Settings(row[15], row[16], row[17], integrator, continue_on_collision)
    return vehicle, gains, settings, row[_STATE0 : _STATE0 + 6]


@njit(cache=True)
def _row(base: np.ndarray, columns: np.ndarray, values: np.ndarray, i: int) -> np.ndarray:
    row = base.copy()
    for j in range(columns.shape[0]):
        row[columns[j]] = values[i, j]
    return row


@njit(parallel=True, cache=True)
def fly_batch(
    base: np.ndarray,
    columns: np.ndarray,
    values: np.ndarray,
    integrator: int,
    continue_on_collision: bool,
    route: np.ndarray,
    arena: np.ndarray,
    vertices: np.ndarray,
    offsets: np.ndarray,
):
    """Fly ``values.shape[0]`` vehicles: vehicle i has the parameter row ``base`` with
    ``row[columns[j]] = values[i, j]``. No telemetry.

    Returns ``(status, steps, stats, waypoint_steps, final_state)``, one row per vehicle.
    """
    n = values.shape[0]
    status = np.empty(n, dtype=np.int8)
    steps = np.empty(n, dtype=np.int64)
    stats = np.empty((n, _engine.N_STATS))
    waypoint_steps = np.empty((n, route.shape[0]), dtype=np.int64)
    final_state = np.empty((n, 6))
    for i in prange(n):
        row = _row(base, columns, values, i)
        vehicle, gains, settings, initial = vehicle_records(row, integrator, continue_on_collision)
        result = fly(initial, vehicle, gains, settings, route, arena, vertices, offsets, False)
        status[i] = result[0]
        steps[i] = result[1]
        stats[i] = result[2]
        waypoint_steps[i] = result[3]
        final_state[i] = result[4]
    return status, steps, stats, waypoint_steps, final_state


@njit(parallel=True, cache=True)
def record_batch(
    base: np.ndarray,
    columns: np.ndarray,
    values: np.ndarray,
    integrator: int,
    continue_on_collision: bool,
    route: np.ndarray,
    arena: np.ndarray,
    vertices: np.ndarray,
    offsets: np.ndarray,
    row_offsets: np.ndarray,
    states: np.ndarray,
    commands: np.ndarray,
    tracked: np.ndarray,
) -> None:
    """Fly again with telemetry into preallocated rows: vehicle i fills rows
    ``row_offsets[i]:row_offsets[i + 1]`` (its step count + 1, known from fly_batch)."""
    for i in prange(values.shape[0]):
        row = _row(base, columns, values, i)
        vehicle, gains, settings, initial = vehicle_records(row, integrator, continue_on_collision)
        result = fly(initial, vehicle, gains, settings, route, arena, vertices, offsets, True)
        lo = row_offsets[i]
        hi = min(row_offsets[i + 1], lo + result[5].shape[0])
        states[lo:hi] = result[5][: hi - lo]
        commands[lo:hi] = result[6][: hi - lo]
        tracked[lo:hi] = result[7][: hi - lo]


# -- variations: validated like scenario fields, vectorised -----------------------------------
@dataclass(frozen=True)
class Variations:
    """Per-vehicle values, normalised: ``table`` holds them as the user gave them (one
    column per name, scenario units), ``columns``/``values`` as the kernel takes them."""

    table: dict[str, np.ndarray]
    columns: np.ndarray  # (K,) indices into PARAMETERS
    values: np.ndarray  # (N, K) float64, kernel units (radians)

    def __len__(self) -> int:
        return self.values.shape[0]


_KEY = re.compile(
    r"^(?P<field>[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)(?:\[(?P<index>-?\d+)\])?$"
)
_PAIR_FIELDS = {f for _, f, component, _ in PARAMETERS if component is not None}
_SCALAR_FIELDS = {f for _, f, component, _ in PARAMETERS if component is None}
VARIABLE_NAMES = tuple(name for name, *_ in PARAMETERS) + tuple(sorted(_PAIR_FIELDS))


def _config_field(dotted: str):
    """The pydantic FieldInfo of a scenario field ``table.name``."""
    table, name = dotted.split(".")
    return Scenario.model_fields[table].annotation.model_fields[name]


def _bounds(dotted: str) -> list[tuple[str, float]]:
    """The scenario's per-value rules for a numeric field, as (operator, limit) pairs."""
    rules = []
    for item in _config_field(dotted).metadata:
        for op, attr in ((">", "gt"), (">=", "ge"), ("<", "lt"), ("<=", "le")):
            limit = getattr(item, attr, None)
            if limit is not None:
                rules.append((op, float(limit)))
    if dotted in DIAGONAL_PAIRS:
        # ControlConfig._non_negative: every gain is >= 0
        assert ControlConfig.__pydantic_decorators__.field_validators["_non_negative"]
        rules.append((">=", 0.0))
    return rules


def _which(bad: np.ndarray) -> str:
    """'(vehicle 3)' or '(vehicle 3 and 41 more)' for a boolean mask with a True."""
    where = np.flatnonzero(bad)
    more = f" and {where.size - 1} more" if where.size > 1 else ""
    return f"(vehicle {int(where[0])}{more})"


def _shown(values: np.ndarray, bad: np.ndarray) -> Any:
    """The first offending value (a number, or a pair as a list)."""
    value = values[np.flatnonzero(bad)[0]]
    return value.tolist() if value.ndim else float(value)


_COMPARE = {
    ">": np.greater,
    ">=": np.greater_equal,
    "<": np.less,
    "<=": np.less_equal,
}


def _unknown(key: str, dotted: str) -> ScenarioError:
    for shared, reason in SHARED.items():
        if dotted == shared or dotted.startswith(shared + ".") or dotted.startswith(shared + "["):
            return ScenarioError(f"{key}: cannot vary per vehicle ({reason})")
    close = difflib.get_close_matches(dotted, VARIABLE_NAMES, n=1, cutoff=0.6)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return ScenarioError(f"{key}: unknown field{hint}")


def _as_numbers(key: str, value: Any) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        kind = "true or false" if array.dtype.kind == "b" else str(array.dtype)
        raise ScenarioError(f"{key}: must be numbers, got {kind}")
    return array.astype(np.float64)


def resolve_field(key: Any) -> tuple[str, str | None]:
    """``"mission.start[0]"`` -> ``("mission.start", "0")``, for a field that can vary per
    vehicle; anything else is a one-line ScenarioError (with a did-you-mean)."""
    if not isinstance(key, str):
        raise ScenarioError(f"variations: field names must be strings, got {key!r}")
    match = _KEY.match(key)
    if match is None:
        raise (
            _unknown(key, key)
            if key.startswith("obstacles")
            else ScenarioError(f"{key}: not a dotted field name like 'vehicle.mass'")
        )
    dotted, index = match["field"], match["index"]
    if dotted not in _PAIR_FIELDS and dotted not in _SCALAR_FIELDS:
        raise _unknown(key, dotted)
    if index is not None:
        if dotted not in _PAIR_FIELDS:
            raise ScenarioError(f"{key}: {dotted} is a single number, not a pair")
        if index not in ("0", "1"):
            raise ScenarioError(f"{key}: the component must be [0] (x) or [1] (y)")
    return dotted, index


def is_scalar_field(key: str) -> bool:
    """Whether one number per vehicle is enough for ``key`` (a component or a scalar field,
    or a diagonal gain meaning both axes); ``mission.start`` needs two."""
    dotted, index = resolve_field(key)
    return index is not None or dotted in _SCALAR_FIELDS or dotted in DIAGONAL_PAIRS


def parse_variations(scenario: Scenario, variations: Mapping[str, Any]) -> Variations:
    """Check ``variations`` (dotted field -> per-vehicle values) as a scenario file would
    be checked, vectorised over vehicles, and normalise them.

    A pair field is varied per component (``"mission.start[0]"``) or whole with an (N, 2)
    array (``"mission.start"``); a diagonal gain also takes an (N,) array for both axes.
    Every problem is a one-line ScenarioError naming the field and a vehicle.
    """
    if not isinstance(variations, Mapping) or not variations:
        raise ScenarioError("variations: give at least one field, e.g. {'vehicle.mass': [...]}")
    table: dict[str, np.ndarray] = {}
    kernel: dict[int, np.ndarray] = {}  # PARAMETERS index -> values in kernel units
    owner: dict[int, str] = {}
    length: tuple[str, int] | None = None

    def put(name: str, key: str, values: np.ndarray) -> None:
        index = COLUMN[name]
        if index in kernel:
            raise ScenarioError(f"{key}: {name} is already varied by '{owner[index]}'")
        degrees = PARAMETERS[index][3]
        kernel[index] = values * DEG if degrees else values
        owner[index] = key

    for key, raw in variations.items():
        dotted, index = resolve_field(key)
        values = _as_numbers(key, raw)
        whole_pair = dotted in _PAIR_FIELDS and index is None
        if whole_pair and values.ndim == 2:
            if values.shape[1] != 2:
                raise ScenarioError(f"{key}: an (N, 2) array needs 2 columns, got {values.shape}")
        elif values.ndim != 1:
            if whole_pair:
                both = " or an (N,) array for both axes" if dotted in DIAGONAL_PAIRS else ""
                raise ScenarioError(
                    f"{key}: give an (N, 2) array{both}, or vary {dotted}[0] / {dotted}[1]"
                )
            raise ScenarioError(
                f"{key}: must be a 1-D array, one value per vehicle; got shape {values.shape}"
            )
        elif whole_pair and dotted not in DIAGONAL_PAIRS:
            raise ScenarioError(
                f"{key}: a pair: give an (N, 2) array, or vary {dotted}[0] / {dotted}[1]"
            )
        n = values.shape[0]
        if n == 0:
            raise ScenarioError(f"{key}: no values (an empty array means no vehicles)")
        if length is not None and n != length[1]:
            raise ScenarioError(
                f"{key}: has {n} values but {length[0]} has {length[1]}; "
                "every field needs one value per vehicle"
            )
        length = (key, n)

        rows = values.reshape(n, -1)
        finite = np.isfinite(rows).all(axis=1)
        if not finite.all():
            raise ScenarioError(
                f"{key}: must be a finite number, got {_shown(values, ~finite)} {_which(~finite)}"
            )
        for op, limit in _bounds(dotted):
            ok = _COMPARE[op](rows, limit).all(axis=1)
            if not ok.all():
                raise ScenarioError(
                    f"{key}: must be {op} {limit:g}, got {_shown(values, ~ok)} {_which(~ok)}"
                )

        if whole_pair and values.ndim == 2:
            for c in (0, 1):
                name = f"{dotted}[{c}]"
                table[name] = values[:, c]
                put(name, key, values[:, c])
        elif whole_pair:  # a diagonal gain, one number for both axes
            table[key] = values
            put(f"{dotted}[0]", key, values)
            put(f"{dotted}[1]", key, values)
        else:
            table[key] = values
            put(key, key, values)

    columns = np.array(sorted(kernel), dtype=np.int64)
    matrix = np.empty((length[1], columns.size))
    for j, c in enumerate(columns):
        matrix[:, j] = kernel[c]
    varied = Variations(table=table, columns=columns, values=matrix)
    _check_consistency(scenario, varied)
    return varied


def _check_consistency(scenario: Scenario, varied: Variations) -> None:
    """scenario.consistency_problems, vectorised over vehicles (the first problem found)."""
    from shapely import contains, contains_xy, intersects, intersects_xy, linestrings
    from shapely.geometry import Polygon, box

    n = len(varied)
    varied_fields = {name.split("[")[0] for name in varied.table}

    def touched(*fields: str) -> bool:
        return not varied_fields.isdisjoint(fields)

    def get(name: str) -> np.ndarray:
        """The per-vehicle values of a parameter (user units), shared ones broadcast."""
        if name in varied.table:
            return varied.table[name]
        dotted, component = PARAMETERS[COLUMN[name]][1:3]
        if component is not None and dotted in varied.table:  # a diagonal gain, both axes
            return varied.table[dotted]
        table, key = dotted.split(".")
        value = getattr(getattr(scenario, table), key)
        return np.full(n, float(value if component is None else value[component]))

    def fail(bad: np.ndarray, message: Callable[[int], str]) -> None:
        if bad.any():
            raise ScenarioError(f"{message(int(np.flatnonzero(bad)[0]))} {_which(bad)}")

    if touched("vehicle.rotor_force_min", "vehicle.rotor_force_max"):
        fmin, fmax = get("vehicle.rotor_force_min"), get("vehicle.rotor_force_max")
        fail(
            ~(fmin < fmax),
            lambda j: (
                "vehicle.rotor_force_min: must be < rotor_force_max "
                f"({float(fmax[j])}), got {float(fmin[j])}"
            ),
        )
    if touched("vehicle.mass", "environment.gravity", "vehicle.rotor_force_max"):
        fmax = get("vehicle.rotor_force_max")
        weight = get("vehicle.mass") * get("environment.gravity")
        fail(
            ~(2 * fmax > weight),
            lambda j: (
                f"vehicle.rotor_force_max: two rotors ({2 * fmax[j]:g} N) cannot lift "
                f"the weight m g = {weight[j]:g} N"
            ),
        )
    if touched("simulation.max_time", "simulation.time_step"):
        steps = get("simulation.max_time") / get("simulation.time_step")
        fail(
            steps > MAX_STEPS,
            lambda j: (
                f"simulation.max_time: max_time / time_step = {steps[j]:.3g} steps, "
                f"more than {MAX_STEPS:.0e}"
            ),
        )
    if not touched("mission.start", "mission.initial_pitch_deg", "vehicle.arm_length"):
        return
    # Placement rules (shapely, as the scenario checks them), only for the vehicles whose
    # footprint comes within 1 um of a wall or an obstacle: the others pass them all.
    x, y = get("mission.start[0]"), get("mission.start[1]")
    theta = get("mission.initial_pitch_deg") * DEG
    arm = get("vehicle.arm_length")
    arena_array, vertices, offsets = scenario.world().kernel_arrays()
    clearance = _footprint_clearances(x, y, theta, arm, arena_array, vertices, offsets)
    near = np.flatnonzero(~(clearance > _PLACEMENT_MARGIN))
    if near.size == 0:
        return
    arena = box(*scenario.arena.bounds)
    shapes = [Polygon(o.vertices()) for o in scenario.obstacles]

    def mask(values: np.ndarray) -> np.ndarray:
        full = np.zeros(n, dtype=bool)
        full[near] = values
        return full

    xn, yn = x[near], y[near]
    fail(
        mask(~contains_xy(arena, xn, yn)),
        lambda j: f"mission.start: {[float(x[j]), float(y[j])]} is not inside the arena",
    )
    for i, shape in enumerate(shapes):
        fail(
            mask(intersects_xy(shape, xn, yn)),
            lambda j, i=i: f"mission.start: {[float(x[j]), float(y[j])]} is inside obstacles[{i}]",
        )
    lines = linestrings(_footprints(xn, yn, theta[near], arm[near]))
    fail(
        mask(~contains(arena, lines)),
        lambda j: "mission.start: the vehicle's footprint touches the arena border",
    )
    for i, shape in enumerate(shapes):
        fail(
            mask(intersects(shape, lines)),
            lambda j, i=i: f"mission.start: the vehicle's footprint touches obstacles[{i}]",
        )


_PLACEMENT_MARGIN = 1e-6  # m; computed clearances are exact to ~1e-15 m


@njit(cache=True)
def _footprint_clearances(x, y, theta, arm, arena, vertices, offsets) -> np.ndarray:
    """The exact footprint clearance of every vehicle's initial pose."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = footprint_clearance(x[i], y[i], theta[i], arm[i], arena, vertices, offsets)
    return out


@njit(cache=True)
def _footprints(x: np.ndarray, y: np.ndarray, theta: np.ndarray, arm: np.ndarray) -> np.ndarray:
    """(N, 2, 2) rotor-centre segments r -/+ l (cos, -sin), from the same
    dynamics.rotor_positions that consistency_problems and the engine use."""
    out = np.empty((x.shape[0], 2, 2))
    for i in range(x.shape[0]):
        ax, ay, bx, by = rotor_positions(x[i], y[i], theta[i], arm[i])
        out[i, 0, 0] = ax
        out[i, 0, 1] = ay
        out[i, 1, 0] = bx
        out[i, 1, 1] = by
    return out


# -- running chunks, locally or on a Dask cluster ---------------------------------------------
@dataclass(frozen=True, eq=False)
class Job:
    """What every chunk of a batch shares: the base row, which columns vary, the loop
    options and the world (small and picklable, sent once per chunk)."""

    base: np.ndarray
    columns: np.ndarray
    integrator: int
    continue_on_collision: bool
    route: np.ndarray
    arena: np.ndarray
    vertices: np.ndarray
    offsets: np.ndarray

    @classmethod
    def of(cls, scenario: Scenario, columns: np.ndarray) -> Job:
        _, _, settings = _engine.model_records(scenario)
        arena, vertices, offsets = scenario.world().kernel_arrays()
        return cls(
            base=base_row(scenario),
            columns=np.ascontiguousarray(columns, dtype=np.int64),
            integrator=settings.integrator,
            continue_on_collision=settings.continue_on_collision,
            route=np.ascontiguousarray(scenario.route),
            arena=arena,
            vertices=np.ascontiguousarray(vertices, dtype=np.float64),
            offsets=offsets,
        )

    def _args(self, values: np.ndarray) -> tuple:
        return (
            self.base,
            self.columns,
            np.ascontiguousarray(values, dtype=np.float64),
            self.integrator,
            self.continue_on_collision,
            self.route,
            self.arena,
            self.vertices,
            self.offsets,
        )


# One parallel kernel launch at a time per process: a Dask worker runs tasks on several
# threads, and numba's thread pool (whatever its threading layer) is shared.
_KERNEL_LOCK = threading.Lock()
_SCHEDULE_CHUNK = 4  # vehicles handed to a thread at a time (flights differ in length)


@contextlib.contextmanager
def _kernel_threads(threads: int | None) -> Iterator[None]:
    with _KERNEL_LOCK:
        old_threads = numba.get_num_threads()
        old_chunk = numba.get_parallel_chunksize()
        try:
            numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
            numba.set_parallel_chunksize(_SCHEDULE_CHUNK)
            yield
        finally:
            numba.set_parallel_chunksize(old_chunk)
            numba.set_num_threads(old_threads)


def run_chunk(job: Job, values: np.ndarray, threads: int | None = None) -> tuple:
    """Fly one chunk of vehicles (rows of ``values``), summaries only."""
    with _kernel_threads(threads):
        return fly_batch(*job._args(values))


def record_chunk(
    job: Job, values: np.ndarray, steps: np.ndarray, threads: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fly one chunk again, keeping the telemetry: (row_offsets, states, commands, waypoint)."""
    row_offsets = np.zeros(steps.shape[0] + 1, dtype=np.int64)
    np.cumsum(steps + 1, out=row_offsets[1:])
    rows = int(row_offsets[-1])
    states = np.empty((rows, 6))
    commands = np.empty((rows, 5))
    tracked = np.empty(rows, dtype=np.int32)
    with _kernel_threads(threads):
        record_batch(*job._args(values), row_offsets, states, commands, tracked)
    return row_offsets, states, commands, tracked


def _chunks(n: int, size: int) -> list[tuple[int, int]]:
    return [(lo, min(lo + size, n)) for lo in range(0, n, size)]


def default_chunk_size(n: int) -> int:
    """About 64 chunks (a smooth progress bar), 256 to 16384 vehicles each."""
    return int(min(16384, max(256, math.ceil(n / 64))))


def _map(
    fn: Callable,
    jobs: list[tuple],
    client: Any,
    progress: Callable[[int], None] | None,
    sizes: list[int],
) -> list:
    """fn(*args) for every args in ``jobs``, in order; locally or on a Dask client."""
    if client is None:
        results = []
        for args, size in zip(jobs, sizes, strict=True):
            results.append(fn(*args))
            if progress:
                progress(size)
        return results
    from distributed import as_completed

    futures = [client.submit(fn, *args, pure=False) for args in jobs]
    size_of = {f.key: size for f, size in zip(futures, sizes, strict=True)}
    try:
        for future in as_completed(futures):
            if future.status == "error":
                future.result()  # raises the task's exception here
            if progress:
                progress(size_of[future.key])
        return client.gather(futures)
    finally:
        for future in futures:
            future.release()


# -- the API ---------------------------------------------------------------------------------
def simulate_batch(
    scenario: Scenario | None,
    variations: Mapping[str, Any],
    keep: str = "summary",
    client: Any = None,
    threads: int | None = None,
    *,
    chunk_size: int | None = None,
    memory_budget: int = TELEMETRY_BUDGET,
    progress: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Fly one vehicle per row of ``variations`` (dotted field -> per-vehicle values).

    ``keep="summary"`` keeps every summary figure of each flight; ``keep="telemetry"``
    also keeps every time series (refused with a ScenarioError when it needs more than
    ``memory_budget`` bytes). With a Dask ``client`` the batch runs in chunks on its
    cluster (each task on ``threads`` threads of its worker, default all its cores);
    otherwise locally, chunk after chunk, on ``threads`` threads (default all cores). The
    results do not depend on where or in how many chunks it ran. ``progress(done, total)``
    is called after each chunk.
    """
    if scenario is None:
        scenario = seed_scenario()
    if keep not in ("summary", "telemetry"):
        raise ScenarioError(f"keep: must be 'summary' or 'telemetry', got {keep!r}")
    limit = numba.config.NUMBA_NUM_THREADS
    if threads is not None and not (isinstance(threads, int) and 1 <= threads <= limit):
        raise ScenarioError(f"threads: must be an integer from 1 to {limit}, got {threads!r}")
    varied = parse_variations(scenario, variations)
    n = len(varied)
    size = int(chunk_size) if chunk_size else default_chunk_size(n)
    if size < 1:
        raise ScenarioError(f"chunk_size: must be >= 1, got {chunk_size!r}")
    job = Job.of(scenario, varied.columns)
    spans = _chunks(n, size)
    sizes = [hi - lo for lo, hi in spans]
    done = 0

    def advance(count: int) -> None:
        nonlocal done
        done += count
        if progress:
            progress(done, n)

    if client is None:
        run_chunk(job, varied.values[:1], threads)  # compile, or load the cache, off the clock
    started = time.perf_counter()
    parts = _map(
        run_chunk,
        [(job, varied.values[lo:hi], threads) for lo, hi in spans],
        client,
        advance if progress else None,
        sizes,
    )
    status, steps, stats, waypoint_steps, final_state = (
        np.concatenate([p[k] for p in parts]) for k in range(5)
    )
    telemetry = None
    if keep == "telemetry":
        rows = int(steps.sum()) + n
        need = rows * _ROW_BYTES
        if need > memory_budget:
            raise ScenarioError(
                f"keep: 'telemetry' for {n} flights needs {need / 2**30:.2f} GiB "
                f"({rows} rows), more than the budget of {memory_budget / 2**30:.2f} GiB; "
                "keep 'summary', fly fewer vehicles or raise memory_budget"
            )
        records = _map(
            record_chunk,
            [(job, varied.values[lo:hi], steps[lo:hi], threads) for lo, hi in spans],
            client,
            None,
            sizes,
        )
        telemetry = Telemetry.join(records)
    elapsed = time.perf_counter() - started
    return BatchResult(
        scenario=scenario,
        parameters=varied.table,
        status_code=status,
        steps=steps,
        stats=stats,
        waypoint_steps=waypoint_steps,
        final_state=final_state,
        time_step=_time_step(scenario, varied),
        telemetry=telemetry,
        elapsed=elapsed,
    )


def _time_step(scenario: Scenario, varied: Variations) -> np.ndarray | float:
    index = COLUMN["simulation.time_step"]
    hits = np.flatnonzero(varied.columns == index)
    if hits.size:
        return varied.values[:, hits[0]].copy()
    return float(scenario.simulation.time_step)


# -- the result ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Telemetry:
    """Every flight's time series, stacked: flight i owns rows ``row_offsets[i]`` to
    ``row_offsets[i + 1]`` (its steps + 1 rows, laid out as Flight's arrays)."""

    row_offsets: np.ndarray  # (N + 1,)
    states: np.ndarray  # (R, 6)
    commands: np.ndarray  # (R, 5), NaN on each flight's last row
    waypoint: np.ndarray  # (R,) 1-based route index tracked

    @classmethod
    def join(cls, parts: list[tuple]) -> Telemetry:
        offsets = [np.zeros(1, dtype=np.int64)]
        base = 0
        for row_offsets, *_ in parts:
            offsets.append(row_offsets[1:] + base)
            base += int(row_offsets[-1])
        return cls(
            row_offsets=np.concatenate(offsets),
            states=np.concatenate([p[1] for p in parts]),
            commands=np.concatenate([p[2] for p in parts]),
            waypoint=np.concatenate([p[3] for p in parts]),
        )

    def rows(self, i: int) -> slice:
        return slice(int(self.row_offsets[i]), int(self.row_offsets[i + 1]))

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.row_offsets, self.states, self.commands, self.waypoint))


def _times(k: np.ndarray, dt: np.ndarray | float) -> np.ndarray:
    """round(int(k) * dt, 10) as Flight.summary computes it (NaN where k < 0), evaluated
    once per distinct (k, dt) with Python's own round."""
    k = np.asarray(k).astype(np.int64)
    if k.size == 0:
        return np.empty(0)
    low = int(k.min())
    span = int(k.max()) - low + 1
    if np.ndim(dt) == 0 and span <= 4 * k.size + 1024:  # a lookup table over the range
        present = np.flatnonzero(np.bincount(k - low, minlength=span)) + low
        table = np.full(span, math.nan)
        table[present - low] = [
            round(int(a) * float(dt), 10) if a >= 0 else math.nan for a in present
        ]
        return table[k - low]
    if np.ndim(dt) == 0:
        unique, inverse = np.unique(k, return_inverse=True)
        pairs = [(int(a), float(dt)) for a in unique]
    else:  # one integer key per distinct (k, dt)
        steps, dts = np.unique(dt, return_inverse=True)
        unique, inverse = np.unique(dts.astype(np.int64) * span + (k - low), return_inverse=True)
        pairs = [(int(u % span) + low, float(steps[u // span])) for u in unique]
    values = np.array([round(a * b, 10) if a >= 0 else math.nan for a, b in pairs])
    return values[inverse.reshape(-1)]


def summary_columns(
    status_code: np.ndarray,
    steps: np.ndarray,
    stats: np.ndarray,
    waypoint_steps: np.ndarray,
    final_state: np.ndarray,
    time_step: np.ndarray | float,
) -> dict[str, np.ndarray]:
    """Every field of Flight.summary() for each flight, flattened to columns (NaN where
    the summary has None)."""
    e = _engine
    to_deg = 180.0 / math.pi  # math.degrees(x) is x * (180 / pi), bit for bit
    names = np.array(e.STATUS_NAMES)
    duration = _times(steps, time_step)
    cols: dict[str, np.ndarray] = {
        "status": names[status_code],
        "steps": steps,
        "duration": duration,
        "arrival_time": np.where(status_code == e.REACHED, duration, np.nan),
    }
    for j in range(waypoint_steps.shape[1]):
        cols[f"waypoint_time_{j + 1}"] = _times(waypoint_steps[:, j], time_step)
    cols["max_pitch_deg"] = stats[:, e.MAX_PITCH] * to_deg
    cols["max_pitch_command_deg"] = stats[:, e.MAX_PITCH_COMMAND] * to_deg
    cols["max_angular_velocity_deg_s"] = stats[:, e.MAX_RATE] * to_deg
    cols["rotor_force_min_1"] = stats[:, e.ROTOR1_MIN]
    cols["rotor_force_min_2"] = stats[:, e.ROTOR2_MIN]
    cols["rotor_force_max_1"] = stats[:, e.ROTOR1_MAX]
    cols["rotor_force_max_2"] = stats[:, e.ROTOR2_MAX]
    for name, index in (
        ("force_x", e.SATURATED_FORCE_X),
        ("force_y", e.SATURATED_FORCE_Y),
        ("torque", e.SATURATED_TORQUE),
        ("rotor", e.SATURATED_ROTOR),
    ):
        cols[f"saturation_steps_{name}"] = stats[:, index].astype(np.int64)
    cols["min_clearance"] = stats[:, e.MIN_CLEARANCE]
    cols["collision_time"] = _times(stats[:, e.FIRST_COLLISION_STEP], time_step)
    cols["path_length"] = stats[:, e.PATH_LENGTH]
    for i, name in enumerate(STATE_COLUMNS):
        value = final_state[:, i]
        cols[f"final_{name}"] = np.where(np.isfinite(value), value, np.nan)
    return cols


@dataclass(frozen=True, eq=False)
class BatchResult:
    """One row per vehicle: the varied parameters, then every summary field.

    ``result["arrival_time"]`` is a column (numpy array) by name; ``result.names`` lists
    them; ``to_pandas()``, ``write_csv``, ``write_parquet`` give the table. The raw kernel
    outputs (``status_code``, ``steps``, ``stats``, ``waypoint_steps``, ``final_state``)
    are kept as they came out of the engine.
    """

    scenario: Scenario
    parameters: dict[str, np.ndarray]
    status_code: np.ndarray  # (N,) engine status codes, names in engine.STATUS_NAMES
    steps: np.ndarray  # (N,)
    stats: np.ndarray  # (N, engine.N_STATS)
    waypoint_steps: np.ndarray  # (N, W), -1 where not reached
    final_state: np.ndarray  # (N, 6)
    time_step: np.ndarray | float
    telemetry: Telemetry | None = None
    elapsed: float = math.nan  # s, wall time of the flights
    _cache: dict = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return int(self.steps.shape[0])

    def columns(self) -> dict[str, np.ndarray]:
        if "columns" not in self._cache:
            cols = dict(self.parameters)
            cols.update(
                summary_columns(
                    self.status_code,
                    self.steps,
                    self.stats,
                    self.waypoint_steps,
                    self.final_state,
                    self.time_step,
                )
            )
            self._cache["columns"] = cols
        return self._cache["columns"]

    @property
    def names(self) -> list[str]:
        return list(self.columns())

    def __getitem__(self, name: str) -> np.ndarray:
        cols = self.columns()
        if name not in cols:
            close = difflib.get_close_matches(name, list(cols), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise KeyError(f"{name!r}: no such column{hint}")
        return cols[name]

    def __contains__(self, name: object) -> bool:
        return name in self.columns()

    @property
    def vehicle_steps(self) -> int:
        return int(self.steps.sum())

    def counts(self) -> dict[str, int]:
        """How many flights ended in each outcome."""
        counts = np.bincount(self.status_code, minlength=len(_engine.STATUS_NAMES))
        return {
            name: int(c)
            for name, c in zip(_engine.STATUS_NAMES, counts, strict=True)
            if name != "running"
        }

    # -- one vehicle ---------------------------------------------------------------------
    def changes(self, i: int) -> dict[str, Any]:
        """The scenario fields of vehicle i that differ from the batch's scenario."""
        changes: dict[str, Any] = {}
        for name, values in self.parameters.items():
            value = float(values[i])
            dotted, _, index = name.partition("[")
            if index:
                pair = changes.get(dotted)
                if pair is None:
                    table, key = dotted.split(".")
                    pair = list(getattr(getattr(self.scenario, table), key))
                pair[int(index[0])] = value
                changes[dotted] = pair
            else:
                changes[dotted] = value
        return changes

    def scenario_for(self, i: int) -> Scenario:
        """The scenario vehicle i flew (validated as any scenario)."""
        return self.scenario.replace(self.changes(i))

    def flight(self, i: int) -> Flight:
        """Vehicle i's Flight: from the kept telemetry, or flown again with ``simulate``."""
        if not 0 <= i < len(self):
            raise IndexError(f"vehicle {i}: the batch has {len(self)}")
        scenario = self.scenario_for(i)
        if self.telemetry is None:
            return _engine.simulate(scenario)
        rows = self.telemetry.rows(i)
        steps = int(self.steps[i])
        return Flight(
            scenario=scenario,
            status=_engine.STATUS_NAMES[self.status_code[i]],
            steps=steps,
            t=np.arange(steps + 1) * scenario.simulation.time_step,
            state=self.telemetry.states[rows],
            commands=self.telemetry.commands[rows],
            waypoint=self.telemetry.waypoint[rows],
            route=scenario.route,
            waypoint_steps=self.waypoint_steps[i].copy(),
            stats=self.stats[i].copy(),
            final_state=self.final_state[i].copy(),
        )

    # -- the table -----------------------------------------------------------------------
    def to_pandas(self):
        """The table as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError('to_pandas() needs pandas: pip install "mav2d[pandas]"') from None
        return pd.DataFrame(self.columns())

    def write_csv(self, path: str | Path) -> Path:
        """CSV with a header; floats written so they read back exactly; NaN as empty."""
        path = Path(path)
        cols = self.columns()
        text = [_csv_strings(a) for a in cols.values()]
        with open(path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(list(cols))
            writer.writerows(zip(*text, strict=True))
        return path

    def write_parquet(self, path: str | Path) -> Path:
        """Parquet (needs pyarrow: ``pip install "mav2d[parquet]"``)."""
        if not parquet_available():
            raise ImportError('write_parquet needs pyarrow: pip install "mav2d[parquet]"')
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        pq.write_table(pa.table(self.columns()), path)
        return path

    def write_table(self, folder: str | Path, stem: str = "results") -> Path:
        """``results.parquet`` when pyarrow is installed, else ``results.csv``."""
        folder = Path(folder)
        if parquet_available():
            return self.write_parquet(folder / f"{stem}.parquet")
        return self.write_csv(folder / f"{stem}.csv")


def parquet_available() -> bool:
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def _csv_strings(values: np.ndarray) -> list[str]:
    if values.dtype.kind == "U":
        return values.tolist()
    if values.dtype.kind in "iub":
        return [str(v) for v in values.tolist()]
    return ["" if v != v else repr(v) for v in values.tolist()]


def read_table(path: str | Path) -> dict[str, np.ndarray]:
    """Read a results table (.csv or .parquet) back into columns."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        return {
            name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names
        }
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        cells = list(zip(*reader, strict=True)) or [()] * len(header)
    return {name: _parse_cells(column) for name, column in zip(header, cells, strict=True)}


def _parse_cells(cells: tuple[str, ...]) -> np.ndarray:
    with contextlib.suppress(ValueError):
        return np.array([int(c) for c in cells], dtype=np.int64)
    with contextlib.suppress(ValueError):
        return np.array([float(c) if c else math.nan for c in cells], dtype=np.float64)
    return np.array(cells)
