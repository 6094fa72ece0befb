"""The controller blocks (eq 4-10): each one, its bounds, and the loops they close."""

import math

import numpy as np
import pytest

from mav2d.control import (
    allocation,
    attitude_controller,
    controller,
    force_bounds,
    guidance,
    pitch_command,
    position_controller,
    rotor_clip,
)
from mav2d.dynamics import body_torque, state_derivative


def test_guidance_eq10(seed_records):
    gains = seed_records[1]
    assert guidance(1.0, 2.0, 3.0, 1.0, gains) == pytest.approx((1.0 + 1.5 * 2.0, 2.0 - 1.5))


def test_allocation_inverts_total_thrust_and_torque():
    rng = np.random.default_rng(1)
    for fc, tau, arm in rng.uniform([1, -2, 0.05], [30, 2, 1], size=(200, 3)):
        f1, f2 = allocation(fc, tau, arm)
        assert f1 + f2 == pytest.approx(fc, rel=1e-14)
        assert body_torque(f1, f2, arm) == pytest.approx(tau, rel=1e-12, abs=1e-14)


def test_force_box_eq6(seed_records):
    vehicle = seed_records[0]
    lo_x, hi_x, lo_y, hi_y = force_bounds(vehicle)
    fmin, fmax = vehicle.rotor_force_min, vehicle.rotor_force_max
    assert hi_x == pytest.approx(2 * fmin * math.tan(math.radians(30)))
    assert lo_x == -hi_x
    assert (lo_y, hi_y) == (2 * fmin, 2 * fmax)


