"""Planners against hand-computed and independently computed shortest routes, verification
by flight, failures that are answers, and the CLI."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
import shapely

from mav2d import seed_scenario
from mav2d.cli import main
from mav2d.errors import ScenarioError
from mav2d.planning import (
    PlanningError,
    merge_close,
    plan,
    plan_and_fly,
    polyline_length,
    route,
)
from mav2d.world import random_world
from tests.reference_paths import shortest_route

SQUARE = {
    "obstacles": [{"bounds": [1.5, 1.0, 2.5, 2.0]}],
    "mission.start": [0.5, 1.5],
    "mission.goal": [3.5, 1.5],
    "mission.waypoints": [],
}


def planned(changes=None, **planning):
    data = {"mission.waypoints": [], "planning.method": "visibility"}
    data.update(changes or {})
    data.update({f"planning.{k}": v for k, v in planning.items()})
    return seed_scenario().replace(data)


def square_length(c: float) -> float:
    """By hand: start -> tangent to the circle about (1.5, 2) -> arc to the top -> along
    the top -> the mirror image to the goal."""
    dx, dy = 1.0, 0.5  # from the start to the corner
    d = math.hypot(dx, dy)
    tangent_angle = math.pi + math.atan2(dy, dx) - math.acos(c / d)  # on the circle
    assert math.pi / 2 <= tangent_angle <= math.pi  # in the corner's normal cone
    return 2 * (math.sqrt(d * d - c * c) + c * (tangent_angle - math.pi / 2)) + 1.0


def assert_clear_of_obstacles(points, world, c, tol=1e-9):
    """Every segment keeps c from every original obstacle and stays in the shrunk arena."""
    points = np.asarray(points)
    xmin, ymin, xmax, ymax = world.arena
    assert (points[:, 0] >= xmin + c - tol).all() and (points[:, 0] <= xmax - c + tol).all()
    assert (points[:, 1] >= ymin + c - tol).all() and (points[:, 1] <= ymax - c + tol).all()
    lines = shapely.linestrings(np.stack([points[:-1], points[1:]], axis=1))
    for poly in world.polygons:
        assert shapely.distance(lines, poly).min() >= c - tol


def assert_never_inside(points, world, c, spacing=None):
    """No segment enters the region the planner forbids (the obstacles grown by the 64-gon
    about the disc of radius c, and the arena's margin of c), touching allowed within
    1e-9 m; with ``spacing``, consecutive points are at least that far apart."""
    points = np.asarray(points)
    xmin, ymin, xmax, ymax = (float(v) for v in world.arena)
    outside = shapely.box(xmin - 1, ymin - 1, xmax + 1, ymax + 1).difference(
        shapely.box(xmin + c, ymin + c, xmax - c, ymax - c)
    )
    forbidden = shapely.union(world.inflated(c), outside).buffer(-1e-9)
    lines = shapely.linestrings(np.stack([points[:-1], points[1:]], axis=1))
    entering = np.flatnonzero(shapely.intersects(forbidden, lines))
    assert len(entering) == 0, f"segments {entering.tolist()} enter the inflated obstacles"
    if spacing is not None:
        gaps = np.hypot(*np.diff(points, axis=0).T)
        assert gaps.min() >= spacing, f"waypoints {gaps.min():.6f} m apart < {spacing} m"


# -- lengths against hand computations and an independent implementation ------------------
@pytest.mark.parametrize("c", [0.2, 0.3, 0.4])
def test_square_route_length_by_hand(c):
    scenario = seed_scenario().replace(SQUARE)
    found = route(scenario, method="visibility", clearance=c)
    exact = square_length(c)
    assert shortest_route(scenario.world().obstacles, (0, 0, 4, 3), c, (0.5, 1.5), (3.5, 1.5))[
        0
    ] == pytest.approx(exact, rel=1e-9)
    assert exact * (1 - 1e-9) <= found.length <= exact * 1.005
    assert found.length == pytest.approx(exact, rel=5e-4)  # the 64-gon costs < 0.05 %
    assert exact <= found.waypoint_length <= exact * 1.005
    assert_clear_of_obstacles(found.points, scenario.world(), c)
    assert_clear_of_obstacles(found.path, scenario.world(), c)


def test_straight_line_when_nothing_is_in_the_way():
    scenario = planned({"obstacles": []})
    found = route(scenario, clearance=0.3)
    assert found.points.tolist() == [[0.5, 1.5], [3.5, 2.5]]
    assert found.length == pytest.approx(math.sqrt(10.0), rel=1e-15)


def test_seed_route_at_0_3_against_the_manual_one():
    scenario = planned(clearance=0.3)
    found = route(scenario)
    world = scenario.world()
    exact, _ = shortest_route(world.obstacles, world.arena, 0.3, (0.5, 1.5), (3.5, 2.5))
    assert found.length == pytest.approx(4.20, abs=0.005)
    assert exact <= found.length <= exact * 1.005
    # the waypoints flown: within 0.5 % too, never inside, at least waypoint_radius apart
    assert exact <= found.waypoint_length <= exact * 1.005
    assert found.short_segments == 0
    assert_never_inside(found.points, world, 0.3, scenario.simulation.waypoint_radius)
    assert_clear_of_obstacles(found.points, world, 0.3)
    seed = seed_scenario()
    assert polyline_length(np.vstack([seed.mission.start, seed.route])) == pytest.approx(6.0)


def test_seed_flight_along_the_route_is_clear():
    result, flight = plan_and_fly(planned(clearance=0.3))
    assert flight.status == "reached"
    assert flight.collision_time is None
    assert result.verified is True
    assert flight.summary()["min_clearance"] >= result.margin
    assert result.tries[-1].min_clearance == flight.summary()["min_clearance"]
    # the route flown is the plan's
    np.testing.assert_array_equal(flight.route, result.route.points[1:])


RANDOM_WORLDS = [(7, s, 0.25) for s in (101, 102, 103, 104, 105, 106)] + [
    (10, s, 0.3) for s in (2000, 2008, 2020, 2047)
]


@pytest.mark.parametrize(("n_obstacles", "seed", "c"), RANDOM_WORLDS)
def test_random_worlds_match_the_independent_shortest_route(n_obstacles, seed, c):
    """The graph's route and the waypoints flown, both within 0.5 % of the exact route
    (tangents and true arcs), never inside, the waypoints at least 0.1 m apart."""
    world = random_world(n_obstacles, seed, polygon_fraction=0.6)
    exact, _ = shortest_route(world.obstacles, world.arena, c, (0.5, 1.5), (3.5, 2.5))
    if not math.isfinite(exact):
        with pytest.raises(PlanningError, match="no route"):
            route(planned({"obstacles": world.obstacle_tables()}), clearance=c)
        return
    found = route(planned({"obstacles": world.obstacle_tables()}), clearance=c)
    assert exact * (1 - 1e-9) <= found.length <= exact * 1.005
    assert exact * (1 - 1e-9) <= found.waypoint_length <= exact * 1.005
    assert found.short_segments == 0
    assert_never_inside(found.points, world, c, spacing=0.1)
    assert_clear_of_obstacles(found.points, world, c)


@pytest.mark.parametrize("seed", [None, 201, 202, 203])
def test_visibility_is_never_longer_than_grid(seed):
    changes = {} if seed is None else {"obstacles": random_world(6, seed).obstacle_tables()}
    scenario = planned(changes, clearance=0.25)
    try:
        vis = route(scenario, method="visibility")
    except PlanningError:
        pytest.skip("no route in this world")
    grid = route(scenario, method="grid")
    assert vis.length <= grid.length
    assert vis.waypoint_length <= grid.waypoint_length
    assert_clear_of_obstacles(grid.points, scenario.world(), 0.25)
    assert_clear_of_obstacles(grid.path, scenario.world(), 0.25)
    # 8-connected moves are at most 1 / cos(22.5 deg) = 8.2 % longer, plus the cell offsets
    assert grid.length <= vis.length * 1.09 + 4 * 0.05


def test_merge_close_keeps_a_fan_outside_its_circle():
    """A fan of 20 points on a circle of radius 0.3 (with an approach and an exit)."""
    from mav2d.world import FreeSpace, World

    world = World(
        np.array([-5.0, -5.0, 5.0, 5.0]), (np.array([[-1e-4, -1e-4], [1e-4, -1e-4], [0, 1e-4]]),)
    )
    free = FreeSpace.build(world, 0.3)
    fan = [(0.3 * math.cos(a), 0.3 * math.sin(a)) for a in np.linspace(0.0, math.pi / 2, 20)]
    points = np.array([(0.3, -2.0), *fan, (-2.0, 0.3)]) * 1.01  # just outside the disc
    merged, short = merge_close(points, free, 0.1)
    assert short == 0
    assert np.hypot(*np.diff(merged, axis=0).T).min() >= 0.1
    assert_clear_of_obstacles(merged, world, 0.3)
    assert polyline_length(merged) <= polyline_length(points) * 1.01


# -- verification -------------------------------------------------------------------------
def test_verify_turns_a_colliding_plan_into_a_clear_flight():
    """Clearance below the arm length (0.2 m): the route hugs the corners and the
    footprint hits one."""
    scenario = planned(clearance=0.15, margin=0.05)
    result = plan(scenario)
    first, last = result.tries[0], result.tries[-1]
    assert first.status == "collision" and not first.clear
    assert last.clear and last.status == "reached" and last.min_clearance >= 0.05
    assert last.clearance > first.clearance
    assert result.flight.status == "reached"
    assert [t["status"] for t in result.to_dict()["tries"]] == [t.status for t in result.tries]


def test_verify_gives_up_after_max_tries():
    """A tiny margin cannot be met with max_tries = 1 when the first flight is too close."""
    with pytest.raises(PlanningError, match=r"planning.verify: no clear flight in 1 tries"):
        plan(planned(clearance=0.2, max_tries=1))


def test_verify_reports_every_try_including_no_route():
    """A 0.55 m gap: no clearance above 0.275 m fits, and the flight through the gap at
    that clearance still comes closer than the 0.08 m margin (a vehicle of arm 0.2 m in
    the middle of the gap is 0.075 m from each side), so verification gives up."""
    gap = {"obstacles": [{"bounds": [2.0, 0.0, 2.2, 1.0]}, {"bounds": [2.0, 1.55, 2.2, 3.0]}]}
    seen = []
    with pytest.raises(PlanningError, match=r"planning\.verify: no clear flight") as info:
        plan(planned(gap, clearance=0.25, margin=0.08), on_try=lambda k, t: seen.append(t))
    assert info.value.tries == tuple(seen)
    statuses = [t.status for t in seen]
    assert statuses[0] == "reached" and "no route" in statuses
    flown = [t for t in seen if t.min_clearance is not None]
    assert all(not t.clear for t in seen)
    assert max(t.clearance for t in flown) == pytest.approx(0.275, abs=1e-3)
    assert len(seen) < planned(gap).planning.max_tries  # stopped: nothing wider fits


def test_without_verify_nothing_is_flown():
    result = plan(planned(clearance=0.3, verify=False))
    assert result.tries == () and result.flight is None and result.verified is None


def test_planning_is_deterministic():
    a, b = plan(planned(clearance=0.3)), plan(planned(clearance=0.3))
    assert a.to_dict() == b.to_dict()


# -- failures are answers -----------------------------------------------------------------
WALLED = {"obstacles": [{"bounds": [3.0, 1.8, 3.2, 3.0]}, {"bounds": [3.0, 1.8, 4.0, 2.0]}]}
GAP = {"obstacles": [{"bounds": [2.0, 0.0, 2.2, 1.4]}, {"bounds": [2.0, 1.8, 2.2, 3.0]}]}


@pytest.mark.parametrize("method", ["visibility", "grid"])
@pytest.mark.parametrize(
    ("changes", "clearance", "expected"),
    [
        (WALLED, 0.25, "the goal is walled in"),
        (GAP, 0.25, r"does not fit through any gap .* about 0.200 m"),
        ({}, 0.6, r"mission.start: \[0.5, 1.5\] is 0.5000 m from the arena wall"),
        ({"mission.goal": [2.75, 1.8]}, 0.3, "mission.goal: .* 0.2000 m from obstacles.1."),
    ],
)
def test_no_route_is_a_one_line_reason(method, changes, clearance, expected):
    with pytest.raises(PlanningError, match=expected) as info:
        route(planned(changes), method=method, clearance=clearance)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ScenarioError)


def test_grid_too_fine_is_refused():
    with pytest.raises(PlanningError, match=r"planning\.grid_resolution: .* cells"):
        route(planned(grid_resolution=0.001), method="grid")


def test_manual_plans_nothing():
    with pytest.raises(PlanningError, match=r"planning\.method"):
        route(seed_scenario())


# -- the scenario table -------------------------------------------------------------------
def test_planning_table_defaults_and_round_trip():
    from mav2d import parse_scenario

    seed = seed_scenario()
    assert seed.planning.method == "manual" and seed.planning.clearance is None
    changed = planned(clearance=0.3, margin=0.02, verify=False, grid_resolution=0.1, max_tries=3)
    assert parse_scenario(changed.to_toml()) == changed
    assert parse_scenario(seed.to_toml()) == seed


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("planning.method", "rrt", "planning.method: must be one of"),
        ("planning.clearance", -0.1, "planning.clearance: must be > 0"),
        ("planning.clearance", math.inf, "planning.clearance: must be a finite number"),
        ("planning.margin", -1.0, "planning.margin: must be >= 0"),
        ("planning.verify", "yes", "planning.verify: must be true or false"),
        ("planning.max_tries", 0, "planning.max_tries: must be >= 1"),
        ("planning.clearence", 0.3, "planning.clearence: unknown key; did you mean 'clearance'"),
    ],
)
def test_planning_table_errors_name_the_field(key, value, message):
    with pytest.raises(ScenarioError, match=message):
        seed_scenario().replace({key: value})


# -- CLI ----------------------------------------------------------------------------------
def test_cli_plan_seed(tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["plan", "--clearance", "0.3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "4.20" in text and "clear" in text
    data = json.loads((out / "plan.json").read_text())
    assert data["method"] == "visibility" and data["clearance"] == 0.3
    assert data["length"] == pytest.approx(4.20, abs=0.005)
    assert data["verified"] is True and data["tries"][0]["status"] == "reached"
    assert (out / "plan.png").stat().st_size > 10_000
    # the printed line pastes into a scenario and flies the same route (to 1e-6 m)
    line = next(s for s in text.splitlines() if s.startswith("waypoints = "))
    pasted = tomllib.loads(line)["waypoints"]
    np.testing.assert_allclose(pasted, data["waypoints"], atol=5e-7)


def test_cli_run_planned_builtin(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "planned", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "reached" and summary["collision_time"] is None
    assert summary["plan"]["verified"] is True
    assert summary["min_clearance"] >= summary["plan"]["margin"]
    assert summary["plan"] == json.loads((out / "plan.json").read_text())
    assert summary["route"][:-1] == summary["plan"]["waypoints"]
    for name in ("path.png", "plan.png", "telemetry.csv", "scenario.toml"):
        assert (out / name).exists()
    assert "try 1" in capsys.readouterr().out


def test_cli_run_manual_has_no_plan(tmp_path):
    out = tmp_path / "seed"
    assert main(["run", "--out", str(out), "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "plan" not in summary and not (out / "plan.json").exists()
    assert summary["steps"] == 2424  # the report's seed flight, untouched


def test_cli_no_route_exit_2_one_line_no_output(tmp_path, capsys):
    scenario = planned(WALLED)
    path = tmp_path / "walled.toml"
    path.write_text(scenario.to_toml())
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: planning: no route") and err.count("\n") == 1
    assert "Traceback" not in err
    assert not out.exists()
    assert main(["run", str(path), "--out", str(out)]) == 2
    assert not out.exists()
