"""The result of a run: time series as numpy arrays, the outcome and a summary.

Plots, files, analysis and the CLI all start from a Flight; none of them re-runs physics.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import engine as _engine
from .scenario import Scenario

TELEMETRY_HEADER = (
    "t",
    "x",
    "y",
    "vx",
    "vy",
    "theta",
    "omega",
    "theta_cmd",
    "f1",
    "f2",
    "tau",
    "fc",
    "waypoint",
)
STATE_COLUMNS = ("x", "y", "vx", "vy", "theta", "omega")


@dataclass(frozen=True, eq=False)
class Flight:
    """One flight. Row k of every series is time t[k] = k Ts; the command columns at
    row k were computed from state[k] and held over the next step (NaN on the last row)."""

    scenario: Scenario
    status: str  # "reached" | "timeout" | "collision" | "diverged"
    steps: int
    t: np.ndarray  # (n,)
    state: np.ndarray  # (n, 6): x, y, vx, vy, theta, omega (SI, rad)
    commands: np.ndarray  # (n, 5): theta_cmd, f1, f2, tau, fc
    waypoint: np.ndarray  # (n,) 1-based index of the route point tracked
    route: np.ndarray  # (w, 2) waypoints then goal
    waypoint_steps: np.ndarray  # (w,) step at which each was reached, -1 if not
    stats: np.ndarray  # engine statistics vector (see engine.N_STATS)
    final_state: np.ndarray  # (6,)

    # -- series by name -----------------------------------------------------------------
    def __getattr__(self, name: str) -> np.ndarray:
        if name in STATE_COLUMNS:
            return self.state[:, STATE_COLUMNS.index(name)]
        if name in _engine.COMMAND_COLUMNS:
            return self.commands[:, _engine.COMMAND_COLUMNS.index(name)]
        raise AttributeError(name)

    @property
    def position(self) -> np.ndarray:
        return self.state[:, :2]

    @property
    def time_step(self) -> float:
        return self.scenario.simulation.time_step

    @property
    def duration(self) -> float:
        return self.steps * self.time_step

    @property
    def arrival_time(self) -> float | None:
        return self.duration if self.status == "reached" else None

    @property
    def waypoint_times(self) -> list[float | None]:
        return [None if k < 0 else int(k) * self.time_step for k in self.waypoint_steps]

    @property
    def collision_time(self) -> float | None:
        k = self.stats[_engine.FIRST_COLLISION_STEP]
        return None if k < 0 else int(k) * self.time_step

    def clearance(self) -> np.ndarray:
        """Footprint clearance (m) at every row, computed from the recorded states."""
        from .world import clearance_series

        arena, vertices, offsets = self.scenario.world().kernel_arrays()
        return clearance_series(
            np.ascontiguousarray(self.state),
            self.scenario.vehicle.arm_length,
            arena,
            vertices,
            offsets,
        )

    # -- summary ------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """The run's figures, as written to summary.json (SI; angles in degrees where the
        key says so)."""
        s = self.stats
        return {
            "scenario": self.scenario.name,
            "status": self.status,
            "arrival_time": _round(self.arrival_time),
            "steps": int(self.steps),
            "duration": _round(self.duration),
            "waypoint_times": [_round(t) for t in self.waypoint_times],
            "route": self.route.tolist(),
            "max_pitch_deg": math.degrees(s[_engine.MAX_PITCH]),
            "max_pitch_command_deg": math.degrees(s[_engine.MAX_PITCH_COMMAND]),
            "max_angular_velocity_deg_s": math.degrees(s[_engine.MAX_RATE]),
            "rotor_force_min": [s[_engine.ROTOR1_MIN], s[_engine.ROTOR2_MIN]],
            "rotor_force_max": [s[_engine.ROTOR1_MAX], s[_engine.ROTOR2_MAX]],
            "saturation_steps": {
                "force_x": int(s[_engine.SATURATED_FORCE_X]),
                "force_y": int(s[_engine.SATURATED_FORCE_Y]),
                "torque": int(s[_engine.SATURATED_TORQUE]),
                "rotor": int(s[_engine.SATURATED_ROTOR]),
            },
            "min_clearance": float(s[_engine.MIN_CLEARANCE]),
            "collision_time": _round(self.collision_time),
            "path_length": float(s[_engine.PATH_LENGTH]),
            "final_state": {
                name: _finite_or_none(v)
                for name, v in zip(STATE_COLUMNS, self.final_state, strict=True)
            },
        }

    # -- files --------------------------------------------------------------------------
    def write_telemetry(self, path: str | Path) -> None:
        """telemetry.csv: header TELEMETRY_HEADER, full float precision, radians."""
        with open(path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(TELEMETRY_HEADER)
            last = len(self.t) - 1
            for k in range(len(self.t)):
                row = [repr(float(self.t[k]))]
                row += [repr(float(v)) for v in self.state[k]]
                if k == last:
                    row += [""] * len(_engine.COMMAND_COLUMNS)
                else:
                    row += [repr(float(v)) for v in self.commands[k]]
                row.append(str(int(self.waypoint[k])))
                writer.writerow(row)


def _round(value: float | None, digits: int = 10) -> float | None:
    """Times are multiples of Ts; drop the float noise of k * Ts."""
    return None if value is None else round(value, digits)


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def read_telemetry(path: str | Path) -> dict[str, np.ndarray]:
    """Read a telemetry.csv back into columns (empty cells are NaN)."""
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        rows = [[float(v) if v != "" else math.nan for v in row] for row in reader]
    data = np.array(rows, dtype=np.float64).reshape(-1, len(header))
    return {name: data[:, i] for i, name in enumerate(header)}
