"""Scenario validation: one test per rule, each feeding a bad file through ``mav2d run``.

Every rejected file must give exit status 2, one line on stderr of the form
``error: <file>: <field>: <reason>``, no traceback, nothing on stdout, and no output
folder. The built-in scenarios are checked against the outcome they claim with an
independent geometry library (shapely), and random scenario dictionaries must either
validate and fly to one of the four outcomes or be refused with a ScenarioError.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from mav2d import Scenario, ScenarioError, load_scenario, parse_scenario, simulate
from mav2d.cli import main
from mav2d.scenario import MAX_STEPS, builtin_names

# (id, file text, dotted field the message must name, words of the reason)
RULES = [
    # unknown keys, with did-you-mean
    ("unknown-key", "[vehicle]\nmas = 1.0", "vehicle.mas", "did you mean 'mass'"),
    ("unknown-table", "[vehical]\nmass = 1.0", "vehical", "did you mean 'vehicle'"),
    ("unknown-top-key", 'nme = "x"', "nme", "did you mean 'name'"),
    ("unknown-no-match", '[vehicle]\ncolour = "red"', "vehicle.colour", "expected one of mass"),
    ("unknown-in-obstacle", "[[obstacles]]\nbound = [1, 1, 2, 2]", "obstacles[0].bound", "bounds"),
    (
        "top-level-key-under-a-table",
        "[arena]\nbounds = [0, 0, 4, 3]\nobstacles = []",
        "arena.obstacles",
        "above the first [table] header",
    ),
    ("unknown-quoted-key", '[vehicle]\n"m s" = 1', 'vehicle."m s"', "unknown key"),
    # wrong types
    ("string-for-number", '[vehicle]\nmass = "1.0"', "vehicle.mass", "got a string '1.0'"),
    ("bool-for-number", "[vehicle]\nmass = true", "vehicle.mass", "got a boolean true"),
    ("table-for-number", "[vehicle.mass]\nvalue = 1.0", "vehicle.mass", "got a table"),
    ("array-for-number", "[vehicle]\nmass = [1.0]", "vehicle.mass", "got an array"),
    ("date-for-number", "[vehicle]\nmass = 1979-05-27", "vehicle.mass", "got a date"),
    ("huge-integer", "[vehicle]\nmass = " + "9" * 400, "vehicle.mass", "too large"),
    ("number-for-table", "vehicle = 3", "vehicle", "must be a table"),
    ("table-for-obstacles", "[obstacles]\nbounds = [1, 1, 2, 2]", "obstacles", "array of tables"),
    ("number-for-obstacle", "obstacles = [3]", "obstacles[0]", "must be a table"),
    ("number-for-string", "[simulation]\nintegrator = 4", "simulation.integrator", "one of"),
    ("number-for-name", "name = 3", "name", "must be a string"),
    ("number-for-description", "description = 3", "description", "must be a string"),
    ("string-for-pair", '[mission]\nstart = "0.5, 1.5"', "mission.start", "2 numbers"),
    ("string-for-waypoints", '[mission]\nwaypoints = "x"', "mission.waypoints", "[x, y] points"),
    ("number-in-waypoints", "[mission]\nwaypoints = [1, 2]", "mission.waypoints[0]", "[x, y]"),
    # every number finite
    ("nan", "[vehicle]\nmass = nan", "vehicle.mass", "finite"),
    ("inf", "[environment]\ngravity = inf", "environment.gravity", "finite"),
    ("minus-inf", "[simulation]\ntime_step = -inf", "simulation.time_step", "finite"),
    ("nan-in-pair", "[control]\nposition_kp = [nan, 0.2]", "control.position_kp[0]", "finite"),
    ("nan-in-start", "[mission]\nstart = [0.5, nan]", "mission.start[1]", "finite"),
    ("inf-in-bounds", "[arena]\nbounds = [0, 0, inf, 3]", "arena.bounds[2]", "finite"),
    ("nan-pitch", "[mission]\ninitial_pitch_deg = nan", "mission.initial_pitch_deg", "finite"),
    # positivity
    *[
        (
            f"{field}-{value}",
            f"[{field.split('.')[0]}]\n{field.split('.')[1]} = {value}",
            field,
            "must be > 0",
        )
        for field in (
            "vehicle.mass",
            "vehicle.arm_length",
            "vehicle.inertia",
            "vehicle.rotor_force_min",
            "vehicle.rotor_force_max",
            "environment.gravity",
            "simulation.time_step",
            "simulation.max_time",
            "simulation.waypoint_radius",
        )
        for value in ("0.0", "-1.0")
    ],
    # rotor forces
    (
        "fmin-equal-fmax",
        "[vehicle]\nrotor_force_min = 9.81",
        "vehicle.rotor_force_min",
        "must be < rotor_force_max",
    ),
    (
        "fmin-above-fmax",
        "[vehicle]\nrotor_force_min = 5.0\nrotor_force_max = 4.0",
        "vehicle.rotor_force_min",
        "must be < rotor_force_max",
    ),
    ("cannot-lift-mass", "[vehicle]\nmass = 2.0", "vehicle.rotor_force_max", "lift"),
    ("cannot-lift-gravity", "[environment]\ngravity = 20.0", "vehicle.rotor_force_max", "lift"),
    # tilt
    ("tilt-zero", "[vehicle]\nmax_tilt_deg = 0.0", "vehicle.max_tilt_deg", "> 0"),
    ("tilt-90", "[vehicle]\nmax_tilt_deg = 90.0", "vehicle.max_tilt_deg", "< 90"),
    ("tilt-negative", "[vehicle]\nmax_tilt_deg = -5.0", "vehicle.max_tilt_deg", "> 0"),
    # gains
    ("gain-k1", "[control]\nattitude_kp = -1.0", "control.attitude_kp", ">= 0"),
    ("gain-k2", "[control]\nattitude_kd = -0.5", "control.attitude_kd", ">= 0"),
    ("gain-k3-scalar", "[control]\nposition_kp = -0.1", "control.position_kp", ">= 0"),
    ("gain-k4-pair", "[control]\nposition_kd = [0.8, -0.8]", "control.position_kd", ">= 0"),
    ("gain-kg", "[control]\nguidance_gain = [-1.5, 1.5]", "control.guidance_gain", ">= 0"),
    # pairs have exactly two numbers
    ("pair-3", "[control]\nposition_kp = [1, 2, 3]", "control.position_kp", "exactly 2"),
    ("pair-1", "[control]\nposition_kp = [1]", "control.position_kp", "exactly 2"),
    ("pair-0", "[mission]\ninitial_velocity = []", "mission.initial_velocity", "exactly 2"),
    ("start-3", "[mission]\nstart = [0.5, 1.5, 0.0]", "mission.start", "exactly 2"),
    ("waypoint-3", "[mission]\nwaypoints = [[1, 2, 3]]", "mission.waypoints[0]", "exactly 2"),
    ("bounds-3", "[arena]\nbounds = [0, 0, 4]", "arena.bounds", "exactly 4"),
    # choices
    ("integrator", '[simulation]\nintegrator = "rk5"', "simulation.integrator", "'rk4' or"),
    ("on-collision", '[simulation]\non_collision = "bounce"', "simulation.on_collision", "'stop'"),
    # arena and obstacles
    ("arena-x-reversed", "[arena]\nbounds = [4, 0, 0, 3]", "arena.bounds", "xmin < xmax"),
    ("arena-y-empty", "[arena]\nbounds = [0, 3, 4, 3]", "arena.bounds", "ymin < ymax"),
    ("rect-reversed", "[[obstacles]]\nbounds = [2, 1, 1, 2]", "obstacles[0].bounds", "xmin < xmax"),
    (
        "rect-outside",
        "[[obstacles]]\nbounds = [3.8, 0.2, 4.5, 0.5]",
        "obstacles[0]",
        "inside the arena",
    ),
    (
        "second-rect-outside",
        "[[obstacles]]\nbounds = [1, 1, 1.5, 2]\n[[obstacles]]\nbounds = [-1, 0.2, 0.2, 0.4]",
        "obstacles[1]",
        "inside the arena",
    ),
    (
        "polygon-outside",
        "[[obstacles]]\npolygon = [[3, 0.2], [5, 0.2], [4, 0.8]]",
        "obstacles[0]",
        "inside the arena",
    ),
    (
        "polygon-2",
        "[[obstacles]]\npolygon = [[1, 1], [2, 1]]",
        "obstacles[0].polygon",
        "at least 3 vertices",
    ),
    (
        "polygon-bowtie",
        "[[obstacles]]\npolygon = [[1, 0.2], [2, 0.8], [2, 0.2], [1, 0.8]]",
        "obstacles[0].polygon",
        "intersect itself",
    ),
    (
        "polygon-zero-area",
        "[[obstacles]]\npolygon = [[1, 0.5], [2, 0.5], [3, 0.5]]",
        "obstacles[0].polygon",
        "non-zero area",
    ),
    (
        "polygon-vertex-3",
        "[[obstacles]]\npolygon = [[1, 1, 1], [2, 1], [2, 2]]",
        "obstacles[0].polygon[0]",
        "exactly 2",
    ),
    (
        "obstacle-both",
        "[[obstacles]]\nbounds = [1, 1, 2, 2]\npolygon = [[1, 1], [2, 1], [2, 2]]",
        "obstacles[0]",
        "exactly one of",
    ),
    ("obstacle-neither", "[[obstacles]]\n", "obstacles[0]", "exactly one of"),
    # start, goal and waypoints
    ("start-outside", "[mission]\nstart = [-1.0, 1.5]", "mission.start", "inside the arena"),
    ("start-in-obstacle", "[mission]\nstart = [1.2, 1.5]", "mission.start", "outside every"),
    (
        "start-footprint-obstacle",
        "[mission]\nstart = [0.85, 1.5]",
        "mission.start",
        "touching obstacles[0]",
    ),
    ("start-footprint-wall", "[mission]\nstart = [0.15, 1.5]", "mission.start", "border"),
    # level, the rotors clear the floor by 0.15 m; pitched 90 degrees, one is under it
    (
        "start-footprint-pitched",
        "[mission]\nstart = [0.5, 0.15]\ninitial_pitch_deg = 90.0",
        "mission.start",
        "border",
    ),
    ("goal-outside", "[mission]\ngoal = [4.5, 2.5]", "mission.goal", "inside the arena"),
    ("goal-on-wall", "[mission]\ngoal = [4.0, 2.5]", "mission.goal", "inside the arena"),
    ("goal-in-obstacle", "[mission]\ngoal = [2.7, 2.5]", "mission.goal", "outside every"),
    (
        "waypoint-outside",
        "[mission]\nwaypoints = [[0.5, 2.5], [2.0, 3.5]]",
        "mission.waypoints[1]",
        "inside the arena",
    ),
    (
        "waypoint-in-obstacle",
        "[mission]\nwaypoints = [[0.5, 2.5], [2.0, 2.5], [1.25, 1.5]]",
        "mission.waypoints[2]",
        "outside every obstacle",
    ),
    (
        "waypoint-on-obstacle-edge",
        "[mission]\nwaypoints = [[1.0, 1.5]]",
        "mission.waypoints[0]",
        "outside every obstacle",
    ),
    # bounded number of steps
    ("too-many-steps-time", "[simulation]\nmax_time = 1e7", "simulation.max_time", "at most 1e+08"),
    ("too-many-steps-dt", "[simulation]\ntime_step = 1e-7", "simulation.max_time", "at most 1e+08"),
    # name is a folder name
    ("name-slash", 'name = "a/b"', "name", "'a/b'"),
    ("name-space", 'name = "my run"', "name", "'my run'"),
    ("name-dots", 'name = ".."', "name", "letters, digits"),
    ("name-empty", 'name = ""', "name", "letters, digits"),
    ("name-long", f'name = "{"a" * 65}"', "name", "1-64"),
    ("name-newline", 'name = "a\\nb"', "name", "'a\\nb'"),
]


def _run_bad(tmp_path, monkeypatch, capsys, content, *extra):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "bad.toml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    code = main(["run", str(path), "--no-plots", *extra])
    captured = capsys.readouterr()
    return code, captured.out, captured.err, str(path)


def _assert_refused(code, out, err, tmp_path):
    assert code == 2
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert not (tmp_path / "mav2d-out").exists()


@pytest.mark.parametrize(
    ("text", "field", "reason"), [r[1:] for r in RULES], ids=[r[0] for r in RULES]
)
def test_each_rule_is_refused_by_run(tmp_path, monkeypatch, capsys, text, field, reason):
    code, out, err, path = _run_bad(tmp_path, monkeypatch, capsys, text)
    _assert_refused(code, out, err, tmp_path)
    assert err.startswith(f"error: {path}: {field}: "), err
    assert reason in err, err


def test_rule_ids_are_unique():
    ids = [r[0] for r in RULES]
    assert len(ids) == len(set(ids))


FILE_PROBLEMS = [
    ("syntax", b"[vehicle\nmass = 1.0\n", "TOML syntax error", "line 1, column 9"),
    ("syntax-value", b"[vehicle]\nmass = \n", "TOML syntax error", "line 2, column 8"),
    ("syntax-duplicate", b"[vehicle]\nmass = 1.0\nmass = 2.0\n", "TOML syntax error", "line 3"),
    ("not-utf8", b'name = "caf\xe9"\n', "not UTF-8", "byte 11"),
    ("utf16", 'name = "x"\n'.encode("utf-16"), "is UTF-16 text", "save it as UTF-8"),
    ("binary", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "is a binary file", ""),
    ("deep", b"a = " + b"[" * 5000 + b"]" * 5000, "TOML nested too deeply", ""),
]


@pytest.mark.parametrize(
    ("content", "what", "where"), [p[1:] for p in FILE_PROBLEMS], ids=[p[0] for p in FILE_PROBLEMS]
)
def test_malformed_files_are_refused(tmp_path, monkeypatch, capsys, content, what, where):
    code, out, err, path = _run_bad(tmp_path, monkeypatch, capsys, content)
    _assert_refused(code, out, err, tmp_path)
    assert err.startswith(f"error: {path}: {what}"), err
    assert where in err


def test_missing_file_and_directory_are_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "nowhere.toml"]) == 2
    assert capsys.readouterr().err == "error: nowhere.toml: no such file or built-in scenario\n"
    (tmp_path / "folder").mkdir()
    assert main(["run", "folder"]) == 2
    assert capsys.readouterr().err == "error: folder: is a directory, not a scenario file\n"
    assert main(["run", "sede"]) == 2
    assert "did you mean the built-in 'seed'?" in capsys.readouterr().err
    assert not (tmp_path / "mav2d-out").exists()


def test_special_and_huge_files_are_refused(tmp_path, monkeypatch, capsys):
    import os

    import mav2d.scenario

    monkeypatch.chdir(tmp_path)
    os.mkfifo("pipe.toml")  # reading it would block: refused without opening
    assert main(["run", "pipe.toml"]) == 2
    assert capsys.readouterr().err == "error: pipe.toml: is not a regular file\n"
    monkeypatch.setattr(mav2d.scenario, "MAX_FILE_BYTES", 100)
    (tmp_path / "big.toml").write_text("# " + "x" * 200 + "\n")
    assert main(["run", "big.toml"]) == 2
    assert "big.toml: is 203 bytes, too large for a scenario file" in capsys.readouterr().err
    assert not (tmp_path / "mav2d-out").exists()


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes("\ufeff[vehicle]\nmass = 1.1\n".encode())
    assert load_scenario(path).vehicle.mass == 1.1


def test_a_file_named_like_a_builtin_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "open").write_text('name = "mine"\n')
    assert load_scenario("open").name == "mine"
    (tmp_path / "open").unlink()
    (tmp_path / "open").mkdir()  # a folder of that name does not hide the built-in
    assert load_scenario("open").name == "open"


def test_more_problems_are_counted_on_the_one_line(tmp_path, monkeypatch, capsys):
    text = "[vehicle]\nmass = -1.0\ninertia = nan\n[simulation]\nintegrator = 'x'\n"
    code, out, err, path = _run_bad(tmp_path, monkeypatch, capsys, text)
    _assert_refused(code, out, err, tmp_path)
    assert err == f"error: {path}: vehicle.mass: must be > 0, got -1.0 (and 2 more problems)\n"


def test_an_existing_output_folder_is_left_as_it_was(tmp_path, monkeypatch, capsys):
    out = tmp_path / "result"
    out.mkdir()
    (out / "telemetry.csv").write_text("old run\n")
    code, _, err, _ = _run_bad(
        tmp_path, monkeypatch, capsys, "[vehicle]\nmass = 0.0", "--out", str(out)
    )
    assert code == 2 and "vehicle.mass" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "result"]
    assert [p.name for p in out.iterdir()] == ["telemetry.csv"]
    assert (out / "telemetry.csv").read_text() == "old run\n"


def test_no_parent_folder_is_created_for_a_bad_file(tmp_path, monkeypatch, capsys):
    out = tmp_path / "a" / "b" / "c"
    code, _, _, _ = _run_bad(
        tmp_path, monkeypatch, capsys, "[arena]\nbounds = [0, 0, 1]", "--out", str(out)
    )
    assert code == 2
    assert not (tmp_path / "a").exists()


def test_a_failure_while_writing_leaves_the_old_folder(tmp_path, monkeypatch, capsys):
    """The run is valid but writing fails half way: the old output stays whole."""
    import mav2d.plots

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mav2d.plots, "save_figures", broken)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "result"
    out.mkdir()
    (out / "summary.json").write_text("{}\n")
    assert main(["run", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {out}: cannot write the output (No space left on device)\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]  # no staging left
    assert [p.name for p in out.iterdir()] == ["summary.json"]


def test_out_that_is_a_file_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "taken").write_text("keep\n")
    assert main(["run", "--no-plots", "--out", "taken"]) == 2
    assert capsys.readouterr().err == "error: taken: exists and is not a folder (--out)\n"
    assert (tmp_path / "taken").read_text() == "keep\n"


# -- the limits themselves ------------------------------------------------------------------
def test_step_bound_is_inclusive():
    """10^8 steps is allowed, one step more is not (checked without running)."""
    ok = Scenario.from_dict({"simulation": {"max_time": MAX_STEPS * 0.5, "time_step": 1.0}})
    assert ok.simulation.max_time / ok.simulation.time_step == MAX_STEPS / 2
    edge = Scenario.from_dict({"simulation": {"max_time": 1e6, "time_step": 0.01}})
    assert edge.simulation.max_time == 1e6
    with pytest.raises(ScenarioError, match=r"simulation\.max_time"):
        Scenario.from_dict({"simulation": {"max_time": 1e6 + 1, "time_step": 0.01}})


def test_lift_bound_is_strict():
    """2 fmax > m g: exactly hovering at full thrust is refused, a little more is fine."""
    with pytest.raises(ScenarioError, match="rotor_force_max"):
        Scenario.from_dict({"vehicle": {"mass": 2.0}})  # 2 x 9.81 = 2 x 9.81
    Scenario.from_dict({"vehicle": {"mass": 1.999}})


def test_footprint_rule_uses_the_arm_length():
    """0.35 m from the obstacle face: blocked by a 0.4 m arm, fine with 0.2 m."""
    Scenario.from_dict({"mission": {"start": [0.65, 1.5]}})
    with pytest.raises(ScenarioError, match="footprint"):
        Scenario.from_dict({"mission": {"start": [0.65, 1.5]}, "vehicle": {"arm_length": 0.4}})


def test_errors_lists_every_field_problem_in_file_order():
    text = (
        "[control]\nposition_kp = [1, 2, 3]\n[vehicle]\nmas = 1.0\nmass = -1.0\n"
        "[vehical]\n[simulation]\ntime_step = nan\n"
    )
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(text, "f.toml")
    assert caught.value.errors == [
        "f.toml: control.position_kp: must have exactly 2 numbers, got 3",
        "f.toml: vehicle.mas: unknown key; did you mean 'mass'?",
        "f.toml: vehicle.mass: must be > 0, got -1.0",
        "f.toml: vehical: unknown key; did you mean 'vehicle'?",
        "f.toml: simulation.time_step: must be a finite number, got nan",
    ]


# -- TOML out and back --------------------------------------------------------------------
def test_to_toml_round_trips_what_the_defaults_would_hide():
    """No obstacles, a polygon, and a description with quotes, newline and control chars."""
    s = Scenario.from_dict(
        {
            "description": 'say "hi"\n\ttab \\ back \x01 \x7f é',
            "obstacles": [],
            "mission": {"waypoints": []},
        }
    )
    again = parse_scenario(s.to_toml())
    assert again == s
    assert again.obstacles == () and again.mission.waypoints == ()
    poly = Scenario.from_dict({"obstacles": [{"polygon": [[1, 1], [1.5, 1], [1.2, 2]]}]})
    assert parse_scenario(poly.to_toml()) == poly


# -- the built-in library -------------------------------------------------------------------
CLAIMS = {"seed": "reached", "open": "reached", "cluttered": "reached", "collision": "collision"}


def _footprints(flight) -> np.ndarray:
    """Rotor segments from the states (SPEC: r -/+ l [cos theta, -sin theta])."""
    x, y, theta = flight.state[:, 0], flight.state[:, 1], flight.state[:, 4]
    arm = flight.scenario.vehicle.arm_length
    dx, dy = arm * np.cos(theta), -arm * np.sin(theta)
    coords = np.stack([np.stack([x - dx, y - dy], -1), np.stack([x + dx, y + dy], -1)], axis=1)
    return shapely.linestrings(coords)


def _distances(flight) -> np.ndarray:
    """(rows, obstacles + 1) footprint distances by shapely: each obstacle, then the walls."""
    s = flight.scenario
    segments = _footprints(flight)
    walls = box(*s.arena.bounds).exterior
    columns = [shapely.distance(segments, Polygon(o.vertices())) for o in s.obstacles]
    inside = shapely.contains(box(*s.arena.bounds), segments)
    columns.append(np.where(inside, shapely.distance(segments, walls), 0.0))
    return np.stack(columns, axis=1)


def test_library_holds_the_promised_scenarios():
    assert set(CLAIMS) <= set(builtin_names())
    for name in builtin_names():
        s = load_scenario(name)
        assert s.name == name
        assert s.description and "\n" not in s.description
    assert load_scenario("open").obstacles == ()
    assert len(load_scenario("cluttered").obstacles) >= 4


@pytest.mark.parametrize("name", sorted(CLAIMS))
def test_builtin_gives_the_outcome_it_claims(name):
    flight = simulate(load_scenario(name))
    assert flight.status == CLAIMS[name]
    d = _distances(flight)
    if CLAIMS[name] == "reached":
        goal = np.array(flight.scenario.mission.goal)
        assert np.hypot(*(flight.state[-1, :2] - goal)) < flight.scenario.simulation.waypoint_radius
        assert all(t is not None for t in flight.waypoint_times)
        assert d.min() > 0.05  # never near contact
    else:
        assert d[:-1].min() > 0.0  # clear until the last state ...
        assert d[-1, 0] <= 1e-12  # ... which touches obstacles[0] (the one in the way)
        assert flight.collision_time == pytest.approx(flight.duration)


def test_scenarios_command_lists_every_builtin(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_names()
    for line, name in zip(lines, builtin_names(), strict=True):
        assert line.split(None, 1)[1] == load_scenario(name).description


# -- property: validate and fly, or refuse --------------------------------------------------
def _junk():
    return st.one_of(
        st.text(max_size=6),
        st.booleans(),
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(10**30), 10**30),
        st.lists(st.floats(-5, 5), max_size=5),
        st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
    )


def _num(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False)


def _not_positive_step():
    """Junk for the time fields that can never make a long run: nothing small and positive."""
    return st.one_of(
        st.text(max_size=4), st.booleans(), st.just(math.nan), st.just(math.inf), _num(-5, 0)
    )


@st.composite
def scenario_dicts(draw):
    """Scenario dicts, half of them with junk somewhere (any key may also be left out).

    Points are drawn in the drawn arena, obstacles are small boxes or polygons in it, goals
    are often near the start, and gains span four decades, so that every outcome and
    every rule turn up. ``max_time`` is at most 5 s: a generated run takes milliseconds.
    """
    clean = draw(st.booleans())

    def maybe(strategy):
        return strategy if clean else st.one_of(*([strategy] * 5), _junk())

    def table(fields: dict, required: tuple[str, ...] = ()):
        """Any subset of ``fields`` (with junk, maybe an unknown key too); when clean, the
        ``required`` ones always, so that the drawn world is the one that is used."""
        if clean:
            must = {k: v for k, v in fields.items() if k in required}
            return st.fixed_dictionaries(
                must, optional={k: v for k, v in fields.items() if k not in required}
            )
        return st.fixed_dictionaries({}, optional={**fields, "bogus": st.integers()})

    x0, y0 = draw(_num(-2, 2)), draw(_num(-2, 2))
    w, h = draw(_num(0.6, 8)), draw(_num(0.6, 8))

    pad = -0.05 * min(w, h) if clean else 0.2  # clean: strictly inside; else a margin out

    def point():
        return st.tuples(_num(x0 - pad, x0 + w + pad), _num(y0 - pad, y0 + h + pad)).map(list)

    def obstacle():
        def rect(c):
            x1, y1 = c[0] + draw(_num(0.05, 1.0)), c[1] + draw(_num(0.05, 1.0))
            return [c[0], c[1], min(x1, x0 + w), min(y1, y0 + h)] if clean else [*c, x1, y1]

        return st.one_of(
            point().map(lambda c: {"bounds": rect(c)}),
            st.lists(point(), min_size=2, max_size=5).map(lambda ps: {"polygon": ps}),
        )

    start = draw(point())
    near_start = st.tuples(_num(-0.4, 0.4), _num(-0.4, 0.4)).map(
        lambda d: [start[0] + d[0], start[1] + d[1]]
    )
    gain = st.one_of(_num(0.0, 10.0), _num(0.0, 1e4), *([] if clean else [_num(-1.0, 0.0)]))
    pair_gain = st.one_of(gain, st.tuples(gain, gain).map(list))
    step_junk = _num(0.01, 5.0) if clean else _not_positive_step()
    simulation = st.fixed_dictionaries(
        {"max_time": st.one_of(_num(0.01, 5.0), step_junk)},  # always given, always small
        optional={
            "time_step": st.one_of(_num(0.002, 0.05), step_junk),
            "integrator": maybe(st.sampled_from(["rk4", "euler"])),
            "waypoint_radius": maybe(_num(0.01, 1.0)),
            "on_collision": maybe(st.sampled_from(["stop", "continue"])),
        },
    )
    tables = {
        "name": maybe(st.from_regex(r"[A-Za-z0-9_-]{1,10}", fullmatch=True)),
        "description": st.text(max_size=20),
        "vehicle": table(
            {
                "mass": maybe(_num(0.05, 3.0)),
                "arm_length": maybe(_num(0.01, 0.5)),
                "inertia": maybe(st.one_of(_num(1e-4, 0.2), _num(1e-9, 1e-6))),
                "rotor_force_min": maybe(_num(0.1, 10.0)),
                "rotor_force_max": maybe(_num(1.0, 30.0)),
                "max_tilt_deg": maybe(_num(1.0, 89.0) if clean else _num(-10.0, 100.0)),
            }
        ),
        "environment": table({"gravity": maybe(_num(0.1, 25.0))}),
        "control": table(
            {
                "attitude_kp": maybe(gain),
                "attitude_kd": maybe(gain),
                "position_kp": maybe(pair_gain),
                "position_kd": maybe(pair_gain),
                "guidance_gain": maybe(pair_gain),
            }
        ),
        "arena": table({"bounds": maybe(st.just([x0, y0, x0 + w, y0 + h]))}, ("bounds",)),
        "obstacles": maybe(
            st.lists(obstacle() if clean else st.one_of(obstacle(), _junk()), max_size=4)
        ),
        "mission": table(
            {
                "start": maybe(st.just(start)),
                "goal": maybe(st.one_of(point(), near_start, near_start)),
                "waypoints": maybe(st.lists(st.one_of(point(), near_start), max_size=2)),
                "initial_velocity": maybe(st.tuples(_num(-3, 3), _num(-3, 3)).map(list)),
                "initial_pitch_deg": maybe(_num(-180.0, 180.0)),
                "initial_rate_deg_s": maybe(_num(-500.0, 500.0)),
            },
            ("start", "goal", "waypoints"),
        ),
    }
    required = {"simulation": simulation}
    if clean:
        required.update(arena=tables.pop("arena"), mission=tables.pop("mission"))
    return draw(st.fixed_dictionaries(required, optional=tables))


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(scenario_dicts())
def test_random_scenarios_fly_or_are_refused(data):
    try:
        scenario = Scenario.from_dict(data, "random")
    except ScenarioError as error:
        assert error.errors and str(error) == error.errors[0]
        for message in error.errors:
            assert message.startswith("random: ") and "\n" not in message
            assert len(message.split(": ")) >= 3  # file: field: reason
        return
    assert parse_scenario(scenario.to_toml()) == scenario  # the TOML says the same
    flight = simulate(scenario)
    assert flight.status in ("reached", "timeout", "collision", "diverged")
    sim = scenario.simulation
    assert flight.duration < sim.max_time + sim.time_step * (1 + 1e-9)
    if flight.status == "timeout":
        assert flight.duration >= sim.max_time - sim.time_step * 1e-9


def test_the_random_generator_is_not_vacuous():
    """Over a fixed (derandomised) sample the generator gives refusals for many different
    fields and valid scenarios that reach, time out and collide."""
    seen: Counter[str] = Counter()
    fields: set[str] = set()

    @settings(
        max_examples=300,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(scenario_dicts())
    def collect(data):
        try:
            scenario = Scenario.from_dict(data)
        except ScenarioError as error:
            seen["refused"] += 1
            fields.update(m.split(": ")[0].split("[")[0] for m in error.errors)
            return
        seen[simulate(scenario).status] += 1

    collect()
    assert seen["refused"] >= 50 and seen["timeout"] >= 20, seen
    assert seen["reached"] >= 1 and seen["collision"] >= 1, seen
    assert len(fields) >= 15, fields


def test_an_unstable_valid_scenario_diverges():
    """Euler with K2 = 0: theta_{k+1} = theta_k + Ts w_k, w_{k+1} = w_k - Ts K1 theta_k (+ cmd)
    has poles z = 1 +- i Ts sqrt(K1), |z|^2 = 1 + Ts^2 K1 = 26: valid input, unstable loop.
    The run must end as 'diverged' (not a crash, not a silent NaN flight)."""
    scenario = Scenario.from_dict(
        {
            "vehicle": {"inertia": 1e-9},
            "control": {"attitude_kp": 1e4, "attitude_kd": 0.0},
            "simulation": {"integrator": "euler", "time_step": 0.05, "max_time": 5.0},
            "mission": {"initial_pitch_deg": 10.0},
        }
    )
    flight = simulate(scenario)
    assert flight.status == "diverged"
    assert flight.steps < 20  # growth by |z| = 5.1 per step reaches 1e6 within a few steps
    assert np.abs(flight.state[-1]).max() > 1e6


def test_cross_field_rules_are_judged_beside_typos_only():
    """An unknown key feeds no rule, so the cross-field rules are still reported beside it;
    beside a bad value they are not (they would be judged on a value nobody wrote)."""
    with pytest.raises(ScenarioError) as caught:
        parse_scenario("[vehicle]\nmas = 1.0\n[mission]\nstart = [1.2, 1.5]\n", "f.toml")
    assert caught.value.errors == [
        "f.toml: vehicle.mas: unknown key; did you mean 'mass'?",
        "f.toml: mission.start: must be outside every obstacle, got [1.2, 1.5] (in obstacles[0])",
    ]
    with pytest.raises(ScenarioError) as caught:
        parse_scenario("[vehicle]\nmass = -1.0\n[mission]\nstart = [1.2, 1.5]\n", "f.toml")
    assert caught.value.errors == ["f.toml: vehicle.mass: must be > 0, got -1.0"]
