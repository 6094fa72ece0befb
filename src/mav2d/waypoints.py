"""From a planned path to waypoints the guidance can follow.

The visibility route wraps every inflated obstacle corner along the 64-gon that stands in
for the clearance disc: a fan of vertices 2 R sin(pi/64) apart (3 cm at 0.3 m), closer
than ``simulation.waypoint_radius`` w, so the guidance would skip them. Each such
**corner** (a run of route vertices on the polygon about one obstacle vertex o, turning
by phi between its two straight legs) is replaced here by a short polyline that stays
outside the inflated obstacle and has its vertices at least w apart. Let
R = r / cos(pi/64), the radius of the circle through the 64-gon's vertices: a line
tangent to that circle, with its normal between the two legs' normals (inside o's normal
cone), supports the inflated obstacle. Let beta = 2 atan(w / 2R), the angle at o of a
piece of length w tangent to the circle at its midpoint. The options, for each corner:

* **tangent chains** (``tangent_chain``): m pieces tangent to the circle at the angles
  psi + k beta, so the m - 1 pieces between them are exactly w long and their vertices
  at radius sqrt(R^2 + w^2/4). A *free* end stops half a piece before its tangent point,
  just outside its leg's line (the leg bends outward by a hair); a *pinned* end runs on
  to the leg's line. For each m near phi / beta and each choice of ends, psi is chosen
  (``best_chain``: a coarse and a fine search) to make the route from the vertex before
  the corner to the one after shortest. The best is usually the chain of
  floor(phi / beta) + 1 pieces with free ends, centred on the arc: on lone corners of
  37, 70 and 120 deg its excess over the arc is within 0.2 % of that of the shortest
  polyline with as many vertices and that spacing (found by constrained numerical
  optimisation while writing this). A leg that is an inner tangent (the next
  corner turns the other way, so its obstacle lies on the other side) must stay pinned:
  bending it outward from one obstacle would bend it into the other.
* **circumscribed polylines** (``circumscribed``): n <= phi / beta equal pieces of
  2R tan(phi/2n) >= w, their end vertices on the legs (n = 1 is where the legs meet);
  excess over the arc about r phi^3 / (12 n^2).
* the raw fan itself, when the polygon's sides are already at least w long.

Every option stays outside the inflated obstacle about o (chains and circumscribed
polylines touch the circle of radius R at most, the raw fan runs along the 64-gon) and
turns only the corner's way. The options are sorted by length;
then every segment of the whole route is checked with shapely against the free space
(no segment may cross into an inflated obstacle or leave the shrunk arena) and for the
spacing, also across the legs to the neighbouring corners. A corner next to a failing
segment takes its next option (of the two corners there, the one it costs less), and a
corner with none left keeps its raw vertices, which ``merge_close`` then merges by
extending the neighbouring segments (always outside, but one vertex per corner).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .world import DISC_SIDES, FreeSpace

__all__ = [
    "Corner",
    "circumscribed",
    "find_corners",
    "merge_close",
    "polyline_length",
    "round_corners",
    "tangent_chain",
]

_ON_DISC = 1e-7  # m: a route vertex this close to o + q_k is on the polygon about o
_ANGLE_TOL = 1e-6  # rad, the same for the direction of q_k
_SPACING_MARGIN = 1e-9  # relative: pieces are built this much longer than w


def polyline_length(points: np.ndarray) -> float:
    points = np.asarray(points, dtype=np.float64)
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T))) if len(points) > 1 else 0.0


# -- corners of the route ---------------------------------------------------------------
@dataclass(frozen=True)
class Corner:
    """A run of route vertices ``path[first:last + 1]`` on the polygon about the obstacle
    vertex ``centre``, turning by ``phi`` (sense ``sign``: +1 left) between its legs."""

    first: int
    last: int
    centre: np.ndarray  # (2,) the obstacle vertex o
    radius: float  # R = r / cos(pi / sides): the circle through the polygon's vertices
    sign: float  # +1: the route turns left (counter-clockwise about o), -1: right
    theta_in: float  # rad, the direction from o normal to the incoming leg
    phi: float  # rad, the turn from the incoming to the outgoing leg, in (0, pi)
    c_in: float  # m, the distance from o to the incoming leg's line (<= radius)
    c_out: float  # m, the same for the outgoing leg


def _polygon_centre(point, centres: np.ndarray, radius: float, sides: int) -> int:
    """Index of the obstacle vertex o with ``point`` = o + q_k (a vertex of the polygon
    of ``sides`` sides and circumradius ``radius`` about o); -1 if none."""
    if len(centres) == 0:
        return -1
    d = point[None, :] - centres
    dist = np.hypot(d[:, 0], d[:, 1])
    for k in np.flatnonzero(np.abs(dist - radius) <= _ON_DISC):
        angle = math.atan2(d[k, 1], d[k, 0]) * sides / (2 * math.pi) - 0.5  # an integer
        if abs(angle - round(angle)) * 2 * math.pi / sides <= _ANGLE_TOL:
            return int(k)
    return -1


def find_corners(
    path: np.ndarray, centres: np.ndarray, clearance: float, sides: int = DISC_SIDES
) -> list[Corner]:
    """The rounded corners of a visibility ``path`` (start, vertices, goal): maximal runs
    of interior vertices on the polygon about one obstacle vertex (``centres``: every
    obstacle vertex), turning about it."""
    path = np.asarray(path, dtype=np.float64)
    radius = clearance / math.cos(math.pi / sides)
    owner = [-1] + [_polygon_centre(p, centres, radius, sides) for p in path[1:-1]] + [-1]
    corners = []
    i = 1
    while i < len(path) - 1:
        if owner[i] < 0:
            i += 1
            continue
        j = i
        while j + 1 < len(path) - 1 and owner[j + 1] == owner[i]:
            j += 1
        corner = _corner(path, i, j, centres[owner[i]], radius)
        if corner is not None:
            corners.append(corner)
        i = j + 1
    return corners


def _corner(path, first: int, last: int, centre, radius: float) -> Corner | None:
    d_in = path[first] - path[first - 1]
    d_out = path[last + 1] - path[last]
    d_in, d_out = d_in / math.hypot(*d_in), d_out / math.hypot(*d_out)
    cross = d_in[0] * d_out[1] - d_in[1] * d_out[0]
    phi = math.atan2(abs(cross), float(np.dot(d_in, d_out)))
    if phi <= 0.0:
        return None
    sign = 1.0 if cross > 0.0 else -1.0
    n_in = -sign * np.array([-d_in[1], d_in[0]])  # from o towards the route
    n_out = -sign * np.array([-d_out[1], d_out[0]])
    c_in = float(np.dot(path[first] - centre, n_in))
    c_out = float(np.dot(path[last] - centre, n_out))
    if c_in <= 0.0 or c_out <= 0.0:  # the route does not turn about o
        return None
    theta_in = math.atan2(n_in[1], n_in[0])
    return Corner(first, last, np.asarray(centre, float), radius, sign, theta_in, phi, c_in, c_out)


# -- polylines around one corner --------------------------------------------------------
# Local frame of a corner: o at the origin, the incoming leg's normal along +x and the
# turn counter-clockwise; ``_to_world`` maps back (rotating by theta_in, mirroring if the
# route turns right).


def _to_world(corner: Corner, local: np.ndarray) -> np.ndarray:
    c, s = math.cos(corner.theta_in), math.sin(corner.theta_in)
    x, y = local[..., 0], corner.sign * local[..., 1]
    return corner.centre + np.stack([c * x - s * y, s * x + c * y], axis=-1)


def _meet(theta_a, c_a, theta_b, c_b) -> np.ndarray:
    """Where the lines x . n(theta_a) = c_a and x . n(theta_b) = c_b meet (arrays broadcast)."""
    ax, ay, bx, by = np.cos(theta_a), np.sin(theta_a), np.cos(theta_b), np.sin(theta_b)
    det = ax * by - ay * bx
    with np.errstate(divide="ignore", invalid="ignore"):  # parallel lines: inf, rejected later
        return np.stack([(c_a * by - c_b * ay) / det, (ax * c_b - bx * c_a) / det], axis=-1)


def _polar(angle, radius) -> np.ndarray:
    angle = np.asarray(angle, dtype=np.float64)
    return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)


def chain_angle(radius: float, spacing: float) -> float:
    """beta: the angle at o of a piece of length ``spacing`` tangent at its midpoint to
    the circle of ``radius``."""
    return 2.0 * math.atan(0.5 * spacing / radius)


def circumscribed(corner: Corner, n: int) -> np.ndarray:
    """The n vertices of the polyline of n equal-angle pieces circumscribed about the
    circle of radius R, its end pieces on the legs' lines (n = 1: where the legs meet)."""
    thetas = corner.phi * np.arange(n + 1) / n
    offsets = np.full(n + 1, corner.radius)
    offsets[0], offsets[-1] = corner.c_in, corner.c_out
    return _to_world(corner, _meet(thetas[:-1], offsets[:-1], thetas[1:], offsets[1:]))


