"""World geometry: the compiled clearance against shapely, inflation, free space, random worlds."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

from mav2d import seed_scenario
from mav2d.world import (
    DISC_SIDES,
    World,
    disc_polygon,
    footprint_clearance,
    inflate,
    random_world,
)


def _random_poses(world: World, rng: np.random.Generator, n: int) -> np.ndarray:
    """Poses all over the arena and a bit outside, half of them close to an obstacle."""
    xmin, ymin, xmax, ymax = world.arena
    xy = rng.uniform([xmin - 0.3, ymin - 0.3], [xmax + 0.3, ymax + 0.3], (n, 2))
    vertices = np.concatenate(world.obstacles)
    near = vertices[rng.integers(0, len(vertices), n // 2)] + rng.normal(0, 0.15, (n // 2, 2))
    xy[: n // 2] = near
    theta = rng.uniform(-math.pi, math.pi, n)
    return np.column_stack([xy, theta])


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_compiled_clearance_agrees_with_shapely(seed):
    world = random_world(8, seed, polygon_fraction=0.6)
    arena, vertices, offsets = world.kernel_arrays()
    rng = np.random.default_rng(100 + seed)
    arm = 0.2
    touching = 0
    for x, y, theta in _random_poses(world, rng, 600):
        compiled = footprint_clearance(x, y, theta, arm, arena, vertices, offsets)
        exact = world.footprint_distance(x, y, theta, arm)
        assert compiled == pytest.approx(exact, abs=1e-12)
        assert world.collides(x, y, theta, arm) == (compiled <= 0.0)
        touching += exact == 0.0
    assert 20 < touching < 580  # both contact and clear poses were exercised


def test_compiled_clearance_agrees_on_random_rectangles():
    rng = np.random.default_rng(7)
    for _ in range(5):
        obstacles = []
        for _ in range(5):
            x0, y0 = rng.uniform(0.2, 3.0), rng.uniform(0.2, 2.2)
            w, h = rng.uniform(0.1, 0.8, 2)
            obstacles.append(np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]]))
        world = World(np.array([0.0, 0.0, 4.0, 3.0]), tuple(obstacles))
        arena, vertices, offsets = world.kernel_arrays()
        for x, y, theta in _random_poses(world, rng, 300):
            compiled = footprint_clearance(x, y, theta, 0.2, arena, vertices, offsets)
            assert compiled == pytest.approx(world.footprint_distance(x, y, theta, 0.2), abs=1e-12)


def test_seed_start_clearance_by_hand():
    world = seed_scenario().world()
    # footprint from (0.3, 1.5) to (0.7, 1.5): 0.3 from the left wall, 0.3 from obstacle 0
    assert world.footprint_distance(0.5, 1.5, 0.0, 0.2) == pytest.approx(0.3, abs=1e-15)
    assert world.nearest(0.5, 1.5) == (pytest.approx(0.5), "the arena wall")
    d, name = world.nearest(2.75, 1.8)
    assert name == "obstacles[1]" and d == pytest.approx(0.2)


def test_disc_polygon_circumscribes_the_disc():
    q = disc_polygon(0.3, 64)
    shape = Polygon(q)
    # every side touches the circle: its distance from the centre is the radius
    assert shape.exterior.distance(Point(0, 0)) == pytest.approx(0.3, abs=1e-12)
    assert np.hypot(*q.T) == pytest.approx(0.3 / math.cos(math.pi / 64))
    # sides face the axes, so a rectangle's inflated sides are exactly r away
    assert q[:, 0].max() == pytest.approx(0.3) and q[:, 1].max() == pytest.approx(0.3)


@pytest.mark.parametrize("r", [0.05, 0.25, 0.6])
def test_inflated_rectangle_area_by_hand(r):
    w, h = 0.5, 1.0
    rect = Polygon([(1, 1), (1 + w, 1), (1 + w, 1 + h), (1, 1 + h)])
    grown = inflate(rect, r)
    n = DISC_SIDES
    # axis-aligned sides and normals: area = wh + perimeter r + area(Q)
    assert grown.area == pytest.approx(w * h + 2 * (w + h) * r + n * r * r * math.tan(math.pi / n))
    assert grown.area > w * h + 2 * (w + h) * r + math.pi * r * r  # the true disc sum is inside


@pytest.mark.parametrize("seed", range(6))
def test_inflation_never_cuts_the_clearance(seed):
    """Inflated by r: every point within r of the obstacle is inside, and every border
    point is between r and r / cos(pi / n) away (convex and non-convex polygons)."""
    world = random_world(6, seed, polygon_fraction=1.0)
    rng = np.random.default_rng(seed)
    r = 0.27
    for poly in world.polygons:
        grown = inflate(poly, r)
        assert grown.geom_type == "Polygon" and grown.covers(poly)
        for ring in [grown.exterior, *grown.interiors]:
            assert ring.distance(poly) >= r - 1e-12
            corners = shapely.points(np.asarray(ring.coords))
            assert (
                shapely.distance(corners, poly).max() <= r / math.cos(math.pi / DISC_SIDES) + 1e-12
            )
        lo, hi = np.array(poly.bounds[:2]) - r, np.array(poly.bounds[2:]) + r
        pts = shapely.points(rng.uniform(lo, hi, (2000, 2)))
        within = shapely.distance(pts, poly) <= r
        assert shapely.covers(grown, pts[within]).all()


def test_free_space_of_the_seed_by_hand():
    world = seed_scenario().world()
    free = world.free_space(0.3)
    assert free.bounds == pytest.approx((0.3, 0.3, 3.7, 2.7))
    assert free.contains(0.5, 1.5)
    assert not free.contains(0.72, 1.5)  # 0.28 from obstacle 0
    assert free.contains(0.7, 1.5)  # exactly 0.3 from it: on the border
    # a segment along the inflated top of obstacle 0 may touch it, one 1 mm lower may not
    assert free.visible([[0.9, 2.3]], [[1.6, 2.3]]).all()
    assert not free.visible([[0.9, 2.299]], [[1.6, 2.299]]).any()
    assert not free.visible([[0.5, 0.2]], [[0.5, 1.5]]).any()  # starts outside the bounds


def test_random_world_is_reproducible_and_valid():
    a = random_world(7, 42)
    b = random_world(7, 42)
    c = random_world(7, 43)
    assert all(np.array_equal(p, q) for p, q in zip(a.obstacles, b.obstacles, strict=True))
    assert not all(
        p.shape == q.shape and np.allclose(p, q)
        for p, q in zip(a.obstacles, c.obstacles, strict=True)
    )
    assert len(a.obstacles) == 7
    scenario = seed_scenario().replace(
        {"obstacles": a.obstacle_tables(), "mission.waypoints": []}
    )  # a valid scenario: inside the arena, start and goal clear
    for poly in scenario.world().polygons:
        assert poly.distance(Point(0.5, 1.5)) >= 0.45 and poly.distance(Point(3.5, 2.5)) >= 0.45
    for p, q in zip(a.polygons, a.polygons[1:], strict=False):
        assert p.distance(q) > 0.0


def test_random_world_refuses_what_does_not_fit():
    with pytest.raises(ValueError, match="placed only"):
        random_world(50, 0, size=(1.5, 2.0), max_attempts=200)


def _shapely_clearances(flight) -> np.ndarray:
    world, arm = flight.scenario.world(), flight.scenario.vehicle.arm_length
    return np.array(
        [world.footprint_distance(x, y, th, arm) for x, y, th in flight.state[:, [0, 1, 4]]]
    )


def test_engine_per_step_clearance_agrees_with_shapely():
    """The engine's running minimum (with its skipped recomputations) is shapely's minimum
    over the recorded states, for the seed and a flight through a random world."""
    from mav2d import plan_and_fly, simulate

    seed = simulate(seed_scenario())
    exact = _shapely_clearances(seed)
    assert seed.summary()["min_clearance"] == pytest.approx(exact.min(), abs=1e-12)
    world = random_world(8, 1007)
    scenario = seed_scenario().replace(
        {
            "obstacles": world.obstacle_tables(),
            "mission.waypoints": [],
            "planning.method": "visibility",
        }
    )
    _, flight = plan_and_fly(scenario)
    exact = _shapely_clearances(flight)
    assert flight.summary()["min_clearance"] == pytest.approx(exact.min(), abs=1e-12)
    np.testing.assert_allclose(flight.clearance(), exact, rtol=0, atol=1e-12)


def test_engine_collision_step_agrees_with_shapely():
    from mav2d import simulate

    # straight through obstacle 0 of the seed
    flight = simulate(
        seed_scenario().replace({"mission.waypoints": [], "mission.goal": [2.0, 1.5]})
    )
    assert flight.status == "collision"
    exact = _shapely_clearances(flight)
    assert exact[-1] == 0.0 and (exact[:-1] > 0.0).all()
