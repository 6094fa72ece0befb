"""The closed loop, compiled: guidance -> PC -> AC -> CA -> dynamics -> integrator.

``fly`` runs one vehicle from its initial state until an outcome, calling the same
compiled block functions as the readable API (``mav2d.control``, ``mav2d.integrators``).
Per step: the command from the state, one integration step, then, in this order, the
divergence, collision, waypoint and time-limit checks.

The footprint clearance is exact but not recomputed against every obstacle on every
step: the distance from the footprint segment to a fixed set changes by at most the
larger of the two rotor-centre displacements, so each obstacle keeps a lower bound on
its distance that is lowered by that displacement each step, and the exact distance is
recomputed only when the bound falls to the flight's running minimum. A skipped step
can therefore neither lower the minimum nor hide a contact.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .control import Gains, controller
from .dynamics import Vehicle, rotor_positions
from .integrators import integrate
from .world import obstacle_clearance, segment_arena_clearance

RUNNING, REACHED, TIMEOUT, COLLISION, DIVERGED = 0, 1, 2, 3, 4
STATUS_NAMES = ("running", "reached", "timeout", "collision", "diverged")
DIVERGENCE_LIMIT = 1e6  # |state component| beyond this counts as diverged

# Layout of the per-flight statistics vector (one row per vehicle in a batch).
MAX_PITCH = 0  # max |theta| over every state, rad
MAX_PITCH_COMMAND = 1  # max |theta_cmd| over every command, rad
MAX_RATE = 2  # max |omega| over every state, rad/s
ROTOR1_MIN, ROTOR1_MAX, ROTOR2_MIN, ROTOR2_MAX = 3, 4, 5, 6  # applied forces, N
SATURATED_FORCE_X, SATURATED_FORCE_Y, SATURATED_TORQUE, SATURATED_ROTOR = 7, 8, 9, 10  # steps
MIN_CLEARANCE = 11  # m, over every state
PATH_LENGTH = 12  # m
FIRST_COLLISION_STEP = 13  # -1 if none
N_STATS = 14

# Columns of the command part of the telemetry.
COMMAND_COLUMNS = ("theta_cmd", "f1", "f2", "tau", "fc")
_INITIAL_CAPACITY = 4096
_BOUND_SLACK = 1e-9  # relative widening of the per-step displacement, for rounding


class Settings(NamedTuple):
    """How the loop runs."""

    time_step: float  # Ts, s: controller period and integration step
    max_time: float  # s: the run ends (timeout) at the first step with t >= max_time
    waypoint_radius: float  # m: a waypoint is reached strictly inside this circle
    integrator: int  # integrators.RK4 or integrators.EULER
    continue_on_collision: bool


@njit(cache=True)
def _grow(buffer: np.ndarray, rows: int) -> np.ndarray:
    bigger = np.empty((rows, *buffer.shape[1:]), dtype=buffer.dtype)
    bigger[: buffer.shape[0]] = buffer
    return bigger


@njit(cache=True)
def fly(
    initial_state: np.ndarray,
    vehicle: Vehicle,
    gains: Gains,
    settings: Settings,
    route: np.ndarray,
    arena: np.ndarray,
    vertices: np.ndarray,
    offsets: np.ndarray,
    record: bool,
):
    """Fly one vehicle along ``route`` ((n, 2) waypoints, the goal last).

    Returns ``(status, steps, stats, waypoint_steps, final_state, states, commands,
    waypoints)``; the last three are the telemetry (empty unless ``record``).
    """
    capacity = _INITIAL_CAPACITY if record else 1
    states = np.empty((capacity, 6))
    commands = np.empty((capacity, 5))
    tracked = np.empty(capacity, dtype=np.int32)

    stats = np.zeros(N_STATS)
    stats[ROTOR1_MIN] = math.inf
    stats[ROTOR2_MIN] = math.inf
    stats[ROTOR1_MAX] = -math.inf
    stats[ROTOR2_MAX] = -math.inf
    stats[FIRST_COLLISION_STEP] = -1.0
    n_route = route.shape[0]
    waypoint_steps = np.full(n_route, -1, dtype=np.int64)

    dt = settings.time_step
    radius2 = settings.waypoint_radius * settings.waypoint_radius
    arm = vehicle.arm_length
    s = (
        initial_state[0],
        initial_state[1],
        initial_state[2],
        initial_state[3],
        initial_state[4],
        initial_state[5],
    )
    stats[MAX_PITCH] = abs(s[4])
    stats[MAX_RATE] = abs(s[5])

    # Exact clearance of the initial pose; it seeds every obstacle's lower bound.
    ax, ay, bx, by = rotor_positions(s[0], s[1], s[4], arm)
    n_obstacles = offsets.shape[0] - 1
    distance_bound = np.empty(n_obstacles)
    min_clearance = segment_arena_clearance(ax, ay, bx, by, arena)
    for k in range(n_obstacles):
        distance_bound[k] = obstacle_clearance(ax, ay, bx, by, vertices, offsets, k)
        min_clearance = min(min_clearance, distance_bound[k])

    active = 0
    step = 0
    status = RUNNING
    path_length = 0.0
    while True:
        command = controller(s, route[active, 0], route[active, 1], vehicle, gains)
        if record:
            if step >= states.shape[0]:
                states = _grow(states, 2 * states.shape[0])
                commands = _grow(commands, 2 * commands.shape[0])
                tracked = _grow(tracked, 2 * tracked.shape[0])
            for i in range(6):
                states[step, i] = s[i]
            commands[step, 0] = command.theta_cmd
            commands[step, 1] = command.f1
            commands[step, 2] = command.f2
            commands[step, 3] = command.tau
            commands[step, 4] = command.fc
            tracked[step] = active + 1
        stats[MAX_PITCH_COMMAND] = max(stats[MAX_PITCH_COMMAND], abs(command.theta_cmd))
        stats[ROTOR1_MIN] = min(stats[ROTOR1_MIN], command.f1)
        stats[ROTOR1_MAX] = max(stats[ROTOR1_MAX], command.f1)
        stats[ROTOR2_MIN] = min(stats[ROTOR2_MIN], command.f2)
        stats[ROTOR2_MAX] = max(stats[ROTOR2_MAX], command.f2)
        stats[SATURATED_FORCE_X] += command.force_x_saturated
        stats[SATURATED_FORCE_Y] += command.force_y_saturated
        stats[SATURATED_TORQUE] += command.torque_saturated
        stats[SATURATED_ROTOR] += command.rotor_saturated

        new = integrate(s, command.f1, command.f2, vehicle, dt, settings.integrator)
        step += 1
        t = step * dt
        path_length += math.sqrt((new[0] - s[0]) ** 2 + (new[1] - s[1]) ** 2)
        s = new
        stats[MAX_PITCH] = max(stats[MAX_PITCH], abs(s[4]))
        stats[MAX_RATE] = max(stats[MAX_RATE], abs(s[5]))

        # 1. divergence
        finite = True
        for i in range(6):
            if not (abs(s[i]) <= DIVERGENCE_LIMIT):  # also catches NaN
                finite = False
        if not finite:
            status = DIVERGED
            break

        # 2. collision: exact walls, obstacles only where their bound allows contact
        nax, nay, nbx, nby = rotor_positions(s[0], s[1], s[4], arm)
        moved = math.sqrt(max((nax - ax) ** 2 + (nay - ay) ** 2, (nbx - bx) ** 2 + (nby - by) ** 2))
        moved = moved * (1.0 + _BOUND_SLACK) + 1e-15
        ax, ay, bx, by = nax, nay, nbx, nby
        clearance = segment_arena_clearance(ax, ay, bx, by, arena)
        for k in range(n_obstacles):
            distance_bound[k] -= moved
            if distance_bound[k] <= min_clearance or distance_bound[k] <= 0.0:
                distance_bound[k] = obstacle_clearance(ax, ay, bx, by, vertices, offsets, k)
                clearance = min(clearance, distance_bound[k])
        min_clearance = min(min_clearance, clearance)
        if clearance <= 0.0:
            if stats[FIRST_COLLISION_STEP] < 0.0:
                stats[FIRST_COLLISION_STEP] = step
            if not settings.continue_on_collision:
                status = COLLISION
                break

        # 3. waypoint: strictly inside the radius; at most one advance per step
        ex = s[0] - route[active, 0]
        ey = s[1] - route[active, 1]
        if ex * ex + ey * ey < radius2:
            waypoint_steps[active] = step
            active += 1
            if active == n_route:
                status = REACHED
                break

        # 4. time limit
        if t >= settings.max_time:
            status = TIMEOUT
            break

    stats[MIN_CLEARANCE] = min_clearance
    stats[PATH_LENGTH] = path_length
    final_state = np.empty(6)
    for i in range(6):
        final_state[i] = s[i]
    if record:
        if step >= states.shape[0]:
            states = _grow(states, step + 1)
            commands = _grow(commands, step + 1)
            tracked = _grow(tracked, step + 1)
        states[step] = final_state
        commands[step] = np.nan
        tracked[step] = min(active + 1, n_route)
        n_rows = step + 1
    else:
        n_rows = 0
    return (
        status,
        step,
        stats,
        waypoint_steps,
        final_state,
        states[:n_rows].copy(),
        commands[:n_rows].copy(),
        tracked[:n_rows].copy(),
    )


# -- from a scenario to the compiled loop and back -------------------------------------
def model_records(scenario) -> tuple[Vehicle, Gains, Settings]:
    """The typed records the compiled functions take, built from a validated Scenario."""
    from .integrators import INTEGRATORS

    v, c, sim = scenario.vehicle, scenario.control, scenario.simulation
    vehicle = Vehicle(
        mass=float(v.mass),
        arm_length=float(v.arm_length),
        inertia=float(v.inertia),
        gravity=float(scenario.environment.gravity),
        rotor_force_min=float(v.rotor_force_min),
        rotor_force_max=float(v.rotor_force_max),
        max_tilt=math.radians(v.max_tilt_deg),
    )
    gains = Gains(
        attitude_kp=float(c.attitude_kp),
        attitude_kd=float(c.attitude_kd),
        position_kp_x=float(c.position_kp[0]),
        position_kp_y=float(c.position_kp[1]),
        position_kd_x=float(c.position_kd[0]),
        position_kd_y=float(c.position_kd[1]),
        guidance_gain_x=float(c.guidance_gain[0]),
        guidance_gain_y=float(c.guidance_gain[1]),
    )
    settings = Settings(
        time_step=float(sim.time_step),
        max_time=float(sim.max_time),
        waypoint_radius=float(sim.waypoint_radius),
        integrator=INTEGRATORS[sim.integrator],
        continue_on_collision=sim.on_collision == "continue",
    )
    return vehicle, gains, settings


def simulate(scenario=None):
    """Fly a scenario (the seed when None) and return its Flight."""
    from .flight import Flight
    from .scenario import seed_scenario

    if scenario is None:
        scenario = seed_scenario()
    vehicle, gains, settings = model_records(scenario)
    route = scenario.route
    arena, vertices, offsets = scenario.world().kernel_arrays()
    status, steps, stats, waypoint_steps, final, states, commands, tracked = fly(
        scenario.initial_state, vehicle, gains, settings, route, arena, vertices, offsets, True
    )
    return Flight(
        scenario=scenario,
        status=STATUS_NAMES[status],
        steps=int(steps),
        t=np.arange(steps + 1) * settings.time_step,
        state=states,
        commands=commands,
        waypoint=tracked,
        route=route,
        waypoint_steps=waypoint_steps,
        stats=stats,
        final_state=final,
    )