def tangent_chain(
    corner: Corner, spacing: float, m: int, psi, pin_in: bool = False, pin_out: bool = False
) -> np.ndarray:
    """The chain of m pieces tangent to the circle of radius R at the angles psi + k beta
    (k < m, from the incoming leg's normal), each interior piece exactly ``spacing`` long.

    A free end stops half a piece before its tangent point (at radius
    sqrt(R^2 + w^2/4), just outside the leg's line, which bends outward by a hair); a
    pinned end runs on to the leg's line. ``psi`` may be an array (the chains stacked):
    returns (..., m + 1, 2) vertices in the corner's local frame.
    """
    w = spacing * (1.0 + _SPACING_MARGIN)
    r = corner.radius
    beta = chain_angle(r, w)
    rho = math.hypot(r, 0.5 * w)
    psi = np.asarray(psi, dtype=np.float64)[..., None]
    last = psi + (m - 1) * beta
    inner = _polar(psi + (np.arange(m - 1) + 0.5) * beta, rho)
    first = _meet(0.0, corner.c_in, psi, r) if pin_in else _polar(psi - 0.5 * beta, rho)
    end = _meet(last, r, corner.phi, corner.c_out) if pin_out else _polar(last + 0.5 * beta, rho)
    return np.concatenate([first, inner, end], axis=-2)


