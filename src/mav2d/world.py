"""The arena and its obstacles, and the footprint queries the engine needs.

The vehicle's footprint is the segment between its two rotor centres. Its clearance
is the distance from that segment to the nearest obstacle or arena wall, 0 when it
touches or crosses one. The compiled functions here work on plain arrays: the arena
``(xmin, ymin, xmax, ymax)``, every obstacle's vertices stacked in one ``(V, 2)``
array, and ``offsets`` such that obstacle k is ``vertices[offsets[k]:offsets[k+1]]``.

The same world as shapely geometry serves everything else: distance and collision
queries (which the compiled clearance agrees with), the obstacles inflated by a
clearance (the Minkowski sum with a disc, rounded corners approximated from outside so
the clearance is never cut), the free space of the planners with its visibility
queries, and ``random_world``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from numba import njit
from shapely.geometry import LineString, MultiPoint, Point, Polygon, box
from shapely.ops import unary_union

from .dynamics import rotor_positions

DISC_SIDES = 64  # sides of the polygon that stands in for the clearance disc in planning
_TOUCH = 1e-9  # m: a planned segment may run along an inflated border within this


@njit(cache=True, error_model="numpy")  # no zero divisor: IEEE result, no check
def point_segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float):
    """Euclidean distance from point p to the segment [a, b]."""
    dx = bx - ax
    dy = by - ay
    length2 = dx * dx + dy * dy
    t = 0.0
    if length2 > 0.0:
        t = ((px - ax) * dx + (py - ay) * dy) / length2
        t = min(max(t, 0.0), 1.0)
    ex = px - (ax + t * dx)
    ey = py - (ay + t * dy)
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True)
def _orientation(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True)
def segments_cross(ax, ay, bx, by, cx, cy, dx, dy) -> bool:
    """Whether [a, b] and [c, d] cross properly (touching is caught by the distances)."""
    o1 = _orientation(ax, ay, bx, by, cx, cy)
    o2 = _orientation(ax, ay, bx, by, dx, dy)
    o3 = _orientation(cx, cy, dx, dy, ax, ay)
    o4 = _orientation(cx, cy, dx, dy, bx, by)
    return ((o1 > 0.0 and o2 < 0.0) or (o1 < 0.0 and o2 > 0.0)) and (
        (o3 > 0.0 and o4 < 0.0) or (o3 < 0.0 and o4 > 0.0)
    )


@njit(cache=True, error_model="numpy")  # no zero divisor: IEEE result, no check
def point_in_polygon(px: float, py: float, vertices: np.ndarray, start: int, stop: int) -> bool:
    """Even-odd ray casting over vertices[start:stop] (a closed ring, last edge implied)."""
    inside = False
    j = stop - 1
    for i in range(start, stop):
        xi, yi = vertices[i, 0], vertices[i, 1]
        xj, yj = vertices[j, 0], vertices[j, 1]
        if (yi > py) != (yj > py):
            x_cross = xi + (py - yi) * (xj - xi) / (yj - yi)
            if px < x_cross:
                inside = not inside
        j = i
    return inside


@njit(cache=True)
def segment_polygon_distance(
    ax: float, ay: float, bx: float, by: float, vertices: np.ndarray, start: int, stop: int
) -> float:
    """Distance from the segment [a, b] to the polygon vertices[start:stop]; 0 if they meet."""
    if point_in_polygon(ax, ay, vertices, start, stop):
        return 0.0
    best = math.inf
    j = stop - 1
    for i in range(start, stop):
        px, py = vertices[j, 0], vertices[j, 1]
        qx, qy = vertices[i, 0], vertices[i, 1]
        if segments_cross(ax, ay, bx, by, px, py, qx, qy):
            return 0.0
        # Disjoint segments: the closest pair involves an endpoint of one of them.
        best = min(best, point_segment_distance(ax, ay, px, py, qx, qy))
        best = min(best, point_segment_distance(bx, by, px, py, qx, qy))
        best = min(best, point_segment_distance(px, py, ax, ay, bx, by))
        j = i
    return best


@njit(cache=True)
def segment_arena_clearance(ax: float, ay: float, bx: float, by: float, arena: np.ndarray):
    """Distance from the segment to the walls of the rectangular arena, 0 outside it.

    Inside a convex arena the distance to its border is concave along the segment, so
    its minimum is at an endpoint.
    """
    xmin, ymin, xmax, ymax = arena[0], arena[1], arena[2], arena[3]
    d = min(ax - xmin, xmax - ax, ay - ymin, ymax - ay)
    d = min(d, bx - xmin, xmax - bx, by - ymin, ymax - by)
    return max(d, 0.0)


@njit(cache=True)
def obstacle_clearance(
    ax: float, ay: float, bx: float, by: float, vertices: np.ndarray, offsets: np.ndarray, k: int
) -> float:
    """Distance from the segment to obstacle k."""
    return segment_polygon_distance(ax, ay, bx, by, vertices, offsets[k], offsets[k + 1])


@njit(cache=True)
def footprint_clearance(
    x: float,
    y: float,
    theta: float,
    arm_length: float,
    arena: np.ndarray,
    vertices: np.ndarray,
    offsets: np.ndarray,
) -> float:
    """Exact clearance of the footprint at one pose: walls and every obstacle."""
    ax, ay, bx, by = rotor_positions(x, y, theta, arm_length)
    best = segment_arena_clearance(ax, ay, bx, by, arena)
    for k in range(offsets.shape[0] - 1):
        best = min(best, obstacle_clearance(ax, ay, bx, by, vertices, offsets, k))
    return best


@njit(cache=True)
def clearance_series(
    states: np.ndarray, arm_length: float, arena: np.ndarray, vertices: np.ndarray, offsets
) -> np.ndarray:
    """Footprint clearance for every row of a (n, 6) state array."""
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = footprint_clearance(
            states[i, 0], states[i, 1], states[i, 4], arm_length, arena, vertices, offsets
        )
    return out


@dataclass(frozen=True)
class World:
    """The arena rectangle and the obstacle polygons, as plain arrays."""

    arena: np.ndarray  # (4,) xmin, ymin, xmax, ymax
    obstacles: tuple[np.ndarray, ...]  # each (k, 2), k >= 3, a simple polygon

    @property
    def vertices(self) -> np.ndarray:
        if not self.obstacles:
            return np.zeros((0, 2))
        return np.ascontiguousarray(np.concatenate(self.obstacles, axis=0), dtype=np.float64)

    @property
    def offsets(self) -> np.ndarray:
        sizes = [len(p) for p in self.obstacles]
        return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(arena, vertices, offsets) in the layout the compiled functions take."""
        return np.asarray(self.arena, dtype=np.float64), self.vertices, self.offsets

    def clearance(self, x: float, y: float, theta: float, arm_length: float) -> float:
        """Footprint clearance at one pose (m)."""
        arena, vertices, offsets = self.kernel_arrays()
        return footprint_clearance(x, y, theta, arm_length, arena, vertices, offsets)

    # -- shapely geometry: the same world as polygons, for queries and planning -------------
    @cached_property
    def polygons(self) -> tuple[Polygon, ...]:
        """The obstacles as shapely polygons, in scenario order."""
        return tuple(Polygon(p) for p in self.obstacles)

    @property
    def arena_box(self) -> Polygon:
        return box(*(float(v) for v in self.arena))

    def nearest(self, x: float, y: float) -> tuple[float, str]:
        """Distance from the point (x, y) to the nearest obstacle or wall, and its name
        (``"obstacles[i]"`` or ``"the arena wall"``); 0 inside an obstacle or outside."""
        p = Point(x, y)
        arena = self.arena_box
        best, name = (p.distance(arena.exterior) if arena.covers(p) else 0.0), "the arena wall"
        for i, shape in enumerate(self.polygons):
            d = p.distance(shape)
            if d < best:
                best, name = d, f"obstacles[{i}]"
        return best, name

    def footprint(self, x: float, y: float, theta: float, arm_length: float) -> LineString:
        """The vehicle's footprint at one pose: the segment between the rotor centres."""
        ax, ay, bx, by = rotor_positions(x, y, theta, arm_length)
        return LineString([(ax, ay), (bx, by)])

    def footprint_distance(self, x: float, y: float, theta: float, arm_length: float) -> float:
        """The footprint's clearance computed by shapely (the compiled ``clearance`` must agree)."""
        segment = self.footprint(x, y, theta, arm_length)
        arena = self.arena_box
        best = segment.distance(arena.exterior) if arena.covers(segment) else 0.0
        for shape in self.polygons:
            best = min(best, segment.distance(shape))
        return best

    def collides(self, x: float, y: float, theta: float, arm_length: float) -> bool:
        """Whether the footprint touches an obstacle or leaves the arena."""
        return self.footprint_distance(x, y, theta, arm_length) <= 0.0

    def inflated(self, clearance: float, sides: int = DISC_SIDES):
        """The union of every obstacle grown by ``clearance`` (see ``inflate``)."""
        shapes = [inflate(p, clearance, sides) for p in self.polygons]
        return unary_union(shapes) if shapes else Polygon()

    def free_space(self, clearance: float, sides: int = DISC_SIDES) -> FreeSpace:
        """Where a point keeps at least ``clearance`` from every obstacle and wall."""
        return FreeSpace.build(self, clearance, sides)

    def obstacle_tables(self) -> list[dict]:
        """The obstacles as scenario tables (``scenario.replace({"obstacles": ...})``)."""
        return [{"polygon": [[float(x), float(y)] for x, y in p]} for p in self.obstacles]


