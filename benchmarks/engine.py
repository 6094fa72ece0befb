"""Speed of one flight: ns per simulated step, compile and cache-load times.

    python benchmarks/engine.py [--repeats N]

Prints, for the seed flight (2424 steps):
- the first call in a fresh process with an empty numba cache (compilation), and with
  the cache that call wrote (cache load), each measured in its own subprocess;
- ns per step through ``mav2d.simulate`` (scenario -> Flight, telemetry kept);
- ns per step through the bare compiled loop ``engine.fly``, with and without telemetry.
Figures are medians over repeated runs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

FIRST_CALL = """
import time
t0 = time.perf_counter()
import mav2d
s = mav2d.seed_scenario()
t1 = time.perf_counter()
mav2d.simulate(s)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def first_call(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", FIRST_CALL], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    return float(out[0]), float(out[1])


def median_ns_per_step(fun, steps: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fun()
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as cache:
        import_s, compile_s = first_call(cache)
        _, load_s = first_call(cache)
    print(f"import mav2d + load seed scenario       {import_s * 1e3:8.1f} ms")
    print(f"first simulate(), empty numba cache     {compile_s * 1e3:8.1f} ms  (compilation)")
    print(f"first simulate(), cache present         {load_s * 1e3:8.1f} ms  (cache load)")

    import mav2d
    from mav2d import engine

    scenario = mav2d.seed_scenario()
    flight = mav2d.simulate(scenario)
    steps = flight.steps
    vehicle, gains, settings = engine.model_records(scenario)
    route = scenario.route
    arena, vertices, offsets = scenario.world().kernel_arrays()
    initial = scenario.initial_state

    def bare(record: bool):
        return lambda: engine.fly(
            initial, vehicle, gains, settings, route, arena, vertices, offsets, record
        )

    bare(True)()
    per_step_api = median_ns_per_step(lambda: mav2d.simulate(scenario), steps, args.repeats)
    per_step_rec = median_ns_per_step(bare(True), steps, args.repeats)
    per_step_bare = median_ns_per_step(bare(False), steps, args.repeats)
    print(f"seed flight: {steps} steps, {flight.status}; medians of {args.repeats} runs")
    print(f"mav2d.simulate(seed)                    {per_step_api:8.1f} ns/step")
    print(f"engine.fly, telemetry kept              {per_step_rec:8.1f} ns/step")
    print(f"engine.fly, summary only                {per_step_bare:8.1f} ns/step")


if __name__ == "__main__":
    main()