def _state_giving_fx(fx, vehicle, gains):
    """A state whose unsaturated Fx (eq 7) is exactly fx, via the velocity term alone."""
    vx = -fx / (vehicle.mass * gains.position_kd_x)
    return (0.0, 0.0, vx, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_force_x_saturation_engages_exactly_at_its_bound(seed_records, side):
    vehicle, gains, _ = seed_records
    bound = force_bounds(vehicle)[1]
    inside = _state_giving_fx(side * bound * (1 - 1e-9), vehicle, gains)
    outside = _state_giving_fx(side * bound * (1 + 1e-9), vehicle, gains)
    fx, _, x_sat, _ = position_controller(inside, 0.0, 0.0, vehicle, gains)
    assert not x_sat and abs(fx) < bound
    fx, _, x_sat, _ = position_controller(outside, 0.0, 0.0, vehicle, gains)
    assert x_sat and fx == side * bound


def test_force_y_saturation_both_bounds(seed_records):
    vehicle, gains, _ = seed_records
    m, g = vehicle.mass, vehicle.gravity
    lo, hi = force_bounds(vehicle)[2:]
    for target, expected in ((hi, hi), (lo, lo)):
        # Fy = m g - m K4 vy: choose vy to land 1e-6 N beyond the bound.
        beyond = target + (1e-6 if target == hi else -1e-6)
        vy = (m * g - beyond) / (m * gains.position_kd_y)
        _, fy, _, y_sat = position_controller((0, 0, 0, vy, 0, 0), 0.0, 0.0, vehicle, gains)
        assert y_sat and fy == expected
    _, fy, _, y_sat = position_controller((0, 0, 0, 0, 0, 0), 0.0, 0.0, vehicle, gains)
    assert not y_sat and fy == m * g


def test_torque_saturation_eq4_eq5(seed_records):
    vehicle, gains, _ = seed_records
    fc = 11.0
    tau_max = (fc - 2 * vehicle.rotor_force_min) * vehicle.arm_length
    J, K1 = vehicle.inertia, gains.attitude_kp
    just_inside = tau_max / (J * K1) * (1 - 1e-9)
    just_outside = tau_max / (J * K1) * (1 + 1e-9)
    tau, sat = attitude_controller(0.0, 0.0, just_inside, fc, vehicle, gains)
    assert not sat and tau < tau_max
    tau, sat = attitude_controller(0.0, 0.0, just_outside, fc, vehicle, gains)
    assert sat and tau == tau_max
    tau, sat = attitude_controller(0.0, 0.0, -just_outside, fc, vehicle, gains)
    assert sat and tau == -tau_max
    # At the torque bound the allocation puts one rotor on f_min (eq 4's purpose).
    f1, f2 = allocation(fc, tau_max, vehicle.arm_length)
    assert f2 == pytest.approx(vehicle.rotor_force_min, rel=1e-12)
    assert f1 == pytest.approx(fc - vehicle.rotor_force_min, rel=1e-12)


def test_rotor_clip_engages_only_beyond_the_range(seed_records):
    vehicle = seed_records[0]
    fmax, fmin = vehicle.rotor_force_max, vehicle.rotor_force_min
    assert rotor_clip(fmax, vehicle) == (fmax, False)
    assert rotor_clip(fmax * (1 + 1e-9), vehicle) == (fmax, True)
    assert rotor_clip(fmin * (1 - 1e-9), vehicle) == (fmin, True)
    assert rotor_clip(0.5 * (fmin + fmax), vehicle) == (0.5 * (fmin + fmax), False)


def test_cascade_composes_the_blocks(seed_records):
    vehicle, gains, _ = seed_records
    state = (1.0, 2.0, 0.1, -0.2, 0.05, -0.1)
    cmd = controller(state, 2.0, 2.5, vehicle, gains)
    # by hand, eq 10, 7, 8, 9, 4, 5
    m, g, J, l = vehicle.mass, vehicle.gravity, vehicle.inertia, vehicle.arm_length
    rc = np.array([1.0, 2.0]) + 1.5 * (np.array([2.0, 2.5]) - np.array([1.0, 2.0]))
    F = m * 0.2 * (rc - [1.0, 2.0]) - m * 0.8 * np.array([0.1, -0.2]) + [0, m * g]
    theta_cmd = math.atan(F[0] / F[1])
    fc = float(np.hypot(*F))
    tau = J * 6 * (theta_cmd - 0.05) - J * 3 * (-0.1)
    assert cmd.theta_cmd == pytest.approx(theta_cmd, rel=1e-14)
    assert cmd.fc == pytest.approx(fc, rel=1e-14)
    assert cmd.tau == pytest.approx(tau, rel=1e-12)
    assert cmd.f1 == pytest.approx(fc / 2 + tau / (2 * l), rel=1e-14)
    assert cmd.f2 == pytest.approx(fc / 2 - tau / (2 * l), rel=1e-14)
    assert pitch_command(F[0], F[1]) == cmd.theta_cmd


def closed_loop_field(s, waypoint, vehicle, gains):
    cmd = controller(tuple(s), waypoint[0], waypoint[1], vehicle, gains)
    return np.array(state_derivative(tuple(s), cmd.f1, cmd.f2, vehicle))


def jacobian(fun, x0, h=1e-6):
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i in range(len(x0)):
        e = np.zeros_like(x0)
        e[i] = h
        cols.append((fun(x0 + e) - fun(x0 - e)) / (2 * h))
    return np.array(cols).T


def test_attitude_loop_characteristic_polynomial(seed_records):
    vehicle, gains, _ = seed_records
    hover = np.array([2.0, 1.5, 0, 0, 0, 0.0])
    A = jacobian(lambda s: closed_loop_field(s, hover[:2], vehicle, gains), hover)
    attitude = A[4:6, 4:6]  # (theta, omega) block: theta'' = -K1 theta - K2 omega
    assert np.poly(attitude) == pytest.approx([1.0, gains.attitude_kd, gains.attitude_kp], abs=1e-6)


@pytest.mark.parametrize("axis", [0, 1])
def test_position_axis_polynomial_with_guidance(seed_records, axis):
    """With the attitude loop taken as fast (theta = theta_cmd), r'' = F / m - g e2, so each
    axis is s^2 + K4 s + K3 Kg: the guidance multiplies K3."""
    vehicle, gains, _ = seed_records
    waypoint = (2.0, 1.5)

    def reduced(z):
        s = [waypoint[0], waypoint[1], 0.0, 0.0, 0.0, 0.0]
        s[axis], s[2 + axis] = z
        rx, ry = guidance(s[0], s[1], waypoint[0], waypoint[1], gains)
        fx, fy, _, _ = position_controller(tuple(s), rx, ry, vehicle, gains)
        theta = pitch_command(fx, fy)
        fc = math.hypot(fx, fy)
        accel = (fc * math.sin(theta), fc * math.cos(theta) - vehicle.mass * vehicle.gravity)
        return np.array([z[1], accel[axis] / vehicle.mass])

    A = jacobian(reduced, [waypoint[axis], 0.0])
    kp = (gains.position_kp_x, gains.position_kp_y)[axis]
    kd = (gains.position_kd_x, gains.position_kd_y)[axis]
    kg = (gains.guidance_gain_x, gains.guidance_gain_y)[axis]
    assert np.poly(A) == pytest.approx([1.0, kd, kp * kg], abs=1e-7)
    assert kp * kg == pytest.approx(0.3)
