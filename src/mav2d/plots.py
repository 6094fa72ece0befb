"""The report's Figure 3 for any Flight: path, rotor forces, pitch, angular velocity."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no screen is assumed

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from .flight import Flight

OBSTACLE_STYLE = {"facecolor": "#c9cfd8", "edgecolor": "#34495e", "linewidth": 1.5}
PATH_COLOR = "#1f77b4"
ROTOR_COLORS = ("#d62728", "#2ca02c")


def draw_world(ax: Axes, scenario, route: np.ndarray | None = None) -> None:
    """Arena border, obstacles, the route joined from the start, the radius circles."""
    xmin, ymin, xmax, ymax = scenario.arena.bounds
    ax.add_patch(
        Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, edgecolor="#1a237e", lw=3)
    )
    for vertices in scenario.world().obstacles:
        ax.add_patch(Polygon(vertices, closed=True, **OBSTACLE_STYLE))
    route = scenario.route if route is None else route
    start = np.asarray(scenario.mission.start)
    line = np.vstack([start, route])
    ax.plot(line[:, 0], line[:, 1], "k--", lw=1, alpha=0.7, label="waypoints")
    ax.plot(route[:, 0], route[:, 1], "ko", ms=3)
    radius = scenario.simulation.waypoint_radius
    for x, y in route:
        ax.add_patch(Circle((x, y), radius, fill=False, ls=":", edgecolor="k", lw=1))
    ax.plot(*start, marker="o", color="#2e7d32", ms=9, ls="none", label="start")
    ax.plot(
        *scenario.mission.goal, marker="*", color="#f9a825", mec="k", ms=15, ls="none", label="goal"
    )
    pad = 0.05 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def plot_path(flight: Flight, ax: Axes) -> None:
    """Figure 3a: the flown path in the arena."""
    draw_world(ax, flight.scenario, flight.route)
    ax.plot(flight.x, flight.y, color=PATH_COLOR, lw=2, label="flown path")
    if flight.status in ("collision", "diverged", "timeout"):
        ax.plot(flight.x[-1], flight.y[-1], "rx", ms=12, mew=3, label=flight.status)
    ax.set_title(f"Path ({flight.status}, {flight.duration:.2f} s)")
    ax.legend(loc="best", fontsize=8, framealpha=0.85)


def plot_rotor_forces(flight: Flight, ax: Axes) -> None:
    """Figure 3b: the rotor forces against time, with the actuator range."""
    t = flight.t[:-1]
    ax.plot(t, flight.f1[:-1], color=ROTOR_COLORS[0], label="$f_1$ (rotor 1)")
    ax.plot(t, flight.f2[:-1], color=ROTOR_COLORS[1], label="$f_2$ (rotor 2)")
    v = flight.scenario.vehicle
    low, high = np.nanmin(flight.commands[:-1, 1:3]), np.nanmax(flight.commands[:-1, 1:3])
    for bound in (v.rotor_force_min, v.rotor_force_max):
        if low - 0.5 <= bound <= high + 0.5:
            ax.axhline(bound, color="0.4", ls=":", lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rotor force [N]")
    ax.set_title("Rotor forces")
    ax.legend(fontsize=8)


def plot_pitch(flight: Flight, ax: Axes) -> None:
    """Figure 3c: the pitch angle and the pitch command, in degrees."""
    ax.plot(flight.t, np.degrees(flight.theta), color=PATH_COLOR, label=r"$\theta$")
    ax.plot(
        flight.t[:-1],
        np.degrees(flight.theta_cmd[:-1]),
        color="#ff7f0e",
        ls="--",
        label=r"$\bar\theta$ (command)",
    )
    ax.set_xlabel("t [s]")
    ax.set_ylabel("pitch [deg]")
    ax.set_title("Pitch angle and command")
    ax.legend(fontsize=8)


def plot_angular_velocity(flight: Flight, ax: Axes) -> None:
    """Figure 3d: the angular velocity, in deg/s."""
    ax.plot(flight.t, np.degrees(flight.omega), color="#9467bd")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\omega$ [deg/s]")
    ax.set_title("Angular velocity")


PANELS = {
    "path": plot_path,
    "rotor_forces": plot_rotor_forces,
    "pitch": plot_pitch,
    "angular_velocity": plot_angular_velocity,
}


def figure(flight: Flight, panel: str) -> Figure:
    """One panel of Figure 3 as its own figure."""
    fig, ax = plt.subplots(figsize=(7, 5.25) if panel == "path" else (7, 4))
    for axis in (ax,):
        axis.grid(True, alpha=0.3)
    PANELS[panel](flight, ax)
    fig.tight_layout()
    return fig


def dashboard(flight: Flight) -> Figure:
    """All four panels, as the report's Figure 3."""
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    for ax, draw in zip(axes.flat, PANELS.values(), strict=True):
        ax.grid(True, alpha=0.3)
        draw(flight, ax)
    s = flight.summary()
    fig.suptitle(
        f"{flight.scenario.name}: {s['status']} in {s['duration']:.2f} s, "
        f"max pitch {s['max_pitch_deg']:.2f} deg, min clearance {s['min_clearance']:.3f} m"
    )
    fig.tight_layout()
    return fig


def save_figures(flight: Flight, folder: str | Path, dpi: int = 120) -> list[Path]:
    """Write path.png, rotor_forces.png, pitch.png, angular_velocity.png, dashboard.png."""
    folder = Path(folder)
    written = []
    for panel in PANELS:
        fig = figure(flight, panel)
        path = folder / f"{panel}.png"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        written.append(path)
    fig = dashboard(flight)
    path = folder / "dashboard.png"
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    written.append(path)
    return written
