"""Sanity tests of the oracle itself (tests/reference_model.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

try:  # tests/ on sys.path (rootdir-relative import, no tests/__init__.py)
    from reference_model import (
        clearance,
        controller,
        derivatives,
        normalise_params,
        reference_flight,
        rk4_step,
        seed_params,
        segment_arena_clearance,
        segment_polygon_distance,
    )
except ImportError:  # tests is a package
    from tests.reference_model import (
        clearance,
        controller,
        derivatives,
        normalise_params,
        reference_flight,
        rk4_step,
        seed_params,
        segment_arena_clearance,
        segment_polygon_distance,
    )


@pytest.fixture(scope="module")
def seed_flight():
    return reference_flight(seed_params())


def test_hover_stays_hover():
    p = seed_params()
    p.update(start=(2.0, 0.5), route=[(2.0, 0.5)], waypoint_radius=0.0, max_time=3.0)
    out = reference_flight(p)
    assert out["status"] == "timeout"
    assert out["steps"] == 300
    s0 = np.array([2.0, 0.5, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(out["state"], np.tile(s0, (301, 1)))
    mg2 = p["mass"] * p["gravity"] / 2
    np.testing.assert_allclose(out["f1"][:-1], mg2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["f2"][:-1], mg2, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out["tau"][:-1], 0.0)
    np.testing.assert_array_equal(out["theta_cmd"][:-1], 0.0)
    assert out["waypoint_times"] == [None]


def test_seed_flight_published_figures(seed_flight):
    out = seed_flight
    assert out["status"] == "reached"
    assert out["steps"] == 2424
    np.testing.assert_allclose(
        out["waypoint_times"], [4.98, 9.62, 14.60, 19.25, 24.24], rtol=0, atol=1e-9
    )
    theta = out["state"][:, 4]
    assert math.degrees(np.max(np.abs(theta))) == pytest.approx(2.2808, abs=5e-5)
    assert math.degrees(np.nanmax(np.abs(out["theta_cmd"]))) == pytest.approx(2.6408, abs=5e-5)
    forces = np.concatenate([out["f1"][:-1], out["f2"][:-1]])
    assert forces.min() == pytest.approx(4.7541, abs=5e-5)
    assert forces.max() == pytest.approx(5.0569, abs=5e-5)
    assert out["min_clearance"] == pytest.approx(0.2619, abs=5e-5)
    assert out["path_length"] == pytest.approx(5.7734, abs=5e-5)
    # the closest approach is to the second obstacle
    q = normalise_params(seed_params())
    q2 = dict(q, obstacles=[q["obstacles"][1]], arena=(-1e9, -1e9, 1e9, 1e9))
    c2 = min(clearance(s[0], s[1], s[4], q2) for s in out["state"])
    assert c2 == pytest.approx(out["min_clearance"], abs=1e-15)


def test_seed_flight_no_bound_engages(seed_flight):
    out = seed_flight
    q = normalise_params(seed_params())
    fmin, fmax = q["fmin"], q["fmax"]
    f1, f2 = out["f1"][:-1], out["f2"][:-1]
    assert np.all((f1 > fmin) & (f1 < fmax) & (f2 > fmin) & (f2 < fmax))
    tau_max = (out["fc"][:-1] - 2 * fmin) * q["l"]
    assert np.all(np.abs(out["tau"][:-1]) < tau_max)
    # unsaturated allocation: f1 - f2 = tau / l and f1 + f2 = fc
    np.testing.assert_allclose(f1 - f2, out["tau"][:-1] / q["l"], atol=1e-12)
    np.testing.assert_allclose(f1 + f2, out["fc"][:-1], atol=1e-12)


def test_telemetry_layout(seed_flight):
    out = seed_flight
    n = out["steps"] + 1
    assert out["state"].shape == (n, 6)
    for key in ("t", "theta_cmd", "f1", "f2", "tau", "fc", "waypoint"):
        assert out[key].shape == (n,)
    np.testing.assert_array_equal(out["t"], np.arange(n) * 0.01)
    for key in ("theta_cmd", "f1", "f2", "tau", "fc"):
        assert np.isnan(out[key][-1])
        assert np.all(np.isfinite(out[key][:-1]))
    wp = out["waypoint"]
    assert wp[0] == 1 and wp[-1] == 5
    assert np.all(np.diff(wp) >= 0) and np.all(np.diff(wp) <= 1)
    # waypoint j is tracked from the row after waypoint j-1 was reached
    for j, tj in enumerate(out["waypoint_times"][:-1], start=1):
        k = round(tj / 0.01)
        assert wp[k - 1] == j and wp[k] == j + 1
    # each row's command is the controller applied to that row's state
    q = normalise_params(seed_params())
    for k in (0, 1, 500, 1234, n - 2):
        cmd = controller(tuple(out["state"][k]), q["route"][wp[k] - 1], q)
        got = [out[key][k] for key in ("theta_cmd", "f1", "f2", "tau", "fc")]
        np.testing.assert_array_equal(got, cmd)


def test_euler_close_to_rk4(seed_flight):
    p = seed_params()
    p["integrator"] = "euler"
    out = reference_flight(p)
    assert out["status"] == "reached"
    assert abs(out["steps"] - seed_flight["steps"]) <= 5
    n = min(out["steps"], seed_flight["steps"]) + 1
    dr = out["state"][:n, :2] - seed_flight["state"][:n, :2]
    assert np.max(np.abs(dr)) < 2e-2


def test_rk4_matches_dop853_with_held_controls():
    solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp
    p = seed_params()
    q = normalise_params(p)
    out = reference_flight(p)
    s = tuple(out["state"][0])
    for k in range(400):
        _, f1, f2, _, _ = controller(s, q["route"][out["waypoint"][k] - 1], q)

        def rhs(_t, y, f1=f1, f2=f2):
            return derivatives(y, f1, f2, q)

        sol = solve_ivp(rhs, (0.0, q["Ts"]), s, method="DOP853", rtol=1e-13, atol=1e-14)
        s = tuple(sol.y[:, -1])
        assert np.max(np.abs(np.array(s) - out["state"][k + 1])) < 1e-11


def test_rk4_step_is_exact_for_constant_acceleration():
    q = normalise_params(seed_params())
    s0 = (1.0, 1.0, 0.3, -0.2, 0.0, 0.0)
    f = 0.6 * q["m"] * q["g"]
    s1 = rk4_step(s0, f, f, 0.5, q)
    ay = 2 * f / q["m"] - q["g"]
    assert s1[0] == pytest.approx(1.0 + 0.3 * 0.5)
    assert s1[1] == pytest.approx(1.0 - 0.2 * 0.5 + 0.5 * ay * 0.25)
    assert s1[3] == pytest.approx(-0.2 + ay * 0.5)


def test_collision_stop_and_continue():
    p = seed_params()
    p["route"] = [(2.0, 1.5)]  # straight through the first obstacle
    out = reference_flight(p)
    assert out["status"] == "collision"
    assert out["min_clearance"] == 0.0
    assert out["waypoint_times"] == [None]
    q = normalise_params(p)
    last = out["state"][-1]
    assert clearance(last[0], last[1], last[4], q) == 0.0
    before = out["state"][-2]
    assert clearance(before[0], before[1], before[4], q) > 0.0

    p["on_collision"] = "continue"
    p["max_time"] = 20.0
    out2 = reference_flight(p)
    assert out2["collided"]
    assert out2["first_collision_time"] == pytest.approx(out["steps"] * 0.01)
    assert out2["status"] == "reached"
    np.testing.assert_array_equal(out2["state"][: out["steps"] + 1], out["state"])


def test_arena_border_collision():
    p = seed_params()
    p.update(start=(0.5, 0.5), route=[(-1.0, 0.5)], obstacles=[])
    out = reference_flight(p)
    assert out["status"] == "collision"
    x_left = out["state"][-1, 0] - p["arm_length"] * math.cos(out["state"][-1, 4])
    assert x_left <= 0.0


def test_timeout_and_diverged():
    p = seed_params()
    p["max_time"] = 3.0
    out = reference_flight(p)
    assert out["status"] == "timeout"
    assert out["steps"] == 300
    assert out["t"][-1] >= 3.0

    p = seed_params()
    p["initial_velocity"] = (math.nan, 0.0)
    out = reference_flight(p)
    assert out["status"] == "diverged"
    assert out["steps"] == 1
    assert math.isfinite(out["min_clearance"])


def test_geometry_against_shapely():
    shapely = pytest.importorskip("shapely")
    from shapely.geometry import LineString, Polygon, box

    rng = np.random.default_rng(1234)
    polys = [
        [(1.0, 1.0), (1.0, 2.0), (1.5, 2.0), (1.5, 1.0)],
        [(0.0, 0.0), (2.0, 0.0), (2.0, 0.5), (0.5, 0.5), (0.5, 2.0), (0.0, 2.0)],  # L shape
        [(2.0, 2.0), (3.0, 2.2), (2.4, 2.9)],
    ]
    arena = (0.0, 0.0, 4.0, 3.0)
    arena_box = box(*arena)
    for _ in range(3000):
        a = tuple(rng.uniform(-0.5, 4.5, 2))
        b = tuple(np.array(a) + rng.uniform(-0.6, 0.6, 2))
        line = LineString([a, b])
        for poly in polys:
            want = line.distance(Polygon(poly))
            assert segment_polygon_distance(a, b, poly) == pytest.approx(want, abs=1e-12)
        want = arena_box.exterior.distance(line) if arena_box.contains(line) else 0.0
        assert segment_arena_clearance(a, b, arena) == pytest.approx(want, abs=1e-12)
    assert shapely.__version__
