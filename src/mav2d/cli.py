"""The ``mav2d`` command.

Every subcommand is a pair: ``add_<name>(subparsers)`` declares its arguments and
``cmd_<name>(args)`` runs it. A ScenarioError (anything the user can get wrong) is
printed as one line ``error: ...`` with exit status 2; nothing is left half-written.
"""

from __future__ import annotations

import argparse
import os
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
    p.add_argument(
        "--animate", action="store_true", help="also write animation.gif (real time, 25 fps)"
    )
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
    plan = None
    if scenario.planning.method != "manual":
        from .planning import plan_and_fly

        plan, flight = plan_and_fly(scenario, on_try=_print_try)
        print(format_plan(plan))
    else:
        flight = simulate(scenario)
    try:
        write_run(
            flight,
            out,
            plots=not args.no_plots,
            plan=plan,
            extra=_run_extras(flight, args.animate),
        )
    except OSError as error:
        raise ScenarioError(f"{out}: cannot write the output ({error.strerror or error})") from None
    print(format_summary(flight.summary()))
    print(f"wrote         {out}/")
    return 0


def _run_extras(flight, animate: bool):
    """legs.json (per-leg metrics) and, with --animate, animation.gif, written inside the
    run's atomic folder."""

    def extra(folder: Path) -> None:
        from .analysis import leg_metrics
        from .output import write_json

        write_json(folder / "legs.json", {"legs": leg_metrics(flight)})
        if animate:
            from .animate import save_animation

            save_animation(flight, folder / "animation.gif", progress=True)

    return extra


