"""Waypoint planners: the shortest route that keeps a clearance, verified by flying it.

The report plans by "manually choosing waypoints that trace the apparently shortest
path". Here the computer does it, in the Plan block of the design (Scenario -> Plan ->
Engine):

1. **Free space** (``world.FreeSpace``): the point r must keep ``clearance`` from every
   obstacle and wall, so the arena shrinks by it and every obstacle grows by it (the
   Minkowski sum with a disc, its rounded corners approximated from outside).
2. **Route**: ``"visibility"`` searches the reduced visibility graph of the free space
   (the start, the goal and the free space's reflex corners, joined where a straight
   segment stays free and is tangent at both ends) with networkx A*; this is the
   shortest route up to the polygon standing in for the disc. ``"grid"`` runs A* on an
   8-connected occupancy grid, for comparison.
3. **Waypoints** (``waypoints.round_corners``): a rounded corner is a fan of close
   vertices, which the guidance cannot follow one by one; each is replaced by a chain of
   pieces tangent to the clearance circle, at least ``simulation.waypoint_radius`` long,
   that stays outside the inflated obstacle. The grid route's close points are merged by
   extending their neighbouring segments to where they meet (``waypoints.merge_close``).
4. **Verification** (``planning.verify``): fly the route with the engine; if the flight
   does not reach the goal or its footprint clearance falls below ``planning.margin``,
   plan again with a larger clearance, up to ``planning.max_tries`` flights.

No route is an answer, not a crash: a ``PlanningError`` names the reason in one line.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely

from .errors import ScenarioError
from .planning_config import PlanningConfig
from .waypoints import merge_close, polyline_length, round_corners
from .world import FreeSpace, World

__all__ = [
    "MAX_GRID_CELLS",
    "Plan",
    "PlanningConfig",
    "PlanningError",
    "Route",
    "Try",
    "grid_route",
    "merge_close",
    "no_route_reason",
    "plan",
    "plan_and_fly",
    "polyline_length",
    "route",
    "visibility_route",
    "widest_clearance",
]

MAX_GRID_CELLS = 250_000
_SIDE_TOL = 1e-9  # m: a point this close to a line counts as on it (tangency test)
_TURN_TOL = 1e-9  # sine of a turn below which a border vertex is straight, not a corner


class PlanningError(ScenarioError):
    """No route (or no verified flight) exists for the scenario as given. When
    verification gave up, ``tries`` holds every try."""

    tries: tuple = ()


@dataclass(frozen=True, eq=False)
class Route:
    """A planned route from the start to the goal."""

    method: str  # "visibility" or "grid"
    clearance: float  # m, between the point r and every obstacle and wall
    path: np.ndarray  # (m, 2): the graph's shortest path, start to goal
    points: np.ndarray  # (n, 2): start, waypoints, goal: ``path`` with its corners rounded
    length: float  # m, of ``path``: the planned route
    waypoint_length: float  # m, of ``points``: what the guidance is given to fly
    free: FreeSpace
    edges: np.ndarray  # (k, 2, 2): the searched graph's edges (visibility), for drawing
    cells: np.ndarray | None = None  # grid: (nx, ny) free-cell mask
    short_segments: int = 0  # consecutive points still closer than the waypoint radius

    @property
    def waypoints(self) -> np.ndarray:
        """The points between the start and the goal: ``mission.waypoints``."""
        return self.points[1:-1]


# -- checks and reasons -------------------------------------------------------------------
def _check_ends(world: World, free: FreeSpace, start, goal) -> None:
    c = free.clearance
    for name, point in (("mission.start", start), ("mission.goal", goal)):
        d, what = world.nearest(float(point[0]), float(point[1]))
        where = [round(float(v), 6) for v in point]
        if d < c:
            raise PlanningError(
                f"{name}: {where} is {d:.4f} m from {what}, closer than the planning "
                f"clearance {c:.4g} m"
            )
        if not free.contains(float(point[0]), float(point[1])):
            raise PlanningError(
                f"{name}: {where} is {d:.4f} m from {what}, inside the clearance {c:.4g} m "
                "once corners are rounded outward; lower planning.clearance a little"
            )


def _connected(world: World, start, goal, clearance: float) -> bool:
    region = world.free_space(clearance, sides=16).region
    s, g = shapely.points(np.asarray(start, float)), shapely.points(np.asarray(goal, float))
    for part in shapely.get_parts(region):
        if part.distance(s) <= 1e-9 and part.distance(g) <= 1e-9:
            return True
    return False


def no_route_reason(world: World, start, goal, clearance: float) -> str:
    """Why no route keeps ``clearance`` between start and goal, in one line."""
    if not _connected(world, start, goal, 0.0):
        return (
            f"planning: no route with clearance {clearance:.4g} m: the goal is walled in "
            "(the obstacles and walls separate it from the start even with zero clearance)"
        )
    if _connected(world, start, goal, clearance):  # should not happen: say so plainly
        return (
            f"planning: no route found with clearance {clearance:.4g} m, although the free "
            "space joins the start and the goal; try a slightly different clearance"
        )
    widest = widest_clearance(world, start, goal, clearance)
    return (
        f"planning: no route with clearance {clearance:.4g} m: it does not fit through any "
        f"gap between the obstacles (the widest clearance with a route is about {widest:.3f} m)"
    )


def widest_clearance(world: World, start, goal, upper: float, iterations: int = 14) -> float:
    """The largest clearance below ``upper`` that still joins start and goal, by bisection
    (from below: the free space is computed with a coarser polygon about the disc)."""
    lo, hi = 0.0, float(upper)
    if _connected(world, start, goal, hi):
        return hi
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _connected(world, start, goal, mid) else (lo, mid)
    return lo


# -- the visibility planner ---------------------------------------------------------------
def _corners(free: FreeSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reflex corners of the free space (where a shortest route can bend), with the
    border vertices before and after each."""
    verts, prevs, nexts = [], [], []
    for part in shapely.get_parts(free.region):
        if part.geom_type != "Polygon" or part.is_empty:
            continue
        part = shapely.geometry.polygon.orient(part, 1.0)  # free space on the left
        for ring in [part.exterior, *part.interiors]:
            v = np.asarray(ring.coords)[:-1]
            keep = np.hypot(*(v - np.roll(v, 1, axis=0)).T) > 1e-12
            v = v[keep]
            if len(v) < 3:
                continue
            p, q = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
            a, b = v - p, q - v
            cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            sine = cross / (np.hypot(*a.T) * np.hypot(*b.T))
            reflex = sine < -_TURN_TOL  # a right turn with the free space on the left
            verts.append(v[reflex])
            prevs.append(p[reflex])
            nexts.append(q[reflex])
    if not verts:
        empty = np.zeros((0, 2))
        return empty, empty, empty
    return np.concatenate(verts), np.concatenate(prevs), np.concatenate(nexts)


