"""Waypoints around rounded corners: the corner polylines against hand geometry, and the
waypoint routes against the independent exact shortest route, never inside and spaced."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mav2d import seed_scenario
from mav2d.planning import route
from mav2d.waypoints import Corner, circumscribed, find_corners, tangent_chain
from mav2d.world import DISC_SIDES, random_world
from tests.reference_paths import shortest_route
from tests.test_planning import assert_clear_of_obstacles, assert_never_inside, planned

R_OF = 1.0 / math.cos(math.pi / DISC_SIDES)  # circle through the 64-gon's vertices, per r


def corner(phi: float, sign: float = 1.0, theta_in: float = 0.3, radius: float = 0.3) -> Corner:
    return Corner(1, 1, np.array([1.0, 2.0]), radius, sign, theta_in, phi, radius, radius)


def polar(c: Corner, angle: float, radius: float) -> np.ndarray:
    a = c.theta_in + c.sign * angle
    return c.centre + radius * np.array([math.cos(a), math.sin(a)])


def line_distance(o, a, b) -> float:
    d = b - a
    return abs(d[0] * (o[1] - a[1]) - d[1] * (o[0] - a[0])) / math.hypot(*d)


# -- one corner by hand ---------------------------------------------------------------------
@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_circumscribed_polyline_by_hand(n, sign):
    """n equal pieces about an arc of 100 deg: vertices at R / cos(phi/2n), angles
    (k + 1/2) phi / n; from tangent point to tangent point 2 n R tan(phi / 2n) long."""
    c = corner(math.radians(100), sign)
    v = circumscribed(c, n)
    half = c.phi / (2 * n)
    expected = np.array([polar(c, (2 * k + 1) * half, c.radius / math.cos(half)) for k in range(n)])
    np.testing.assert_allclose(v, expected, atol=1e-12)
    ends = np.vstack([polar(c, 0.0, c.radius), v, polar(c, c.phi, c.radius)])
    length = np.sum(np.hypot(*np.diff(ends, axis=0).T))
    assert length == pytest.approx(2 * n * c.radius * math.tan(half), rel=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize(
    ("pin_in", "pin_out", "m", "psi"),
    [(False, False, 4, 0.29), (True, False, 3, 0.6), (True, True, 3, 0.45)],
)
def test_tangent_chain_pieces_touch_the_circle_and_are_w_long(pin_in, pin_out, m, psi, sign):
    """m pieces about a 90 deg arc of radius 0.3 m, w = 0.1 m (beta = 0.33 rad), the first
    tangent at psi, chosen by hand so that every piece is at least w long and free ends
    are within beta / 2 of their leg's normal."""
    c = corner(math.radians(90), sign)
    w = 0.1
    beta = 2 * math.atan(w / (2 * c.radius))
    local = tangent_chain(c, w, m, psi, pin_in, pin_out)
    # back to the world frame by hand: a local angle a is at theta_in + sign a
    v = np.array([polar(c, math.atan2(y, x), math.hypot(x, y)) for x, y in local])
    pieces = np.hypot(*np.diff(v, axis=0).T)
    np.testing.assert_allclose(pieces[1:-1], w, rtol=1e-8)  # the interior pieces
    assert pieces.min() >= w
    for k in range(m):  # each piece tangent to the circle, at psi + k beta
        assert line_distance(c.centre, v[k], v[k + 1]) == pytest.approx(c.radius, rel=1e-12)
        mid = polar(c, psi + k * beta, c.radius)
        assert line_distance(mid, v[k], v[k + 1]) == pytest.approx(0.0, abs=1e-12)
    rho = math.hypot(c.radius, w / 2)
    n_in = polar(c, 0.0, 1.0) - c.centre
    n_out = polar(c, c.phi, 1.0) - c.centre
    if pin_in:  # on the incoming leg's line
        assert np.dot(v[0] - c.centre, n_in) == pytest.approx(c.c_in, abs=1e-12)
    else:  # half a piece before its tangent point, outside the leg's line
        assert math.dist(v[0], c.centre) == pytest.approx(rho, rel=1e-9)
        assert np.dot(v[0] - c.centre, n_in) >= c.c_in
        assert pieces[0] == pytest.approx(w, rel=1e-8)
    if pin_out:
        assert np.dot(v[-1] - c.centre, n_out) == pytest.approx(c.c_out, abs=1e-12)
    else:
        assert math.dist(v[-1], c.centre) == pytest.approx(rho, rel=1e-9)
        assert np.dot(v[-1] - c.centre, n_out) >= c.c_out