# -- animate ----------------------------------------------------------------------------
def add_animate(sub) -> None:
    p = sub.add_parser(
        "animate", help="render a flight as a GIF or MP4 (from a run folder or a scenario)"
    )
    p.add_argument(
        "source",
        nargs="?",
        metavar="SCENARIO|RUN_DIR",
        help="a run folder (its telemetry.csv, no re-simulation) or a scenario TOML file or "
        "built-in name (default: seed)",
    )
    p.add_argument(
        "--out", help="output file (default: RUN_DIR/animation.<fmt> or mav2d-out/<name>.<fmt>)"
    )
    p.add_argument("--format", choices=("gif", "mp4"), help="default: from --out, else gif")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="simulated seconds per second (default 1: real time)",
    )
    p.add_argument(
        "--tilt-scale",
        type=float,
        default=1.0,
        help="draw the pitch this many times larger (labelled in the frame; default 1: true)",
    )
    p.add_argument("--width", type=int, default=800, help="frame width in pixels (default 800)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_animate)


def cmd_animate(args: argparse.Namespace) -> int:
    from .animate import Track, check_options, save_animation
    from .engine import simulate
    from .scenario import load_scenario, seed_scenario

    suffix = Path(args.out).suffix.lstrip(".").lower() if args.out else ""
    fmt = args.format or suffix or "gif"
    if args.format and suffix in ("gif", "mp4") and suffix != args.format:
        raise ScenarioError(f"--out: a .{suffix} file cannot hold --format {args.format}")
    check_options(args.fps, args.speed, fmt, args.tilt_scale, args.width)
    if args.source and Path(args.source).is_dir():
        track = Track.from_run(args.source)
        out = Path(args.out) if args.out else Path(args.source) / f"animation.{fmt}"
    else:
        scenario = load_scenario(args.source) if args.source else seed_scenario()
        track = Track.from_flight(simulate(scenario))
        out = Path(args.out) if args.out else Path("mav2d-out") / f"{scenario.name}.{fmt}"
    info = save_animation(
        track,
        out,
        fmt=fmt,
        fps=args.fps,
        speed=args.speed,
        tilt_scale=args.tilt_scale,
        width=args.width,
        progress=not args.quiet,
    )
    seconds = info["frames"] / info["fps"]
    print(
        f"wrote         {out} ({info['frames']} frames, {info['width']} x {info['height']} px, "
        f"{seconds:.2f} s at {info['fps']:g} fps, {track.duration:.2f} s of flight)"
    )
    return 0


# -- analyze ----------------------------------------------------------------------------
def add_analyze(sub) -> None:
    p = sub.add_parser(
        "analyze",
        help="loop settling times, the closed loop linearised about hover, step responses, "
        "per-leg metrics",
    )
    p.add_argument(
        "scenario", nargs="?", help="a scenario TOML file or built-in name (default: seed)"
    )
    p.add_argument("--out", help="output folder (default: mav2d-out/<name>-analysis)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    _add_set(p)
    p.set_defaults(func=cmd_analyze)


def cmd_analyze(args: argparse.Namespace) -> int:
    from .analysis import analyze, format_analysis, save_analysis

    scenario = _resolve(args)
    analysis = analyze(scenario)
    out = _default_out(scenario, args.out, "-analysis")
    save_analysis(analysis, out, plots=not args.no_plots)
    print(format_analysis(analysis))
    print(f"wrote         {out}/")
    return 0


# -- plan -------------------------------------------------------------------------------
def add_plan(sub) -> None:
    p = sub.add_parser(
        "plan",
        help="find the shortest route that keeps a clearance, and verify it by flying it",
    )
    p.add_argument(
        "scenario", nargs="?", help="a scenario TOML file or built-in name (default: seed)"
    )
    p.add_argument("--out", help="output folder (default: mav2d-out/<name>-plan)")
    p.add_argument(
        "--method",
        choices=("visibility", "grid"),
        help="planner (default: the scenario's planning.method, or visibility if manual)",
    )
    p.add_argument(
        "--clearance", type=float, help="m (default: planning.clearance, or arm + margin)"
    )
    p.add_argument("--no-verify", action="store_true", help="do not fly the plan")
    _add_set(p)
    p.add_argument("--no-plots", action="store_true", help="skip plan.png")
    p.set_defaults(func=cmd_plan)


def _print_try(number: int, t) -> None:
    if t.min_clearance is None:
        print(f"try {number:<9} clearance {t.clearance:.3f} m: no route")
        return
    outcome = f"reached at {t.arrival_time:.2f} s" if t.status == "reached" else t.status.upper()
    verdict = "clear" if t.clear else "too close, re-plan"
    print(
        f"try {number:<9} clearance {t.clearance:.3f} m: {outcome}, flown clearance "
        f"{t.min_clearance:.4f} m: {verdict}"
    )


def format_plan(plan) -> str:
    r = plan.route
    kind = "shortest" if r.method == "visibility" else "on the grid"
    lines = [
        f"plan          {plan.method}, clearance {plan.clearance:.3f} m (margin {plan.margin:g} m)",
        f"route         {r.length:.4f} m {kind}; {len(plan.waypoints)} waypoints, "
        f"{r.waypoint_length:.4f} m through them",
    ]
    if r.short_segments:
        lines.append(
            f"note          {r.short_segments} waypoint legs stay shorter than "
            "simulation.waypoint_radius (merging them would cut into the clearance)"
        )
    return "\n".join(lines)


def _toml_points(points) -> str:
    return "[" + ", ".join(f"[{x:.6f}, {y:.6f}]" for x, y in points) + "]"


def cmd_plan(args: argparse.Namespace) -> int:
    from .output import atomic_folder, write_json
    from .planning import plan as make_plan

    scenario = _resolve(args)
    method = args.method or (
        scenario.planning.method if scenario.planning.method != "manual" else "visibility"
    )
    if args.clearance is not None and not (0 < args.clearance < float("inf")):
        raise ScenarioError(f"--clearance: must be a finite number > 0, got {args.clearance}")
    result = make_plan(
        scenario,
        method=method,
        clearance=args.clearance,
        verify=False if args.no_verify else None,
        on_try=_print_try,
    )
    out = _default_out(scenario, args.out, "-plan")
    with atomic_folder(out) as staging:
        write_json(staging / "plan.json", result.to_dict())
        if not args.no_plots:
            from .plan_figures import save_plan_figure

            save_plan_figure(result, staging / "plan.png")
    print(f"scenario      {scenario.name}")
    print(format_plan(result))
    print(f"waypoints = {_toml_points(result.waypoints)}")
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
    _add_set(p)
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import run_sweep

    scenario = _resolve(args)
    return run_sweep(args, scenario, _default_out(scenario, args.out, "-sweep"))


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
COMMANDS = [
    add_run,
    add_show,
    add_check,
    add_scenarios,
    add_plan,
    add_sweep,
    add_analyze,
    add_animate,
]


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
    except BrokenPipeError:
        # the reader went away (`mav2d show | head`): stop quietly, as other tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
