"""Batch engine throughput: vehicle-steps per second for the seed flight with perturbed
starts, on 1 thread and on all threads, beside the single-flight figure.

Every vehicle starts at the seed's (0.5, 1.5) m moved by U(-0.05, 0.05) m in x and in y
(fixed seed), flies the full loop (controller, RK4, divergence check, exact footprint
clearance, waypoint and time checks) and keeps its summary only (no telemetry), as the
hand-written C reference in ``benchmarks/c_reference.py`` does in its batch mode. With
``--compare-c`` (needs gcc) that reference runs too, interleaved, on the same threads.

Run:  python benchmarks/batch.py [--sizes 1e3,1e4,1e5,1e6] [--threads 1,2]
                                 [--compare-c] [--c-sizes 1e4,1e5] [--write DIR]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from mav2d import seed_scenario, simulate, simulate_batch  # noqa: E402
from mav2d.engine import fly, model_records  # noqa: E402


def perturbed_starts(n: int, seed: int = 20240601) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "mission.start[0]": 0.5 + rng.uniform(-0.05, 0.05, n),
        "mission.start[1]": 1.5 + rng.uniform(-0.05, 0.05, n),
    }


def single_flight(reps: int) -> tuple[float, float, int]:
    """ns per step of the seed flight: compiled loop alone, and simulate() with telemetry."""
    scenario = seed_scenario()
    vehicle, gains, settings = model_records(scenario)
    arena, vertices, offsets = scenario.world().kernel_arrays()
    args = (scenario.initial_state, vehicle, gains, settings, scenario.route, arena, vertices)
    steps = fly(*args, offsets, False)[1]
    best_loop = best_sim = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            fly(*args, offsets, False)
        best_loop = min(best_loop, (time.perf_counter() - t0) / reps / steps * 1e9)
        t0 = time.perf_counter()
        for _ in range(max(1, reps // 4)):
            simulate(scenario)
        best_sim = min(best_sim, (time.perf_counter() - t0) / max(1, reps // 4) / steps * 1e9)
    return best_loop, best_sim, int(steps)


def batch(n: int, threads: int) -> tuple[float, object]:
    result = simulate_batch(seed_scenario(), perturbed_starts(n), threads=threads)
    return result.vehicle_steps / result.elapsed, result


def load_c_reference(path: Path):
    if not path.exists():
        return None
    spec = importlib.util.spec_from_file_location("c_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e3,1e4,1e5,1e6", help="batch sizes")
    all_threads = numba.config.NUMBA_NUM_THREADS
    ap.add_argument("--threads", default=f"1,{all_threads}", help="thread counts")
    ap.add_argument("--reps", type=int, default=200, help="single-flight repetitions")
    ap.add_argument("--compare-c", action="store_true", help="also run the C reference")
    ap.add_argument("--c-sizes", default="1e4,1e5", help="batch sizes for the C reference")
    ap.add_argument(
        "--c-reference", type=Path, default=HERE / "c_reference.py", help="its driver script"
    )
    ap.add_argument("--write", metavar="DIR", help="also time writing the largest table there")
    a = ap.parse_args(argv)
    sizes = [int(float(s)) for s in a.sizes.split(",") if s]
    threads = [int(t) for t in a.threads.split(",") if t]

    simulate_batch(seed_scenario(), perturbed_starts(4))  # compile or load the cache
    print(
        f"mav2d batch engine, seed scenario with perturbed starts (U +-0.05 m); numba "
        f"{numba.__version__}, threading layer {numba.threading_layer()}, "
        f"cpu_count {os.cpu_count()}"
    )
    loop_ns, sim_ns, steps = single_flight(a.reps)
    print(
        f"single flight: {loop_ns:6.1f} ns/step = {1e9 / loop_ns:.3e} steps/s (compiled loop, "
        f"no telemetry); {sim_ns:6.1f} ns/step with simulate() and telemetry; {steps} steps"
    )
    largest = None
    for n in sizes:
        for t in threads:
            rate, result = batch(n, t)
            counts = ", ".join(f"{k} {v}" for k, v in result.counts().items() if v)
            print(
                f"batch N={n:>8d} threads={t:>2d}: {rate:.3e} vehicle-steps/s "
                f"({result.vehicle_steps} steps in {result.elapsed:.2f} s, "
                f"{n / result.elapsed:,.0f} vehicles/s; {counts})"
            )
            largest = result
    if a.write and largest is not None:
        folder = Path(a.write)
        folder.mkdir(parents=True, exist_ok=True)
        for writer, name in (
            (largest.write_parquet, "results.parquet"),
            (largest.write_csv, "results.csv"),
        ):
            t0 = time.perf_counter()
            try:
                writer(folder / name)
            except ImportError as error:
                print(f"table: {error}")
                continue
            size = (folder / name).stat().st_size / 2**20
            print(
                f"table: {name} of {len(largest)} rows in {time.perf_counter() - t0:.2f} s "
                f"({size:.0f} MiB)"
            )

    if a.compare_c:
        c = load_c_reference(a.c_reference)
        if c is None:
            print(f"C reference: {a.c_reference} not found")
            return 0
        with tempfile.TemporaryDirectory(prefix="mav2d_cref_") as tmp:
            exe = c.compile_loop(Path(tmp))
            params = Path(tmp) / "seed.txt"
            params.write_text(c.params_text(c.SEED))
            for n in (int(float(s)) for s in a.c_sizes.split(",") if s):
                for t in threads:
                    r = c.run(exe, params, "batch", n, t, 1)
                    c_rate = float(r["vehicle_steps_per_s"])
                    ours, _ = batch(n, t)
                    print(
                        f"vs C  N={n:>8d} threads={t:>2d}: C {c_rate:.3e}, mav2d {ours:.3e} "
                        f"vehicle-steps/s, ratio {ours / c_rate:.2f}"
                    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
