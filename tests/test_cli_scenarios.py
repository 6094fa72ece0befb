"""``mav2d show``, ``check``, ``run --set``, and the CLI's behaviour on bad input as a
separate process (one line on stderr, exit status 2, no traceback)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mav2d import load_scenario, parse_scenario, seed_scenario
from mav2d.cli import main
from mav2d.scenario import builtin_names

SRC = str(Path(__file__).resolve().parents[1] / "src")


def _run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# -- show ---------------------------------------------------------------------------------
def test_show_prints_the_seed_by_default(capsys):
    code, out, err = _run(["show"], capsys)
    assert code == 0 and err == ""
    assert parse_scenario(out) == seed_scenario()
    assert out == seed_scenario().to_toml()
    assert 'name = "seed"' in out and "[vehicle]" in out and "[[obstacles]]" in out


@pytest.mark.parametrize("name", builtin_names())
def test_show_writes_every_field_and_reads_back_equal(name, capsys):
    code, out, _ = _run(["show", name], capsys)
    assert code == 0
    assert parse_scenario(out) == load_scenario(name)
    for field in ("mass", "rotor_force_max", "guidance_gain", "time_step", "on_collision"):
        assert f"\n{field} = " in out  # resolved: the defaults are written too


def test_show_applies_set(capsys):
    code, out, _ = _run(["show", "--set", "vehicle.mass=1.2"], capsys)
    assert code == 0
    assert parse_scenario(out).vehicle.mass == 1.2


def test_show_then_run_reproduces_run(tmp_path, monkeypatch, capsys):
    """``mav2d show > s.toml && mav2d run s.toml`` gives the same telemetry as ``mav2d run``,
    byte for byte, and the resolved scenario.toml it records is the file shown."""
    monkeypatch.chdir(tmp_path)
    _, shown, _ = _run(["show"], capsys)
    Path("s.toml").write_text(shown)
    assert _run(["run", "--no-plots", "--out", "a"], capsys)[0] == 0
    assert _run(["run", "s.toml", "--no-plots", "--out", "b"], capsys)[0] == 0
    assert Path("a/telemetry.csv").read_bytes() == Path("b/telemetry.csv").read_bytes()
    assert Path("a/scenario.toml").read_text() == shown
    assert Path("b/scenario.toml").read_text() == shown
    lines = Path("a/telemetry.csv").read_text().splitlines()
    assert len(lines) == 1 + 2425  # header + the seed's 2424 steps and its initial state


# -- run --set ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("sets", "file_text"),
    [
        (["vehicle.mass=1.2"], "[vehicle]\nmass = 1.2\n"),
        (
            ["control.position_kp=[0.3,0.3]", "simulation.integrator=euler"],
            '[control]\nposition_kp = [0.3, 0.3]\n[simulation]\nintegrator = "euler"\n',
        ),
    ],
)
def test_set_equals_a_file_saying_the_same(sets, file_text, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    Path("same.toml").write_text(file_text)
    args = [a for s in sets for a in ("--set", s)]
    assert _run(["run", "--no-plots", "--out", "by-set", *args], capsys)[0] == 0
    assert _run(["run", "same.toml", "--no-plots", "--out", "by-file"], capsys)[0] == 0
    assert _run(["run", "--no-plots", "--out", "seed"], capsys)[0] == 0
    by_set = Path("by-set/telemetry.csv").read_bytes()
    assert by_set == Path("by-file/telemetry.csv").read_bytes()
    assert by_set != Path("seed/telemetry.csv").read_bytes()  # the override did something
    recorded = parse_scenario(Path("by-set/scenario.toml").read_text())
    assert recorded == load_scenario("same.toml")


def test_set_renames_the_default_output_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = ["run", "open", "--no-plots", "--set", "name=open-heavy", "--set", "vehicle.mass=1.5"]
    code, _, _ = _run(argv, capsys)
    assert code == 0
    assert (tmp_path / "mav2d-out" / "open-heavy" / "telemetry.csv").is_file()
    assert "mass = 1.5" in (tmp_path / "mav2d-out" / "open-heavy" / "scenario.toml").read_text()


def test_bad_set_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(["run", "--set", "vehicle.mas=1.2"], capsys)
    assert (code, out) == (2, "")
    assert err == "error: --set: vehicle.mas: unknown key; did you mean 'mass'?\n"
    assert list(tmp_path.iterdir()) == []


# -- check --------------------------------------------------------------------------------
def test_check_reports_every_error_of_every_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    Path("good.toml").write_text("[vehicle]\nmass = 1.1\n")
    Path("two.toml").write_text("[vehicle]\nmas = 1.0\n[simulation]\ntime_step = -0.1\n")
    Path("cross.toml").write_text(
        "[mission]\nstart = [1.2, 1.5]\nwaypoints = [[5.0, 1.0], [2.7, 2.5]]\n"
    )
    Path("broken.toml").write_text("[vehicle\n")
    code, out, err = _run(
        ["check", "good.toml", "two.toml", "cross.toml", "broken.toml", "seed", "none.toml"],
        capsys,
    )
    assert code == 2
    assert out.splitlines() == ["good.toml: OK (scenario 'seed')", "seed: OK (scenario 'seed')"]
    assert err.splitlines() == [
        "error: two.toml: vehicle.mas: unknown key; did you mean 'mass'?",
        "error: two.toml: simulation.time_step: must be > 0, got -0.1",
        "error: cross.toml: mission.start: must be outside every obstacle, got [1.2, 1.5] "
        "(in obstacles[0])",
        "error: cross.toml: mission.waypoints[0]: must be inside the arena "
        "[0.0, 0.0, 4.0, 3.0], got [5.0, 1.0]",
        "error: cross.toml: mission.waypoints[1]: must be outside every obstacle, "
        "got [2.7, 2.5] (in obstacles[1])",
        "error: broken.toml: TOML syntax error: Expected ']' at the end of a table "
        "declaration (at line 1, column 9)",
        "error: none.toml: no such file or built-in scenario",
    ]
    assert list(tmp_path.glob("mav2d-out*")) == []


def test_check_passes_good_files(capsys):
    code, out, err = _run(["check", *builtin_names()], capsys)
    assert code == 0 and err == ""
    assert len(out.splitlines()) == len(builtin_names())


# -- as a separate process: no traceback ever -------------------------------------------
def _mav2d(*args, cwd):
    env = {**os.environ, "PYTHONPATH": SRC, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "mav2d", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("content", "args", "expected"),
    [
        (b"[vehicle]\nmass = \n", [],
         "bad.toml: TOML syntax error: Invalid value (at line 2, column 8)"),
        (b"\x00\x01\x02binary", [], "bad.toml: is a binary file, not TOML"),
        (b"[vehicle]\nmas = 1.0\n", [], "bad.toml: vehicle.mas: unknown key; did you mean 'mass'?"),
        (b"", ["--set", "control.position_kp=[1,2,3]"],
         "--set: control.position_kp: must have exactly 2 numbers, got 3"),
    ],
)  # fmt: skip
def test_process_prints_one_line_and_exits_2(tmp_path, content, args, expected):
    (tmp_path / "bad.toml").write_bytes(content)
    result = _mav2d("run", "bad.toml", *args, cwd=tmp_path)
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr == f"error: {expected}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_process_check_and_show(tmp_path):
    (tmp_path / "bad.toml").write_text("[vehicle]\nmass = -1.0\ninertia = 0.0\n")
    result = _mav2d("check", "bad.toml", "open", cwd=tmp_path)
    assert result.returncode == 2
    assert result.stdout == "open: OK (scenario 'open')\n"
    assert result.stderr.splitlines() == [
        "error: bad.toml: vehicle.mass: must be > 0, got -1.0",
        "error: bad.toml: vehicle.inertia: must be > 0, got 0.0",
    ]
    shown = _mav2d("show", "cluttered", cwd=tmp_path)
    assert shown.returncode == 0 and shown.stderr == ""
    assert parse_scenario(shown.stdout) == load_scenario("cluttered")
