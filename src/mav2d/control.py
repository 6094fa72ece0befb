"""The flight controller of the report's Figure 2, block by block (eq 4-10).

Guidance (GD) -> position controller (PC) -> attitude controller (AC) -> control
allocation (CA) -> per-rotor clip. Evaluated once per sampling period Ts from the
measured state; the rotor forces it returns are held over the step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba import njit

from .dynamics import State, Vehicle


class Gains(NamedTuple):
    """Controller gains; the matrix gains of the report are diagonal."""

    attitude_kp: float  # K1
    attitude_kd: float  # K2
    position_kp_x: float  # K3, x
    position_kp_y: float  # K3, y
    position_kd_x: float  # K4, x
    position_kd_y: float  # K4, y
    guidance_gain_x: float  # Kg, x
    guidance_gain_y: float  # Kg, y


class Command(NamedTuple):
    """What the controller computes from one state, and which bounds engaged."""

    theta_cmd: float  # pitch command, eq 8, rad
    f1: float  # rotor 1 force applied, N (after the clip)
    f2: float  # rotor 2 force applied, N
    tau: float  # torque command of eq 5, N m
    fc: float  # total thrust command ||F||, N
    force_x_saturated: bool
    force_y_saturated: bool
    torque_saturated: bool
    rotor_saturated: bool


@njit(cache=True)
def saturate(value: float, lower: float, upper: float) -> tuple[float, bool]:
    """sat_[lower, upper](value) and whether it engaged (strictly outside the box)."""
    if value < lower:
        return lower, True
    if value > upper:
        return upper, True
    return value, False


@njit(cache=True)
def guidance(x: float, y: float, waypoint_x: float, waypoint_y: float, gains: Gains):
    """Position command r_cmd = r + Kg (w_j - r) (eq 10)."""
    return (
        x + gains.guidance_gain_x * (waypoint_x - x),
        y + gains.guidance_gain_y * (waypoint_y - y),
    )


@njit(cache=True)
def force_bounds(vehicle: Vehicle) -> tuple[float, float, float, float]:
    """The box of eq 6: Fx in [-2 fmin tan(theta_max), +...], Fy in [2 fmin, 2 fmax]."""
    fx_limit = 2.0 * vehicle.rotor_force_min * math.tan(vehicle.max_tilt)
    return -fx_limit, fx_limit, 2.0 * vehicle.rotor_force_min, 2.0 * vehicle.rotor_force_max


@njit(cache=True)
def position_controller(
    state: State, x_cmd: float, y_cmd: float, vehicle: Vehicle, gains: Gains
) -> tuple[float, float, bool, bool]:
    """Force command F = sat(m K3 (r_cmd - r) - m K4 v + m g e2) (eq 6, 7), element-wise."""
    x, y, vx, vy = state[0], state[1], state[2], state[3]
    m = vehicle.mass
    fx = m * gains.position_kp_x * (x_cmd - x) - m * gains.position_kd_x * vx
    fy = m * gains.position_kp_y * (y_cmd - y) - m * gains.position_kd_y * vy + m * vehicle.gravity
    fx_lo, fx_hi, fy_lo, fy_hi = force_bounds(vehicle)
    fx, x_saturated = saturate(fx, fx_lo, fx_hi)
    fy, y_saturated = saturate(fy, fy_lo, fy_hi)
    return fx, fy, x_saturated, y_saturated


@njit(cache=True, error_model="numpy")  # no zero divisor: IEEE result, no check
def pitch_command(fx: float, fy: float) -> float:
    """theta_cmd = atan(e1' F / e2' F) (eq 8); Fy >= 2 fmin > 0 after eq 7."""
    return math.atan(fx / fy)


@njit(cache=True)
def torque_bound(fc: float, vehicle: Vehicle) -> float:
    """tau_max = (fc - 2 fmin) l (eq 4), from the commanded total thrust fc."""
    return (fc - 2.0 * vehicle.rotor_force_min) * vehicle.arm_length


@njit(cache=True)
def attitude_controller(
    theta: float, omega: float, theta_cmd: float, fc: float, vehicle: Vehicle, gains: Gains
) -> tuple[float, bool]:
    """tau = sat_[-tau_max, tau_max](J K1 (theta_cmd - theta) - J K2 omega) (eq 4, 5)."""
    J = vehicle.inertia
    tau = J * gains.attitude_kp * (theta_cmd - theta) - J * gains.attitude_kd * omega
    tau_max = torque_bound(fc, vehicle)
    return saturate(tau, -tau_max, tau_max)


@njit(cache=True, error_model="numpy")  # no zero divisor: IEEE result, no check
def allocation(fc: float, tau: float, arm_length: float) -> tuple[float, float]:
    """[f1, f2] = [[1/2, 1/(2l)], [1/2, -1/(2l)]] [fc, tau] (eq 9)."""
    return 0.5 * fc + tau / (2.0 * arm_length), 0.5 * fc - tau / (2.0 * arm_length)


@njit(cache=True)
def rotor_clip(force: float, vehicle: Vehicle) -> tuple[float, bool]:
    """The physical actuator range [fmin, fmax].

    Eq 4 keeps the allocation inside [fmin, fc - fmin], so only fmax can really bind;
    the allocation lands on fmin itself (to rounding) whenever the torque saturates,
    so engagement is counted only beyond a relative 1e-12 of the bound.
    """
    lo = vehicle.rotor_force_min
    hi = vehicle.rotor_force_max
    slack = 1e-12 * hi
    engaged = force < lo - slack or force > hi + slack
    return min(max(force, lo), hi), engaged


@njit(cache=True)
def controller(
    state: State, waypoint_x: float, waypoint_y: float, vehicle: Vehicle, gains: Gains
) -> Command:
    """The whole cascade GD -> PC -> AC -> CA for one sampling period."""
    x_cmd, y_cmd = guidance(state[0], state[1], waypoint_x, waypoint_y, gains)
    fx, fy, x_sat, y_sat = position_controller(state, x_cmd, y_cmd, vehicle, gains)
    theta_cmd = pitch_command(fx, fy)
    fc = math.sqrt(fx * fx + fy * fy)  # fc = ||F|| (eq 9)
    tau, tau_sat = attitude_controller(state[4], state[5], theta_cmd, fc, vehicle, gains)
    f1, f2 = allocation(fc, tau, vehicle.arm_length)
    f1, f1_clipped = rotor_clip(f1, vehicle)
    f2, f2_clipped = rotor_clip(f2, vehicle)
    return Command(theta_cmd, f1, f2, tau, fc, x_sat, y_sat, tau_sat, f1_clipped or f2_clipped)