def _tangent_at(u, w, prev, nxt) -> np.ndarray:
    """Whether the line u->w leaves the border neighbours of its vertex on one side."""
    d = w - u
    norm = np.hypot(d[:, 0], d[:, 1])
    norm = np.where(norm > 0.0, norm, 1.0)
    s1 = (d[:, 0] * (prev[:, 1] - u[:, 1]) - d[:, 1] * (prev[:, 0] - u[:, 0])) / norm
    s2 = (d[:, 0] * (nxt[:, 1] - u[:, 1]) - d[:, 1] * (nxt[:, 0] - u[:, 0])) / norm
    return ~(((s1 < -_SIDE_TOL) & (s2 > _SIDE_TOL)) | ((s1 > _SIDE_TOL) & (s2 < -_SIDE_TOL)))


def _tangent_pairs(corners, prev, nxt, block: int = 2_000_000) -> tuple[np.ndarray, np.ndarray]:
    """The corner pairs (i < j) whose line is tangent at both corners, in blocks of rows
    so that memory stays bounded."""
    n = len(corners)
    found_i, found_j = [], []
    rows = max(1, block // max(n, 1))
    for first in range(0, n, rows):
        i, j = _rows_upper(first, rows, n)
        ok = _tangent_at(corners[i], corners[j], prev[i], nxt[i])
        i, j = i[ok], j[ok]
        ok = _tangent_at(corners[j], corners[i], prev[j], nxt[j])
        found_i.append(i[ok])
        found_j.append(j[ok])
    if not found_i:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(found_i), np.concatenate(found_j)


def _rows_upper(first: int, rows: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j), i in [first, first + rows), j > i."""
    i = np.arange(first, min(first + rows, n))
    counts = n - 1 - i
    ii = np.repeat(i, counts)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    jj = np.arange(len(ii)) - starts + ii + 1
    return ii, jj


def _shortest(n_nodes: int, pos: np.ndarray, i: np.ndarray, j: np.ndarray, s: int, g: int):
    import networkx as nx

    graph = nx.Graph()
    graph.add_nodes_from(range(n_nodes))
    weights = np.hypot(*(pos[j] - pos[i]).T)
    graph.add_weighted_edges_from(zip(i.tolist(), j.tolist(), weights.tolist(), strict=True))

    def heuristic(a: int, b: int) -> float:
        return float(math.hypot(pos[a, 0] - pos[b, 0], pos[a, 1] - pos[b, 1]))

    try:
        return nx.astar_path(graph, s, g, heuristic=heuristic, weight="weight")
    except nx.NetworkXNoPath:
        return None


def visibility_route(
    world: World, start, goal, clearance: float, waypoint_radius: float = 0.1
) -> Route:
    """The shortest route from ``start`` to ``goal`` keeping ``clearance`` (visibility graph)."""
    free = world.free_space(clearance)
    _check_ends(world, free, start, goal)
    corners, prev, nxt = _corners(free)
    n = len(corners)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    pos = np.vstack([corners, start, goal])
    s, g = n, n + 1
    i, j = _tangent_pairs(corners, prev, nxt)  # corner to corner: tangent at both ends
    # start and goal to every corner (tangent there), and to each other
    k = np.arange(n)
    ends_i, ends_j = [], []
    for e in (s, g):
        e_pos = np.repeat(pos[e][None, :], n, axis=0)
        keep = _tangent_at(corners, e_pos, prev, nxt)
        ends_i.append(k[keep])
        ends_j.append(np.full(int(keep.sum()), e))
    i = np.concatenate([i, *ends_i, [s]]).astype(np.int64)
    j = np.concatenate([j, *ends_j, [g]]).astype(np.int64)
    visible = free.visible(pos[i], pos[j])
    i, j = i[visible], j[visible]
    path = _shortest(n + 2, pos, i, j, s, g)
    if path is None:
        raise PlanningError(no_route_reason(world, start, goal, clearance))
    raw = pos[path]
    points, short = round_corners(raw, free, world.vertices, waypoint_radius)
    return Route(
        method="visibility",
        clearance=float(clearance),
        path=raw,
        points=points,
        length=polyline_length(raw),
        waypoint_length=polyline_length(points),
        free=free,
        edges=np.stack([pos[i], pos[j]], axis=1),
        short_segments=short,
    )


# -- the grid planner -------------------------------------------------------------------
def grid_route(
    world: World,
    start,
    goal,
    clearance: float,
    waypoint_radius: float = 0.1,
    resolution: float = 0.05,
) -> Route:
    """A* on an 8-connected occupancy grid of cell size ``resolution``: a cell is free when
    its centre is, and a move when the segment between the centres is."""
    free = world.free_space(clearance)
    _check_ends(world, free, start, goal)
    xmin, ymin, xmax, ymax = (float(v) for v in world.arena)
    nx_ = math.floor((xmax - xmin) / resolution + 1e-9)
    ny_ = math.floor((ymax - ymin) / resolution + 1e-9)
    if nx_ * ny_ > MAX_GRID_CELLS:
        raise PlanningError(
            f"planning.grid_resolution: {resolution:g} m makes {nx_ * ny_} cells, more than "
            f"{MAX_GRID_CELLS}; use a coarser grid"
        )
    if nx_ < 1 or ny_ < 1:
        raise PlanningError(f"planning.grid_resolution: {resolution:g} m is larger than the arena")
    xs = xmin + (np.arange(nx_) + 0.5) * resolution
    ys = ymin + (np.arange(ny_) + 0.5) * resolution
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    centres = np.column_stack([gx.ravel(), gy.ravel()])
    cells = free.contains_many(centres).reshape(nx_, ny_)
    ids = np.arange(nx_ * ny_).reshape(nx_, ny_)
    ii, jj = [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = ids[max(0, -dx) : nx_ - max(0, dx), max(0, -dy) : ny_ - max(0, dy)]
        b = ids[max(0, dx) : nx_ - max(0, -dx), max(0, dy) : ny_ - max(0, -dy)]
        a, b = a.ravel(), b.ravel()
        both = cells.ravel()[a] & cells.ravel()[b]
        a, b = a[both], b[both]
        ok = free.visible(centres[a], centres[b])
        ii.append(a[ok])
        jj.append(b[ok])
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    n = nx_ * ny_
    s, g = n, n + 1
    pos = np.vstack([centres, start, goal])
    free_ids = ids.ravel()[cells.ravel()]
    for e, point in ((s, start), (g, goal)):
        near = free_ids[np.hypot(*(centres[free_ids] - point).T) <= 1.5 * resolution]
        near = near[free.visible(centres[near], np.repeat(point[None, :], len(near), 0))]
        ii.append(near)
        jj.append(np.full(len(near), e))
    if math.hypot(*(goal - start)) <= 1.5 * resolution:
        ii.append(np.array([s]))
        jj.append(np.array([g]))
    i, j = np.concatenate(ii).astype(np.int64), np.concatenate(jj).astype(np.int64)
    path = _shortest(n + 2, pos, i, j, s, g)
    if path is None:
        if _connected(world, start, goal, clearance):
            raise PlanningError(
                f"planning.grid_resolution: no route on the {resolution:g} m grid, though "
                f"one keeps clearance {clearance:g} m; use a finer grid"
            )
        raise PlanningError(no_route_reason(world, start, goal, clearance))
    raw = pos[path]
    turns = [0]  # keep the vertices where the direction changes
    for k in range(1, len(raw) - 1):
        a, b = raw[k] - raw[k - 1], raw[k + 1] - raw[k]
        if abs(a[0] * b[1] - a[1] * b[0]) > 1e-12 or np.dot(a, b) < 0:
            turns.append(k)
    turns.append(len(raw) - 1)
    points, short = merge_close(raw[turns], free, waypoint_radius)
    return Route(
        method="grid",
        clearance=float(clearance),
        path=raw,
        points=points,
        length=polyline_length(raw),
        waypoint_length=polyline_length(points),
        free=free,
        edges=np.zeros((0, 2, 2)),
        cells=cells,
        short_segments=short,
    )


def route(scenario, method: str | None = None, clearance: float | None = None) -> Route:
    """Plan the scenario's route once, with its [planning] settings (or those given)."""
    cfg = scenario.planning
    method = method or cfg.method
    c = _clearance(scenario) if clearance is None else float(clearance)
    world = scenario.world()
    m = scenario.mission
    radius = scenario.simulation.waypoint_radius
    if method == "visibility":
        return visibility_route(world, m.start, m.goal, c, radius)
    if method == "grid":
        return grid_route(world, m.start, m.goal, c, radius, cfg.grid_resolution)
    raise PlanningError(f"planning.method: {method!r} plans nothing; choose 'visibility' or 'grid'")


def _clearance(scenario) -> float:
    cfg = scenario.planning
    if cfg.clearance is not None:
        return float(cfg.clearance)
    return float(scenario.vehicle.arm_length + cfg.margin)


# -- plan, fly, verify ------------------------------------------------------------------
@dataclass(frozen=True)
class Try:
    """One verification flight."""

    clearance: float  # m, the planning clearance of this try
    waypoint_length: float | None  # m, of the waypoint route flown (None: no route)
    status: str  # the flight's outcome, or "no route"
    min_clearance: float | None  # m, the flown footprint's closest approach
    arrival_time: float | None  # s
    clear: bool  # reached the goal with min_clearance >= margin
    reason: str | None = None  # why there was no route

    def to_dict(self) -> dict[str, Any]:
        data = {
            "clearance": self.clearance,
            "waypoint_length": self.waypoint_length,
            "status": self.status,
            "min_clearance": self.min_clearance,
            "arrival_time": self.arrival_time,
            "clear": self.clear,
        }
        if self.reason is not None:
            data["reason"] = self.reason
        return data


@dataclass(frozen=True, eq=False)
class Plan:
    """The result of planning a scenario: the route, the scenario that flies it, and (with
    verify) every verification flight."""

    method: str
    margin: float
    route: Route
    scenario: Any  # the Scenario with mission.waypoints replaced by the route
    tries: tuple[Try, ...] = ()
    flight: Any = field(default=None)  # the last verification flight, if any

    @property
    def clearance(self) -> float:
        return self.route.clearance

    @property
    def waypoints(self) -> np.ndarray:
        return self.route.waypoints

    @property
    def length(self) -> float:
        return self.route.length

    @property
    def verified(self) -> bool | None:
        return self.tries[-1].clear if self.tries else None

    def to_dict(self) -> dict[str, Any]:
        """plan.json (and the ``plan`` entry of summary.json)."""
        m = self.scenario.mission
        data: dict[str, Any] = {
            "scenario": self.scenario.name,
            "method": self.method,
            "clearance": self.clearance,
            "margin": self.margin,
            "start": list(m.start),
            "goal": list(m.goal),
            "waypoints": self.waypoints.tolist(),
            "length": self.length,
            "waypoint_length": self.route.waypoint_length,
            "short_segments": self.route.short_segments,
            "verified": self.verified,
        }
        if self.tries:
            data["tries"] = [t.to_dict() for t in self.tries]
        return data


def _with_route(scenario, found: Route):
    return scenario.replace({"mission.waypoints": found.waypoints.tolist()})


def plan(
    scenario,
    *,
    method: str | None = None,
    clearance: float | None = None,
    verify: bool | None = None,
    on_try: Callable[[int, Try], None] | None = None,
) -> Plan:
    """Plan the scenario's route; with verify, fly it and re-plan with a larger clearance
    until a flight reaches the goal with its footprint at least ``margin`` clear.

    A re-plan adds the shortfall (margin - flown clearance) plus half the margin (at
    least 1 cm) to the clearance; when that clearance no longer fits between the
    obstacles, the next try takes the widest that does (and the tries end if that is no
    wider than the last one flown). Every try, flown or not, counts towards
    ``planning.max_tries`` and is reported. Raises PlanningError when the first plan
    finds no route, or when no try gives a clear flight.
    """
    from .engine import simulate

    cfg = scenario.planning
    method = method or cfg.method
    verify = cfg.verify if verify is None else verify
    c = _clearance(scenario) if clearance is None else float(clearance)
    step = max(0.5 * cfg.margin, 0.01)
    tries: list[Try] = []
    flown = None  # clearance of the last flown try
    too_wide = math.inf  # smallest clearance found to have no route
    for attempt in range(cfg.max_tries if verify else 1):
        try:
            found = route(scenario, method=method, clearance=c)
        except PlanningError as error:
            if flown is None:
                raise
            too_wide = c
            tries.append(Try(c, None, "no route", None, None, False, str(error)))
            if on_try is not None:
                on_try(attempt + 1, tries[-1])
            m = scenario.mission
            c = widest_clearance(scenario.world(), m.start, m.goal, too_wide)
            if c <= flown + 1e-4:  # no wider route than the one flown
                break
            continue
        planned = _with_route(scenario, found)
        if not verify:
            return Plan(method, cfg.margin, found, planned)
        flight = simulate(planned)
        summary = flight.summary()
        d = float(summary["min_clearance"])
        clear = flight.status == "reached" and d >= cfg.margin
        arrival = summary["arrival_time"]
        tries.append(Try(c, found.waypoint_length, flight.status, d, arrival, clear))
        if on_try is not None:
            on_try(attempt + 1, tries[-1])
        if clear:
            return Plan(method, cfg.margin, found, planned, tuple(tries), flight)
        flown = c
        c = c + (cfg.margin - min(d, cfg.margin)) + step
        if c >= too_wide - 1e-3:
            c = 0.5 * (flown + too_wide)
    flights = [t for t in tries if t.min_clearance is not None]
    best = max(flights, key=lambda t: (t.status == "reached", t.min_clearance))
    error = PlanningError(
        f"planning.verify: no clear flight in {len(tries)} tries (clearance "
        f"{tries[0].clearance:.3f} to {max(t.clearance for t in tries):.3f} m); the best: "
        f"{best.status} with clearance {best.clearance:.3f} m, flown footprint clearance "
        f"{best.min_clearance:.4f} m < margin {cfg.margin:g} m"
        if best.status == "reached"
        else f"planning.verify: no clear flight in {len(tries)} tries (clearance "
        f"{tries[0].clearance:.3f} to {max(t.clearance for t in tries):.3f} m); the best: "
        f"{best.status} with clearance {best.clearance:.3f} m"
    )
    error.tries = tuple(tries)
    raise error


def plan_and_fly(scenario, **options):
    """Plan (see ``plan``) and fly the result: ``(plan, flight)``."""
    from .engine import simulate

    result = plan(scenario, **options)
    flight = result.flight if result.flight is not None else simulate(result.scenario)
    return result, flight
