"""How long the seed flight takes to render as an animation, and how large the files are.

    PYTHONPATH=src python benchmarks/bench_animate.py [--fps 25] [--width 800]

Prints figures; asserts nothing. The first call compiles the engine (numba caches it).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mav2d import seed_scenario, simulate
from mav2d.animate import Renderer, Track, frame_times, save_animation


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--fps", type=float, default=25.0)
    parser.add_argument("--width", type=int, default=800)
    args = parser.parse_args()

    flight = simulate(seed_scenario())
    track = Track.from_flight(flight)
    times = frame_times(track.duration, args.fps)

    start = time.perf_counter()
    renderer = Renderer(track, width=args.width)
    setup = time.perf_counter() - start
    start = time.perf_counter()
    for t in times:
        renderer.draw(float(t))
    draw = time.perf_counter() - start
    print(f"frames            {len(times)} ({track.duration:.2f} s of flight at {args.fps:g} fps)")
    print(f"figure setup      {setup:.3f} s")
    print(f"draw only         {draw:.2f} s ({1e3 * draw / len(times):.2f} ms/frame)")

    formats = ["gif"]
    try:
        import imageio_ffmpeg  # noqa: F401

        formats.append("mp4")
    except ImportError:
        print("mp4               skipped (imageio-ffmpeg not installed)")
    with tempfile.TemporaryDirectory() as folder:
        for fmt in formats:
            path = Path(folder) / f"seed.{fmt}"
            start = time.perf_counter()
            save_animation(flight, path, fps=args.fps, width=args.width)
            total = time.perf_counter() - start
            size = path.stat().st_size / 1e6
            print(f"{fmt} end to end    {total:.2f} s, {size:.2f} MB")


if __name__ == "__main__":
    main()
