"""Sweeps and Monte Carlo: grid and random specs, the sweep summary, the output folder.

A sweep is a batch (``mav2d.batch``) whose per-vehicle values come from specs:

* ``--grid FIELD=START:STOP:COUNT``: COUNT evenly spaced values from START to STOP
  (both included); several grids form their product, the first one varying slowest.
* ``--random FIELD=normal(MU,SIGMA)`` or ``FIELD=uniform(LO,HI)``: ``--samples`` draws
  per grid point (or in all, without a grid), from a generator seeded by ``--seed`` and
  the spec's position, so a seed always gives the same numbers.

Fields are the dotted scenario fields of ``simulate_batch``; a pair is varied per
component (``mission.start[0]``) and a diagonal gain by one number for both axes
(``control.position_kp``) or per axis (``control.position_kp[1]``).
"""

from __future__ import annotations

import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from .batch import DIAGONAL_PAIRS, BatchResult, is_scalar_field, resolve_field
from .errors import ScenarioError

_NUMBER = r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"
_GRID = re.compile(rf"^{_NUMBER}:{_NUMBER}:\s*(\d+)\s*$")
_RANDOM = re.compile(rf"^\s*(normal|uniform)\s*\({_NUMBER},{_NUMBER}\)\s*$")
DISTRIBUTIONS = {"normal": ("mu", "sigma"), "uniform": ("lo", "hi")}
MAX_VEHICLES = 10**8
CONNECT_TIMEOUT = "10s"  # to reach a Dask scheduler


@dataclass(frozen=True)
class GridAxis:
    field: str
    start: float
    stop: float
    count: int

    def values(self) -> np.ndarray:
        return np.linspace(self.start, self.stop, self.count)

    def describe(self) -> dict[str, Any]:
        return {"field": self.field, "start": self.start, "stop": self.stop, "count": self.count}


@dataclass(frozen=True)
class RandomSpec:
    field: str
    distribution: str  # "normal" | "uniform"
    a: float  # mu or lo
    b: float  # sigma or hi

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.distribution == "normal":
            return rng.normal(self.a, self.b, n)
        return rng.uniform(self.a, self.b, n)

    def describe(self) -> dict[str, Any]:
        names = DISTRIBUTIONS[self.distribution]
        return {
            "field": self.field,
            "distribution": self.distribution,
            names[0]: self.a,
            names[1]: self.b,
        }

    def __str__(self) -> str:
        return f"{self.field}={self.distribution}({self.a:g},{self.b:g})"


def _components(field: str) -> set[str]:
    """The parameter components a field sets (a diagonal gain sets both axes)."""
    dotted, index = resolve_field(field)
    if index is None and dotted in DIAGONAL_PAIRS:
        return {f"{dotted}[0]", f"{dotted}[1]"}
    return {field}


def _split(option: str, spec: str) -> tuple[str, str]:
    field, sep, rest = spec.partition("=")
    field = field.strip()
    if not sep or not field:
        raise ScenarioError(f"{option} {spec}: expected FIELD=..., e.g. vehicle.mass=0.8:1.2:5")
    resolve_field(field)
    if not is_scalar_field(field):
        raise ScenarioError(
            f"{option} {spec}: {field} is a pair; vary {field}[0] and/or {field}[1]"
        )
    return field, rest


