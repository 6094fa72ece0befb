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
    """The scenario named on the command line (the seed by default), with its ``--set``
    overrides applied; every mistake is a ScenarioError raised before anything is written."""
    from .overrides import apply_overrides
    from .scenario import load_scenario, seed_scenario

    scenario = load_scenario(args.scenario) if args.scenario else seed_scenario()
    return apply_overrides(scenario, getattr(args, "set", None) or [])


def _add_set(p) -> None:
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a field, e.g. vehicle.mass=1.2 or control.position_kp=[0.3,0.3] "
        "(repeatable; VALUE is a TOML value)",
    )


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
    _add_set(p)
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
    out = _default_out(scenario, args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"{out}: exists and is not a folder (--out)")
    flight = simulate(scenario)
    try:
        write_run(flight, out, plots=not args.no_plots)
    except OSError as error:
        raise ScenarioError(f"{out}: cannot write the output ({error.strerror or error})") from None
    print(format_summary(flight.summary()))
    print(f"wrote         {out}/")
    return 0


# -- show, check, scenarios ---------------------------------------------------------------
def add_show(sub) -> None:
    p = sub.add_parser(
        "show", help="print the fully resolved scenario as TOML (start a file from it)"
    )
    p.add_argument(
        "scenario", nargs="?", help="a scenario TOML file or built-in name (default: seed)"
    )
    _add_set(p)
    p.set_defaults(func=cmd_show)


def cmd_show(args: argparse.Namespace) -> int:
    sys.stdout.write(_resolve(args).to_toml())
    return 0


def add_check(sub) -> None:
    p = sub.add_parser("check", help="validate scenario files without running them")
    p.add_argument("files", nargs="+", metavar="FILE", help="scenario TOML files or built-in names")
    p.set_defaults(func=cmd_check)


def cmd_check(args: argparse.Namespace) -> int:
    """Every problem of every file, one line each; exit status 2 if any."""
    from .scenario import load_scenario

    failed = False
    for source in args.files:
        try:
            scenario = load_scenario(source)
        except ScenarioError as error:
            failed = True
            for message in error.errors:
                print(f"error: {_one_line(message)}", file=sys.stderr)
        else:
            print(f"{_one_line(source)}: OK (scenario '{scenario.name}')")
    return 2 if failed else 0


def add_scenarios(sub) -> None:
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=cmd_scenarios)


def cmd_scenarios(args: argparse.Namespace) -> int:
    from .scenario import builtin_names, load_scenario

    names = builtin_names()
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {_one_line(load_scenario(name).description)}")
    return 0


# -- entry point ------------------------------------------------------------------------
COMMANDS = [add_run, add_show, add_check, add_scenarios]


def _one_line(text: str) -> str:
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


def _error_line(error: ScenarioError) -> str:
    """The first problem, and how many more there are (``mav2d check`` lists them all)."""
    more = len(error.errors) - 1
    tail = f" (and {more} more problem{'s' if more > 1 else ''})" if more > 0 else ""
    return f"error: {_one_line(str(error))}{tail}"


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
        print(_error_line(error), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
