"""Watch a flight: an animated GIF (Pillow) or MP4 (imageio-ffmpeg) of the vehicle flying.

Each frame shows the arena, the obstacles, the waypoints (the active one highlighted), the
trail flown so far, the vehicle as its body with both rotors and a thrust arrow on each
rotor scaled by f1 and f2, and a clock. Beside it: a close-up of the vehicle at its true
pitch against a level line, and the pitch history with a cursor. By default the animation
runs in real time (``fps`` frames per simulated second, times ``speed``).

The seed's pitch never exceeds about 2.3 degrees, which no honest drawing makes visible
at arena scale; ``tilt_scale`` multiplies the *drawn* tilt (main view and close-up) and the
frame then says so. It is 1 (off) by default.

It starts from a Flight or from a finished run's folder (telemetry.csv + scenario.toml):
nothing is simulated again. Frames are rendered with blitting (the static background is
drawn once) and streamed to the file, so memory stays flat however long the flight.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from .errors import ScenarioError

BODY_COLOR = "#6a1b9a"  # the body and its centre of mass; used by nothing else
ROTOR_COLORS = ("#d62728", "#2ca02c")  # rotor 1, rotor 2 (as in the rotor-force plot)
TRAIL_COLOR = "#1f77b4"
ACTIVE_COLOR = "#ff6f00"
THRUST_COLOR = "#e65100"
FORMATS = ("gif", "mp4")
GIF_MAX_FPS = 50  # browsers slow frames shorter than 20 ms down to 100 ms


class AnimationError(ScenarioError):
    """An animation request that cannot be carried out (one line, exit status 2)."""


# -- what an animation needs --------------------------------------------------------------
@dataclass(frozen=True)
class Track:
    """The series an animation draws, from a Flight or a run folder's telemetry."""

    scenario: object  # mav2d.Scenario
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    theta_cmd: np.ndarray  # NaN on the last row
    f1: np.ndarray  # held from row k to k+1; NaN on the last row
    f2: np.ndarray
    waypoint: np.ndarray  # 1-based index of the route point tracked
    status: str | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def route(self) -> np.ndarray:
        return self.scenario.route

    @classmethod
    def from_flight(cls, flight) -> Track:
        return cls(
            scenario=flight.scenario,
            t=flight.t,
            x=flight.x,
            y=flight.y,
            theta=flight.theta,
            theta_cmd=flight.theta_cmd,
            f1=flight.f1,
            f2=flight.f2,
            waypoint=flight.waypoint.astype(int),
            status=flight.status,
        )

    @classmethod
    def from_run(cls, folder: str | Path) -> Track:
        """Read a finished run (``mav2d run``'s folder): telemetry.csv, scenario.toml and,
        if present, summary.json for the outcome."""
        from .flight import read_telemetry
        from .scenario import load_scenario

        folder = Path(folder)
        telemetry = folder / "telemetry.csv"
        if not telemetry.is_file():
            raise AnimationError(f"{folder}: no telemetry.csv here (not a mav2d run folder)")
        if not (folder / "scenario.toml").is_file():
            raise AnimationError(f"{folder}: no scenario.toml here (not a mav2d run folder)")
        scenario = load_scenario(folder / "scenario.toml")
        try:
            data = read_telemetry(telemetry)
        except (ValueError, StopIteration) as error:
            raise AnimationError(f"{telemetry}: not a readable telemetry file ({error})") from None
        needed = ("t", "x", "y", "theta", "theta_cmd", "f1", "f2", "waypoint")
        missing = [name for name in needed if name not in data]
        if missing:
            raise AnimationError(f"{telemetry}: missing column(s) {', '.join(missing)}")
        if len(data["t"]) < 2:
            raise AnimationError(f"{telemetry}: needs at least two rows")
        status = None
        summary = folder / "summary.json"
        if summary.is_file():
            try:
                status = json.loads(summary.read_text()).get("status")
            except (ValueError, AttributeError):
                status = None
        waypoint = data["waypoint"]
        if not np.all(np.isfinite(waypoint)):
            raise AnimationError(f"{telemetry}: the waypoint column has empty cells")
        return cls(
            scenario=scenario,
            t=data["t"],
            x=data["x"],
            y=data["y"],
            theta=data["theta"],
            theta_cmd=data["theta_cmd"],
            f1=data["f1"],
            f2=data["f2"],
            waypoint=np.clip(waypoint.astype(int), 1, len(scenario.route)),
            status=status,
        )


