"""The ``mav2d`` command.

Every subcommand is a pair: ``add_<name>(subparsers)`` declares its arguments and
``cmd_<name>(args)`` runs it. A ScenarioError (anything the user can get wrong) is
printed as one line ``error: ...`` with exit status 2; nothing is left half-written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import ScenarioError


def _resolve(args: argparse.Namespace):
    """The scenario named on the command line (the seed by default)."""
    from .scenario import load_scenario, seed_scenario

    return load_scenario(args.scenario) if args.scenario else seed_scenario()


def _default_out(scenario, out: str | None, suffix: str = "") -> Path:
    return Path(out) if out else Path("mav2d-out") / f"{scenario.name}{suffix}"


# -- run --------------------------------------------------------------------------------
def add_run(sub) -> None:
    p = sub.add_parser("run", help="fly a scenario and write its telemetry, summary and figures")
    p.add_argument(
        "scenario", nargs="?", help="a scenario TOML file or built-in name (default: seed)"
    )
    p.add_argument("--out", help="output folder (default: mav2d-out/<name>)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.set_defaults(func=cmd_run)


def format_summary(summary: dict) -> str:
    s = summary
    lines = [f"scenario      {s['scenario']}"]
    if s["status"] == "reached":
        lines.append(
            f"outcome       reached the goal at t = {s['arrival_time']:.2f} s ({s['steps']} steps)"
        )
    else:
        lines.append(
            f"outcome       {s['status'].upper()} at t = {s['duration']:.2f} s ({s['steps']} steps)"
        )
    times = ", ".join("-" if t is None else f"{t:.2f}" for t in s["waypoint_times"])
    lines.append(f"waypoints     reached at [{times}] s")
    lines.append(
        f"pitch         max {s['max_pitch_deg']:.4f} deg "
        f"(command max {s['max_pitch_command_deg']:.4f} deg)"
    )
    lines.append(f"rate          max {s['max_angular_velocity_deg_s']:.4f} deg/s")
    lo, hi = min(s["rotor_force_min"]), max(s["rotor_force_max"])
    lines.append(f"rotor forces  {lo:.4f} .. {hi:.4f} N")
    sat = s["saturation_steps"]
    engaged = ", ".join(f"{k} {v} steps" for k, v in sat.items() if v)
    lines.append(f"saturation    {engaged if engaged else 'none engaged'}")
    lines.append(f"clearance     min {s['min_clearance']:.4f} m (footprint to obstacles and walls)")
    lines.append(f"path length   {s['path_length']:.4f} m")
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    from .engine import simulate
    from .output import write_run

    scenario = _resolve(args)
    flight = simulate(scenario)
    out = _default_out(scenario, args.out)
    write_run(flight, out, plots=not args.no_plots)
    print(format_summary(flight.summary()))
    print(f"wrote         {out}/")
    return 0


# -- sweep ------------------------------------------------------------------------------
def add_sweep(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="fly many variations of a scenario (grid or Monte Carlo) and summarise them",
        description="Fly one vehicle per grid point and/or random draw, in parallel, and "
        "write results.parquet (or .csv), sweep.json and figures.",
    )
    p.add_argument(
        "scenario", nargs="?", help="a scenario TOML file or built-in name (default: seed)"
    )
    p.add_argument(
        "--grid",
        action="append",
        metavar="FIELD=START:STOP:COUNT",
        help="evenly spaced values of a field; several grids form their product",
    )
    p.add_argument(
        "--random",
        action="append",
        metavar="FIELD=DIST",
        help="random values of a field: normal(MU,SIGMA) or uniform(LO,HI)",
    )
    p.add_argument(
        "--samples", type=int, help="random draws (per grid point with a grid; default 100)"
    )
    p.add_argument("--seed", type=int, help="seed of the random draws (default 0)")
    p.add_argument("--out", help="output folder (default: mav2d-out/<name>-sweep)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask cluster")
    p.add_argument("--threads", type=int, help="local threads (default: all cores)")
    p.add_argument(
        "--format", default="auto", choices=("auto", "parquet", "csv"), help="results table"
    )
    p.add_argument("--paths", type=int, default=40, help="flights drawn in paths.png (0: none)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import run_sweep

    scenario = _resolve(args)
    return run_sweep(args, scenario, _default_out(scenario, args.out, "-sweep"))


# -- entry point ------------------------------------------------------------------------
COMMANDS = [add_run, add_sweep]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mav2d",
        description="Simulate, control and analyse a planar two-rotor MAV.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
