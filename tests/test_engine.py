"""The closed loop: the seed flight's published figures, every outcome, exactness of the
clearance bookkeeping, determinism."""

import math

import numpy as np
import pytest

import mav2d
from mav2d.world import clearance_series


def test_seed_flight_reproduces_the_published_figures(seed_flight):
    s = seed_flight.summary()
    assert s["status"] == "reached"
    assert s["steps"] == 2424
    assert s["arrival_time"] == pytest.approx(24.24)
    assert s["waypoint_times"] == pytest.approx([4.98, 9.62, 14.60, 19.25, 24.24])
    assert round(s["max_pitch_deg"], 4) == 2.2808
    assert round(s["max_pitch_command_deg"], 4) == 2.6408
    assert round(min(s["rotor_force_min"]), 4) == 4.7541
    assert round(max(s["rotor_force_max"]), 4) == 5.0569
    assert s["saturation_steps"] == {"force_x": 0, "force_y": 0, "torque": 0, "rotor": 0}
    assert round(s["min_clearance"], 4) == 0.2619
    assert round(s["path_length"], 4) == 5.7734
    # the report: "the pitch angle maximum value was of only 3 degrees"
    assert s["max_pitch_deg"] < 3.0


def test_seed_ends_inside_the_goal_circle(seed_flight, seed):
    goal = np.array(seed.mission.goal)
    assert np.linalg.norm(seed_flight.position[-1] - goal) < seed.simulation.waypoint_radius
    assert np.linalg.norm(seed_flight.position[-2] - goal) >= seed.simulation.waypoint_radius


def test_rows_are_states_at_k_ts_and_the_command_applied(seed_flight, seed):
    f = seed_flight
    assert len(f.t) == f.steps + 1 == f.state.shape[0]
    assert f.t[100] == 100 * seed.simulation.time_step
    assert np.all(np.isnan(f.commands[-1])) and not np.any(np.isnan(f.commands[:-1]))
    # integrating row k's state with row k's rotor forces gives row k+1
    from mav2d.engine import model_records
    from mav2d.integrators import rk4_step

    vehicle = model_records(seed)[0]
    for k in (0, 500, 1337, f.steps - 1):
        nxt = rk4_step(tuple(f.state[k]), f.f1[k], f.f2[k], vehicle, 0.01)
        assert np.array_equal(np.array(nxt), f.state[k + 1])
    # the waypoint column is the 1-based route index tracked, advancing one at a time
    assert f.waypoint[0] == 1 and f.waypoint[-1] == len(f.route)
    assert set(np.diff(f.waypoint)) <= {0, 1}


def test_min_clearance_equals_the_full_check_over_every_row(seed_flight, seed):
    """The engine skips obstacles whose distance bound stays above the running minimum;
    that must give exactly the minimum of the full per-row computation."""
    full = seed_flight.clearance()
    assert full.shape == seed_flight.t.shape
    assert seed_flight.summary()["min_clearance"] == full.min()


def test_clearance_bookkeeping_exact_on_a_close_pass(seed):
    # the route hugs the first obstacle's corner: contact is within millimetres
    s = seed.replace(
        {"mission.waypoints": [[0.5, 2.32], [1.72, 2.32]], "mission.goal": [1.72, 0.5]}
    )
    f = mav2d.simulate(s)
    assert f.summary()["min_clearance"] == f.clearance().min()


def test_collision_outcome_stops_at_first_contact(seed):
    s = seed.replace({"mission.waypoints": [], "mission.goal": [3.5, 1.5]})  # through obstacle 1
    f = mav2d.simulate(s)
    assert f.status == "collision"
    clear = f.clearance()
    assert clear[-1] == 0.0 and np.all(clear[:-1] > 0.0)
    assert f.summary()["min_clearance"] == 0.0
    assert f.collision_time == pytest.approx(f.duration)
    assert f.arrival_time is None


def test_collision_continue_flies_on(seed):
    s = seed.replace(
        {"mission.waypoints": [], "mission.goal": [3.5, 1.5], "simulation.on_collision": "continue"}
    )
    f = mav2d.simulate(s)
    assert f.status == "reached"
    assert f.collision_time is not None and f.collision_time < f.duration
    assert f.summary()["min_clearance"] == 0.0


