"""mav2d.animate: frame count and timing, the vehicle where the telemetry says, the drawn
tilt, run folders without re-simulation, formats and errors. Kept cheap: small frames and
low frame rates."""

from __future__ import annotations

import io
import math
import sys

import numpy as np
import pytest
from PIL import Image

import mav2d.engine
from mav2d import seed_scenario, simulate
from mav2d.animate import (
    BODY_COLOR,
    AnimationError,
    Progress,
    Renderer,
    Track,
    frame_times,
    gif_delays,
    save_animation,
)
from mav2d.cli import main

WIDTH = 320


@pytest.fixture(scope="module")
def flight():
    return simulate(seed_scenario())


def _body_pixels(frame: np.ndarray, renderer: Renderer, tolerance: float = 40.0) -> np.ndarray:
    """(row, column) of the pixels in the main view drawn in the body colour."""
    target = np.array([int(BODY_COLOR[i : i + 2], 16) for i in (1, 3, 5)], dtype=float)
    near = np.linalg.norm(frame[:, :, :3].astype(float) - target, axis=2) < tolerance
    x0, y0, x1, y1 = renderer.ax.bbox.extents  # display pixels, origin bottom left
    h = frame.shape[0]
    mask = np.zeros_like(near)
    mask[int(h - y1) : int(h - y0), int(x0) : int(x1)] = True
    return np.argwhere(near & mask)


def _body_centre(frame, renderer):
    pixels = _body_pixels(frame, renderer)
    assert len(pixels) > 10, "the vehicle's body is not in the frame"
    row, col = pixels.mean(axis=0)
    return renderer.data_point(col + 0.5, row + 0.5)


def test_frame_times_real_time():
    times = frame_times(24.24, fps=25.0, speed=1.0)
    assert len(times) == 607  # 0, 0.04, ..., 24.24 s
    np.testing.assert_allclose(np.diff(times), 0.04, atol=1e-12)
    assert times[-1] == 24.24
    odd = frame_times(24.24, fps=4.0, speed=1.0)  # 0 .. 24.0 every 0.25 s, then the end
    assert len(odd) == 98 and odd[-2] == 24.0 and odd[-1] == 24.24
    assert len(frame_times(24.24, fps=5.0, speed=2.0)) == 62  # 0 .. 24.0 every 0.4 s + end


def test_gif_delays_keep_real_time():
    for fps in (25.0, 30.0, 12.0, 7.0):
        delays = gif_delays(300, fps)
        assert all(d % 10 == 0 and d >= 10 for d in delays)
        assert abs(sum(delays) - 300 * 1000.0 / fps) <= 5.0
    assert set(gif_delays(10, 25.0)) == {40}


def test_seed_gif_frames_and_vehicle_at_start_and_goal(flight, tmp_path):
    path = tmp_path / "seed.gif"
    info = save_animation(flight, path, fps=2.0, width=WIDTH)
    expected = math.ceil(24.24 * 2.0) + 1  # 0, 0.5, ..., 24.0, then 24.24
    assert info["frames"] == expected == 50
    renderer = Renderer(Track.from_flight(flight), width=WIDTH)
    with Image.open(path) as gif:
        assert gif.n_frames == expected
        assert gif.size == (renderer.width, renderer.height)
        assert gif.info["duration"] == 500
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"))
    metres_per_pixel = 4.4 / renderer.ax.bbox.width
    start = _body_centre(first, renderer)
    assert np.hypot(start[0] - 0.5, start[1] - 1.5) < 2.5 * metres_per_pixel
    end = _body_centre(last, renderer)
    final = flight.final_state
    assert np.hypot(end[0] - final[0], end[1] - final[1]) < 2.5 * metres_per_pixel
    assert np.hypot(end[0] - 3.5, end[1] - 2.5) < 0.1 + 2.5 * metres_per_pixel


def test_vehicle_follows_the_telemetry_mid_flight(flight):
    renderer = Renderer(Track.from_flight(flight), width=WIDTH)
    metres_per_pixel = 4.4 / renderer.ax.bbox.width
    for time in (3.0, 7.0, 12.0, 17.5):
        k = round(time / 0.01)
        x, y = _body_centre(renderer.draw(time), renderer)
        assert np.hypot(x - flight.x[k], y - flight.y[k]) < 2.5 * metres_per_pixel