def _chain_ok(corner: Corner, spacing: float, m: int, psi, pin_in, pin_out, local):
    """Which stacked chains are valid: tangent normals between the legs' normals, free
    ends outside the legs' lines, pieces at least ``spacing`` long."""
    beta = chain_angle(corner.radius, spacing * (1.0 + _SPACING_MARGIN))
    last = psi + (m - 1) * beta
    ok = (psi >= (1e-9 if pin_in else 0.0)) & (last <= corner.phi - (1e-9 if pin_out else 0.0))
    with np.errstate(invalid="ignore"):
        pieces = np.hypot(*np.moveaxis(np.diff(local, axis=-2), -1, 0))
        ok &= (pieces >= spacing).all(axis=-1)
        if not pin_in:
            ok &= local[..., 0, 0] >= corner.c_in
        if not pin_out:
            n_out = np.array([math.cos(corner.phi), math.sin(corner.phi)])
            ok &= local[..., -1, :] @ n_out >= corner.c_out
    return ok


def best_chain(
    corner: Corner, path: np.ndarray, spacing: float, m: int, pin_in: bool, pin_out: bool
) -> np.ndarray | None:
    """The shortest valid chain of m pieces (``tangent_chain``) between the route
    vertices before and after the corner, over where it starts (psi); None if none."""
    beta = chain_angle(corner.radius, spacing * (1.0 + _SPACING_MARGIN))
    span = corner.phi - (m - 1) * beta
    if span < 0.0:
        return None
    lo, hi, best = 0.0, span, None
    for _ in range(2):  # a coarse search, then a fine one about the best
        psi = np.linspace(lo, hi, 65)
        local = tangent_chain(corner, spacing, m, psi, pin_in, pin_out)
        ok = _chain_ok(corner, spacing, m, psi, pin_in, pin_out, local)
        if not ok.any():
            return best
        ends = np.broadcast_to(path[[corner.first - 1, corner.last + 1]], (len(psi), 2, 2))
        with np.errstate(invalid="ignore"):  # chains with ends at infinity (not ok)
            world = _to_world(corner, local)
            stacked = np.concatenate([ends[:, :1], world, ends[:, 1:]], axis=1)
            lengths = np.hypot(*np.moveaxis(np.diff(stacked, axis=1), -1, 0)).sum(axis=1)
        k = int(np.argmin(np.where(ok, lengths, np.inf)))
        best = world[k]
        step = (hi - lo) / 64
        lo, hi = max(psi[k] - step, 0.0), min(psi[k] + step, span)
    return best


