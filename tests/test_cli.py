"""`mav2d run` end to end: the files it writes and what they hold."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mav2d
from mav2d.cli import main
from mav2d.flight import TELEMETRY_HEADER, read_telemetry

SUMMARY_KEYS = {
    "scenario", "status", "arrival_time", "steps", "duration", "waypoint_times",
    "max_pitch_deg", "max_pitch_command_deg", "max_angular_velocity_deg_s",
    "rotor_force_min", "rotor_force_max", "saturation_steps", "min_clearance",
    "path_length", "final_state",
}  # fmt: skip
FIGURES = ("path.png", "rotor_forces.png", "pitch.png", "angular_velocity.png", "dashboard.png")


@pytest.fixture(scope="module")
def seed_run(tmp_path_factory):
    """`mav2d run` as a user types it, in a fresh folder (default output location)."""
    cwd = tmp_path_factory.mktemp("run")
    env = dict(os.environ, MPLBACKEND="Agg")
    src = str(Path(mav2d.__file__).resolve().parents[1])
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    done = subprocess.run(
        [sys.executable, "-m", "mav2d", "run"], cwd=cwd, env=env, capture_output=True, text=True
    )
    return done, cwd / "mav2d-out" / "seed"


def test_run_prints_a_readable_summary(seed_run):
    done, _ = seed_run
    assert done.returncode == 0, done.stderr
    assert "reached the goal at t = 24.24 s" in done.stdout
    assert "max 2.2808 deg" in done.stdout
    assert "none engaged" in done.stdout
    assert "0.2619 m" in done.stdout


def test_run_writes_every_file(seed_run):
    _, out = seed_run
    for name in ("telemetry.csv", "summary.json", "scenario.toml", *FIGURES):
        assert (out / name).stat().st_size > 0, name
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no staging left


def test_telemetry_file(seed_run, seed_flight):
    _, out = seed_run
    header = (out / "telemetry.csv").read_text().splitlines()[0]
    assert header == ",".join(TELEMETRY_HEADER)
    data = read_telemetry(out / "telemetry.csv")
    assert len(data["t"]) == 2425
    # full precision: the file holds the flight's numbers exactly
    assert np.array_equal(data["x"], seed_flight.x)
    assert np.array_equal(data["theta"], seed_flight.theta)
    assert np.isnan(data["f1"][-1]) and not np.isnan(data["f1"][:-1]).any()
    assert data["waypoint"][0] == 1 and data["waypoint"][-1] == 5


def test_summary_file(seed_run):
    _, out = seed_run
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["status"] == "reached" and summary["steps"] == 2424
    assert summary["waypoint_times"] == pytest.approx([4.98, 9.62, 14.6, 19.25, 24.24])
    assert set(summary["final_state"]) == {"x", "y", "vx", "vy", "theta", "omega"}
    # extremes agree with the telemetry rows
    data = read_telemetry(out / "telemetry.csv")
    assert summary["rotor_force_max"][0] == np.nanmax(data["f1"])
    assert summary["max_pitch_deg"] == pytest.approx(np.degrees(np.abs(data["theta"]).max()))
    steps = np.hypot(np.diff(data["x"]), np.diff(data["y"]))
    assert summary["path_length"] == pytest.approx(steps.sum(), rel=1e-12)


def test_resolved_scenario_repeats_the_run(seed_run, tmp_path, capsys):
    _, out = seed_run
    assert mav2d.load_scenario(out / "scenario.toml") == mav2d.seed_scenario()
    assert main(["run", str(out / "scenario.toml"), "--out", str(tmp_path / "again"),
                 "--no-plots"]) == 0  # fmt: skip
    assert (tmp_path / "again" / "telemetry.csv").read_bytes() == (
        out / "telemetry.csv"
    ).read_bytes()
    assert not (tmp_path / "again" / "path.png").exists()


def test_run_of_a_user_file_with_partial_tables(tmp_path, capsys):
    scenario = tmp_path / "mine.toml"
    scenario.write_text('name = "mine"\n[vehicle]\nmass = 1.1\n[simulation]\nmax_time = 3.0\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "timeout" and summary["scenario"] == "mine"
    resolved = mav2d.load_scenario(tmp_path / "o" / "scenario.toml")
    assert resolved.vehicle.mass == 1.1 and resolved.vehicle.arm_length == 0.2
    assert "TIMEOUT" in capsys.readouterr().out
