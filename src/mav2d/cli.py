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
    p.add_argument(
        "--animate", action="store_true", help="also write animation.gif (real time, 25 fps)"
    )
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
    plan = None
    if scenario.planning.method != "manual":
        from .planning import plan_and_fly

        plan, flight = plan_and_fly(scenario, on_try=_print_try)
        print(format_plan(plan))
    else:
        flight = simulate(scenario)
    out = _default_out(scenario, args.out)
    write_run(
        flight, out, plots=not args.no_plots, plan=plan, extra=_run_extras(flight, args.animate)
    )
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


# -- entry point ------------------------------------------------------------------------
COMMANDS = [add_run, add_plan, add_analyze, add_animate]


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
    except BrokenPipeError:
        # the reader went away (`mav2d show | head`): stop quietly, as other tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