def frame_times(duration: float, fps: float = 25.0, speed: float = 1.0) -> np.ndarray:
    """Simulated time shown by each frame: every speed/fps s from 0, the last frame at the
    end of the flight (ceil(duration fps / speed) + 1 frames)."""
    step = speed / fps
    n = math.ceil(duration / step - 1e-9) + 1
    return np.minimum(np.arange(n) * step, duration)


def gif_delays(n_frames: int, fps: float) -> list[int]:
    """Per-frame delays in ms, multiples of the GIF's 10 ms tick, whose running sum stays
    within 5 ms of real time (30 fps gives 30, 30, 40, 30, 30, 40, ... ms)."""
    ticks = [round(100.0 * k / fps) for k in range(n_frames + 1)]
    return [10 * max(1, b - a) for a, b in itertools.pairwise(ticks)]


def check_options(fps: float, speed: float, fmt: str, tilt_scale: float, width: int) -> None:
    """Refuse bad options up front, naming the option."""
    if not (math.isfinite(fps) and fps > 0):
        raise AnimationError(f"--fps: must be a positive number, got {fps:g}")
    if not (math.isfinite(speed) and speed > 0):
        raise AnimationError(f"--speed: must be a positive number, got {speed:g}")
    if fmt not in FORMATS:
        raise AnimationError(f"--format: must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "gif" and fps > GIF_MAX_FPS:
        raise AnimationError(
            f"--fps: a GIF cannot show more than {GIF_MAX_FPS} frames per second "
            f"(viewers slow faster ones down), got {fps:g}; use --format mp4"
        )
    if not (math.isfinite(tilt_scale) and tilt_scale >= 1):
        raise AnimationError(f"--tilt-scale: must be >= 1 (1 = true tilt), got {tilt_scale:g}")
    if not 160 <= width <= 3840:
        raise AnimationError(f"--width: must be between 160 and 3840 pixels, got {width}")
    if fmt == "mp4":
        mp4_writer()


def mp4_writer():
    """imageio_ffmpeg, or a one-line error saying how to get it."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise AnimationError(
            "--format mp4 needs the optional imageio-ffmpeg package: "
            "pip install 'mav2d[video]' (or use --format gif)"
        ) from None
    return imageio_ffmpeg


# -- drawing ------------------------------------------------------------------------------
def _even16(value: float) -> int:
    return max(16, round(value / 16.0) * 16)


class Renderer:
    """Draws frames of one Track onto a fixed-size figure, reusing every artist."""

    def __init__(self, track: Track, width: int = 800, tilt_scale: float = 1.0, speed: float = 1.0):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from .plots import draw_world

        self.track = track
        self.tilt_scale = float(tilt_scale)
        self.speed = float(speed)
        sc = track.scenario
        v = sc.vehicle
        self.arm = float(v.arm_length)
        self.hover_force = float(v.mass * sc.environment.gravity / 2.0)
        self.width = _even16(width)
        self.height = _even16(self.width * 0.52)
        dpi = 100.0 * self.width / 800.0
        fig = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(fig)
        self.figure = fig

        # main view: the arena, 66 % of the width
        ax = fig.add_axes((0.055, 0.09, 0.60, 0.84))
        draw_world(ax, sc, track.route)
        ax.text(
            1.0,
            1.015,
            sc.name,
            transform=ax.transAxes,
            va="bottom",
            ha="right",
            fontsize=9,
            color="0.3",
        )
        ax.legend(loc="lower right", fontsize=6, framealpha=0.85)
        ax.tick_params(labelsize=7)
        ax.xaxis.label.set_size(8)
        ax.yaxis.label.set_size(8)
        self.ax = ax
        xmin, ymin, xmax, ymax = sc.arena.bounds
        span = max(xmax - xmin, ymax - ymin)
        # thrust arrows: hover force per rotor drawn as 8 % of the arena's larger side
        self.arrow_scale = 0.08 * span / self.hover_force
        self.prop_half = 0.35 * self.arm
        self.mast = 0.15 * self.arm

        anim = []

        def animated(artist):
            artist.set_animated(True)
            anim.append(artist)
            return artist

        (self.trail,) = ax.plot([], [], color=TRAIL_COLOR, lw=1.8)
        animated(self.trail)
        (self.active,) = ax.plot(
            [], [], "o", ms=13, mfc="none", mec=ACTIVE_COLOR, mew=2.5, label="active waypoint"
        )
        animated(self.active)
        self.thrust = animated(
            ax.quiver(
                np.zeros(2),
                np.zeros(2),
                np.zeros(2),
                np.zeros(2),
                angles="xy",
                scale_units="xy",
                scale=1.0,
                color=THRUST_COLOR,
                width=0.006,
                zorder=5,
            )
        )
        (self.body,) = ax.plot([], [], color=BODY_COLOR, lw=3.5, solid_capstyle="round", zorder=6)
        animated(self.body)
        (self.centre,) = ax.plot([], [], "o", color=BODY_COLOR, ms=5, zorder=7)
        animated(self.centre)
        self.props = [animated(ax.plot([], [], color=c, lw=2.5, zorder=6)[0]) for c in ROTOR_COLORS]
        self.clock = animated(
            ax.text(
                0.0,
                1.015,
                "",
                transform=ax.transAxes,
                va="bottom",
                ha="left",
                fontsize=9,
                family="monospace",
            )
        )
        self.banner = animated(
            ax.text(
                0.5,
                0.05,
                "",
                transform=ax.transAxes,
                ha="center",
                va="bottom",
                fontsize=11,
                weight="bold",
                zorder=9,
                bbox={"fc": "white", "ec": "0.5", "alpha": 0.9},
            )
        )
        if self.tilt_scale != 1.0:
            ax.text(
                0.985,
                0.975,
                f"tilt drawn x{self.tilt_scale:g}",
                transform=ax.transAxes,
                ha="right",
                va="top",
                fontsize=8,
                color="#b71c1c",
                bbox={"fc": "white", "ec": "#b71c1c", "alpha": 0.85},
            )

        # close-up: the vehicle alone, centred, at its (drawn) pitch, with a level line
        cx = fig.add_axes((0.70, 0.43, 0.28, 0.50))
        half = 1.45 * self.arm
        cx.set_xlim(-half, half)
        cx.set_ylim(-0.75 * half, 1.05 * half)
        cx.set_aspect("equal", adjustable="box")
        cx.set_xticks([])
        cx.set_yticks([])
        cx.axhline(0.0, color="0.55", ls="--", lw=1)
        cx.axvline(0.0, color="0.8", ls=":", lw=1)
        label = (
            "close-up, true angle"
            if self.tilt_scale == 1
            else (f"close-up, tilt x{self.tilt_scale:g}")
        )
        cx.set_title(label, fontsize=8)
        self.cx = cx
        self.close_scale = 0.45 * half / self.hover_force
        self.close_thrust = animated(
            cx.quiver(
                np.zeros(2),
                np.zeros(2),
                np.zeros(2),
                np.zeros(2),
                angles="xy",
                scale_units="xy",
                scale=1.0,
                color=THRUST_COLOR,
                width=0.02,
                zorder=5,
            )
        )
        (self.close_body,) = cx.plot([], [], color=BODY_COLOR, lw=5, solid_capstyle="round")
        animated(self.close_body)
        self.close_props = [animated(cx.plot([], [], color=c, lw=4)[0]) for c in ROTOR_COLORS]
        self.close_text = animated(
            cx.text(0.03, 0.04, "", transform=cx.transAxes, fontsize=8, family="monospace")
        )

        # pitch history with a cursor
        px = fig.add_axes((0.715, 0.09, 0.265, 0.26))
        t = track.t
        px.plot(t, np.degrees(track.theta), color=BODY_COLOR, lw=1.2, label=r"$\theta$")
        px.plot(
            t, np.degrees(track.theta_cmd), color="#ff7f0e", lw=1, ls="--", label=r"$\bar\theta$"
        )
        px.set_xlim(0.0, max(track.duration, 1e-9))
        px.set_xlabel("t [s]", fontsize=7, labelpad=1)
        px.set_ylabel("pitch [deg]", fontsize=7, labelpad=1)
        px.tick_params(labelsize=6)
        px.grid(True, alpha=0.3)
        px.legend(fontsize=6, loc="upper right", ncol=2, framealpha=0.8)
        self.cursor = animated(px.axvline(0.0, color="0.2", lw=1))
        (self.cursor_dot,) = px.plot([], [], "o", color=BODY_COLOR, ms=4)
        animated(self.cursor_dot)
        self.animated = anim

        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(fig.bbox)

    # -- the state at a time ----------------------------------------------------------
    def state_at(self, time: float) -> dict[str, float]:
        """Pose interpolated between samples; rotor forces and waypoint held (ZOH)."""
        tr = self.track
        k = int(np.clip(np.searchsorted(tr.t, time, side="right") - 1, 0, len(tr.t) - 1))
        held = min(k, len(tr.t) - 2)  # the last row has no command
        return {
            "t": time,
            "x": float(np.interp(time, tr.t, tr.x)),
            "y": float(np.interp(time, tr.t, tr.y)),
            "theta": float(np.interp(time, tr.t, tr.theta)),
            "f1": float(tr.f1[held]),
            "f2": float(tr.f2[held]),
            "waypoint": int(tr.waypoint[k]),
            "k": k,
        }

    def _vehicle(self, x, y, theta, arrow_scale):
        """Body segment, rotor props and thrust arrows of the vehicle at (x, y, theta)."""
        c, s = math.cos(theta), math.sin(theta)
        along = np.array([c, -s])  # body x axis in S_G (rotor 2 side)
        up = np.array([s, c])  # thrust direction D e2
        centre = np.array([x, y])
        r1, r2 = centre - self.arm * along, centre + self.arm * along
        props = []
        for r in (r1, r2):
            hub = r + self.mast * up
            a, b = hub - self.prop_half * along, hub + self.prop_half * along
            props.append(((r[0], hub[0], a[0], b[0]), (r[1], hub[1], a[1], b[1])))
        return r1, r2, up, props

    def draw(self, time: float) -> np.ndarray:
        """Render the frame at simulated ``time``; returns (height, width, 3) uint8."""
        st = self.state_at(time)
        tr = self.track
        drawn = st["theta"] * self.tilt_scale
        r1, r2, up, props = self._vehicle(st["x"], st["y"], drawn, self.arrow_scale)
        k = st["k"]
        self.trail.set_data(np.append(tr.x[: k + 1], st["x"]), np.append(tr.y[: k + 1], st["y"]))
        j = st["waypoint"] - 1
        self.active.set_data([tr.route[j, 0]], [tr.route[j, 1]])
        self.body.set_data([r1[0], r2[0]], [r1[1], r2[1]])
        self.centre.set_data([st["x"]], [st["y"]])
        for line, (px, py) in zip(self.props, props, strict=True):
            # mast, then the prop bar: drawn as one polyline hub -> a -> b
            line.set_data([px[0], px[1], px[2], px[3]], [py[0], py[1], py[2], py[3]])
        forces = np.array([st["f1"], st["f2"]])
        self.thrust.set_offsets(np.array([r1, r2]))
        self.thrust.set_UVC(forces * self.arrow_scale * up[0], forces * self.arrow_scale * up[1])
        n_route = len(tr.route)
        line = f"t = {time:6.2f} s"
        if self.speed != 1:
            line += f" (x{self.speed:g})"
        line += f"   waypoint {j + 1}/{n_route}   pitch {math.degrees(st['theta']):+5.2f} deg"
        self.clock.set_text(line)
        status = tr.status if time >= tr.duration - 1e-12 else None
        self.banner.set_visible(status is not None)
        if status == "reached":
            self.banner.set_text(f"goal reached at {tr.duration:.2f} s")
            self.banner.set_color("#1b5e20")
        elif status is not None:
            self.banner.set_text(f"{status.upper()} at {tr.duration:.2f} s")
            self.banner.set_color("#b71c1c")

        c1, c2, cup, cprops = self._vehicle(0.0, 0.0, drawn, self.close_scale)
        self.close_body.set_data([c1[0], c2[0]], [c1[1], c2[1]])
        for line, (px, py) in zip(self.close_props, cprops, strict=True):
            line.set_data([px[0], px[1], px[2], px[3]], [py[0], py[1], py[2], py[3]])
        self.close_thrust.set_offsets(np.array([c1, c2]))
        self.close_thrust.set_UVC(
            forces * self.close_scale * cup[0], forces * self.close_scale * cup[1]
        )
        self.close_text.set_text(f"f1 {st['f1']:.3f} N\nf2 {st['f2']:.3f} N")
        self.cursor.set_xdata([time, time])
        self.cursor_dot.set_data([time], [math.degrees(st["theta"])])

        self.canvas.restore_region(self.background)
        for artist in self.animated:
            artist.axes.draw_artist(artist)
        self.canvas.blit(self.figure.bbox)
        rgba = np.asarray(self.canvas.buffer_rgba())
        return rgba[:, :, :3].copy()

    def data_point(self, column: float, row: float) -> tuple[float, float]:
        """Main-view data coordinates of a pixel (column, row counted from the top)."""
        x, y = self.ax.transData.inverted().transform((column, self.height - row))
        return float(x), float(y)


# -- writing ------------------------------------------------------------------------------
class Progress:
    """A one-line progress bar on a stream (stderr by default)."""

    def __init__(self, total: int, label: str = "rendering", stream: TextIO | None = None):
        self.total = max(total, 1)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.shown = -1

    def update(self, done: int) -> None:
        percent = 100 * done // self.total
        if percent == self.shown:
            return
        self.shown = percent
        filled = 30 * done // self.total
        bar = "#" * filled + "-" * (30 - filled)
        self.stream.write(f"\r{self.label} [{bar}] {done}/{self.total} frames")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def render_frames(
    track: Track,
    fps: float = 25.0,
    speed: float = 1.0,
    tilt_scale: float = 1.0,
    width: int = 800,
) -> Iterator[np.ndarray]:
    """Every frame of the animation, as (height, width, 3) uint8 arrays."""
    renderer = Renderer(track, width=width, tilt_scale=tilt_scale, speed=speed)
    for time in frame_times(track.duration, fps, speed):
        yield renderer.draw(float(time))


class _GifStream:
    """Frames written to a GIF as they come, so memory stays flat: one global palette of
    255 colours plus a transparent index; each frame is cropped to what changed since the
    previous one, and unchanged pixels inside the crop are transparent (they show the
    frame below), which compresses well. Encoded with Pillow's frame-level GIF API."""

    TRANSPARENT = 255

    def __init__(self, handle, palette_frames: list[np.ndarray]):
        from PIL import Image

        self.Image = Image
        sample = Image.fromarray(np.concatenate(palette_frames, axis=0))
        self.palette = sample.quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=0)
        colours = list(self.palette.getpalette()[: 3 * 255])
        self.palette_bytes = colours + [0] * (768 - len(colours))
        self.handle = handle
        self.previous: np.ndarray | None = None

    def _image(self, indices: np.ndarray):
        image = self.Image.fromarray(np.ascontiguousarray(indices, dtype=np.uint8), mode="P")
        image.putpalette(self.palette_bytes)
        return image

    def write(self, frame: np.ndarray, delay_ms: int) -> None:
        from PIL import GifImagePlugin

        quantized = self.Image.fromarray(frame).quantize(palette=self.palette, dither=0)
        indices = np.asarray(quantized)
        params = {"duration": delay_ms, "disposal": 1, "optimize": False}
        if self.previous is None:
            piece = self._image(indices)
            header, _ = GifImagePlugin.getheader(piece, info={"loop": 0, "optimize": False})
            for block in header:
                self.handle.write(block)
            offset = (0, 0)
        else:
            changed = indices != self.previous
            rows = np.nonzero(changed.any(axis=1))[0]
            cols = np.nonzero(changed.any(axis=0))[0]
            if len(rows):
                r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
            else:
                r0, r1, c0, c1 = 0, 1, 0, 1
            crop = np.where(changed[r0:r1, c0:c1], indices[r0:r1, c0:c1], self.TRANSPARENT)
            piece = self._image(crop)
            offset = (int(c0), int(r0))
            params["transparency"] = self.TRANSPARENT
        self.previous = indices
        for block in GifImagePlugin.getdata(piece, offset=offset, **params):
            self.handle.write(block)

    def close(self) -> None:
        self.handle.write(b";")