def _finite(option: str, spec: str, text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ScenarioError(f"{option} {spec}: {text} is not a finite number")
    return value


def parse_grid(spec: str) -> GridAxis:
    """``FIELD=START:STOP:COUNT`` -> GridAxis (a one-line ScenarioError if malformed)."""
    field, rest = _split("--grid", spec)
    match = _GRID.match(rest)
    if match is None:
        raise ScenarioError(f"--grid {spec}: expected FIELD=START:STOP:COUNT, e.g. {field}=0.5:2:8")
    start, stop = (_finite("--grid", spec, match[i]) for i in (1, 2))
    count = int(match[3])
    if count < 1:
        raise ScenarioError(f"--grid {spec}: COUNT must be >= 1, got {count}")
    return GridAxis(field, start, stop, count)


def parse_random(spec: str) -> RandomSpec:
    """``FIELD=normal(MU,SIGMA)`` or ``FIELD=uniform(LO,HI)`` -> RandomSpec."""
    field, rest = _split("--random", spec)
    match = _RANDOM.match(rest)
    if match is None:
        raise ScenarioError(
            f"--random {spec}: expected FIELD=normal(MU,SIGMA) or FIELD=uniform(LO,HI)"
        )
    kind = match[1]
    a, b = (_finite("--random", spec, match[i]) for i in (2, 3))
    if kind == "normal" and b < 0:
        raise ScenarioError(f"--random {spec}: SIGMA must be >= 0, got {b:g}")
    if kind == "uniform" and not a <= b:
        raise ScenarioError(f"--random {spec}: needs LO <= HI, got {a:g} > {b:g}")
    return RandomSpec(field, kind, a, b)


@dataclass(frozen=True)
class SweepPlan:
    """The specs of a sweep and the per-vehicle values they give."""

    grid: tuple[GridAxis, ...] = ()
    random: tuple[RandomSpec, ...] = ()
    samples: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.grid and not self.random:
            raise ScenarioError("sweep: give at least one --grid or --random variation")
        seen: set[str] = set()
        for spec in (*self.grid, *self.random):
            touched = _components(spec.field)
            if seen & touched:
                raise ScenarioError(f"{spec.field}: varied twice")
            seen |= touched
        if not isinstance(self.samples, int) or self.samples < 1:
            raise ScenarioError(f"--samples: must be >= 1, got {self.samples!r}")
        if self.samples != 1 and not self.random:
            raise ScenarioError("--samples: needs a --random variation (a grid is exhaustive)")
        if self.vehicles > MAX_VEHICLES:
            raise ScenarioError(f"sweep: {self.vehicles} vehicles, more than {MAX_VEHICLES:.0e}")

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(axis.count for axis in self.grid)

    @property
    def vehicles(self) -> int:
        return math.prod(self.shape) * (self.samples if self.random else 1)

    def variations(self) -> dict[str, np.ndarray]:
        """Field -> per-vehicle values: the grid in C order (the first axis slowest), each
        grid point repeated ``samples`` times, then the random draws."""
        repeat = self.samples if self.random else 1
        out: dict[str, np.ndarray] = {}
        if self.grid:
            mesh = np.meshgrid(*(axis.values() for axis in self.grid), indexing="ij")
            for axis, values in zip(self.grid, mesh, strict=True):
                out[axis.field] = np.repeat(values.reshape(-1), repeat)
        streams = np.random.SeedSequence(self.seed).spawn(len(self.random))
        for spec, stream in zip(self.random, streams, strict=True):
            out[spec.field] = spec.draw(np.random.default_rng(stream), self.vehicles)
        return out

    def describe(self) -> dict[str, Any]:
        return {
            "grid": [axis.describe() for axis in self.grid],
            "random": [spec.describe() for spec in self.random],
            "samples": self.samples if self.random else None,
            "seed": self.seed if self.random else None,
            "vehicles": self.vehicles,
        }


def plan_from_specs(
    grid: list[str] | None, random: list[str] | None, samples: int | None, seed: int | None
) -> SweepPlan:
    """The plan for the command line's --grid/--random/--samples/--seed."""
    random = random or []
    if samples is not None and not random:
        raise ScenarioError("--samples: needs a --random variation (a grid is exhaustive)")
    if seed is not None and seed < 0:
        raise ScenarioError(f"--seed: must be >= 0, got {seed}")
    return SweepPlan(
        grid=tuple(parse_grid(s) for s in grid or []),
        random=tuple(parse_random(s) for s in random),
        samples=1 if not random else (100 if samples is None else samples),
        seed=0 if seed is None else seed,
    )


# -- the sweep summary ---------------------------------------------------------------------
QUANTILES = {
    "min": 0.0,
    "p05": 0.05,
    "p25": 0.25,
    "median": 0.5,
    "p75": 0.75,
    "p95": 0.95,
    "max": 1.0,
}
FAILURE_ORDER = ("collision", "diverged", "timeout")


def _quantiles(values: np.ndarray) -> dict[str, float] | None:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    out = {name: float(np.quantile(values, q)) for name, q in QUANTILES.items()}
    out["mean"] = float(values.mean())
    return out


def _case(result: BatchResult, i: int) -> dict[str, Any]:
    row: dict[str, Any] = {"vehicle": int(i)}
    row.update({name: float(values[i]) for name, values in result.parameters.items()})
    for name in ("status", "steps", "duration", "arrival_time", "min_clearance", "max_pitch_deg"):
        value = result[name][i]
        row[name] = value.item() if hasattr(value, "item") else value
    return row


def worst_cases(result: BatchResult, count: int = 5) -> dict[str, list[dict[str, Any]]]:
    """The flights to look at first, with their parameters: failures (collision, diverged,
    timeout; earliest first), the slowest arrivals and the closest approaches."""
    status = result["status"]
    rank = np.full(len(result), len(FAILURE_ORDER))
    for r, name in enumerate(FAILURE_ORDER):
        rank[status == name] = r
    failed = np.flatnonzero(rank < len(FAILURE_ORDER))
    failed = failed[np.lexsort((result["duration"][failed], rank[failed]))][:count]
    arrival = result["arrival_time"]
    reached = np.flatnonzero(np.isfinite(arrival))
    slowest = reached[np.argsort(-arrival[reached], kind="stable")][:count]
    closest = np.argsort(result["min_clearance"], kind="stable")[:count]
    return {
        "failures": [_case(result, i) for i in failed],
        "slowest": [_case(result, i) for i in slowest],
        "closest": [_case(result, i) for i in closest],
    }


def sweep_summary(result: BatchResult, plan: SweepPlan | None = None, **extra: Any) -> dict:
    """What sweep.json holds: outcome counts, success rate, quantiles, worst cases."""
    n = len(result)
    counts = result.counts()
    summary: dict[str, Any] = {"scenario": result.scenario.name}
    if plan is not None:
        summary.update(plan.describe())
    else:
        summary["vehicles"] = n
    summary["varied"] = list(result.parameters)
    summary["outcomes"] = counts
    summary["success_rate"] = counts["reached"] / n
    summary["arrival_time"] = _quantiles(result["arrival_time"])
    summary["min_clearance"] = _quantiles(result["min_clearance"])
    summary["max_pitch_deg"] = _quantiles(result["max_pitch_deg"])
    summary["worst_cases"] = worst_cases(result)
    summary["vehicle_steps"] = result.vehicle_steps
    summary["elapsed_s"] = result.elapsed
    if result.elapsed > 0:
        summary["vehicles_per_s"] = n / result.elapsed
        summary["vehicle_steps_per_s"] = result.vehicle_steps / result.elapsed
    summary.update(extra)
    return summary


def format_sweep(summary: dict) -> str:
    """The few lines the CLI prints."""
    s = summary
    lines = [f"scenario      {s['scenario']}, {s['vehicles']} vehicles ({', '.join(s['varied'])})"]
    outcomes = ", ".join(f"{name} {count}" for name, count in s["outcomes"].items() if count)
    lines.append(f"outcomes      {outcomes}")
    lines.append(f"success rate  {100 * s['success_rate']:.2f} %")
    a = s["arrival_time"]
    if a:
        lines.append(
            f"arrival time  median {a['median']:.2f} s, 5-95 % {a['p05']:.2f}..{a['p95']:.2f} s, "
            f"max {a['max']:.2f} s"
        )
    c = s["min_clearance"]
    lines.append(f"clearance     min {c['min']:.4f} m, median {c['median']:.4f} m")
    if "vehicles_per_s" in s:
        lines.append(
            f"speed         {s['elapsed_s']:.2f} s, {s['vehicles_per_s']:,.0f} vehicles/s, "
            f"{s['vehicle_steps_per_s']:.3g} vehicle-steps/s"
        )
    return "\n".join(lines)


# -- progress --------------------------------------------------------------------------------
class ProgressBar:
    """Plain-text progress on stderr: a bar redrawn in place on a terminal, a line every
    10 % otherwise (logs, CI)."""

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 30) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.started = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._next_line = 1  # next tenth to report

    def __call__(self, done: int, total: int | None = None) -> None:
        total = total or self.total
        fraction = done / total if total else 1.0
        tenths = 10 * done // total if total else 10
        if not self.tty and tenths < self._next_line and done < total:
            return
        self._next_line = tenths + 1
        elapsed = time.perf_counter() - self.started
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else math.inf
        filled = round(self.width * fraction)
        bar = "#" * filled + "." * (self.width - filled)
        text = (
            f"sweep [{bar}] {100 * fraction:5.1f} % {done}/{total} vehicles, {rate:,.0f} vehicles/s"
        )
        text += f", {_clock(eta)} left" if done < total else f", {_clock(elapsed)}"
        if self.tty:
            end = "\n" if done >= total else ""
            self.stream.write("\r" + text + end)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    seconds = round(seconds)
    return f"{seconds // 60}:{seconds % 60:02d}"


