"""mav2d.analysis against independent facts: the report's numbers, scipy.signal, the
block-diagram algebra of the cascade, and the reference model of tests/reference_model.py."""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest
from scipy import signal

from mav2d import engine, seed_scenario, simulate
from mav2d.analysis import (
    SecondOrderLoop,
    analyze,
    controller_jacobian,
    design_loops,
    format_analysis,
    leg_metrics,
    linearise,
    plant_jacobians,
    step_info,
)
from mav2d.cli import main
from mav2d.engine import model_records
from mav2d.errors import ScenarioError
from mav2d.integrators import EULER, RK4
from tests import reference_model as ref


@pytest.fixture(scope="module")
def seed():
    return seed_scenario()


@pytest.fixture(scope="module")
def records(seed):
    return model_records(seed)


@pytest.fixture(scope="module")
def seed_analysis(seed):
    return analyze(seed)


# -- the report's settling times and the exact ones -------------------------------------
def test_report_settling_times_to_four_decimals(records):
    loops = design_loops(records[1])
    assert round(loops["attitude"].envelope_settling_time(), 4) == 1.9972
    assert round(loops["position_x"].envelope_settling_time(), 4) == 7.4893
    # the same number from its textbook form ln(1/0.05) / (zeta wn)
    zeta, wn = 3.0 / (2.0 * math.sqrt(6.0)), math.sqrt(6.0)
    assert loops["attitude"].envelope_settling_time() == pytest.approx(
        math.log(20.0) / (zeta * wn), rel=1e-14
    )


@functools.cache
def _scipy_step(kd, kp, t_end, n=80_001):
    t = np.linspace(0.0, t_end, n)
    _, y = signal.step(([kp], [1.0, kd, kp]), T=t)
    return t, y


@pytest.mark.parametrize(
    ("kd", "kp", "t_end"),
    [
        (3.0, 6.0, 12.0),  # AC of the seed
        (0.8, 0.2, 40.0),  # PC of the seed
        (0.8, 0.3, 40.0),  # PC with guidance
        (0.4, 4.0, 60.0),  # lightly damped: many oscillations before settling
        (3.0, 2.0, 30.0),  # overdamped
        (2.0, 1.0, 30.0),  # critically damped
    ],
)
@pytest.mark.parametrize("band", [0.05, 0.02])
def test_exact_settling_time_brackets_scipy_step(kd, kp, t_end, band):
    loop = SecondOrderLoop("test", kp, kd)
    t, y = _scipy_step(kd, kp, t_end)
    outside = np.nonzero(np.abs(y - 1.0) > band)[0][-1]
    assert t[outside] <= loop.settling_time(band) <= t[outside + 1]


def test_exact_settling_times_of_the_seed(records):
    loops = design_loops(records[1])
    assert loops["attitude"].settling_time(0.05) == pytest.approx(2.12, abs=0.005)
    assert loops["attitude"].settling_time(0.02) == pytest.approx(2.44, abs=0.005)
    assert loops["position_x"].settling_time(0.05) == pytest.approx(8.89, abs=0.005)
    assert loops["position_x"].settling_time(0.02) == pytest.approx(10.37, abs=0.005)


@pytest.mark.parametrize(("kd", "kp"), [(3.0, 6.0), (0.8, 0.3), (0.4, 4.0), (3.0, 2.0)])
def test_rise_overshoot_peak_against_a_sampled_scipy_step(kd, kp):
    loop = SecondOrderLoop("test", kp, kd)
    t, y = _scipy_step(kd, kp, 40.0)
    dt = t[1] - t[0]
    k = int(np.argmax(y))
    assert loop.overshoot == pytest.approx(max(0.0, 100 * (y[k] - 1.0)), abs=1e-4)
    if loop.peak_time is not None:
        assert loop.peak_time == pytest.approx(t[k], abs=dt)
    first = [t[np.nonzero(y >= level)[0][0]] for level in (0.1, 0.9)]
    assert loop.rise_time() == pytest.approx(first[1] - first[0], abs=2 * dt)
    # and the analytic response itself
    np.testing.assert_allclose(loop.step_response(t), y, atol=1e-9)


def test_unstable_loops_have_no_settling_time():
    assert SecondOrderLoop("undamped", 6.0, 0.0).settling_time() is None
    assert SecondOrderLoop("no stiffness", 0.0, 3.0).envelope_settling_time() is None
    with pytest.raises(ValueError):
        SecondOrderLoop("x", 1.0, 1.0).settling_time(1.5)


# -- step_info on sampled data ----------------------------------------------------------
def test_step_info_first_order_lag():
    t = np.linspace(0.0, 20.0, 200_001)
    y = 2.0 * (1.0 - np.exp(-t / 0.5))  # a step of 2 through 1 / (0.5 s + 1)
    info = step_info(t, y, initial=0.0, final=2.0, settling_band=0.02)
    assert info["rise_time"] == pytest.approx(0.5 * math.log(9.0), abs=1e-6)
    assert info["settling_time"] == pytest.approx(0.5 * math.log(50.0), abs=1e-6)
    assert info["overshoot_percent"] == 0.0