def disc_polygon(radius: float, sides: int = DISC_SIDES) -> np.ndarray:
    """A regular polygon circumscribed about the disc of ``radius`` centred on the origin.

    Its vertices sit at radius r / cos(pi / n), at angles (2k + 1) pi / n, so that for n a
    multiple of 4 its sides face the axes and touch the circle: the disc lies inside it.
    """
    k = np.arange(sides)
    angles = (2 * k + 1) * math.pi / sides
    r = radius / math.cos(math.pi / sides)
    return np.column_stack([r * np.cos(angles), r * np.sin(angles)])


def inflate(polygon: Polygon, radius: float, sides: int = DISC_SIDES) -> Polygon:
    """The Minkowski sum of ``polygon`` and a disc of ``radius``, approximated from outside.

    The disc is replaced by the circumscribed polygon Q of ``disc_polygon``; P + Q is
    computed exactly as P united with, for every edge e, the convex hull of e + Q (a point
    p + q outside P crosses the border of P on its way from p, so it lies in some e + Q).
    It contains every point within ``radius`` of P and none farther than r / cos(pi / n).
    """
    if radius <= 0.0:
        return polygon
    q = disc_polygon(radius, sides)
    ring = np.asarray(polygon.exterior.coords)[:-1]
    if polygon.convex_hull.area - polygon.area <= 1e-12 * max(polygon.area, 1.0):
        return MultiPoint((ring[:, None, :] + q[None, :, :]).reshape(-1, 2)).convex_hull
    pieces = [polygon]
    for a, b in zip(ring, np.roll(ring, -1, axis=0), strict=True):
        pieces.append(MultiPoint(np.vstack([a + q, b + q])).convex_hull)
    return unary_union(pieces)


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """The points that keep ``clearance`` from every obstacle and wall: the arena shrunk by
    the clearance (exact for a rectangle) minus the inflated obstacles."""

    clearance: float
    bounds: tuple[float, float, float, float]  # the shrunk arena
    inflated: object  # shapely (Multi)Polygon: the inflated obstacles
    blocked: object  # ``inflated`` eroded by _TOUCH and prepared: a segment may touch it
    region: object  # shapely geometry of the free space (empty if none)

    @classmethod
    def build(cls, world: World, clearance: float, sides: int = DISC_SIDES) -> FreeSpace:
        xmin, ymin, xmax, ymax = (float(v) for v in world.arena)
        c = float(clearance)
        bounds = (xmin + c, ymin + c, xmax - c, ymax - c)
        inflated = world.inflated(c, sides)
        blocked = inflated.buffer(-_TOUCH) if not inflated.is_empty else inflated
        shapely.prepare(blocked)
        if bounds[0] < bounds[2] and bounds[1] < bounds[3]:
            region = box(*bounds).difference(inflated)
        else:
            region = Polygon()
        return cls(c, bounds, inflated, blocked, region)

    def contains(self, x: float, y: float) -> bool:
        """Whether the point is free (on the border counts as free)."""
        xmin, ymin, xmax, ymax = self.bounds
        inside = xmin - _TOUCH <= x <= xmax + _TOUCH and ymin - _TOUCH <= y <= ymax + _TOUCH
        return inside and not self.blocked.intersects(Point(x, y))

    def contains_many(self, points: np.ndarray) -> np.ndarray:
        """``contains`` for every row of an (n, 2) array."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        xmin, ymin, xmax, ymax = self.bounds
        inside = (
            (p[:, 0] >= xmin - _TOUCH)
            & (p[:, 0] <= xmax + _TOUCH)
            & (p[:, 1] >= ymin - _TOUCH)
            & (p[:, 1] <= ymax + _TOUCH)
        )
        if self.blocked.is_empty or len(p) == 0:
            return inside
        return inside & ~shapely.intersects_xy(self.blocked, p[:, 0], p[:, 1])

    def visible(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """For segments a[i] -> b[i] ((n, 2) each): whether each stays in the free space
        (it may run along a border but not cross into an inflated obstacle)."""
        a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
        xmin, ymin, xmax, ymax = self.bounds
        ends = np.concatenate([a, b])
        inside = (
            (ends[:, 0] >= xmin - _TOUCH)
            & (ends[:, 0] <= xmax + _TOUCH)
            & (ends[:, 1] >= ymin - _TOUCH)
            & (ends[:, 1] <= ymax + _TOUCH)
        )
        inside = inside[: len(a)] & inside[len(a) :]  # the arena is convex
        if self.blocked.is_empty or len(a) == 0:
            return inside
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        return inside & ~shapely.intersects(self.blocked, lines)


def random_world(
    n_obstacles: int,
    seed: int,
    arena: tuple[float, float, float, float] = (0.0, 0.0, 4.0, 3.0),
    size: tuple[float, float] = (0.2, 0.8),
    polygon_fraction: float = 0.5,
    keep_clear: tuple[tuple[float, float], ...] = ((0.5, 1.5), (3.5, 2.5)),
    clear_radius: float = 0.45,
    gap: float = 0.0,
    max_attempts: int = 10_000,
) -> World:
    """A reproducible world of ``n_obstacles`` random rectangles and polygons.

    Each obstacle is a rectangle or (with probability ``polygon_fraction``) a star-shaped
    polygon of 3 to 7 vertices, possibly non-convex, its extent drawn from ``size``; it
    lies inside the arena, at least ``clear_radius`` from every point of ``keep_clear``
    (the start and goal), and farther than ``gap`` from the other obstacles.
    """
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = arena
    outer = box(xmin, ymin, xmax, ymax)
    keep = [Point(p) for p in keep_clear]
    shapes: list[Polygon] = []
    for _ in range(max_attempts):
        if len(shapes) == n_obstacles:
            break
        cx, cy = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if rng.uniform() < polygon_fraction:
            k = int(rng.integers(3, 8))
            angles = np.sort(rng.uniform(0.0, 2 * math.pi, k))
            radii = 0.5 * rng.uniform(*size) * rng.uniform(0.45, 1.0, k)
            ring = np.column_stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)])
        else:
            w, h = rng.uniform(*size, 2)
            x0, x1, y0, y1 = cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2
            ring = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        shape = Polygon(ring)
        if not shape.is_valid or shape.area < 1e-3 or not outer.contains(shape):
            continue
        if any(shape.distance(p) < clear_radius for p in keep):
            continue
        if any(shape.distance(other) <= gap for other in shapes):
            continue
        shapes.append(shape)
    if len(shapes) < n_obstacles:
        raise ValueError(
            f"random_world: placed only {len(shapes)} of {n_obstacles} obstacles in "
            f"{max_attempts} attempts; use fewer or smaller obstacles"
        )
    return World(
        arena=np.array(arena, dtype=np.float64),
        obstacles=tuple(np.asarray(s.exterior.coords)[:-1].copy() for s in shapes),
    )
