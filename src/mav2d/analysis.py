"""Why the controller works: loop step metrics, the linearised closed loop, per-leg metrics.

The report designs each loop of its cascade as a second-order system (section 2):

- attitude controller (AC, eq 5):  theta'' + K2 theta' + K1 theta = K1 theta_cmd
- position controller (PC, eq 7):  r'' + K4 r' + K3 r = K3 r_cmd
- with guidance (eq 10), r_cmd - r = Kg (w - r), so the PC really closes
  r'' + K4 r' + K3 Kg r = K3 Kg w.

and justifies its gains with the envelope settling time ``ln(1/0.05) / (zeta wn)``, and with
the rule that the AC must be much faster than the PC. This module checks those claims:
exact step metrics of the second-order loops (root finding on the analytic response), the
whole closed loop linearised about hover (finite differences of the compiled controller and
integrator, beside the Jacobian derived by hand), its eigenvalues and timescale separation,
step responses of the linear loops beside the nonlinear simulation, and per-leg metrics of
any Flight. Nothing here re-implements the model: the controller, dynamics and integrator
are the compiled functions of ``mav2d.control``, ``mav2d.dynamics`` and ``mav2d.integrators``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from .control import Gains, allocation, attitude_controller, controller, rotor_clip
from .dynamics import Vehicle, state_derivative
from .errors import ScenarioError
from .integrators import EULER, integrate

STATE_NAMES = ("x", "y", "vx", "vy", "theta", "omega")
X_BLOCK = (0, 2, 4, 5)  # x, vx, theta, omega: the horizontal loop with the attitude loop inside
Y_BLOCK = (1, 3)  # y, vy: the vertical loop, decoupled at hover


# == 1. second-order loops =============================================================
def _bisect(fun, lo: float, hi: float, tol: float = 1e-14) -> float:
    """A root of ``fun`` in [lo, hi] where fun(lo) > 0 >= fun(hi) (or the reverse)."""
    f_lo = fun(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if hi - lo <= tol * (1.0 + abs(mid)):
            break
        f_mid = fun(mid)
        if (f_mid > 0) == (f_lo > 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class SecondOrderLoop:
    """The closed loop ``y'' + kd y' + kp y = kp u``: transfer kp / (s^2 + kd s + kp)."""

    name: str
    kp: float
    kd: float

    @property
    def stable(self) -> bool:
        return self.kp > 0 and self.kd > 0

    @property
    def natural_frequency(self) -> float:
        """wn = sqrt(kp), rad/s."""
        return math.sqrt(self.kp)

    @property
    def damping_ratio(self) -> float | None:
        """zeta = kd / (2 wn); None when kp = 0."""
        return self.kd / (2.0 * math.sqrt(self.kp)) if self.kp > 0 else None

    @property
    def polynomial(self) -> str:
        return f"s^2 + {self.kd:g} s + {self.kp:g}"

    def poles(self) -> np.ndarray:
        return np.roots([1.0, self.kd, self.kp]).astype(complex)

    def envelope_settling_time(self, band: float = 0.05) -> float | None:
        """The report's estimate ln(1/band) / (zeta wn) = 2 ln(1/band) / kd."""
        return 2.0 * math.log(1.0 / band) / self.kd if self.stable else None

    # -- the analytic unit-step response ---------------------------------------------
    def _error(self, t):
        """e(t) = y(t) - 1 for a unit step at t = 0 from rest."""
        t = np.asarray(t, dtype=float)
        sigma = 0.5 * self.kd
        disc = sigma * sigma - self.kp
        if disc < 0:  # underdamped: e = -e^{-sigma t} (cos wd t + sigma/wd sin wd t)
            wd = math.sqrt(-disc)
            return -np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t))
        if disc == 0:  # critically damped: e = -(1 + wn t) e^{-wn t}
            return -(1.0 + sigma * t) * np.exp(-sigma * t)
        beta = math.sqrt(disc)  # overdamped, written with exponentials that cannot overflow
        slow, fast = np.exp((beta - sigma) * t), np.exp(-(beta + sigma) * t)
        return -(0.5 * (slow + fast) + sigma / beta * 0.5 * (slow - fast))

    def step_response(self, t) -> np.ndarray:
        """y(t) for a unit step in the command at t = 0, from rest (exact)."""
        return 1.0 + self._error(t)

    @property
    def _underdamped(self) -> bool:
        return 0.25 * self.kd * self.kd < self.kp

    @property
    def peak_time(self) -> float | None:
        """pi / wd (underdamped); None when the response does not overshoot."""
        if not (self.stable and self._underdamped):
            return None
        return math.pi / math.sqrt(self.kp - 0.25 * self.kd * self.kd)

    @property
    def overshoot(self) -> float | None:
        """Percent overshoot 100 e^{-zeta pi / sqrt(1 - zeta^2)} (0 if not underdamped)."""
        if not self.stable:
            return None
        peak = self.peak_time
        return 0.0 if peak is None else 100.0 * math.exp(-0.5 * self.kd * peak)

    def settling_time(self, band: float = 0.05) -> float | None:
        """Exact: the last time |y - 1| = band, by root finding on the analytic response.

        Underdamped: the extrema of e = y - 1 are at t_k = k pi / wd with |e(t_k)| =
        e^{-sigma t_k}, and |e| is monotone between them, so the last crossing lies in
        (t_k, t_{k+1}) for the last k with e^{-sigma t_k} > band. Otherwise y rises
        monotonically and the crossing is the one root of y = 1 - band.
        """
        if not 0.0 < band < 1.0:
            raise ValueError(f"band must be in (0, 1), got {band}")
        if not self.stable:
            return None
        sigma = 0.5 * self.kd
        gap = abs(float(self._error(0.0)))  # = 1
        if self._underdamped:
            half_period = math.pi / math.sqrt(self.kp - sigma * sigma)
            k = math.floor(math.log(gap / band) / (sigma * half_period))
            while k > 0 and math.exp(-sigma * k * half_period) <= band:  # rounding guard
                k -= 1
            while math.exp(-sigma * (k + 1) * half_period) > band:
                k += 1
            lo, hi = k * half_period, (k + 1) * half_period
            return _bisect(lambda t: abs(float(self._error(t))) - band, lo, hi)
        hi = 1.0 / sigma
        while -float(self._error(hi)) > band:
            hi *= 2.0
        return _bisect(lambda t: -float(self._error(t)) - band, 0.0, hi)

    def rise_time(self, low: float = 0.1, high: float = 0.9) -> float | None:
        """Time from the first crossing of ``low`` to the first of ``high`` (10-90 %)."""
        if not self.stable:
            return None
        end = self.peak_time
        if end is None:
            end = 1.0 / (0.5 * self.kd)
            while float(self.step_response(end)) < high:
                end *= 2.0

        def crossing(level: float) -> float:
            return _bisect(lambda t: level - float(self.step_response(t)), 0.0, end)

        return crossing(high) - crossing(low)

    def summary(self) -> dict[str, Any]:
        return {
            "polynomial": self.polynomial,
            "kp": self.kp,
            "kd": self.kd,
            "natural_frequency": self.natural_frequency,
            "damping_ratio": self.damping_ratio,
            "poles": [[p.real, p.imag] for p in self.poles()],
            "envelope_settling_time_5": self.envelope_settling_time(0.05),
            "settling_time_5": self.settling_time(0.05),
            "settling_time_2": self.settling_time(0.02),
            "rise_time": self.rise_time(),
            "overshoot_percent": self.overshoot,
            "peak_time": self.peak_time,
        }


