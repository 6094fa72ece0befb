"""How long `mav2d analyze` takes on the seed (without and with its figures).

    PYTHONPATH=src python benchmarks/bench_analyze.py

Prints figures; asserts nothing.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from mav2d import seed_scenario
from mav2d.analysis import analyze, save_analysis


def main() -> None:
    scenario = seed_scenario()
    analyze(scenario)  # compile and warm up
    start = time.perf_counter()
    analysis = analyze(scenario)
    print(f"analyze (seed)        {time.perf_counter() - start:.3f} s")
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        save_analysis(analysis, Path(folder) / "out")
        print(f"json + two figures    {time.perf_counter() - start:.3f} s")


if __name__ == "__main__":
    main()
