"""mav2d's telemetry against an independent plain-Python implementation of SPEC.md
(tests/reference_model.py), to 1e-9 in every state column, on scenarios that exercise
every bound and outcome."""

import numpy as np
import pytest

import mav2d
from tests.reference_model import reference_flight


def reference_params(s: mav2d.Scenario) -> dict:
    v, c, sim, m = s.vehicle, s.control, s.simulation, s.mission
    return {
        "mass": v.mass,
        "arm_length": v.arm_length,
        "inertia": v.inertia,
        "gravity": s.environment.gravity,
        "rotor_force_min": v.rotor_force_min,
        "rotor_force_max": v.rotor_force_max,
        "max_tilt_deg": v.max_tilt_deg,
        "attitude_kp": c.attitude_kp,
        "attitude_kd": c.attitude_kd,
        "position_kp": c.position_kp,
        "position_kd": c.position_kd,
        "guidance_gain": c.guidance_gain,
        "time_step": sim.time_step,
        "max_time": sim.max_time,
        "integrator": sim.integrator,
        "waypoint_radius": sim.waypoint_radius,
        "on_collision": sim.on_collision,
        "arena": s.arena.bounds,
        "obstacles": [o.vertices().tolist() for o in s.obstacles],
        "start": m.start,
        "route": s.route.tolist(),
        "initial_velocity": m.initial_velocity,
        "initial_pitch_deg": m.initial_pitch_deg,
        "initial_rate_deg_s": m.initial_rate_deg_s,
    }


CASES = {
    "seed": {},
    "euler": {"simulation.integrator": "euler"},
    # big gains and a small tilt: the Fx box, the torque bound and the rotor clip engage
    "saturating": {
        "control.position_kp": [8.0, 8.0],
        "control.position_kd": [3.0, 3.0],
        "control.attitude_kp": 400.0,
        "control.attitude_kd": 40.0,
        "vehicle.max_tilt_deg": 10.0,
        "vehicle.rotor_force_max": 5.3,
        "obstacles": [],
        "arena.bounds": [-3.0, -3.0, 7.0, 6.0],
    },
    "colliding": {"mission.waypoints": [], "mission.goal": [3.5, 1.5]},
    "timeout": {"simulation.max_time": 7.5, "mission.initial_pitch_deg": 5.0},
    "tilted_start": {
        "mission.initial_velocity": [0.4, -0.3],
        "mission.initial_pitch_deg": -8.0,
        "mission.initial_rate_deg_s": 30.0,
        "simulation.time_step": 0.02,
        "obstacles": [{"polygon": [[1.6, 0.6], [2.6, 0.9], [2.0, 1.3]]}],
    },
}


@pytest.mark.parametrize("case", list(CASES))
def test_telemetry_matches_the_reference(seed, case):
    scenario = seed.replace(CASES[case])
    ours = mav2d.simulate(scenario)
    ref = reference_flight(reference_params(scenario))
    assert ours.status == ref["status"]
    assert ours.steps == ref["steps"]
    np.testing.assert_allclose(ours.t, ref["t"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.state, ref["state"], rtol=0, atol=1e-9)
    for k, name in enumerate(("theta_cmd", "f1", "f2", "tau", "fc")):
        np.testing.assert_allclose(ours.commands[:, k], ref[name], rtol=0, atol=1e-9)
    assert np.array_equal(ours.waypoint, ref["waypoint"])
    times = [t for t in ours.waypoint_times]
    assert [t is None for t in times] == [t is None for t in ref["waypoint_times"]]
    assert ours.summary()["min_clearance"] == pytest.approx(ref["min_clearance"], abs=1e-9)


def test_the_saturating_case_really_saturates(seed):
    f = mav2d.simulate(seed.replace(CASES["saturating"]))
    s = f.summary()["saturation_steps"]
    assert f.status == "reached"
    assert min(s.values()) > 0, s