def test_step_info_not_settled_and_flat():
    t = np.linspace(0.0, 1.0, 11)
    assert step_info(t, t, final=2.0)["settling_time"] is None
    assert step_info(t, np.zeros(11))["rise_time"] is None


# -- linearisation about hover ----------------------------------------------------------
def _block_diagram_polynomial(gains):
    """1 + L = 0 for L = (K3 Kg + K4 s)/g * g/s^2 * K1/(s^2 + K2 s + K1): the outer x loop
    closed around the attitude loop, written from the block diagram, not from A."""
    k1, k2 = gains.attitude_kp, gains.attitude_kd
    outer = np.polymul([1.0, 0.0, 0.0], [1.0, k2, k1])  # s^2 (s^2 + K2 s + K1)
    num = k1 * np.array([gains.position_kd_x, gains.position_kp_x * gains.guidance_gain_x])
    return np.polyadd(outer, num)


def _sort(z):
    z = np.asarray(z, dtype=complex)
    return z[np.lexsort((z.imag, z.real))]


def test_linearised_eigenvalues_match_the_block_diagram(records):
    vehicle, gains, settings = records
    lin = linearise(vehicle, gains, settings.time_step, settings.integrator, (3.5, 2.5))
    expected = np.concatenate(
        [
            np.roots(_block_diagram_polynomial(gains)),
            np.roots([1.0, gains.position_kd_y, gains.position_kp_y * gains.guidance_gain_y]),
        ]
    )
    np.testing.assert_allclose(_sort(lin.eigenvalues), _sort(expected), atol=1e-7)
    # the seed's numbers, to the 4 decimals printed
    att = lin.modes["attitude"]
    np.testing.assert_allclose(sorted(att.imag), [-1.5734, 1.5734], atol=5e-5)
    np.testing.assert_allclose(att.real, [-0.9326, -0.9326], atol=5e-5)
    assert lin.jacobian_error < 1e-7
    assert lin.step_jacobian_error < 1e-7


def _reference_jacobians(q, w, h):
    """Finite differences of the independent reference model's closed loop."""
    hover = np.array([w[0], w[1], 0.0, 0.0, 0.0, 0.0])

    def rate(s):
        _, f1, f2, _, _ = ref.controller(tuple(s), w, q)
        return np.array(ref.derivatives(tuple(s), f1, f2, q))

    def step(s):
        _, f1, f2, _, _ = ref.controller(tuple(s), w, q)
        return np.array(ref.rk4_step(tuple(s), f1, f2, h, q))

    cols_a, cols_phi = [], []
    for i in range(6):
        d = np.zeros(6)
        d[i] = 1e-6
        cols_a.append((rate(hover + d) - rate(hover - d)) / 2e-6)
        cols_phi.append((step(hover + d) - step(hover - d)) / 2e-6)
    return np.column_stack(cols_a), np.column_stack(cols_phi)


def test_jacobians_match_the_reference_model(records):
    vehicle, gains, settings = records
    w = (3.5, 2.5)
    lin = linearise(vehicle, gains, settings.time_step, RK4, w)
    a_ref, phi_ref = _reference_jacobians(ref.normalise_params(ref.seed_params()), w, 0.01)
    np.testing.assert_allclose(lin.jacobian, a_ref, atol=1e-7)
    np.testing.assert_allclose(lin.step_jacobian, phi_ref, atol=1e-7)


def test_sampled_loop_matches_the_exact_zoh_discretisation(records):
    """RK4 over one hold of the linear plant is exp(A Ts) to O(Ts^5): scipy's ZOH of the
    plant, closed with the controller gain, has the same eigenvalues to ~1e-10."""
    vehicle, gains, _ = records

    a, b = plant_jacobians(vehicle)
    ad, bd, *_ = signal.cont2discrete((a, b, np.eye(6), np.zeros((6, 2))), 0.01, "zoh")
    z_exact = np.linalg.eigvals(ad + bd @ controller_jacobian(vehicle, gains))
    lin = linearise(vehicle, gains, 0.01, RK4)
    np.testing.assert_allclose(_sort(lin.step_eigenvalues), _sort(z_exact), atol=1e-9)
    # the hold delays the loop a little: log(z)/Ts is near, not on, the continuous poles
    gap = np.abs(_sort(lin.step_eigenvalues_continuous) - _sort(lin.eigenvalues))
    assert 1e-4 < gap.max() < 0.05


def test_euler_step_jacobian(records):
    vehicle, gains, _ = records
    lin = linearise(vehicle, gains, 0.01, EULER)
    assert lin.step_jacobian_error < 1e-7
    np.testing.assert_allclose(lin.step_jacobian, np.eye(6) + 0.01 * lin.jacobian, atol=1e-7)


