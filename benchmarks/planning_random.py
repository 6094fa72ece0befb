"""Planning on random worlds: accuracy against an independent exact shortest route, the
verified flights, and the time each step takes.

    PYTHONPATH=src python benchmarks/planning_random.py [--worlds 50] [--obstacles 8] [--seed 1000]

For each world (``mav2d.world.random_world``, rectangles and polygons, none of them in
the repository), the visibility planner's route at the default clearance (arm length +
margin) is compared with tests/reference_paths.py (tangent segments and true circular
arcs, its own Dijkstra): the graph's route and the waypoints flown (``route`` and
``waypoints`` columns, excess over the exact length). The waypoints are checked with
shapely against the inflated obstacles and the shrunk arena (``inside``: segments that
enter them by more than 1e-9 m) and for their spacing (``gap``: the smallest distance
between consecutive waypoints). Then the plan is flown with verification. Prints one
line per world and the totals.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import numpy as np
import shapely
from reference_paths import shortest_route

from mav2d import seed_scenario
from mav2d.planning import PlanningError, plan, route
from mav2d.world import random_world


def entering(points: np.ndarray, world, c: float) -> int:
    """Waypoint segments that enter the inflated obstacles or the arena's margin."""
    xmin, ymin, xmax, ymax = (float(v) for v in world.arena)
    outside = shapely.box(xmin - 1, ymin - 1, xmax + 1, ymax + 1).difference(
        shapely.box(xmin + c, ymin + c, xmax - c, ymax - c)
    )
    forbidden = shapely.union(world.inflated(c), outside).buffer(-1e-9)
    lines = shapely.linestrings(np.stack([points[:-1], points[1:]], axis=1))
    return int(np.sum(shapely.intersects(forbidden, lines)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=50)
    parser.add_argument("--obstacles", type=int, default=8)
    parser.add_argument("--seed", type=int, default=1000, help="first world's seed")
    parser.add_argument("--clearance", type=float, help="m; default arm length + margin")
    args = parser.parse_args()

    base = seed_scenario().replace({"planning.method": "visibility", "mission.waypoints": []})
    c = base.vehicle.arm_length + base.planning.margin if args.clearance is None else args.clearance
    base = base.replace({"planning.clearance": c})
    start, goal = base.mission.start, base.mission.goal
    rows = []
    t_plan = t_ref = t_verify = 0.0
    plan(base)  # compile and warm up
    print(f"clearance {c:g} m, margin {base.planning.margin:g} m, {args.obstacles} obstacles")
    print(
        "seed   exact[m]  route    waypoints  n   gap[m]  inside  grid[m]  tries  arrival  outcome"
    )
    for k in range(args.worlds):
        seed = args.seed + k
        world = random_world(args.obstacles, seed, polygon_fraction=0.5)
        scenario = base.replace({"obstacles": world.obstacle_tables()})
        t0 = time.perf_counter()
        exact, _ = shortest_route(world.obstacles, world.arena, c, start, goal)
        t1 = time.perf_counter()
        try:
            found = route(scenario)
        except PlanningError as error:
            t_ref += t1 - t0
            agree = "agrees" if not math.isfinite(exact) else f"DISAGREES (exact {exact:.4f})"
            print(f"{seed}  no route ({agree}): {error}")
            rows.append(dict(seed=seed, route=False, agree=not math.isfinite(exact)))
            continue
        t2 = time.perf_counter()
        try:
            grid_length = route(scenario, method="grid").length
        except PlanningError:  # a gap narrower than the grid resolves
            grid_length = math.inf
        try:
            result = plan(scenario)
            tries = result.tries
            outcome = f"{tries[-1].status}, flown clearance {tries[-1].min_clearance:.4f} m"
            verified = True
        except PlanningError as error:
            tries, outcome, verified = (), f"not verified: {error}", False
        t3 = time.perf_counter()
        t_ref += t1 - t0
        t_plan += t2 - t1
        t_verify += t3 - t2
        excess = found.length / exact - 1
        wexcess = found.waypoint_length / exact - 1
        gap = float(np.hypot(*np.diff(found.points, axis=0).T).min())
        inside = entering(found.points, world, c)
        arrival = tries[-1].arrival_time if verified else None
        print(
            f"{seed}  {exact:8.4f}  {100 * excess:6.3f}%  {100 * wexcess:6.3f}%"
            f"  {len(found.waypoints):2d}  {gap:6.3f}  {inside:6d}  {grid_length:8.4f}"
            f"  {len(tries) or '-':>5}  {arrival or math.nan:6.2f}s  {outcome}"
        )
        rows.append(
            dict(
                seed=seed,
                route=True,
                agree=math.isfinite(exact),
                excess=excess,
                wexcess=wexcess,
                gap=gap,
                inside=inside,
                short=found.short_segments,
                grid_ok=found.length <= grid_length,
                grid_none=not math.isfinite(grid_length),
                verified=verified,
                collided=any(t.status == "collision" for t in tries if verified),
                reached=verified and tries[-1].status == "reached",
                tries=len(tries),
                arrival=arrival,
            )
        )
    routed = [r for r in rows if r["route"]]
    verified = [r for r in routed if r["verified"]]
    print()
    print(f"worlds                     {len(rows)}")
    print(f"route exists               {len(routed)} (no route: {len(rows) - len(routed)})")
    print(f"route / no-route agree     {sum(r['agree'] for r in rows)} of {len(rows)}")
    if routed:
        print(f"route vs exact, max        +{100 * max(r['excess'] for r in routed):.4f} %")
        print(f"route vs exact, min        {100 * min(r['excess'] for r in routed):+.4f} %")
        print(f"waypoints vs exact, max    +{100 * max(r['wexcess'] for r in routed):.4f} %")
        print(f"waypoints vs exact, min    {100 * min(r['wexcess'] for r in routed):+.4f} %")
        print(
            f"waypoint segments inside   {sum(r['inside'] for r in routed)} "
            f"(in {sum(r['inside'] > 0 for r in routed)} worlds)"
        )
        print(
            f"closest waypoints          {min(r['gap'] for r in routed):.4f} m "
            f"(waypoint radius {base.simulation.waypoint_radius:g} m; "
            f"{sum(r['short'] for r in routed)} segments reported shorter)"
        )
        print(
            f"visibility <= grid         {sum(r['grid_ok'] for r in routed)} of {len(routed)}"
            f" (the grid found no route in {sum(r['grid_none'] for r in routed)})"
        )
        print(
            f"verified (clear flight)    {len(verified)} of {len(routed)}, re-planned in "
            f"{sum(r['tries'] > 1 for r in verified)}"
        )
        print(
            f"verified flights reached   {sum(r['reached'] for r in verified)} of {len(verified)}"
        )
        if verified:
            arrivals = [r["arrival"] for r in verified]
            print(
                f"arrival time (verified)    mean {np.mean(arrivals):.2f} s, "
                f"max {max(arrivals):.2f} s"
            )
        print(
            f"time per world             reference {1e3 * t_ref / len(routed):.1f} ms, "
            f"plan {1e3 * t_plan / len(routed):.1f} ms, grid + verify "
            f"{1e3 * t_verify / len(routed):.1f} ms"
        )


if __name__ == "__main__":
    main()
