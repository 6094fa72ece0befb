"""Convergence order of the integrators against the analytic constant-force flight."""

import math

import numpy as np

from mav2d.integrators import euler_step, rk4_step
from tests.test_dynamics import constant_force_analytic


def final_error(step, vehicle, dt, duration=1.0):
    f1, f2 = 5.6, 4.4
    s = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for _ in range(round(duration / dt)):
        s = step(s, f1, f2, vehicle, dt)
    theta, omega, vx, vy = constant_force_analytic(vehicle, f1, f2, duration)
    return math.hypot(s[2] - vx, s[3] - vy)


def observed_orders(step, vehicle, steps):
    errors = [final_error(step, vehicle, dt) for dt in steps]
    return np.log2(np.array(errors[:-1]) / np.array(errors[1:]))


def test_rk4_converges_at_order_four(seed_records):
    orders = observed_orders(rk4_step, seed_records[0], [0.1, 0.05, 0.025, 0.0125])
    assert np.all(np.abs(orders - 4.0) < 0.15), orders


def test_euler_converges_at_order_one(seed_records):
    orders = observed_orders(euler_step, seed_records[0], [0.0025, 0.00125, 0.000625, 0.0003125])
    assert np.all(np.abs(orders - 1.0) < 0.05), orders
