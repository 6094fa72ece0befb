"""Figures of a sweep: a heatmap over a 2-D grid, histograms for Monte Carlo, and the
paths of a sample of flights over the arena (re-flown with ``simulate``: a batch keeps
no time series unless asked)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no screen is assumed

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize, to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .batch import BatchResult
from .plots import draw_world
from .sweep import FAILURE_ORDER, SweepPlan, worst_cases

OUTCOME_COLORS = {
    "reached": "#2ca02c",
    "collision": "#d62728",
    "timeout": "#8c8c8c",
    "diverged": "#111111",
}
OUTCOME_LETTERS = {"collision": "C", "timeout": "T", "diverged": "D"}
ANNOTATE_UP_TO = 16  # cells per axis that still get their value written in


def _ticks(ax, axis: str, values: np.ndarray) -> None:
    """Tick the cell centres with their values (every k-th when there are many)."""
    step = max(1, math.ceil(len(values) / 12))
    where = np.arange(0, len(values), step)
    labels = [f"{values[i]:.4g}" for i in where]
    if axis == "x":
        ax.set_xticks(where, labels, rotation=45 if len(labels) > 6 else 0)
    else:
        ax.set_yticks(where, labels)


def _cells(result: BatchResult, plan: SweepPlan, name: str) -> np.ndarray:
    """A column as (nx, ny, rest): the first two grid axes, then everything else."""
    nx, ny = plan.shape[0], plan.shape[1]
    return np.asarray(result[name]).reshape(nx, ny, -1)


def _nanmedian(values: np.ndarray) -> np.ndarray:
    out = np.full(values.shape[:2], np.nan)
    for index in np.ndindex(*values.shape[:2]):
        cell = values[index]
        cell = cell[np.isfinite(cell)]
        if cell.size:
            out[index] = np.median(cell)
    return out


def heatmap_figure(result: BatchResult, plan: SweepPlan) -> Figure:
    """Arrival time (and outcome) over the first two grid axes. With one flight per cell,
    failed cells take their outcome's colour and letter; with several, the panels show
    the success rate and the median arrival time of the flights that reached."""
    gx, gy = plan.grid[0], plan.grid[1]
    status = _cells(result, plan, "status")
    arrival = _cells(result, plan, "arrival_time")
    nx, ny, per = status.shape
    annotate = nx <= ANNOTATE_UP_TO and ny <= ANNOTATE_UP_TO
    median = _nanmedian(arrival)
    cmap = colormaps["viridis"]
    finite = median[np.isfinite(median)]
    norm = Normalize(*(finite.min(), finite.max()) if finite.size else (0.0, 1.0))
    if norm.vmin == norm.vmax:
        norm = Normalize(norm.vmin - 0.5, norm.vmax + 0.5)

    def arrival_panel(ax, failed_colors: bool) -> None:
        image = cmap(norm(np.nan_to_num(median, nan=norm.vmin)))
        for index in np.ndindex(nx, ny):
            if not np.isfinite(median[index]):
                outcome = status[index][0] if failed_colors else "timeout"
                image[index] = to_rgba(OUTCOME_COLORS.get(outcome, "#8c8c8c"))
        ax.imshow(np.transpose(image, (1, 0, 2)), origin="lower", aspect="auto")
        if annotate:
            for i, j in np.ndindex(nx, ny):
                if np.isfinite(median[i, j]):
                    text = f"{median[i, j]:.1f}"
                    shade = norm(median[i, j])
                    color = "white" if shade < 0.6 else "black"
                else:
                    text = OUTCOME_LETTERS.get(status[i, j][0], "-") if failed_colors else "-"
                    color = "white"
                ax.text(i, j, text, ha="center", va="center", fontsize=8, color=color)
        bar = ax.figure.colorbar(ScalarMappable(norm, cmap), ax=ax)
        bar.set_label("median arrival time [s]" if per > 1 else "arrival time [s]")
        _ticks(ax, "x", gx.values())
        _ticks(ax, "y", gy.values())
        ax.set_xlabel(gx.field)
        ax.set_ylabel(gy.field)

    reached = np.mean(status == "reached", axis=2)
    title = (
        f"{result.scenario.name}: {len(result)} flights over {gx.field} x {gy.field}, "
        f"{100 * reached.mean():.1f} % reached"
    )
    if per == 1:
        fig, ax = plt.subplots(figsize=(9, 7))
        arrival_panel(ax, failed_colors=True)
        present = [o for o in FAILURE_ORDER if np.any(status == o)]
        if present:
            handles = [
                Patch(color=OUTCOME_COLORS[o], label=f"{o} ({OUTCOME_LETTERS[o]})") for o in present
            ]
            ax.legend(
                handles=handles,
                loc="upper center",
                bbox_to_anchor=(0.5, -0.14),
                ncol=len(handles),
                fontsize=9,
                frameon=False,
            )
        ax.set_title("Arrival time at the goal (coloured) or outcome")
    else:
        fig, (left, right) = plt.subplots(1, 2, figsize=(15, 6.5))
        rate_cmap = colormaps["RdYlGn"]
        left.imshow(reached.T, origin="lower", aspect="auto", cmap=rate_cmap, vmin=0, vmax=1)
        if annotate:
            for i, j in np.ndindex(nx, ny):
                left.text(i, j, f"{100 * reached[i, j]:.0f}", ha="center", va="center", fontsize=8)
        bar = fig.colorbar(ScalarMappable(Normalize(0, 100), rate_cmap), ax=left)
        bar.set_label("success rate [%]")
        _ticks(left, "x", gx.values())
        _ticks(left, "y", gy.values())
        left.set_xlabel(gx.field)
        left.set_ylabel(gy.field)
        left.set_title(f"Flights that reached the goal ({per} per cell)")
        arrival_panel(right, failed_colors=False)
        right.set_title("Median arrival time (grey: none reached)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def grid_line_figure(result: BatchResult, plan: SweepPlan) -> Figure:
    """A 1-D grid: arrival time of every flight against the field, failures marked."""
    axis = plan.grid[0]
    x = np.asarray(result[axis.field])
    status = result["status"]
    arrival = result["arrival_time"]
    fig, ax = plt.subplots(figsize=(9, 5))
    ok = status == "reached"
    ax.plot(x[ok], arrival[ok], "o", color=OUTCOME_COLORS["reached"], ms=4, label="reached")
    bottom = np.nanmin(arrival) if ok.any() else 0.0
    for outcome in FAILURE_ORDER:
        hit = status == outcome
        if hit.any():
            ax.plot(
                x[hit],
                np.full(hit.sum(), bottom),
                "x",
                color=OUTCOME_COLORS[outcome],
                ms=8,
                mew=2,
                label=outcome,
            )
    ax.set_xlabel(axis.field)
    ax.set_ylabel("arrival time [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=9)
    ax.set_title(
        f"{result.scenario.name}: arrival time against {axis.field} "
        f"({100 * ok.mean():.1f} % of {len(result)} reached)"
    )
    fig.tight_layout()
    return fig


def _stacked_hist(ax, values: np.ndarray, status: np.ndarray, bins: int = 40) -> None:
    finite = np.isfinite(values)
    if not finite.any():
        ax.text(0.5, 0.5, "no finite values", ha="center", va="center", transform=ax.transAxes)
        return
    edges = np.histogram_bin_edges(values[finite], bins=bins)
    groups, colors, labels = [], [], []
    for outcome in ("reached", *FAILURE_ORDER):
        chosen = finite & (status == outcome)
        if chosen.any():
            groups.append(values[chosen])
            colors.append(OUTCOME_COLORS[outcome])
            labels.append(f"{outcome} ({chosen.sum()})")
    ax.hist(groups, bins=edges, stacked=True, color=colors, label=labels)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.set_ylabel("flights")


def histogram_figure(result: BatchResult, plan: SweepPlan | None) -> Figure:
    """Monte Carlo: arrival time, closest approach, and each random field by outcome."""
    status = result["status"]
    fields = [spec.field for spec in plan.random] if plan is not None else []
    panels = 2 + len(fields)
    columns = 2 if panels <= 4 else 3
    rows = math.ceil(panels / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(6.5 * columns, 4.2 * rows), squeeze=False)
    flat = list(axes.flat)
    ax = flat[0]
    arrival = result["arrival_time"]
    reached = arrival[np.isfinite(arrival)]
    if reached.size:
        values, counts = np.unique(reached, return_counts=True)
        if values.size <= 60:  # arrival times are multiples of Ts: one bar per value
            width = 0.8 * (np.diff(values).min() if values.size > 1 else 1.0)
            ax.bar(values, counts, width=width, color=OUTCOME_COLORS["reached"])
        else:
            lo, hi = np.quantile(reached, [0.005, 0.995])  # stragglers would squash the rest
            outside = int(np.sum((reached < lo) | (reached > hi))) if hi > lo else 0
            ax.hist(
                reached,
                bins=50,
                range=(lo, hi) if hi > lo else None,
                color=OUTCOME_COLORS["reached"],
                label=f"{outside} flights outside the range shown" if outside else None,
            )
        for q, style in ((0.5, "-"), (0.95, "--")):
            value = np.quantile(reached, q)
            ax.axvline(value, color="k", ls=style, lw=1, label=f"{int(q * 100)} %: {value:.2f} s")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no flight reached the goal", ha="center", transform=ax.transAxes)
    ax.set_xlabel("arrival time [s]")
    ax.set_ylabel("flights")
    ax.grid(True, alpha=0.3)
    ax.set_title("Arrival time (flights that reached)")
    _stacked_hist(flat[1], result["min_clearance"], status)
    flat[1].set_xlabel("closest approach of the footprint [m]")
    flat[1].set_title("Minimum clearance, by outcome")
    for ax, name in zip(flat[2:], fields, strict=False):
        _stacked_hist(ax, np.asarray(result[name]), status)
        ax.set_xlabel(name)
        ax.set_title(f"{name}, by outcome")
    for ax in flat[panels:]:
        ax.set_visible(False)
    rate = 100 * np.mean(status == "reached")
    fig.suptitle(f"{result.scenario.name}: {len(result)} flights, success rate {rate:.2f} %")
    fig.tight_layout()
    return fig


def sample_indices(result: BatchResult, count: int) -> np.ndarray:
    """A deterministic sample: the worst failures first, then evenly spread flights."""
    n = len(result)
    if count >= n:
        return np.arange(n)
    failures = [c["vehicle"] for c in worst_cases(result, count=max(1, count // 4))["failures"]]
    spread = np.linspace(0, n - 1, count).round().astype(np.int64)
    chosen = list(dict.fromkeys([*failures, *spread.tolist()]))[:count]
    return np.array(sorted(chosen), dtype=np.int64)


def paths_figure(result: BatchResult, count: int = 40) -> Figure:
    """The paths of a sample of flights over the arena, coloured by outcome."""
    fig, ax = plt.subplots(figsize=(9, 7))
    draw_world(ax, result.scenario)
    seen: dict[str, int] = {}
    for i in sample_indices(result, count):
        flight = result.flight(int(i))
        color = OUTCOME_COLORS.get(flight.status, "k")
        ax.plot(flight.x, flight.y, color=color, lw=1, alpha=0.6)
        if flight.status != "reached":
            ax.plot(flight.x[-1], flight.y[-1], "x", color=color, ms=7, mew=2)
        seen[flight.status] = seen.get(flight.status, 0) + 1
    handles = [
        Patch(color=OUTCOME_COLORS.get(s, "k"), label=f"{s} ({c})") for s, c in sorted(seen.items())
    ]
    ax.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, frameon=False
    )
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{result.scenario.name}: paths of {sum(seen.values())} of {len(result)} flights")
    fig.tight_layout()
    return fig


def save_sweep_figures(
    result: BatchResult, folder: str | Path, plan: SweepPlan | None = None, paths: int = 40
) -> list[Path]:
    """heatmap.png (2-D grid or more), grid.png (1-D grid), histograms.png (Monte Carlo or
    no plan), paths.png (unless ``paths`` is 0)."""
    folder = Path(folder)
    figures: list[tuple[str, Figure]] = []
    if plan is not None and len(plan.grid) >= 2:
        figures.append(("heatmap.png", heatmap_figure(result, plan)))
    if plan is not None and len(plan.grid) == 1:
        figures.append(("grid.png", grid_line_figure(result, plan)))
    if plan is None or plan.random:
        figures.append(("histograms.png", histogram_figure(result, plan)))
    written = []
    for name, fig in figures:
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        written.append(folder / name)
    if paths > 0:
        fig = paths_figure(result, paths)
        fig.savefig(folder / "paths.png", dpi=110)
        plt.close(fig)
        written.append(folder / "paths.png")
    return written