# -- the output folder -----------------------------------------------------------------------
def write_sweep(
    result: BatchResult,
    folder: str | Path,
    plan: SweepPlan | None = None,
    table_format: str = "auto",
    plots: bool = True,
    paths: int = 40,
    extra: dict | None = None,
) -> tuple[Path, dict]:
    """Write a sweep's folder whole or not at all: ``results.parquet`` (or ``.csv``),
    ``sweep.json``, ``scenario.toml`` and the figures. Returns (folder, summary)."""
    from .batch import parquet_available
    from .output import atomic_folder, write_json

    notes = check_format(table_format)
    summary = sweep_summary(result, plan, **(extra or {}))
    with atomic_folder(folder) as staging:
        if table_format == "csv" or not parquet_available():
            table = result.write_csv(staging / "results.csv")
        else:
            table = result.write_parquet(staging / "results.parquet")
        summary["table"] = table.name
        summary["notes"] = notes
        (staging / "scenario.toml").write_text(result.scenario.to_toml())
        if plots:
            from .sweep_plots import save_sweep_figures

            summary["figures"] = [p.name for p in save_sweep_figures(result, staging, plan, paths)]
        write_json(staging / "sweep.json", summary)
    return Path(folder), summary


def check_format(table_format: str) -> list[str]:
    """Refuse an impossible table format before any flight; return notes to print."""
    from .batch import parquet_available

    if table_format not in ("auto", "csv", "parquet"):
        raise ScenarioError(f"--format: must be auto, csv or parquet, got {table_format!r}")
    if table_format == "parquet" and not parquet_available():
        raise ScenarioError('--format parquet: needs pyarrow (pip install "mav2d[parquet]")')
    if table_format == "auto" and not parquet_available():
        return ['pyarrow is not installed: wrote results.csv (pip install "mav2d[parquet]")']
    return []