def _atomic_file(target: Path):
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    return Path(name)


def save_animation(
    source,
    path: str | Path,
    fmt: str | None = None,
    fps: float = 25.0,
    speed: float = 1.0,
    tilt_scale: float = 1.0,
    width: int = 800,
    progress: bool | TextIO = False,
) -> dict:
    """Render ``source`` (a Flight, a Track or a run folder) to ``path`` as GIF or MP4
    (``fmt`` from the suffix when None). The file appears whole or not at all. Returns
    {"path", "frames", "width", "height", "fps", "speed", "format"}."""
    from .flight import Flight

    path = Path(path)
    if fmt is None:
        fmt = path.suffix.lower().lstrip(".") or "gif"
    check_options(fps, speed, fmt, tilt_scale, width)
    if isinstance(source, Flight):
        track = Track.from_flight(source)
    elif isinstance(source, Track):
        track = source
    else:
        track = Track.from_run(source)
    times = frame_times(track.duration, fps, speed)
    renderer = Renderer(track, width=width, tilt_scale=tilt_scale, speed=speed)
    bar = None
    if progress:
        bar = Progress(len(times), stream=None if progress is True else progress)
    staging = _atomic_file(path)
    try:
        if fmt == "gif":
            picks = sorted({0, len(times) // 3, 2 * len(times) // 3, len(times) - 1})
            palette_frames = [renderer.draw(float(times[i])) for i in picks]
            delays = gif_delays(len(times), fps)
            with open(staging, "wb") as handle:
                stream = _GifStream(handle, palette_frames)
                for i, time in enumerate(times):
                    stream.write(renderer.draw(float(time)), delays[i])
                    if bar:
                        bar.update(i + 1)
                stream.close()
        else:
            ffmpeg = mp4_writer()
            writer = ffmpeg.write_frames(
                str(staging),
                (renderer.width, renderer.height),
                fps=fps,
                codec="libx264",
                pix_fmt_in="rgb24",
                pix_fmt_out="yuv420p",
                quality=7,
                macro_block_size=16,
                output_params=["-f", "mp4"],
            )
            writer.send(None)
            try:
                for i, time in enumerate(times):
                    writer.send(np.ascontiguousarray(renderer.draw(float(time))))
                    if bar:
                        bar.update(i + 1)
            finally:
                writer.close()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(staging, 0o666 & ~umask)  # mkstemp made it private
        os.replace(staging, path)
    except BaseException:
        staging.unlink(missing_ok=True)
        raise
    return {
        "path": str(path),
        "frames": len(times),
        "width": renderer.width,
        "height": renderer.height,
        "fps": fps,
        "speed": speed,
        "format": fmt,
    }
