"""One-step integrators for the plant with the rotor forces held (zero-order hold)."""

from __future__ import annotations

from numba import njit

from .dynamics import State, Vehicle, state_derivative

RK4 = 0
EULER = 1
INTEGRATORS = {"rk4": RK4, "euler": EULER}


@njit(cache=True)
def _axpy(state: State, h: float, rate: State) -> State:
    """state + h * rate, component-wise."""
    return (
        state[0] + h * rate[0],
        state[1] + h * rate[1],
        state[2] + h * rate[2],
        state[3] + h * rate[3],
        state[4] + h * rate[4],
        state[5] + h * rate[5],
    )


@njit(cache=True)
def euler_step(state: State, f1: float, f2: float, vehicle: Vehicle, dt: float) -> State:
    """Explicit Euler: s + dt f(s). First order."""
    return _axpy(state, dt, state_derivative(state, f1, f2, vehicle))


@njit(cache=True, error_model="numpy")  # no zero divisor: IEEE result, no check
def rk4_step(state: State, f1: float, f2: float, vehicle: Vehicle, dt: float) -> State:
    """Classic Runge-Kutta: the whole state (theta included) advanced at every stage."""
    k1 = state_derivative(state, f1, f2, vehicle)
    k2 = state_derivative(_axpy(state, 0.5 * dt, k1), f1, f2, vehicle)
    k3 = state_derivative(_axpy(state, 0.5 * dt, k2), f1, f2, vehicle)
    k4 = state_derivative(_axpy(state, dt, k3), f1, f2, vehicle)
    w = dt / 6.0
    return (
        state[0] + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        state[1] + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        state[2] + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        state[3] + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        state[4] + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        state[5] + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
    )


@njit(cache=True)
def integrate(
    state: State, f1: float, f2: float, vehicle: Vehicle, dt: float, method: int
) -> State:
    """Advance one step with the integrator code ``method`` (RK4 or EULER)."""
    if method == EULER:
        return euler_step(state, f1, f2, vehicle, dt)
    return rk4_step(state, f1, f2, vehicle, dt)