def candidates(
    corner: Corner, path: np.ndarray, spacing: float, pin_in: bool, pin_out: bool
) -> list[np.ndarray]:
    """The corner's polylines with their pieces at least ``spacing`` long, shortest first
    (from the route vertex before the run to the one after), ending with the raw run.

    ``pin_in``/``pin_out``: the leg on that side must keep its line (it is an inner
    tangent, with the next obstacle on the other side, or leads to a vertex that is not
    a corner), so chains may not bend it.
    """
    beta = chain_angle(corner.radius, spacing * (1.0 + _SPACING_MARGIN))
    n_c = math.floor(corner.phi / beta)  # the most equal pieces of at least ``spacing``
    # the finest few and the single vertex (coarser ones are longer, but reach farther
    # along the legs, which helps when the next corner is close)
    options = [circumscribed(corner, n) for n in sorted({1, *range(max(n_c - 2, 1), n_c + 1)})]
    for p_in in (True,) if pin_in else (True, False):
        for p_out in (True,) if pin_out else (True, False):
            for m in range(max(n_c - 1, 1), n_c + 2):
                chain = best_chain(corner, path, spacing, m, p_in, p_out)
                if chain is not None:
                    options.append(chain)
    raw = path[corner.first : corner.last + 1]
    options.append(raw)  # when the spacing is finer than the polygon's sides
    options = [v for v in options if _wraps(corner, path, v, spacing)]
    options.sort(key=lambda v: _local_length(corner, path, v))
    options.append(raw)  # the last resort, for merge_close
    return options


def _wraps(corner: Corner, path: np.ndarray, vertices: np.ndarray, spacing: float) -> bool:
    """Whether the polyline from the vertex before the corner through ``vertices`` to the
    one after turns only the corner's way and never turns back (a chain whose end lines
    meet behind it does), with its pieces at least ``spacing`` long."""
    if not np.isfinite(vertices).all():
        return False
    if len(vertices) > 1 and np.hypot(*np.diff(vertices, axis=0).T).min() < spacing:
        return False
    d = np.diff(np.vstack([path[corner.first - 1], vertices, path[corner.last + 1]]), axis=0)
    turns = _turns(corner.sign, d[:-1], d[1:])
    # the turn from the first piece to the last, the short way: the sum differs by 2 pi
    # if the polyline turns back
    d_in = path[corner.first] - path[corner.first - 1]
    d_out = path[corner.last + 1] - path[corner.last]
    total = corner.phi + _turns(corner.sign, d[:1], d_in[None])[0]
    total += _turns(corner.sign, d_out[None], d[-1:])[0]
    return bool((turns >= -1e-9).all() and abs(turns.sum() - total) <= 1e-6)


