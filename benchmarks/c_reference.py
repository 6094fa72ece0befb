"""Hand-written C reference loop: the speed bar for mav2d's simulation engine.

Compiles ``benchmarks/c_reference/loop.c`` with ``gcc -O2 -march=native -fopenmp`` (no
``-ffast-math``: IEEE-exact maths) into a temporary directory and reports

* single flight: ns per step (median over repeated seed flights), with the full per-step
  work (controller, RK4, divergence check, footprint clearance against the arena and every
  obstacle edge, collision / waypoint / time checks, a 13-double telemetry row per step),
  and the seed flight's outcome so one can check it agrees with SPEC.md (2424 steps,
  min clearance 0.2619 m);
* batch: vehicle-steps per second for N vehicles with starts perturbed by U(-0.05, 0.05) m
  (fixed seed), no telemetry, OpenMP over vehicles, on 1 thread and on all threads;
* the same with the clearance check switched off, to show what it costs.

Run:  python benchmarks/c_reference.py  [--reps 200] [--sizes 10000,100000]
                                        [--no-clear-sizes 10000] [--threads N]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "c_reference" / "loop.c"
CFLAGS = ["-O2", "-march=native", "-fopenmp"]

# The seed scenario of SPEC.md (Table 1 and text).
M, G = 1.0, 9.81
SEED = {
    "mass": M,
    "arm_length": 0.2,
    "inertia": 0.02,
    "gravity": G,
    "rotor_force_min": 0.375 * M * G,
    "rotor_force_max": M * G,
    "max_tilt_deg": 30.0,
    "attitude_kp": 6.0,
    "attitude_kd": 3.0,
    "position_kp": (0.2, 0.2),
    "position_kd": (0.8, 0.8),
    "guidance_gain": (1.5, 1.5),
    "time_step": 0.01,
    "max_time": 60.0,
    "waypoint_radius": 0.1,
    "arena": (0.0, 0.0, 4.0, 3.0),
    "start": (0.5, 1.5),
    "route": [(0.5, 2.5), (2.0, 2.5), (2.0, 1.5), (3.5, 1.5), (3.5, 2.5)],
    "obstacles": [
        [(1.0, 1.0), (1.0, 2.0), (1.5, 2.0), (1.5, 1.0)],
        [(2.5, 2.0), (2.5, 3.0), (3.0, 3.0), (3.0, 2.0)],
    ],
}


def params_text(p: dict) -> str:
    """The whitespace-separated parameter stream loop.c reads."""
    nums: list[float] = [
        p["mass"],
        p["arm_length"],
        p["inertia"],
        p["gravity"],
        p["rotor_force_min"],
        p["rotor_force_max"],
        p["max_tilt_deg"],
        p["attitude_kp"],
        p["attitude_kd"],
        *p["position_kp"],
        *p["position_kd"],
        *p["guidance_gain"],
        p["time_step"],
        p["max_time"],
        p["waypoint_radius"],
        *p["arena"],
        *p["start"],
        len(p["route"]),
    ]
    for w in p["route"]:
        nums.extend(w)
    nums.append(len(p["obstacles"]))
    for poly in p["obstacles"]:
        nums.append(len(poly))
        for v in poly:
            nums.extend(v)
    return " ".join(repr(float(v)) for v in nums) + "\n"


def compile_loop(workdir: Path) -> Path:
    gcc = shutil.which("gcc") or "/usr/bin/gcc"
    exe = workdir / "loop"
    cmd = [gcc, *CFLAGS, "-o", str(exe), str(SOURCE), "-lm"]
    subprocess.run(cmd, check=True)
    return exe


def run(exe: Path, *args: object) -> dict[str, str]:
    out = subprocess.run(
        [str(exe), *map(str, args)], check=True, capture_output=True, text=True
    ).stdout
    res = {}
    for line in out.splitlines():
        key, _, value = line.partition(" ")
        res[key] = value
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=200, help="repeated seed flights")
    ap.add_argument("--sizes", default="10000,100000", help="batch sizes (with clearance)")
    ap.add_argument(
        "--no-clear-sizes", default="10000", help="batch sizes for the no-clearance variant"
    )
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="'all threads'")
    a = ap.parse_args(argv)
    sizes = [int(float(s)) for s in a.sizes.split(",") if s]
    nc_sizes = [int(float(s)) for s in a.no_clear_sizes.split(",") if s]
    thread_counts = sorted({1, a.threads})

    with tempfile.TemporaryDirectory(prefix="mav2d_cref_") as tmp:
        work = Path(tmp)
        exe = compile_loop(work)
        pfile = work / "seed.txt"
        pfile.write_text(params_text(SEED))

        print(f"C reference loop: gcc {' '.join(CFLAGS)} ({SOURCE.name}), seed scenario")
        load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
        print(f"cpu_count {os.cpu_count()}, load average {load} (other load skews timings)")
        for clear in (1, 0):
            r = run(exe, pfile, "single", a.reps, clear)
            label = "with clearance" if clear else "NO clearance  "
            print(
                f"single flight {label}: {float(r['ns_per_step_median']):8.1f} ns/step "
                f"(median of {a.reps}, min {float(r['ns_per_step_min']):.1f}), telemetry on"
            )
            if clear:
                seed = r
        fr = seed["force_range"].split()
        print(
            f"seed flight: status {seed['status']}, steps {seed['steps']}, "
            f"min clearance {float(seed['min_clearance']):.4f} m, "
            f"path length {float(seed['path_length']):.4f} m, "
            f"max |theta| {float(seed['max_abs_theta_deg']):.4f} deg, "
            f"rotor forces {float(fr[0]):.4f}..{float(fr[1]):.4f} N"
        )
        ok = seed["status"] == "reached" and seed["steps"] == "2424"
        ok = ok and abs(float(seed["min_clearance"]) - 0.2619) < 5e-5
        print(f"seed flight agrees with SPEC.md (2424 steps, 0.2619 m): {'yes' if ok else 'NO'}")

        for clear, ns in ((1, sizes), (0, nc_sizes)):
            for n in ns:
                for t in thread_counts:
                    r = run(exe, pfile, "batch", n, t, clear)
                    label = "with clearance" if clear else "NO clearance  "
                    print(
                        f"batch {label} N={n:>7d} threads={t:>2d}: "
                        f"{float(r['vehicle_steps_per_s']):.3e} vehicle-steps/s "
                        f"({int(r['vehicle_steps'])} steps in {float(r['seconds']):.2f} s; "
                        f"{r['reached'].split()[0]} reached)"
                    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
