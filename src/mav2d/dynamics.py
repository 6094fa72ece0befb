"""The plant: the planar bi-rotor's equations of motion (report eq 1-3).

State ``s = (x, y, vx, vy, theta, omega)`` in SI units, theta in radians, held as a
6-tuple of floats so the compiled loop allocates nothing per step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba import njit

State = tuple[float, float, float, float, float, float]


class Vehicle(NamedTuple):
    """Physical parameters of the vehicle and its environment (all SI)."""

    mass: float  # m, kg
    arm_length: float  # l, m: rotor 1 at body x = -l, rotor 2 at +l
    inertia: float  # J, kg m^2
    gravity: float  # g, m/s^2
    rotor_force_min: float  # f_min per rotor, N
    rotor_force_max: float  # f_max per rotor, N
    max_tilt: float  # theta_max of eq 6, rad


@njit(cache=True)
def thrust_direction(theta: float) -> tuple[float, float]:
    """D(theta) e2 in S_G, with eq 3's D = [[cos, sin], [-sin, cos]]."""
    return math.sin(theta), math.cos(theta)


@njit(cache=True)
def body_torque(f1: float, f2: float, arm_length: float) -> float:
    """tau = (f1 - f2) l: a positive torque increases theta."""
    return (f1 - f2) * arm_length


@njit(cache=True, error_model="numpy")  # no zero divisor: IEEE result, no check
def state_derivative(state: State, f1: float, f2: float, vehicle: Vehicle) -> State:
    """ds/dt for rotor forces f1, f2 held constant."""
    _, _, vx, vy, theta, omega = state
    ux, uy = thrust_direction(theta)
    specific_thrust = (f1 + f2) / vehicle.mass
    ax = specific_thrust * ux  # eq 1, x row
    ay = specific_thrust * uy - vehicle.gravity  # eq 1, y row: -g e2 + ...
    alpha = body_torque(f1, f2, vehicle.arm_length) / vehicle.inertia  # eq 2
    return (vx, vy, ax, ay, omega, alpha)


@njit(cache=True)
def rotor_positions(
    x: float, y: float, theta: float, arm_length: float
) -> tuple[float, float, float, float]:
    """Centres of rotor 1 and rotor 2 in S_G: r -/+ l [cos(theta), -sin(theta)]."""
    cx = arm_length * math.cos(theta)
    cy = -arm_length * math.sin(theta)
    return x - cx, y - cy, x + cx, y + cy