def connect(address: str):
    """A Dask client for ``tcp://HOST:PORT`` (needs the optional extra mav2d[dask])."""
    try:
        from distributed import Client
    except ImportError:
        raise ScenarioError('--scheduler: needs Dask (pip install "mav2d[dask]")') from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as error:
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ScenarioError(f"--scheduler {address}: cannot connect ({reason})") from None


def run_sweep(args: Any, scenario: Any, out: Path) -> int:
    """``mav2d sweep``: plan, fly (locally or on Dask), write the folder, print a summary."""
    from .batch import simulate_batch

    plan = plan_from_specs(args.grid, args.random, args.samples, args.seed)
    if args.paths < 0:
        raise ScenarioError(f"--paths: must be >= 0, got {args.paths}")
    check_format(args.format)
    variations = plan.variations()
    client = connect(args.scheduler) if args.scheduler else None
    try:
        progress = None if args.quiet else ProgressBar(plan.vehicles)
        result = simulate_batch(
            scenario, variations, client=client, threads=args.threads, progress=progress
        )
    finally:
        if client is not None:
            client.close()
    extra = {"scheduler": args.scheduler, "threads": args.threads}
    folder, summary = write_sweep(
        result, out, plan, args.format, plots=not args.no_plots, paths=args.paths, extra=extra
    )
    print(format_sweep(summary))
    for note in summary["notes"]:
        print(f"note          {note}")
    print(f"wrote         {folder}/")
    return 0