def design_loops(gains: Gains) -> dict[str, SecondOrderLoop]:
    """The report's loops: AC (K1, K2), PC (K3, K4) per axis, and PC with guidance (K3 Kg)."""
    g = gains
    return {
        "attitude": SecondOrderLoop("attitude", g.attitude_kp, g.attitude_kd),
        "position_x": SecondOrderLoop("position x", g.position_kp_x, g.position_kd_x),
        "position_y": SecondOrderLoop("position y", g.position_kp_y, g.position_kd_y),
        "position_x_guided": SecondOrderLoop(
            "position x, guided", g.position_kp_x * g.guidance_gain_x, g.position_kd_x
        ),
        "position_y_guided": SecondOrderLoop(
            "position y, guided", g.position_kp_y * g.guidance_gain_y, g.position_kd_y
        ),
    }


# == 2. step metrics of a sampled response =============================================
def step_info(
    t: np.ndarray,
    y: np.ndarray,
    initial: float | None = None,
    final: float | None = None,
    settling_band: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> dict[str, float | None]:
    """Step metrics of a sampled response, in the manner of python-control's ``step_info``.

    The step is from ``initial`` (default y[0]) to ``final`` (default y[-1]) at time t[0];
    times are measured from t[0] and crossings are interpolated linearly between samples.
    ``settling_time`` is None when the response has not settled by its last sample.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    y0 = float(y[0]) if initial is None else float(initial)
    yf = float(y[-1]) if final is None else float(final)
    empty = dict.fromkeys(("rise_time", "settling_time", "overshoot_percent", "peak_time"))
    if yf == y0 or len(t) < 2 or not np.all(np.isfinite(y)):
        return {**empty, "peak": None, "final": yf}
    u = (y - y0) / (yf - y0)
    t0 = t[0]

    def first_crossing(level: float) -> float | None:
        above = np.nonzero(u >= level)[0]
        if len(above) == 0:
            return None
        i = int(above[0])
        if i == 0:
            return 0.0
        frac = (level - u[i - 1]) / (u[i] - u[i - 1])
        return float(t[i - 1] + frac * (t[i] - t[i - 1]) - t0)

    lo, hi = (first_crossing(level) for level in rise_limits)
    rise = hi - lo if lo is not None and hi is not None else None

    distance = np.abs(u - 1.0)
    outside = np.nonzero(distance > settling_band)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(u) - 1:
        settling = None
    else:
        i = int(outside[-1])
        frac = (distance[i] - settling_band) / (distance[i] - distance[i + 1])
        settling = float(t[i] + frac * (t[i + 1] - t[i]) - t0)

    k = int(np.argmax(u))
    return {
        "rise_time": rise,
        "settling_time": settling,
        "overshoot_percent": max(0.0, float(u[k] - 1.0) * 100.0),
        "peak_time": float(t[k] - t0),
        "peak": float(y[k]),
        "final": yf,
    }


# == 3. the closed loop linearised about hover ==========================================
def closed_loop_rate(
    state: np.ndarray, waypoint: tuple[float, float], vehicle: Vehicle, gains: Gains
) -> np.ndarray:
    """ds/dt with the controller evaluated continuously (no hold): the vector field
    f(s, controller(s)) of the compiled dynamics and controller."""
    s = tuple(float(v) for v in state)
    command = controller(s, waypoint[0], waypoint[1], vehicle, gains)
    return np.array(state_derivative(s, command.f1, command.f2, vehicle))


def closed_loop_step(
    state: np.ndarray,
    waypoint: tuple[float, float],
    vehicle: Vehicle,
    gains: Gains,
    time_step: float,
    integrator: int,
) -> np.ndarray:
    """One sampling period of the loop the engine flies: the controller, then the held rotor
    forces integrated over Ts (the compiled ``controller`` and ``integrate``)."""
    s = tuple(float(v) for v in state)
    command = controller(s, waypoint[0], waypoint[1], vehicle, gains)
    return np.array(integrate(s, command.f1, command.f2, vehicle, time_step, integrator))


def numerical_jacobian(fun, point: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central finite differences d fun / d point, column by column."""
    point = np.asarray(point, dtype=float)
    columns = []
    for i in range(len(point)):
        delta = np.zeros_like(point)
        delta[i] = step
        columns.append((fun(point + delta) - fun(point - delta)) / (2.0 * step))
    return np.column_stack(columns)


def plant_jacobians(vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """(A_p, B_p) of eq 1-3 about hover (theta = 0, f1 = f2 = m g / 2), by hand.

    x'' = (f1 + f2)/m sin(theta) -> d/dtheta = g;   y'' = (f1 + f2)/m cos(theta) - g
    -> d/df_i = 1/m;   theta'' = (f1 - f2) l / J -> d/df1 = l/J, d/df2 = -l/J.
    """
    m, l, J, g = vehicle.mass, vehicle.arm_length, vehicle.inertia, vehicle.gravity
    a = np.zeros((6, 6))
    a[0, 2] = a[1, 3] = a[4, 5] = 1.0
    a[2, 4] = g
    b = np.zeros((6, 2))
    b[3, :] = 1.0 / m
    b[5, 0], b[5, 1] = l / J, -l / J
    return a, b


def controller_jacobian(vehicle: Vehicle, gains: Gains) -> np.ndarray:
    """d(f1, f2)/ds of eq 4-10 about hover, by hand (no bound engaged).

    F = m K3 Kg (w - r) - m K4 v + m g e2 (eq 7 with eq 10); at hover F = (0, m g), so
    d theta_cmd = dFx / (m g) (eq 8) and d fc = dFy (eq 9's norm); tau = J K1 (theta_cmd -
    theta) - J K2 omega (eq 5); f1, f2 = fc/2 +- tau/(2 l) (eq 9).
    """
    m, l, J, g = vehicle.mass, vehicle.arm_length, vehicle.inertia, vehicle.gravity
    d_fx = m * np.array([-gains.position_kp_x * gains.guidance_gain_x, 0, -gains.position_kd_x, 0])
    d_fy = m * np.array([0, -gains.position_kp_y * gains.guidance_gain_y, 0, -gains.position_kd_y])
    d_theta_cmd = np.concatenate([d_fx / (m * g), [0.0, 0.0]])
    d_fc = np.concatenate([d_fy, [0.0, 0.0]])
    d_tau = J * gains.attitude_kp * d_theta_cmd
    d_tau[4] -= J * gains.attitude_kp
    d_tau[5] -= J * gains.attitude_kd
    return np.vstack([0.5 * d_fc + d_tau / (2 * l), 0.5 * d_fc - d_tau / (2 * l)])


def analytic_jacobian(vehicle: Vehicle, gains: Gains) -> np.ndarray:
    """A = A_p + B_p K_c: the continuous closed loop about hover, derived by hand."""
    a, b = plant_jacobians(vehicle)
    return a + b @ controller_jacobian(vehicle, gains)


def analytic_step_jacobian(
    vehicle: Vehicle, gains: Gains, time_step: float, integrator: int
) -> np.ndarray:
    """d s_{k+1} / d s_k of the sampled loop about hover, by hand.

    About an equilibrium every RK4 stage sits at the same point, so the map's Jacobian is
    RK4 applied to the linear plant with the input held: s+ = R(h A_p) s + h P(h A_p) B_p u,
    R(M) = I + M + M^2/2 + M^3/6 + M^4/24, P(M) = I + M/2 + M^2/6 + M^3/24, u = K_c s.
    (Euler: R = I + M, P = I.)
    """
    a, b = plant_jacobians(vehicle)
    k = controller_jacobian(vehicle, gains)
    h = time_step
    eye = np.eye(6)
    m1 = h * a
    if integrator == EULER:
        r, p = eye + m1, eye
    else:
        m2 = m1 @ m1
        m3 = m2 @ m1
        r = eye + m1 + m2 / 2 + m3 / 6 + m2 @ m2 / 24
        p = eye + m1 / 2 + m2 / 6 + m3 / 24
    return r + h * p @ b @ k


def characteristic_polynomials(gains: Gains) -> dict[str, list[float]]:
    """The closed loop's characteristic polynomials about hover, by hand from A.

    x block (x, vx, theta, omega): x'' = g theta, theta'' = K1 (theta_cmd - theta) - K2
    theta', theta_cmd = -(K3 Kg x + K4 x') / g, so
    s^4 + K2 s^3 + K1 s^2 + K1 K4 s + K1 K3 Kg = 0 (m, J, l and g drop out);
    y block: s^2 + K4 s + K3 Kg. Compare the product of the design loops,
    (s^2 + K2 s + K1)(s^2 + K4 s + K3 Kg): the coupling is what the cascade neglects.
    """
    g = gains
    k1, k2 = g.attitude_kp, g.attitude_kd
    return {
        "x": [1.0, k2, k1, k1 * g.position_kd_x, k1 * g.position_kp_x * g.guidance_gain_x],
        "y": [1.0, g.position_kd_y, g.position_kp_y * g.guidance_gain_y],
    }


def _sorted_roots(values) -> np.ndarray:
    values = np.asarray(values, dtype=complex)
    return values[np.lexsort((values.imag, -np.abs(values)))]


def _pairs(values) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in values]


@dataclass(frozen=True)
class Linearisation:
    """The closed loop about hover at ``waypoint``: continuous and sampled."""

    waypoint: tuple[float, float]
    hover_state: np.ndarray
    time_step: float
    integrator: int
    jacobian: np.ndarray  # A by finite differences of the compiled vector field
    jacobian_analytic: np.ndarray
    step_jacobian: np.ndarray  # Phi by finite differences of the compiled one-step map
    step_jacobian_analytic: np.ndarray
    modes: dict[str, np.ndarray]  # "attitude", "position_x", "position_y": continuous eigs
    polynomial_roots: dict[str, np.ndarray]  # from characteristic_polynomials

    @property
    def eigenvalues(self) -> np.ndarray:
        return _sorted_roots(np.linalg.eigvals(self.jacobian))

    @property
    def step_eigenvalues(self) -> np.ndarray:
        """z, the eigenvalues of Phi."""
        return _sorted_roots(np.linalg.eigvals(self.step_jacobian))

    @property
    def step_eigenvalues_continuous(self) -> np.ndarray:
        """log(z) / Ts: the sampled loop's poles on the s-plane."""
        return _sorted_roots(np.log(self.step_eigenvalues.astype(complex)) / self.time_step)

    @property
    def jacobian_error(self) -> float:
        return float(np.max(np.abs(self.jacobian - self.jacobian_analytic)))

    @property
    def step_jacobian_error(self) -> float:
        return float(np.max(np.abs(self.step_jacobian - self.step_jacobian_analytic)))

    @property
    def stable(self) -> bool:
        return bool(np.all(np.abs(self.step_eigenvalues) < 1.0))

    def separation(self) -> dict[str, float | None]:
        """Attitude vs position pole speed: decay rates (-Re, which set settling times)
        and moduli, slowest attitude pole over fastest position pole."""
        att = self.modes["attitude"]
        pos = np.concatenate([self.modes["position_x"], self.modes["position_y"]])
        decay_pos = float(np.max(-pos.real))
        return {
            "decay_rate_ratio": float(np.min(-att.real)) / decay_pos if decay_pos > 0 else None,
            "modulus_ratio": float(np.min(np.abs(att)) / np.max(np.abs(pos))),
        }

    def summary(self) -> dict[str, Any]:
        return {
            "waypoint": list(self.waypoint),
            "hover_state": self.hover_state,
            "time_step": self.time_step,
            "states": list(STATE_NAMES),
            "jacobian": self.jacobian,
            "jacobian_analytic": self.jacobian_analytic,
            "jacobian_max_error": self.jacobian_error,
            "step_jacobian": self.step_jacobian,
            "step_jacobian_analytic": self.step_jacobian_analytic,
            "step_jacobian_max_error": self.step_jacobian_error,
            "eigenvalues": _pairs(self.eigenvalues),
            "eigenvalues_analytic": _pairs(
                _sorted_roots(np.concatenate(list(self.polynomial_roots.values())))
            ),
            "step_eigenvalues_z": _pairs(self.step_eigenvalues),
            "step_eigenvalues_log_z_over_ts": _pairs(self.step_eigenvalues_continuous),
            "modes": {name: _pairs(v) for name, v in self.modes.items()},
            "stable": self.stable,
            "separation": self.separation(),
        }


def hover_problem(vehicle: Vehicle, gains: Gains, waypoint: tuple[float, float]) -> str | None:
    """Why hover at ``waypoint`` is not an equilibrium the loop can be linearised about."""
    state = (waypoint[0], waypoint[1], 0.0, 0.0, 0.0, 0.0)
    command = controller(state, waypoint[0], waypoint[1], vehicle, gains)
    if command.force_y_saturated or command.force_x_saturated:
        return "hover thrust m g is outside the force box of eq 6 (2 fmin .. 2 fmax)"
    if command.torque_saturated or command.rotor_saturated:
        return "no torque authority at hover (tau_max = (m g - 2 fmin) l <= 0)"
    if command.fc - 2.0 * vehicle.rotor_force_min <= 0.0:
        return "no torque authority at hover (tau_max = (m g - 2 fmin) l <= 0)"
    rate = closed_loop_rate(np.array(state), waypoint, vehicle, gains)
    if np.max(np.abs(rate)) > 1e-9:
        return "hover is not an equilibrium of the closed loop"
    return None


def linearise(
    vehicle: Vehicle,
    gains: Gains,
    time_step: float,
    integrator: int,
    waypoint: tuple[float, float] = (0.0, 0.0),
    step: float = 1e-6,
) -> Linearisation:
    """Linearise the closed loop about hover at ``waypoint`` (the dynamics do not depend on
    where). Raises ScenarioError when hover is not a smooth equilibrium of the loop."""
    problem = hover_problem(vehicle, gains, waypoint)
    if problem is not None:
        raise ScenarioError(f"cannot linearise about hover: {problem}")
    hover = np.array([waypoint[0], waypoint[1], 0.0, 0.0, 0.0, 0.0])
    jac = numerical_jacobian(lambda s: closed_loop_rate(s, waypoint, vehicle, gains), hover, step)
    phi = numerical_jacobian(
        lambda s: closed_loop_step(s, waypoint, vehicle, gains, time_step, integrator), hover, step
    )
    polys = characteristic_polynomials(gains)
    x_block = np.ix_(X_BLOCK, X_BLOCK)
    x_eigs = _sorted_roots(np.linalg.eigvals(jac[x_block]))
    y_eigs = _sorted_roots(np.linalg.eigvals(jac[np.ix_(Y_BLOCK, Y_BLOCK)]))
    return Linearisation(
        waypoint=(float(waypoint[0]), float(waypoint[1])),
        hover_state=hover,
        time_step=time_step,
        integrator=integrator,
        jacobian=jac,
        jacobian_analytic=analytic_jacobian(vehicle, gains),
        step_jacobian=phi,
        step_jacobian_analytic=analytic_step_jacobian(vehicle, gains, time_step, integrator),
        # the x block's two fastest poles are the attitude loop's, the other two the x loop's
        modes={"attitude": x_eigs[:2], "position_x": x_eigs[2:], "position_y": y_eigs},
        polynomial_roots={k: _sorted_roots(np.roots(v)) for k, v in polys.items()},
    )


# == 4. step responses: linear loops beside the nonlinear simulation ===================
@dataclass(frozen=True)
class Response:
    """One step response: a label, times from the step, the output, its metrics."""

    label: str
    kind: str  # "design" (second-order loop), "linear" (linearised loop), "nonlinear"
    t: np.ndarray
    y: np.ndarray
    step: float  # the commanded change
    metrics: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {"label": self.label, "kind": self.kind, "step": self.step, **self.metrics}


def _metrics(t: np.ndarray, y: np.ndarray, step: float) -> dict[str, Any]:
    info5 = step_info(t, y, initial=0.0, final=step, settling_band=0.05)
    info2 = step_info(t, y, initial=0.0, final=step, settling_band=0.02)
    return {
        "rise_time": info2["rise_time"],
        "overshoot_percent": info2["overshoot_percent"],
        "peak_time": info2["peak_time"],
        "settling_time_5": info5["settling_time"],
        "settling_time_2": info2["settling_time"],
    }


def _response(label: str, kind: str, t: np.ndarray, y: np.ndarray, step: float) -> Response:
    return Response(label, kind, t, y, step, _metrics(t, y, step))


def _design_response(label: str, loop: SecondOrderLoop, t: np.ndarray, step: float) -> Response:
    """The second-order loop's exact response; its metrics are the exact ones."""
    y = step * loop.step_response(t)
    metrics = {
        "rise_time": loop.rise_time(),
        "overshoot_percent": loop.overshoot,
        "peak_time": loop.peak_time,
        "settling_time_5": loop.settling_time(0.05),
        "settling_time_2": loop.settling_time(0.02),
    }
    return Response(label, "design", t, y, step, metrics)


@njit(cache=True)
def _pitch_step_loop(theta_cmd: float, steps: int, vehicle: Vehicle, gains: Gains, dt, method):
    """The inner loop alone: AC -> CA -> rotor clip -> plant, with the PC replaced by a fixed
    pitch command and the hover thrust fc = m g. Returns theta at every sample."""
    s = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    fc = vehicle.mass * vehicle.gravity
    theta = np.empty(steps + 1)
    theta[0] = 0.0
    for k in range(steps):
        tau, _ = attitude_controller(s[4], s[5], theta_cmd, fc, vehicle, gains)
        f1, f2 = allocation(fc, tau, vehicle.arm_length)
        f1, _ = rotor_clip(f1, vehicle)
        f2, _ = rotor_clip(f2, vehicle)
        s = integrate(s, f1, f2, vehicle, dt, method)
        theta[k + 1] = s[4]
    return theta


def pitch_step(
    scenario, step_deg: float = 5.0, duration: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The nonlinear attitude loop's response (t, theta in rad) to a pitch-command step."""
    from .engine import model_records

    vehicle, gains, settings = model_records(scenario)
    if duration is None:
        duration = _horizon(design_loops(gains)["attitude"], 3.0, 60.0)
    steps = max(1, round(duration / settings.time_step))
    theta = _pitch_step_loop(
        math.radians(step_deg), steps, vehicle, gains, settings.time_step, settings.integrator
    )
    return np.arange(steps + 1) * settings.time_step, theta


def step_scenario(scenario, distance: float = 1.0, guidance: bool = True, duration: float = 20.0):
    """The scenario's vehicle and controller in an open arena: hover at the origin, one
    waypoint ``distance`` m away in x, flown for ``duration`` s (the waypoint's circle is
    shrunk to nothing, so the run ends on the time bound). ``guidance=False`` sets Kg = 1,
    so that r_cmd = w: the PC alone, as in the report's settling-time claim."""
    size = 10.0 * (abs(distance) + 1.0)
    changes: dict[str, Any] = {
        "name": f"{scenario.name}-step",
        "obstacles": [],
        "arena.bounds": [-size, -size, size, size],
        "mission.start": [0.0, 0.0],
        "mission.goal": [float(distance), 0.0],
        "mission.waypoints": [],
        "mission.initial_velocity": [0.0, 0.0],
        "mission.initial_pitch_deg": 0.0,
        "mission.initial_rate_deg_s": 0.0,
        "simulation.waypoint_radius": 1e-12,
        "simulation.max_time": float(duration),
        "simulation.on_collision": "continue",
    }
    if not guidance:
        changes["control.guidance_gain"] = [1.0, 1.0]
    return scenario.replace(changes)


def _horizon(loop: SecondOrderLoop, factor: float, cap: float) -> float:
    settle = loop.settling_time(0.02) if loop.stable else None
    return cap / 2 if settle is None else float(min(cap, max(2.0, factor * settle)))


def step_responses(scenario, distance: float = 1.0, pitch_deg: float = 5.0) -> dict:
    """Pitch-command and position steps: the design loop, the linearised loop (sampled, from
    the finite-difference Phi) and the nonlinear simulation, each with its metrics."""
    from .engine import model_records, simulate

    _, gains, settings = model_records(scenario)
    loops = design_loops(gains)
    ts = settings.time_step

    t_pitch, theta = pitch_step(scenario, pitch_deg)
    step = math.radians(pitch_deg)
    pitch = [
        _design_response(
            "AC design loop " + loops["attitude"].polynomial, loops["attitude"], t_pitch, step
        ),
        _response("nonlinear AC loop (sampled, held thrust)", "nonlinear", t_pitch, theta, step),
    ]

    duration = max(
        _horizon(loops["position_x_guided"], 2.0, 120.0), _horizon(loops["position_x"], 2.0, 120.0)
    )
    position = []
    for guided in (True, False):
        s = step_scenario(scenario, distance, guided, duration)
        v, g, st = model_records(s)
        flight = simulate(s)
        t = flight.t
        key = "position_x_guided" if guided else "position_x"
        tag = "with guidance" if guided else "without guidance (Kg = 1)"
        position.append(
            _design_response(f"design loop {loops[key].polynomial}, {tag}", loops[key], t, distance)
        )
        try:
            lin = linearise(v, g, st.time_step, st.integrator)
            dev = np.zeros(6)
            dev[0] = -distance  # the state relative to hover at the waypoint
            xs = np.empty(len(t))
            for k in range(len(t)):
                xs[k] = distance + dev[0]
                dev = lin.step_jacobian @ dev
            position.append(_response(f"linearised loop, {tag}", "linear", t, xs, distance))
        except ScenarioError:
            pass
        position.append(
            _response(f"nonlinear simulation, {tag}", "nonlinear", t, flight.x, distance)
        )
    return {
        "pitch": pitch,
        "position": position,
        "pitch_step_deg": pitch_deg,
        "position_step": distance,
        "time_step": ts,
    }


# == 5. per-leg metrics of a flight ====================================================
@njit(cache=True)
def saturation_flags(
    states: np.ndarray, route: np.ndarray, tracked: np.ndarray, vehicle: Vehicle, gains: Gains
) -> np.ndarray:
    """(n - 1, 4) booleans: force x, force y, torque, rotor bounds engaged at each command,
    recomputed from the recorded states with the compiled controller."""
    n = states.shape[0] - 1
    flags = np.zeros((max(n, 0), 4), dtype=np.bool_)
    for k in range(n):
        s = (states[k, 0], states[k, 1], states[k, 2], states[k, 3], states[k, 4], states[k, 5])
        j = tracked[k] - 1
        c = controller(s, route[j, 0], route[j, 1], vehicle, gains)
        flags[k, 0] = c.force_x_saturated
        flags[k, 1] = c.force_y_saturated
        flags[k, 2] = c.torque_saturated
        flags[k, 3] = c.rotor_saturated
    return flags


SATURATION_NAMES = ("force_x", "force_y", "torque", "rotor")


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    length2 = float(ab @ ab)
    if length2 == 0.0:
        return np.linalg.norm(points - a, axis=1)
    s = np.clip((points - a) @ ab / length2, 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


def leg_metrics(flight, band: float = 0.05) -> list[dict[str, Any]]:
    """Metrics of each waypoint leg of a Flight.

    Leg j runs from the moment waypoint j-1 is reached (the start for j = 0) until waypoint
    j is reached (or the flight ends); its planned segment is from waypoint j-1 (or the
    start) to waypoint j, of length L, direction u. Along-track progress p = (r - a).u / L.

    - ``rise_time``: p from 10 % to 90 %, measured over the leg and the next one (the vehicle
      switches to the next waypoint 0.1 m early, so p keeps rising after the switch);
    - ``overshoot``: how far the vehicle went past the waypoint along u, beyond the planned
      path's own extent in that direction, until the next waypoint is reached (m and % of L);
    - ``settling_time``: when |1 - p| last left ``band`` (5 % of L), over the same window;
      None if it had not settled by the window's end;
    - ``tracking_error_max`` / ``_rms``: distance from the planned path (the polyline from
      the start through every waypoint) during the leg;
    - ``saturation_time``: seconds during the leg with any bound engaged (and per bound).
    Times are from the start of the leg.
    """
    from .engine import model_records

    scenario = flight.scenario
    vehicle, gains, _ = model_records(scenario)
    ts = flight.time_step
    route = flight.route
    flags = saturation_flags(
        np.ascontiguousarray(flight.state),
        np.ascontiguousarray(route),
        np.ascontiguousarray(flight.waypoint.astype(np.int32)),
        vehicle,
        gains,
    )
    last = len(flight.t) - 1
    reached = [int(k) for k in flight.waypoint_steps]
    start = np.asarray(scenario.mission.start, dtype=float)
    path = np.vstack([start, route])
    legs: list[dict[str, Any]] = []
    begin = 0
    for j in range(len(route)):
        if begin > last or (j > 0 and reached[j - 1] < 0):
            break
        a = start if j == 0 else route[j - 1]
        b = route[j]
        end = reached[j] if reached[j] >= 0 else last
        after = end
        if reached[j] >= 0 and j + 1 < len(route):
            after = reached[j + 1] if reached[j + 1] >= 0 else last
        pos = flight.position
        t_leg = flight.t[begin : after + 1]
        pos_window = pos[begin : after + 1]
        cross = np.min(
            [_segment_distance(pos[begin : end + 1], p, q) for p, q in itertools.pairwise(path)],
            axis=0,
        )
        length = float(np.linalg.norm(b - a))
        leg: dict[str, Any] = {
            "leg": j + 1,
            "from": a.tolist(),
            "to": b.tolist(),
            "length": length,
            "start_time": begin * ts,
            "reach_time": None if reached[j] < 0 else reached[j] * ts,
            "duration": (end - begin) * ts,
            "rise_time": None,
            "overshoot": None,
            "overshoot_percent": None,
            "settling_time": None,
            "tracking_error_max": float(np.max(cross)),
            "tracking_error_rms": float(np.sqrt(np.mean(cross**2))),
        }
        if length > 0.0:
            u = (b - a) / length
            progress = (pos_window - a) @ u / length
            info = step_info(t_leg, progress, initial=0.0, final=1.0, settling_band=band)
            leg["rise_time"] = info["rise_time"]
            leg["settling_time"] = info["settling_time"]
            planned_beyond = 0.0
            if j + 1 < len(route):
                planned_beyond = max(0.0, float((route[j + 1] - b) @ u))
            if reached[j] >= 0:
                beyond = float(np.max((pos[end : after + 1] - b) @ u))
                over = max(0.0, beyond - planned_beyond)
                leg["overshoot"] = over
                leg["overshoot_percent"] = 100.0 * over / length
        window = flags[begin:end]
        any_bound = window.any(axis=1) if len(window) else np.zeros(0, dtype=bool)
        leg["saturation_time"] = float(np.count_nonzero(any_bound) * ts)
        leg["saturation_time_by_bound"] = {
            name: float(np.count_nonzero(window[:, i]) * ts)
            for i, name in enumerate(SATURATION_NAMES)
        }
        legs.append(leg)
        begin = end
    return legs


# == 6. the whole analysis ==============================================================
@dataclass(frozen=True)
class Analysis:
    scenario: Any
    loops: dict[str, SecondOrderLoop]
    linearisation: Linearisation | None
    linearisation_problem: str | None
    responses: dict[str, Any]
    legs: list[dict[str, Any]]
    flight_status: str

    def separation(self) -> dict[str, float | None]:
        """Attitude vs position speed: the design loops' envelope ratio (st_PC / st_AC =
        K2 / K4), their natural-frequency ratio, and the full loop's pole ratios."""
        att = self.loops["attitude"]
        guided = [self.loops["position_x_guided"], self.loops["position_y_guided"]]
        out: dict[str, float | None] = {
            "design_settling_ratio": None,
            "design_frequency_ratio": None,
        }
        if att.stable and all(p.stable for p in guided):
            out["design_settling_ratio"] = min(
                p.envelope_settling_time() / att.envelope_settling_time() for p in guided
            )
            out["design_frequency_ratio"] = min(
                att.natural_frequency / p.natural_frequency for p in guided
            )
        if self.linearisation is not None:
            out.update(self.linearisation.separation())
        return out

    def to_dict(self) -> dict[str, Any]:
        att, pc = self.loops["attitude"], self.loops["position_x"]
        return {
            "scenario": self.scenario.name,
            "report": {
                "st_AC": att.envelope_settling_time(0.05),
                "st_PC": pc.envelope_settling_time(0.05),
                "formula": "ln(1/0.05) / (zeta wn) = 2 ln(20) / kd",
            },
            "loops": {name: loop.summary() for name, loop in self.loops.items()},
            "guidance": {
                "note": "with eq 10 the PC closes s^2 + K4 s + K3 Kg, not s^2 + K4 s + K3",
                "effective_kp": [
                    self.loops["position_x_guided"].kp,
                    self.loops["position_y_guided"].kp,
                ],
            },
            "linearisation": None if self.linearisation is None else self.linearisation.summary(),
            "linearisation_problem": self.linearisation_problem,
            "separation": self.separation(),
            "step_responses": {
                "pitch_step_deg": self.responses["pitch_step_deg"],
                "position_step": self.responses["position_step"],
                "pitch": [r.summary() for r in self.responses["pitch"]],
                "position": [r.summary() for r in self.responses["position"]],
            },
            "flight_status": self.flight_status,
            "legs": self.legs,
        }


def analyze(scenario=None, flight=None) -> Analysis:
    """Every analysis of a scenario (the seed when None); ``flight`` (its Flight) is flown
    when not given."""
    from .engine import model_records, simulate
    from .scenario import seed_scenario

    if scenario is None:
        scenario = flight.scenario if flight is not None else seed_scenario()
    if flight is None:
        flight = simulate(scenario)
    vehicle, gains, settings = model_records(scenario)
    waypoint = tuple(float(v) for v in scenario.mission.goal)
    try:
        lin, problem = (
            linearise(vehicle, gains, settings.time_step, settings.integrator, waypoint),
            None,
        )
    except ScenarioError as error:
        lin, problem = None, str(error)
    return Analysis(
        scenario=scenario,
        loops=design_loops(gains),
        linearisation=lin,
        linearisation_problem=problem,
        responses=step_responses(scenario),
        legs=leg_metrics(flight),
        flight_status=flight.status,
    )


# -- the terminal table -----------------------------------------------------------------
def _num(value: float | None, fmt: str = ".4f", unit: str = "") -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:{fmt}}{unit}"


def _complex(z: complex) -> str:
    if abs(z.imag) < 1e-12:
        return f"{z.real:+.4f}"
    return f"{z.real:+.4f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.4f}j"


def format_analysis(analysis: Analysis) -> str:
    """A readable table of the analysis for the terminal."""
    a = analysis
    lines = [f"scenario      {a.scenario.name}", ""]
    head = (
        f"{'loop':<40} {'wn':>7} {'zeta':>7} {'st report':>10} {'st 5%':>8} {'st 2%':>8} "
        f"{'rise':>7} {'overshoot':>9}"
    )
    lines += ["second-order design loops (times in s, wn in rad/s)", head, "-" * len(head)]
    rows = [("attitude (AC)", "attitude")]
    same = a.loops["position_x"] == a.loops["position_y"] or (
        a.loops["position_x"].kp == a.loops["position_y"].kp
        and a.loops["position_x"].kd == a.loops["position_y"].kd
        and a.loops["position_x_guided"].kp == a.loops["position_y_guided"].kp
    )
    if same:
        rows += [("position (PC)", "position_x"), ("position + guidance", "position_x_guided")]
    else:
        rows += [
            ("position x (PC)", "position_x"),
            ("position y (PC)", "position_y"),
            ("position x + guidance", "position_x_guided"),
            ("position y + guidance", "position_y_guided"),
        ]
    for title, key in rows:
        loop = a.loops[key]
        lines.append(
            f"{title + '  ' + loop.polynomial:<40} {_num(loop.natural_frequency):>7} "
            f"{_num(loop.damping_ratio):>7} {_num(loop.envelope_settling_time()):>10} "
            f"{_num(loop.settling_time(0.05)):>8} {_num(loop.settling_time(0.02)):>8} "
            f"{_num(loop.rise_time()):>7} {_num(loop.overshoot, '.2f', ' %'):>9}"
        )
    att, pc = a.loops["attitude"], a.loops["position_x"]
    lines.append(
        f"report        st_AC = {_num(att.envelope_settling_time())} s, "
        f"st_PC = {_num(pc.envelope_settling_time())} s: ln(1/0.05) / (zeta wn), the envelope"
    )
    lines.append("              bound, not the step response's settling time (st 5%, st 2%)")
    lines.append(
        "guidance      eq 10 gives r_cmd - r = Kg (w - r): the PC closes s^2 + K4 s + K3 Kg "
        f"(K3 Kg = {a.loops['position_x_guided'].kp:g})"
    )
    lines.append("")
    lin = a.linearisation
    if lin is None:
        lines.append(f"linearisation {a.linearisation_problem}")
    else:
        lines.append(
            f"closed loop linearised about hover at {list(lin.waypoint)} "
            f"(Ts = {lin.time_step:g} s, {'euler' if lin.integrator == EULER else 'rk4'})"
        )
        head = (
            f"  {'mode':<12} {'continuous (FD of vector field)':>32} {'log(z)/Ts (FD of step)':>26}"
        )
        lines += [head, "  " + "-" * (len(head) - 2)]
        sampled = list(lin.step_eigenvalues_continuous)
        for mode in ("attitude", "position_x", "position_y"):
            for z in lin.modes[mode]:
                near = min(sampled, key=lambda w, z=z: abs(w - z))
                sampled.remove(near)
                lines.append(f"  {mode:<12} {_complex(z):>32} {_complex(near):>26}")
        roots = ", ".join(_complex(z) for z in lin.polynomial_roots["x"])
        lines.append("  analytic     x block: roots of s^4 + K2 s^3 + K1 s^2 + K1 K4 s + K1 K3 Kg")
        lines.append(f"               = {roots}")
        lines.append(
            f"  Jacobian     max |A_fd - A_hand| = {lin.jacobian_error:.1e}, "
            f"max |Phi_fd - Phi_hand| = {lin.step_jacobian_error:.1e}; "
            f"{'stable' if lin.stable else 'UNSTABLE'} (max |z| = "
            f"{np.max(np.abs(lin.step_eigenvalues)):.6f})"
        )
    sep = a.separation()
    lines.append(
        f"separation    design: st_PC / st_AC = {_num(sep['design_settling_ratio'], '.2f')}, "
        f"wn_AC / wn_PC = {_num(sep['design_frequency_ratio'], '.2f')}"
    )
    if lin is not None:
        lines.append(
            f"              full loop: slowest attitude / fastest position pole, decay rate "
            f"{_num(sep['decay_rate_ratio'], '.2f')}, modulus {_num(sep['modulus_ratio'], '.2f')}"
        )
    lines.append("")
    r = a.responses
    head = f"{'step response':<58} {'rise':>7} {'overshoot':>9} {'st 5%':>8} {'st 2%':>8}"
    lines += [
        f"step responses (pitch command {r['pitch_step_deg']:g} deg, "
        f"position {r['position_step']:g} m in x)",
        head,
        "-" * len(head),
    ]
    for resp in r["pitch"] + r["position"]:
        m = resp.metrics
        lines.append(
            f"{resp.label[:58]:<58} {_num(m['rise_time'], '.3f'):>7} "
            f"{_num(m['overshoot_percent'], '.2f', ' %'):>9} "
            f"{_num(m['settling_time_5'], '.3f'):>8} {_num(m['settling_time_2'], '.3f'):>8}"
        )
    lines.append("")
    lines.append(
        f"legs of the flight ({a.flight_status}): reached at t [s]; rise, settling from the "
        "leg's start [s];"
    )
    lines.append("overshoot past the waypoint, tracking error from the planned path [m]; sat [s]")
    head = (
        f"{'leg':>3} {'to':>13} {'length':>7} {'reached':>8} {'rise':>6} {'overshoot':>10} "
        f"{'settle 5%':>9} {'track max':>9} {'rms':>7} {'sat':>5}"
    )
    lines += [head, "-" * len(head)]
    for leg in a.legs:
        to = f"({leg['to'][0]:g}, {leg['to'][1]:g})"
        lines.append(
            f"{leg['leg']:>3} {to:>13} {leg['length']:>7.3f} {_num(leg['reach_time'], '.2f'):>8} "
            f"{_num(leg['rise_time'], '.2f'):>6} {_num(leg['overshoot'], '.4f', ' m'):>10} "
            f"{_num(leg['settling_time'], '.2f'):>9} {leg['tracking_error_max']:>9.4f} "
            f"{leg['tracking_error_rms']:>7.4f} {leg['saturation_time']:>5.2f}"
        )
    return "\n".join(lines)


# -- figures ----------------------------------------------------------------------------
def pole_map(analysis: Analysis):
    """The s-plane: the design loops' poles, the full loop's, and log(z)/Ts of the step."""
    import matplotlib.pyplot as plt

    from . import plots  # noqa: F401  (selects the file-only backend)

    fig, ax = plt.subplots(figsize=(7, 5.5))
    design = [("attitude", "#d62728"), ("position_x_guided", "#1f77b4")]
    for key, color in design:
        poles = analysis.loops[key].poles()
        ax.plot(
            poles.real,
            poles.imag,
            "o",
            mfc="none",
            mec=color,
            ms=10,
            mew=1.5,
            label=f"design {key.replace('_x_guided', ' + guidance')}: "
            f"{analysis.loops[key].polynomial}",
        )
    lin = analysis.linearisation
    if lin is not None:
        colors = {"attitude": "#d62728", "position_x": "#1f77b4", "position_y": "#2ca02c"}
        for mode, values in lin.modes.items():
            ax.plot(
                values.real,
                values.imag,
                "x",
                color=colors[mode],
                ms=10,
                mew=2,
                label=f"full loop, {mode.replace('_', ' ')} modes",
            )
        z = lin.step_eigenvalues_continuous
        ax.plot(z.real, z.imag, "+", color="k", ms=14, mew=1, label="sampled loop, log(z)/Ts")
    ax.axvline(0.0, color="0.3", lw=1)
    ax.axhline(0.0, color="0.3", lw=1)
    ax.set_xlabel("Re(s) [1/s]")
    ax.set_ylabel("Im(s) [rad/s]")
    ax.set_title(f"{analysis.scenario.name}: closed-loop poles about hover")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def step_figure(analysis: Analysis):
    """The pitch-command step and the position step: design, linearised, nonlinear."""
    import matplotlib.pyplot as plt

    from . import plots  # noqa: F401

    r = analysis.responses
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.8))
    styles = {"design": "--", "linear": ":", "nonlinear": "-"}
    for resp in r["pitch"]:
        ax1.plot(
            resp.t,
            np.degrees(resp.y),
            styles[resp.kind],
            lw=2,
            label=resp.label,
            zorder=4 if resp.kind == "design" else 3,
        )
    step = r["pitch_step_deg"]
    for band, alpha in ((0.05, 0.12), (0.02, 0.2)):
        ax1.axhspan(step * (1 - band), step * (1 + band), color="0.5", alpha=alpha, lw=0)
    st = analysis.loops["attitude"].envelope_settling_time()
    if st is not None:
        ax1.axvline(st, color="0.3", ls="-.", lw=1, label=f"report st_AC = {st:.4f} s")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel(r"$\theta$ [deg]")
    ax1.set_title(f"Pitch-command step of {step:g} deg")
    ax1.legend(fontsize=8, loc="lower right")
    ax1.grid(True, alpha=0.3)
    colors = {"with": "#1f77b4", "without": "#ff7f0e"}
    for resp in r["position"]:
        color = colors["without" if "without" in resp.label else "with"]
        ax2.plot(
            resp.t,
            resp.y,
            styles[resp.kind],
            color=color,
            lw=1.8 if resp.kind != "linear" else 2.5,
            zorder=3 if resp.kind == "linear" else 2,
            label=resp.label,
        )
    d = r["position_step"]
    for band, alpha in ((0.05, 0.12), (0.02, 0.2)):
        ax2.axhspan(d * (1 - band), d * (1 + band), color="0.5", alpha=alpha, lw=0)
    st = analysis.loops["position_x"].envelope_settling_time()
    if st is not None:
        ax2.axvline(st, color="0.3", ls="-.", lw=1, label=f"report st_PC = {st:.4f} s")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("x [m]")
    ax2.set_title(f"Position step of {d:g} m (x)")
    ax2.legend(fontsize=7, loc="lower right")
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def save_analysis(analysis: Analysis, folder: str | Path, plots: bool = True) -> Path:
    """analysis.json (and poles.png, step_responses.png) in an atomic folder."""
    import matplotlib.pyplot as plt

    from .output import atomic_folder, write_json

    with atomic_folder(folder) as staging:
        write_json(staging / "analysis.json", analysis.to_dict())
        if plots:
            for name, make in (("poles.png", pole_map), ("step_responses.png", step_figure)):
                fig = make(analysis)
                fig.savefig(staging / name, dpi=120)
                plt.close(fig)
    return Path(folder)
