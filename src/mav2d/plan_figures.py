"""plan.png: the planner's view of the world, the route it found and the flight along it."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no screen is assumed

import matplotlib.pyplot as plt
import numpy as np
import shapely
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch, Rectangle
from matplotlib.path import Path as MplPath

from .plots import PATH_COLOR, draw_world

INFLATED_STYLE = {"facecolor": "#e57373", "edgecolor": "#c62828", "alpha": 0.25, "lw": 0.8}
GRAPH_COLOR = "0.55"
ROUTE_COLOR = "#6a1b9a"


def _patch(polygon, **style) -> PathPatch:
    """A matplotlib patch for a shapely polygon, holes included."""
    vertices, codes = [], []
    for ring in [polygon.exterior, *polygon.interiors]:
        xy = np.asarray(ring.coords)
        vertices.append(xy)
        codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(xy) - 2) + [MplPath.CLOSEPOLY]
    return PathPatch(MplPath(np.concatenate(vertices), codes), **style)


def draw_plan(ax: Axes, plan, flight=None) -> None:
    """Inflated obstacles and the shrunk arena shaded, the searched graph faintly, the
    shortest route, the waypoints given to the guidance and (if given) the flown path."""
    route = plan.route
    free = route.free
    draw_world(ax, plan.scenario, plan.scenario.route)
    for part in shapely.get_parts(free.inflated):
        if part.geom_type == "Polygon" and not part.is_empty:
            ax.add_patch(_patch(part, zorder=0.5, **INFLATED_STYLE))
    xmin, ymin, xmax, ymax = free.bounds
    ax.add_patch(
        Rectangle(
            (xmin, ymin),
            xmax - xmin,
            ymax - ymin,
            fill=False,
            ls="--",
            lw=1,
            edgecolor=INFLATED_STYLE["edgecolor"],
            alpha=0.6,
            label="clearance bounds",
        )
    )
    if len(route.edges):
        ax.add_collection(
            LineCollection(route.edges, colors=GRAPH_COLOR, lw=0.5, alpha=0.5, zorder=0.8)
        )
    if route.cells is not None:
        x0, y0 = plan.scenario.arena.bounds[:2]
        nx, ny = route.cells.shape
        h = plan.scenario.planning.grid_resolution
        ax.imshow(
            np.where(route.cells.T, 1.0, np.nan),
            origin="lower",
            extent=(x0, x0 + nx * h, y0, y0 + ny * h),
            cmap="Greens",
            vmin=0,
            vmax=4,
            alpha=0.5,
            interpolation="nearest",
            zorder=0.4,
        )
    label = "shortest route" if route.method == "visibility" else "grid route"
    ax.plot(*route.path.T, color=ROUTE_COLOR, lw=1.2, alpha=0.8, label=label)
    if flight is not None:
        ax.plot(flight.x, flight.y, color=PATH_COLOR, lw=1.5, alpha=0.9, label="flown path")
    title = f"{route.method} plan: clearance {route.clearance:.3f} m, route {route.length:.3f} m"
    if plan.tries:
        last = plan.tries[-1]
        title += f"\nverified in {len(plan.tries)} tr{'y' if len(plan.tries) == 1 else 'ies'}"
        title += f", flown clearance {last.min_clearance:.3f} m"
    ax.set_title(title, fontsize=10)
    ax.legend(loc="best", fontsize=7, framealpha=0.85)


def plan_figure(plan, flight=None) -> Figure:
    fig, ax = plt.subplots(figsize=(8, 6.2))
    ax.grid(True, alpha=0.3)
    draw_plan(ax, plan, flight)
    fig.tight_layout()
    return fig


def save_plan_figure(plan, path: str | Path, flight=None, dpi: int = 120) -> Path:
    fig = plan_figure(plan, flight if flight is not None else plan.flight)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)
