"""The arena and its obstacles, and the footprint queries the engine needs.

The vehicle's footprint is the segment between its two rotor centres. Its clearance
is the distance from that segment to the nearest obstacle or arena wall, 0 when it
touches or crosses one. The compiled functions here work on plain arrays: the arena
``(xmin, ymin, xmax, ymax)``, every obstacle's vertices stacked in one ``(V, 2)``
array, and ``offsets`` such that obstacle k is ``vertices[offsets[k]:offsets[k+1]]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .dynamics import rotor_positions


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