def test_seed_corners_and_their_turns_by_hand():
    """At 0.3 m the route wraps (1, 2) and (1.5, 2) clockwise and (2.5, 2) and (3, 2)
    anticlockwise; the turns: from the start's tangent to the top, and the inner tangent
    between the circles about (1.5, 2) and (2.5, 2), asin(2c / 1)."""
    c = 0.3
    scenario = planned(clearance=c)
    found = route(scenario)
    corners = find_corners(found.path, scenario.world().vertices, c)
    assert [tuple(k.centre) for k in corners] == [(1, 2), (1.5, 2), (2.5, 2), (3, 2)]
    assert [k.sign for k in corners] == [-1, -1, 1, 1]
    d = math.hypot(0.5, 0.5)
    outer = math.pi + math.atan2(0.5, 0.5) - math.acos(c / d) - math.pi / 2
    inner = math.asin(2 * c / 1.0)
    turns = [k.phi for k in corners]
    np.testing.assert_allclose(turns, [outer, inner, inner, outer], atol=2e-3)  # the 64-gon
    for k in corners:
        assert k.radius == pytest.approx(c * R_OF)


@pytest.mark.parametrize("c", [0.25, 0.3, 0.4])
def test_square_waypoints_beat_the_circumscribed_bound(c):
    """The route over a square wraps two corners of turn phi each (by hand, as in
    test_planning.square_length). The waypoint route must be no longer than with the
    circumscribed polyline of n = floor(phi / beta) equal pieces of at least w, whose
    excess is 2 n R tan(phi / 2n) - r phi per corner (plus R - r on the arcs), and much
    shorter than one vertex per corner, r (2 tan(phi / 2) - phi)."""
    from tests.test_planning import SQUARE, square_length

    scenario = seed_scenario().replace(SQUARE)
    found = route(scenario, method="visibility", clearance=c)
    exact = square_length(c)
    d = math.hypot(1.0, 0.5)
    phi = math.pi + math.atan2(0.5, 1.0) - math.acos(c / d) - math.pi / 2
    w, big_r = 0.1, c * R_OF
    n = math.floor(phi / (2 * math.atan(w / (2 * big_r))))
    circumscribed_excess = 2 * (2 * n * big_r * math.tan(phi / (2 * n)) - c * phi)
    single_vertex_excess = 2 * c * (2 * math.tan(phi / 2) - phi)
    excess = found.waypoint_length - exact
    assert 0.0 <= excess <= circumscribed_excess + 1e-4
    assert excess <= 0.5 * single_vertex_excess
    assert_never_inside(found.points, scenario.world(), c, spacing=w)


# -- whole routes -------------------------------------------------------------------------
JUNCTIONS = {
    # a 6 cm wide wall: two corners turning the same way, 6 cm of leg between them
    "thin wall": {
        "obstacles": [{"bounds": [1.5, 1.0, 1.56, 2.0]}],
        "mission.start": [0.5, 1.5],
        "mission.goal": [3.5, 1.5],
    },
    # over one box, under the next: an inner tangent of 0.14 m between opposite turns
    "inner tangent": {
        "obstacles": [{"bounds": [1.0, 0.5, 1.5, 2.0]}, {"bounds": [1.8, 2.42, 2.4, 3.0]}],
        "mission.start": [0.5, 1.0],
        "mission.goal": [3.0, 1.9],
    },
}


@pytest.mark.parametrize("name", sorted(JUNCTIONS))
def test_short_legs_between_corners(name):
    scenario = planned(JUNCTIONS[name])
    world, m, c = scenario.world(), scenario.mission, 0.25
    found = route(scenario, clearance=c)
    exact, _ = shortest_route(world.obstacles, world.arena, c, m.start, m.goal)
    assert exact * (1 - 1e-9) <= found.waypoint_length <= exact * 1.005
    assert found.short_segments == 0
    assert_never_inside(found.points, world, c, spacing=scenario.simulation.waypoint_radius)
    assert_clear_of_obstacles(found.points, world, c)


@pytest.mark.parametrize("radius", [0.02, 0.1, 0.25, 0.5])
@pytest.mark.parametrize("c", [0.2, 0.35])
def test_never_inside_and_spaced_for_any_waypoint_radius(radius, c):
    """Over random worlds (rectangles and polygons): no waypoint segment enters the
    forbidden region, and consecutive waypoints keep the waypoint radius, or the route
    says how many do not (in world 300 at 0.2 m a 61 deg corner sits 8 cm below the
    shrunk top wall with another obstacle beside it: no 0.25 m pieces fit there)."""
    for seed in range(300, 304):
        world = random_world(8, seed, polygon_fraction=0.6)
        changes = {"obstacles": world.obstacle_tables(), "simulation.waypoint_radius": radius}
        try:
            found = route(planned(changes), clearance=c)
        except Exception as error:  # no route in this world: not this test's business
            assert "no route" in str(error)
            continue
        assert_never_inside(found.points, world, c)
        gaps = np.hypot(*np.diff(found.points, axis=0).T)
        assert int(np.sum(gaps < radius)) == found.short_segments
        if radius <= 0.1:  # larger radii may not fit between obstacles and walls
            assert found.short_segments == 0
