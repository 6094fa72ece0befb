"""Independent exact shortest routes with a clearance (the test oracle for planning).

The shortest path of a point that keeps distance c from polygonal obstacles (and from
the walls of a rectangular arena) is made of straight segments tangent to circles of
radius c about obstacle vertices, and arcs of those circles. This module builds that
graph directly, with true circular arcs: the start, the goal and the tangent points of
every point-circle and circle-circle tangent (outer and inner), joined by the tangent
segments and by arcs between neighbouring tangent points on each circle, each kept only
if it stays at least c (within a tolerance) from every obstacle and inside the shrunk
arena; then a plain Dijkstra.

Nothing here comes from ``mav2d``; shapely is used only for the exact distance between
a segment (or point) and an original obstacle polygon, and networkx not at all.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import shapely

TOL = 1e-7  # m, a piece may come this much closer than c (tangency in floating point)
ARC_STEP = math.radians(0.5)  # arcs are checked at points this far apart


def _tangent_points_from_point(p, o, c):
    d = math.hypot(p[0] - o[0], p[1] - o[1])
    if d <= c:
        return []
    base = math.atan2(p[1] - o[1], p[0] - o[0])
    alpha = math.acos(c / d)
    return [base + alpha, base - alpha]  # angles on the circle about o


def _circle_circle(o1, o2, c):
    """Pairs of angles (on circle 1, on circle 2) of the common tangents, equal radii."""
    dx, dy = o2[0] - o1[0], o2[1] - o1[1]
    d = math.hypot(dx, dy)
    if d <= 1e-12:
        return []
    base = math.atan2(dy, dx)
    pairs = [(base + math.pi / 2, base + math.pi / 2), (base - math.pi / 2, base - math.pi / 2)]
    if d > 2 * c:
        beta = math.acos(2 * c / d)
        pairs += [(base + beta, base + beta + math.pi), (base - beta, base - beta + math.pi)]
    return pairs


def shortest_route(obstacles, arena, c, start, goal):
    """Length of the shortest route keeping clearance c, and its pieces; inf if none.

    ``obstacles``: list of (k, 2) vertex arrays; ``arena``: (xmin, ymin, xmax, ymax).
    """
    polygons = [shapely.Polygon(np.asarray(o, float)) for o in obstacles]
    for poly in polygons:
        shapely.prepare(poly)
    lo = (arena[0] + c - TOL, arena[1] + c - TOL)
    hi = (arena[2] - c + TOL, arena[3] - c + TOL)

    def points_ok(xy):
        xy = np.asarray(xy, float).reshape(-1, 2)
        ok = (xy[:, 0] >= lo[0]) & (xy[:, 0] <= hi[0]) & (xy[:, 1] >= lo[1]) & (xy[:, 1] <= hi[1])
        pts = shapely.points(xy)
        for poly in polygons:
            ok &= shapely.distance(pts, poly) >= c - TOL
        return ok

    def segments_ok(a, b):
        a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
        ok = points_ok(a) & points_ok(b)  # the shrunk arena is convex
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        for poly in polygons:
            ok &= shapely.distance(lines, poly) >= c - TOL
        return ok

    centres = [tuple(v) for o in obstacles for v in np.asarray(o, float)]
    start, goal = tuple(map(float, start)), tuple(map(float, goal))
    if not (points_ok([start])[0] and points_ok([goal])[0]):
        return math.inf, []

    nodes = [start, goal]  # points; index 0 start, 1 goal
    on_circle: dict[int, list[tuple[float, int]]] = {k: [] for k in range(len(centres))}

    def node_on(k, angle):
        o = centres[k]
        nodes.append((o[0] + c * math.cos(angle), o[1] + c * math.sin(angle)))
        on_circle[k].append((angle % (2 * math.pi), len(nodes) - 1))
        return len(nodes) - 1

    seg_a, seg_b, seg_nodes = [], [], []
    seg_a.append(start)
    seg_b.append(goal)
    seg_nodes.append((0, 1, None))
    for k, o in enumerate(centres):
        for e, p in ((0, start), (1, goal)):
            for angle in _tangent_points_from_point(p, o, c):
                q = (o[0] + c * math.cos(angle), o[1] + c * math.sin(angle))
                seg_a.append(p)
                seg_b.append(q)
                seg_nodes.append((e, None, (k, angle)))
    for k1 in range(len(centres)):
        for k2 in range(k1 + 1, len(centres)):
            o1, o2 = centres[k1], centres[k2]
            for a1, a2 in _circle_circle(o1, o2, c):
                p = (o1[0] + c * math.cos(a1), o1[1] + c * math.sin(a1))
                q = (o2[0] + c * math.cos(a2), o2[1] + c * math.sin(a2))
                seg_a.append(p)
                seg_b.append(q)
                seg_nodes.append(((k1, a1), None, (k2, a2)))
    ok = segments_ok(seg_a, seg_b)

    edges: dict[int, list[tuple[int, float]]] = {}

    def add_edge(u, v, w):
        edges.setdefault(u, []).append((v, w))
        edges.setdefault(v, []).append((u, w))

    for keep, a, b, (u, v, w) in zip(ok, seg_a, seg_b, seg_nodes, strict=True):
        if not keep:
            continue
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        iu = u if isinstance(u, int) else node_on(*u)
        iv = v if v is not None else node_on(*w)
        add_edge(iu, iv, length)

    # arcs between neighbouring tangent points on each circle
    for k, items in on_circle.items():
        if len(items) < 2:
            continue
        items.sort()
        o = centres[k]
        for m in range(len(items)):
            (a1, n1), (a2, n2) = items[m], items[(m + 1) % len(items)]
            sweep = (a2 - a1) % (2 * math.pi)
            if sweep <= 1e-12:  # the same point, reached by two tangents
                add_edge(n1, n2, 0.0)
                continue
            steps = max(2, math.ceil(sweep / ARC_STEP))
            angles = a1 + sweep * np.arange(1, steps) / steps
            pts = np.column_stack([o[0] + c * np.cos(angles), o[1] + c * np.sin(angles)])
            if points_ok(pts).all():
                add_edge(n1, n2, c * sweep)

    # Dijkstra
    best = {0: 0.0}
    came: dict[int, int] = {}
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == 1:
            break
        if d > best.get(u, math.inf):
            continue
        for v, w in edges.get(u, ()):
            nd = d + w
            if nd < best.get(v, math.inf):
                best[v] = nd
                came[v] = u
                heapq.heappush(heap, (nd, v))
    if 1 not in best:
        return math.inf, []
    path = [1]
    while path[-1] != 0:
        path.append(came[path[-1]])
    return best[1], [nodes[i] for i in reversed(path)]