def test_wall_collision(seed):
    s = seed.replace({"mission.waypoints": [], "mission.goal": [0.05, 1.5]})
    f = mav2d.simulate(s)
    assert f.status == "collision"
    from mav2d.dynamics import rotor_positions

    def beyond_wall(k):
        ax, ay, bx, by = rotor_positions(f.x[k], f.y[k], f.theta[k], 0.2)
        return min(ax, bx) <= 0.0

    assert beyond_wall(-1) and not beyond_wall(-2)


def test_timeout_outcome(seed):
    s = seed.replace({"simulation.max_time": 60.0, "control.position_kp": 0.0})
    f = mav2d.simulate(s)
    assert f.status == "timeout"
    assert f.steps == 6000 and len(f.t) == 6001  # also exercises telemetry buffer growth
    assert f.duration == pytest.approx(60.0)
    assert f.summary()["waypoint_times"] == [None] * 5


def test_diverged_outcome(seed):
    # Euler at Ts = 0.01 with K1 = 1e4 is unstable (|z| = sqrt(1 + Ts^2 K1) > 1), and a tiny
    # inertia lets the saturated torque spin the vehicle past the 1e6 limit.
    s = seed.replace(
        {
            "vehicle.inertia": 1e-6,
            "control.attitude_kp": 1e4,
            "control.attitude_kd": 0.0,
            "simulation.integrator": "euler",
            "mission.initial_pitch_deg": 1.0,
            "simulation.on_collision": "continue",
        }
    )
    f = mav2d.simulate(s)
    assert f.status == "diverged"
    assert np.max(np.abs(f.state[-1])) > 1e6
    assert np.all(np.abs(f.state[-2]) <= 1e6)


def test_goal_is_not_repeated_when_it_is_the_last_waypoint(seed):
    s = seed.replace({"mission.waypoints": [[0.5, 2.5], [3.5, 2.5]]})
    assert len(s.route) == 2
    s2 = seed.replace({"mission.waypoints": [[0.5, 2.5]]})
    assert s2.route.tolist() == [[0.5, 2.5], [3.5, 2.5]]


def test_same_scenario_same_numbers(seed):
    a, b = mav2d.simulate(seed), mav2d.simulate(seed)
    assert np.array_equal(a.state, b.state)
    assert np.array_equal(a.commands, b.commands, equal_nan=True)
    assert a.summary() == b.summary()


def test_clearance_series_matches_shapely_on_the_seed(seed_flight, seed):
    from shapely.geometry import LineString, box

    obstacles = [box(*o.bounds) for o in seed.obstacles]
    walls = box(*seed.arena.bounds).exterior
    arena, vertices, offsets = seed.world().kernel_arrays()
    rows = np.linspace(0, seed_flight.steps, 40).astype(int)
    ours = clearance_series(seed_flight.state[rows], 0.2, arena, vertices, offsets)
    for value, k in zip(ours, rows, strict=True):
        x, y, th = seed_flight.x[k], seed_flight.y[k], seed_flight.theta[k]
        c, s = 0.2 * math.cos(th), -0.2 * math.sin(th)
        seg = LineString([(x - c, y - s), (x + c, y + s)])
        expected = min([seg.distance(o) for o in obstacles] + [seg.distance(walls)])
        assert value == pytest.approx(expected, abs=1e-12)


def test_a_recorded_flight_beyond_the_memory_budget_is_refused(seed):
    from mav2d.engine import TELEMETRY_BUDGET_BYTES, TELEMETRY_ROW_BYTES

    rows = TELEMETRY_BUDGET_BYTES // TELEMETRY_ROW_BYTES
    s = seed.replace({"simulation.max_time": 2 * rows * 0.01})
    with pytest.raises(mav2d.ScenarioError, match=r"^simulation\.max_time: .*GiB"):
        mav2d.simulate(s)
    # within the budget, a long limit is no obstacle to a flight that ends early
    ok = seed.replace({"simulation.max_time": 0.5 * rows * 0.01})
    assert mav2d.simulate(ok).steps == 2424