def _turns(sign: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed angles (positive the corner's way) from the directions a to b, rowwise."""
    cross = sign * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return np.arctan2(cross, np.einsum("ij,ij->i", a, b))


def _local_length(corner: Corner, path: np.ndarray, vertices: np.ndarray) -> float:
    """Length from the route vertex before the corner through ``vertices`` to the one after."""
    return polyline_length(np.vstack([path[corner.first - 1], vertices, path[corner.last + 1]]))


# -- the whole route ----------------------------------------------------------------------
@dataclass
class _Stretch:
    """A stretch of the waypoint route: one fixed route vertex, or a corner's options
    (shortest first, the raw run last) with their lengths about the corner."""

    options: list[np.ndarray]
    lengths: list[float]
    choice: int = 0

    @property
    def points(self) -> np.ndarray:
        return self.options[self.choice]

    @property
    def can_change(self) -> bool:
        return self.choice + 1 < len(self.options)

    @property
    def extra(self) -> float:
        """How much longer the next option is (the raw run counts as infinitely long)."""
        return self.lengths[self.choice + 1] - self.lengths[self.choice]


def _pins(corners: list[Corner], k: int, n_points: int) -> tuple[bool, bool]:
    """Whether corner k's incoming and outgoing legs must keep their lines: a leg to a
    corner turning the other way is an inner tangent (a chain lifted off it would cut
    the next inflated obstacle), and a leg to a route vertex that is no corner is left
    alone; legs to the start and the goal, and outer tangents, may bend outward."""
    corner = corners[k]
    before = corners[k - 1] if k > 0 and corners[k - 1].last == corner.first - 1 else None
    after = corners[k + 1] if k + 1 < len(corners) else None
    after = after if after is not None and after.first == corner.last + 1 else None

    def pinned(vertex: int, neighbour: Corner | None) -> bool:
        if vertex in (0, n_points - 1):
            return False
        return neighbour is None or neighbour.sign != corner.sign

    return pinned(corner.first - 1, before), pinned(corner.last + 1, after)


def _stretches(path: np.ndarray, corners: list[Corner], spacing: float) -> list[_Stretch]:
    """The route as stretches: each corner with its options, every other vertex fixed."""
    stretches, i, k = [], 0, 0
    while i < len(path):
        if k < len(corners) and corners[k].first == i:
            corner = corners[k]
            options = candidates(corner, path, spacing, *_pins(corners, k, len(path)))
            lengths = [_local_length(corner, path, v) for v in options[:-1]] + [math.inf]
            stretches.append(_Stretch(options, lengths))
            i, k = corner.last + 1, k + 1
        else:
            stretches.append(_Stretch([path[i : i + 1]], [0.0]))
            i += 1
    return stretches


def round_corners(
    path: np.ndarray,
    free: FreeSpace,
    centres: np.ndarray,
    spacing: float,
    sides: int = DISC_SIDES,
) -> tuple[np.ndarray, int]:
    """Waypoints for a visibility ``path``: every rounded corner replaced by its shortest
    polyline that keeps the spacing and stays in ``free``; then ``merge_close`` for what
    is left. Returns the points (start and goal included) and the number of segments
    still shorter than ``spacing``."""
    path = np.asarray(path, dtype=np.float64)
    stretches = _stretches(path, find_corners(path, centres, free.clearance, sides), spacing)
    while True:
        points = np.concatenate([s.points for s in stretches])
        owner = np.concatenate([np.full(len(s.points), k) for k, s in enumerate(stretches)])
        a, b = points[:-1], points[1:]
        bad = (np.hypot(*(b - a).T) < spacing) | ~free.visible(a, b)
        # the first bad segment with a corner that can change: the cheaper one changes
        movable = next(
            (m for s in np.flatnonzero(bad) if (m := _movable(stretches, owner, s))), None
        )
        if movable is None:
            break
        k = min(movable, key=lambda k: stretches[k].extra)
        stretches[k].choice += 1
    return merge_close(points, free, spacing)


def _movable(stretches: list[_Stretch], owner: np.ndarray, segment: int) -> list[int]:
    ends = sorted({int(owner[segment]), int(owner[segment + 1])})
    return [k for k in ends if stretches[k].can_change]


# -- merging what is left -------------------------------------------------------------------
def _line_meet(p0, p1, q0, q1):
    """Where the line p0->p1 extended forward meets the line q0->q1 extended backward,
    with both extensions non-negative; None if they do not meet that way."""
    d1, d2 = p1 - p0, q1 - q0
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) <= 1e-15 * (np.dot(d1, d1) + np.dot(d2, d2)):
        return None
    w = q0 - p1
    t1 = (w[0] * d2[1] - w[1] * d2[0]) / den  # X = p1 + t1 d1
    t2 = (w[0] * d1[1] - w[1] * d1[0]) / den  # X = q0 + t2 d2
    if t1 < 0.0 or t2 > 0.0:
        return None
    return p1 + t1 * d1


def merge_close(points: np.ndarray, free: FreeSpace, spacing: float) -> tuple[np.ndarray, int]:
    """Merge consecutive points closer than ``spacing`` (the start and goal stay fixed).

    The shortest such segment goes first. Its two ends are replaced by the point where
    the segments before and after it meet when extended (around a convex corner these
    extensions are supporting lines, so the route stays outside), or one end is dropped;
    of the candidates whose new segments stay in ``free``, the shortest route wins.
    Returns the points and the number of segments that could not be lengthened.
    """
    pts = [np.asarray(p, dtype=np.float64) for p in points]
    stuck: set[int] = set()
    while True:
        seg = [float(np.hypot(*(pts[i + 1] - pts[i]))) for i in range(len(pts) - 1)]
        short = [i for i in range(len(seg)) if seg[i] < spacing and i not in stuck]
        if not short:
            return np.array(pts).reshape(-1, 2), sum(1 for s in seg if s < spacing)
        i = min(short, key=lambda k: seg[k])
        n = len(pts)
        options = []
        if i >= 1 and i + 1 <= n - 2:
            x = _line_meet(pts[i - 1], pts[i], pts[i + 1], pts[i + 2])
            if x is not None:
                merged = [*pts[:i], x, *pts[i + 2 :]]
                options.append((merged, [(pts[i - 1], x), (x, pts[i + 2])]))
        if i >= 1:
            options.append((pts[:i] + pts[i + 1 :], [(pts[i - 1], pts[i + 1])]))
        if i + 1 <= n - 2:
            options.append((pts[: i + 1] + pts[i + 2 :], [(pts[i], pts[i + 2])]))
        best = None
        for new, segments in options:
            a = np.array([s[0] for s in segments])
            b = np.array([s[1] for s in segments])
            if free.visible(a, b).all():
                length = polyline_length(np.array(new))
                if best is None or length < best[0]:
                    best = (length, new)
        if best is None:
            stuck.add(i)
        else:
            pts = best[1]
            stuck.clear()
