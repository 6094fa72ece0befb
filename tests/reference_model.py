"""Independent reference implementation of SPEC.md (the test oracle).

Plain Python floats and the ``math`` module for the simulation loop, numpy only to
pack the telemetry at the end.  Nothing here is imported from ``mav2d`` and nothing
is shared with it: the point is to have a second, deliberately simple and readable
implementation that the package can be checked against.

Conventions (from SPEC.md and the brief the tests were written against):

* state ``s = [x, y, vx, vy, theta, omega]`` in SI units, theta in radians;
* thrust direction in the ground frame ``[sin(theta), cos(theta)]``;
* rotor 1 at body x = -l, rotor 2 at body x = +l, ``tau = (f1 - f2) l``;
* footprint = the segment between ``r -/+ l [cos(theta), -sin(theta)]``;
* row k of the telemetry is the state at ``t_k = k Ts`` and the command computed
  from it; the last row is the final state with NaN commands.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "clearance",
    "controller",
    "derivatives",
    "euler_step",
    "footprint",
    "normalise_params",
    "point_in_polygon",
    "point_segment_distance",
    "reference_flight",
    "rk4_step",
    "seed_params",
    "segment_arena_clearance",
    "segment_polygon_distance",
    "segment_segment_distance",
    "segments_intersect",
]

DIVERGENCE_LIMIT = 1e6


# --------------------------------------------------------------------------- params
def seed_params() -> dict:
    """The seed scenario of SPEC.md (Table 1 and text), as a params dict."""
    m, g = 1.0, 9.81
    return {
        "mass": m,
        "arm_length": 0.2,
        "inertia": 0.02,
        "gravity": g,
        "rotor_force_min": 0.375 * m * g,
        "rotor_force_max": m * g,
        "max_tilt_deg": 30.0,
        "attitude_kp": 6.0,
        "attitude_kd": 3.0,
        "position_kp": (0.2, 0.2),
        "position_kd": (0.8, 0.8),
        "guidance_gain": (1.5, 1.5),
        "time_step": 0.01,
        "max_time": 60.0,
        "integrator": "rk4",
        "waypoint_radius": 0.1,
        "on_collision": "stop",
        "arena": (0.0, 0.0, 4.0, 3.0),
        "obstacles": [
            [(1.0, 1.0), (1.0, 2.0), (1.5, 2.0), (1.5, 1.0)],
            [(2.5, 2.0), (2.5, 3.0), (3.0, 3.0), (3.0, 2.0)],
        ],
        "start": (0.5, 1.5),
        "route": [(0.5, 2.5), (2.0, 2.5), (2.0, 1.5), (3.5, 1.5), (3.5, 2.5)],
        "initial_velocity": (0.0, 0.0),
        "initial_pitch_deg": 0.0,
        "initial_rate_deg_s": 0.0,
    }


def normalise_params(params: dict) -> dict:
    """Copy ``params`` into plain floats/tuples and derive the constant bounds."""
    p = dict(params)
    out = {
        "m": float(p["mass"]),
        "l": float(p["arm_length"]),
        "J": float(p["inertia"]),
        "g": float(p["gravity"]),
        "fmin": float(p["rotor_force_min"]),
        "fmax": float(p["rotor_force_max"]),
        "theta_max": math.radians(float(p["max_tilt_deg"])),
        "K1": float(p["attitude_kp"]),
        "K2": float(p["attitude_kd"]),
        "K3": tuple(float(v) for v in p["position_kp"]),
        "K4": tuple(float(v) for v in p["position_kd"]),
        "Kg": tuple(float(v) for v in p["guidance_gain"]),
        "Ts": float(p["time_step"]),
        "max_time": float(p["max_time"]),
        "integrator": str(p["integrator"]),
        "radius": float(p["waypoint_radius"]),
        "on_collision": str(p["on_collision"]),
        "arena": tuple(float(v) for v in p["arena"]),
        "obstacles": [[(float(a), float(b)) for a, b in poly] for poly in p["obstacles"]],
        "start": tuple(float(v) for v in p["start"]),
        "route": [(float(a), float(b)) for a, b in p["route"]],
        "v0": tuple(float(v) for v in p["initial_velocity"]),
        "theta0": math.radians(float(p["initial_pitch_deg"])),
        "omega0": math.radians(float(p["initial_rate_deg_s"])),
    }
    if out["integrator"] not in ("rk4", "euler"):
        raise ValueError(f"unknown integrator {out['integrator']!r}")
    if out["on_collision"] not in ("stop", "continue"):
        raise ValueError(f"unknown on_collision {out['on_collision']!r}")
    if not out["route"]:
        raise ValueError("route must hold at least one waypoint")
    # eq 6: the box on the commanded force vector
    out["Fx_max"] = 2.0 * out["fmin"] * math.tan(out["theta_max"])
    out["Fy_min"] = 2.0 * out["fmin"]
    out["Fy_max"] = 2.0 * out["fmax"]
    return out


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


# ------------------------------------------------------------------------ controller
def controller(s, w, q: dict):
    """Eq 4-10 from the state ``s`` and active waypoint ``w``.

    Returns ``(theta_cmd, f1, f2, tau, fc)``: tau is the saturated torque command of
    eq 5, fc = ||F|| of eq 9, and f1, f2 the allocated rotor forces after clipping to
    the physical range [fmin, fmax].
    """
    x, y, vx, vy, theta, omega = s
    m, l, J = q["m"], q["l"], q["J"]
    # eq 10: guidance
    rcx = x + q["Kg"][0] * (w[0] - x)
    rcy = y + q["Kg"][1] * (w[1] - y)
    # eq 7: position controller, element-wise saturation (eq 6)
    Fx = m * q["K3"][0] * (rcx - x) - m * q["K4"][0] * vx
    Fy = m * q["K3"][1] * (rcy - y) - m * q["K4"][1] * vy + m * q["g"]
    Fx = _clip(Fx, -q["Fx_max"], q["Fx_max"])
    Fy = _clip(Fy, q["Fy_min"], q["Fy_max"])
    # eq 8
    theta_cmd = math.atan(Fx / Fy)
    # eq 9 (fc) and eq 4 (torque bound)
    fc = math.hypot(Fx, Fy)
    tau_max = (fc - 2.0 * q["fmin"]) * l
    # eq 5
    tau = _clip(J * q["K1"] * (theta_cmd - theta) - J * q["K2"] * omega, -tau_max, tau_max)
    # eq 9: allocation, then the physical actuator range
    f1 = fc / 2.0 + tau / (2.0 * l)
    f2 = fc / 2.0 - tau / (2.0 * l)
    f1 = _clip(f1, q["fmin"], q["fmax"])
    f2 = _clip(f2, q["fmin"], q["fmax"])
    return theta_cmd, f1, f2, tau, fc


# -------------------------------------------------------------------------- dynamics
def derivatives(s, f1: float, f2: float, q: dict):
    """Eq 1-3: time derivative of the state with the rotor forces held."""
    _, _, vx, vy, theta, omega = s
    thrust = (f1 + f2) / q["m"]
    return (
        vx,
        vy,
        thrust * math.sin(theta),
        thrust * math.cos(theta) - q["g"],
        omega,
        (f1 - f2) * q["l"] / q["J"],
    )


def rk4_step(s, f1: float, f2: float, h: float, q: dict):
    """Classic RK4, whole state advanced at every stage, controls held."""
    k1 = derivatives(s, f1, f2, q)
    s2 = tuple(a + 0.5 * h * b for a, b in zip(s, k1, strict=True))
    k2 = derivatives(s2, f1, f2, q)
    s3 = tuple(a + 0.5 * h * b for a, b in zip(s, k2, strict=True))
    k3 = derivatives(s3, f1, f2, q)
    s4 = tuple(a + h * b for a, b in zip(s, k3, strict=True))
    k4 = derivatives(s4, f1, f2, q)
    return tuple(
        a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
    )


def euler_step(s, f1: float, f2: float, h: float, q: dict):
    """Explicit Euler, controls held."""
    d = derivatives(s, f1, f2, q)
    return tuple(a + h * b for a, b in zip(s, d, strict=True))


# -------------------------------------------------------------------------- geometry
def footprint(x: float, y: float, theta: float, l: float):
    """Rotor centres ``r -/+ l [cos(theta), -sin(theta)]`` (rotor 1 first)."""
    c, s = math.cos(theta), math.sin(theta)
    return (x - l * c, y + l * s), (x + l * c, y - l * s)


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def point_segment_distance(p, a, b) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    L2 = dx * dx + dy * dy
    if L2 == 0.0:
        return math.hypot(p[0] - a[0], p[1] - a[1])
    t = _clip(((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L2, 0.0, 1.0)
    return math.hypot(p[0] - (a[0] + t * dx), p[1] - (a[1] + t * dy))


def _within_box(p, a, b) -> bool:
    return min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= p[1] <= max(a[1], b[1])


def segments_intersect(a, b, c, d) -> bool:
    """Closed segments ab and cd share at least one point (touching counts)."""
    d1 = _cross(c, d, a)
    d2 = _cross(c, d, b)
    d3 = _cross(a, b, c)
    d4 = _cross(a, b, d)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    if d1 == 0.0 and _within_box(a, c, d):
        return True
    if d2 == 0.0 and _within_box(b, c, d):
        return True
    if d3 == 0.0 and _within_box(c, a, b):
        return True
    return d4 == 0.0 and _within_box(d, a, b)


def segment_segment_distance(a, b, c, d) -> float:
    if segments_intersect(a, b, c, d):
        return 0.0
    return min(
        point_segment_distance(a, c, d),
        point_segment_distance(b, c, d),
        point_segment_distance(c, a, b),
        point_segment_distance(d, a, b),
    )


def point_in_polygon(p, poly) -> bool:
    """Even-odd ray casting (points exactly on the boundary may go either way; the
    edge distance is then 0 anyway)."""
    x, y = p
    inside = False
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        if (y1 > y) != (y2 > y):
            xi = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < xi:
                inside = not inside
    return inside


def segment_polygon_distance(a, b, poly) -> float:
    """Distance from segment ab to the closed polygon region (0 if they meet)."""
    if point_in_polygon(a, poly) or point_in_polygon(b, poly):
        return 0.0
    n = len(poly)
    return min(segment_segment_distance(a, b, poly[i], poly[(i + 1) % n]) for i in range(n))


def segment_arena_clearance(a, b, arena) -> float:
    """Distance from segment ab to the border of the rectangular arena, 0 if any part
    of it is on or outside the border.  For a convex arena the nearest point of an
    inside segment to the border is one of its endpoints."""
    xmin, ymin, xmax, ymax = arena
    d = min(min(p[0] - xmin, xmax - p[0], p[1] - ymin, ymax - p[1]) for p in (a, b))
    return max(d, 0.0)


def clearance(x: float, y: float, theta: float, q: dict) -> float:
    """Footprint clearance to the arena border and every obstacle."""
    a, b = footprint(x, y, theta, q["l"])
    c = segment_arena_clearance(a, b, q["arena"])
    for poly in q["obstacles"]:
        c = min(c, segment_polygon_distance(a, b, poly))
    return c


# ---------------------------------------------------------------------------- flight
def _diverged(s) -> bool:
    return any((not math.isfinite(v)) or abs(v) > DIVERGENCE_LIMIT for v in s)


def reference_flight(params: dict) -> dict:
    """Fly one mission as SPEC.md describes and return the full telemetry."""
    q = normalise_params(params)
    Ts, route = q["Ts"], q["route"]
    step = rk4_step if q["integrator"] == "rk4" else euler_step

    s = (q["start"][0], q["start"][1], q["v0"][0], q["v0"][1], q["theta0"], q["omega0"])
    active = 0  # 0-based index of the active waypoint
    waypoint_times: list = [None] * len(route)
    states = [s]
    cmds = []
    wp_rows = [1]
    c0 = clearance(s[0], s[1], s[4], q)
    min_clear = c0 if math.isfinite(c0) else math.inf
    collided = False
    first_collision_time = None
    k = 0
    status = None
    while status is None:
        cmd = controller(s, route[active], q)
        cmds.append(cmd)
        _, f1, f2, _, _ = cmd
        s = step(s, f1, f2, Ts, q)
        k += 1
        t = k * Ts
        states.append(s)
        # 1. divergence
        if _diverged(s):
            status = "diverged"
            wp_rows.append(active + 1)
            break
        # 2. collision
        c = clearance(s[0], s[1], s[4], q)
        min_clear = min(min_clear, c)
        if c <= 0.0:
            if not collided:
                collided = True
                first_collision_time = t
            if q["on_collision"] == "stop":
                status = "collision"
                wp_rows.append(active + 1)
                break
        # 3. waypoint (at most one advance per step)
        w = route[active]
        if math.hypot(s[0] - w[0], s[1] - w[1]) < q["radius"]:
            waypoint_times[active] = t
            active += 1
            if active == len(route):
                status = "reached"
                wp_rows.append(len(route))
                break
        # 4. time bound
        if t >= q["max_time"]:
            status = "timeout"
        wp_rows.append(active + 1)

    nan = (math.nan,) * 5
    cmds.append(nan)
    state = np.array(states, dtype=float)
    cmd_arr = np.array(cmds, dtype=float)
    n = state.shape[0]
    steps = n - 1
    path_length = float(np.sum(np.hypot(np.diff(state[:, 0]), np.diff(state[:, 1]))))
    return {
        "t": np.arange(n, dtype=float) * Ts,
        "state": state,
        "theta_cmd": cmd_arr[:, 0],
        "f1": cmd_arr[:, 1],
        "f2": cmd_arr[:, 2],
        "tau": cmd_arr[:, 3],
        "fc": cmd_arr[:, 4],
        "waypoint": np.array(wp_rows, dtype=int),
        "status": status,
        "steps": steps,
        "waypoint_times": waypoint_times,
        "min_clearance": float(min_clear),
        # extras (not part of the required interface)
        "collided": collided,
        "first_collision_time": first_collision_time,
        "path_length": path_length,
    }
