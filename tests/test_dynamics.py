"""The plant (eq 1-3) against analytic solutions."""

import math

import numpy as np
import pytest
from scipy.special import fresnel

from mav2d.dynamics import rotor_positions, state_derivative, thrust_direction
from mav2d.integrators import rk4_step


def test_thrust_direction_follows_eq3(seed_records):
    # D(theta) e2 is the second column of [[cos, sin], [-sin, cos]]: (sin, cos).
    for theta in np.linspace(-1.5, 1.5, 7):
        ux, uy = thrust_direction(theta)
        D = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
        assert (ux, uy) == pytest.approx(tuple(D @ np.array([0.0, 1.0])), abs=1e-15)
    # a positive pitch tilts the thrust towards +x
    assert thrust_direction(0.1)[0] > 0


def test_hover_is_an_exact_equilibrium(seed_records):
    vehicle = seed_records[0]
    f = 0.5 * vehicle.mass * vehicle.gravity
    s = (1.0, 2.0, 0.0, 0.0, 0.0, 0.0)
    assert state_derivative(s, f, f, vehicle) == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for _ in range(1000):
        s = rk4_step(s, f, f, vehicle, 0.01)
    assert s == (1.0, 2.0, 0.0, 0.0, 0.0, 0.0)


def test_free_fall_matches_parabola(seed_records):
    vehicle = seed_records[0]
    s = (0.3, 5.0, 0.7, 1.0, 0.2, 0.0)
    dt, n = 0.01, 250
    for _ in range(n):
        s = rk4_step(s, 0.0, 0.0, vehicle, dt)
    t = n * dt
    g = vehicle.gravity
    # RK4 integrates a quadratic in t exactly; only rounding remains.
    assert s[0] == pytest.approx(0.3 + 0.7 * t, abs=1e-12)
    assert s[1] == pytest.approx(5.0 + 1.0 * t - 0.5 * g * t * t, abs=1e-12)
    assert s[3] == pytest.approx(1.0 - g * t, abs=1e-12)
    assert s[4] == 0.2 and s[5] == 0.0


def constant_force_analytic(vehicle, f1, f2, t):
    """Start at rest, theta = 0: theta = a t^2 / 2 and the velocity is a Fresnel integral."""
    alpha = (f1 - f2) * vehicle.arm_length / vehicle.inertia
    accel = (f1 + f2) / vehicle.mass
    scale = math.sqrt(math.pi / alpha)
    S, C = fresnel(t / scale)
    vx = accel * scale * S  # integral of sin(alpha s^2 / 2)
    vy = accel * scale * C - vehicle.gravity * t
    return 0.5 * alpha * t * t, alpha * t, vx, vy


def test_pure_rotation_and_velocity_against_fresnel(seed_records):
    vehicle = seed_records[0]
    f1, f2 = 5.2, 4.9
    s = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    dt, n = 0.001, 1500
    for _ in range(n):
        s = rk4_step(s, f1, f2, vehicle, dt)
    theta, omega, vx, vy = constant_force_analytic(vehicle, f1, f2, n * dt)
    assert s[4] == pytest.approx(theta, abs=1e-12)
    assert s[5] == pytest.approx(omega, abs=1e-12)
    assert s[2] == pytest.approx(vx, abs=1e-9)
    assert s[3] == pytest.approx(vy, abs=1e-9)


def test_rotor_positions_convention():
    # rotor 1 at body x = -l, rotor 2 at +l; positive theta lowers rotor 2 (clockwise, y up)
    ax, ay, bx, by = rotor_positions(1.0, 1.0, 0.0, 0.2)
    assert (ax, ay, bx, by) == pytest.approx((0.8, 1.0, 1.2, 1.0))
    ax, ay, bx, by = rotor_positions(0.0, 0.0, 0.3, 0.2)
    assert by < 0 < ay
    assert math.hypot(bx - ax, by - ay) == pytest.approx(0.4)