def test_separation_ratios(seed_analysis):
    sep = seed_analysis.separation()
    assert sep["design_settling_ratio"] == pytest.approx(3.0 / 0.8)  # K2 / K4
    assert sep["design_frequency_ratio"] == pytest.approx(math.sqrt(6.0 / 0.3))
    roots = np.roots(_block_diagram_polynomial(model_records(seed_scenario())[1]))
    fast, slow = roots[np.abs(roots) > 1.0], roots[np.abs(roots) < 1.0]
    assert sep["decay_rate_ratio"] == pytest.approx(
        min(-fast.real) / max(-slow.real.max(), 0.4), rel=1e-6
    )


def test_hover_that_is_not_an_equilibrium_is_reported(seed):
    heavy = seed.replace({"vehicle.rotor_force_min": 6.0})  # 2 fmin > m g: Fy saturates
    v, g, s = model_records(heavy)
    with pytest.raises(ScenarioError, match="hover"):
        linearise(v, g, s.time_step, s.integrator)


# -- step responses: linear loops beside the nonlinear simulation ------------------------
def test_nonlinear_steps_follow_the_linear_loops(seed_analysis):
    r = seed_analysis.responses
    design, nonlinear = r["pitch"]
    assert nonlinear.kind == "nonlinear"
    # a 5 deg pitch step: the sampled nonlinear AC loop is the design loop to a few %
    np.testing.assert_allclose(nonlinear.y, design.y, atol=0.03 * nonlinear.step)
    for name in ("settling_time_5", "settling_time_2", "rise_time"):
        assert nonlinear.metrics[name] == pytest.approx(design.metrics[name], rel=0.03)
    by_label = {x.label: x for x in r["position"]}
    for tag in ("with guidance", "without guidance (Kg = 1)"):
        lin = by_label[f"linearised loop, {tag}"]
        sim = by_label[f"nonlinear simulation, {tag}"]
        # a 1 m step keeps the pitch under 2 deg: the linearisation holds to < 1 mm
        assert np.max(np.abs(lin.y - sim.y)) < 1e-3
        assert sim.y[-1] == pytest.approx(1.0, abs=1e-3)


# -- per-leg metrics ----------------------------------------------------------------------
def test_first_leg_is_the_guided_vertical_design_loop(seed):
    """Leg 1 is straight up from rest, and leg 2 keeps y = 2.5 as the command, so over both
    legs y(t) is the step response of s^2 + K4 s + K3 Kg (sampled at Ts)."""
    flight = simulate(seed)
    legs = leg_metrics(flight)
    assert [leg["reach_time"] for leg in legs] == pytest.approx([4.98, 9.62, 14.60, 19.25, 24.24])
    loop = SecondOrderLoop("y", 0.2 * 1.5, 0.8)
    first = legs[0]
    assert first["rise_time"] == pytest.approx(loop.rise_time(), abs=0.02)
    assert first["overshoot"] == pytest.approx(loop.overshoot / 100.0, abs=2e-3)
    assert first["settling_time"] == pytest.approx(loop.settling_time(0.05), abs=0.05)
    assert first["tracking_error_max"] == 0.0  # x never moves off 0.5
    assert all(leg["saturation_time"] == 0.0 for leg in legs)
    assert legs[-1]["settling_time"] is None or legs[-1]["settling_time"] <= 24.24


def test_leg_saturation_times_add_up_to_the_engine_counts(seed):
    hard = seed.replace({"control.position_kp": [4.0, 4.0], "simulation.max_time": 30.0})
    flight = simulate(hard)
    legs = leg_metrics(flight)
    ts = flight.time_step
    stats = flight.stats
    totals = {
        "force_x": stats[engine.SATURATED_FORCE_X],
        "force_y": stats[engine.SATURATED_FORCE_Y],
        "torque": stats[engine.SATURATED_TORQUE],
        "rotor": stats[engine.SATURATED_ROTOR],
    }
    assert totals["force_x"] > 0  # the point of the scenario
    for name, count in totals.items():
        assert sum(leg["saturation_time_by_bound"][name] for leg in legs) == pytest.approx(
            count * ts
        )


# -- the command ----------------------------------------------------------------------------
def test_cli_analyze_seed(tmp_path, capsys):
    out = tmp_path / "an"
    assert main(["analyze", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "st_AC = 1.9972 s" in text
    assert "st_PC = 7.4893 s" in text
    for value in ("2.1217", "2.4351", "8.8904", "10.3742", "-0.9326", "1.5734", "1.64"):
        assert value in text
    data = json.loads((out / "analysis.json").read_text())
    assert round(data["report"]["st_AC"], 4) == 1.9972
    assert data["linearisation"]["stable"] is True
    assert len(data["legs"]) == 5
    assert (out / "poles.png").stat().st_size > 0
    assert (out / "step_responses.png").stat().st_size > 0


def test_cli_analyze_bad_scenario(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[control]\nattitude_kp = -1.0\n")
    out = tmp_path / "an"
    assert main(["analyze", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "control.attitude_kp" in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_analysis_without_hover_equilibrium(seed):
    heavy = seed.replace({"vehicle.rotor_force_min": 6.0, "simulation.max_time": 5.0})
    a = analyze(heavy)
    assert a.linearisation is None and "hover" in a.linearisation_problem
    assert "cannot linearise" in format_analysis(a)
    assert a.to_dict()["linearisation"] is None