@pytest.mark.parametrize("scale", [1.0, 10.0])
def test_drawn_tilt(flight, scale):
    """At t = 6 s the seed pitches +2.24 deg (towards +x): rotor 1 (left) up. The body's
    pixels, fitted with a line, lie at -theta * scale (the main view has equal aspect)."""
    renderer = Renderer(Track.from_flight(flight), width=640, tilt_scale=scale)
    frame = renderer.draw(6.0)
    theta = math.degrees(flight.theta[600])
    pixels = _body_pixels(frame, renderer, tolerance=25.0).astype(float)
    rows, cols = pixels[:, 0], pixels[:, 1]
    slope = np.polyfit(cols, -rows, 1)[0]  # image rows grow downwards
    assert math.degrees(math.atan(slope)) == pytest.approx(-theta * scale, abs=1.0 + 0.05 * scale)


def test_run_folder_animates_without_simulating(flight, tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    assert main(["run", "--no-plots", "--out", str(run)]) == 0
    assert (run / "legs.json").is_file()
    # the same frames from the telemetry file as from the Flight in memory
    from_file = Renderer(Track.from_run(run), width=WIDTH)
    in_memory = Renderer(Track.from_flight(flight), width=WIDTH)
    for time in (0.0, 9.3, 24.24):
        np.testing.assert_array_equal(from_file.draw(time), in_memory.draw(time))

    def no_simulation(*args, **kwargs):
        raise AssertionError("animate re-simulated the flight")

    monkeypatch.setattr(mav2d.engine, "simulate", no_simulation)
    capsys.readouterr()
    assert main(["animate", str(run), "--fps", "1", "--width", str(WIDTH)]) == 0
    out = capsys.readouterr()
    assert "26 frames" in out.out
    assert "26/26 frames" in out.err  # the progress bar
    with Image.open(run / "animation.gif") as gif:
        assert gif.n_frames == 26


def test_run_animate_writes_the_gif_in_the_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    short = tmp_path / "short.toml"
    short.write_text('name = "short"\n[mission]\nwaypoints = []\ngoal = [0.5, 2.0]\n')
    assert main(["run", str(short), "--no-plots", "--animate", "--out", str(out)]) == 0
    with Image.open(out / "animation.gif") as gif:
        flight_time = float(
            np.loadtxt(out / "telemetry.csv", delimiter=",", skiprows=1, usecols=0)[-1]
        )
        assert gif.n_frames == math.ceil(flight_time * 25 - 1e-9) + 1


def test_mp4_needs_imageio_ffmpeg(flight, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(AnimationError, match=r"mav2d\[video\]"):
        save_animation(flight, tmp_path / "a.mp4")
    assert main(["animate", "--format", "mp4", "--out", str(tmp_path / "b.mp4")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --format mp4 needs") and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_mp4_when_available(flight, tmp_path):
    ffmpeg = pytest.importorskip("imageio_ffmpeg")
    path = tmp_path / "seed.mp4"
    info = save_animation(flight, path, fps=2.0, width=WIDTH)
    reader = ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert tuple(meta["size"]) == (info["width"], info["height"])
    assert sum(1 for _ in reader) == info["frames"] == 50


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--fps", "0"], "--fps: must be a positive number"),
        (["--fps", "60"], "--fps: a GIF cannot show more than 50"),
        (["--speed", "-1"], "--speed: must be a positive number"),
        (["--tilt-scale", "0.5"], "--tilt-scale: must be >= 1"),
        (["--width", "20"], "--width: must be between"),
        (["--out", "a.gif", "--format", "mp4"], "--out: a .gif file cannot hold"),
    ],
)
def test_bad_options(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["animate", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {message}")
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_not_a_run_folder(tmp_path, capsys):
    assert main(["animate", str(tmp_path)]) == 2
    assert "no telemetry.csv" in capsys.readouterr().err
    (tmp_path / "telemetry.csv").write_text("t,x\n0,oops\n")
    (tmp_path / "scenario.toml").write_text("")
    assert main(["animate", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "telemetry.csv" in err and len(err.strip().splitlines()) == 1


def test_progress_bar():
    stream = io.StringIO()
    bar = Progress(8, stream=stream)
    for i in range(1, 9):
        bar.update(i)
    text = stream.getvalue()
    assert text.endswith("8/8 frames\n")
    assert text.count("\r") == 8
