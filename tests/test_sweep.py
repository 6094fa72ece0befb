"""Sweeps: specs parse and validate like scenario fields, seeds reproduce, the CLI writes a
whole folder (table, sweep.json, figures) or nothing, Dask gives the local table."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mav2d import ScenarioError, read_table
from mav2d.cli import main
from mav2d.sweep import ProgressBar, SweepPlan, parse_grid, parse_random, plan_from_specs


# -- specs -----------------------------------------------------------------------------------
def test_grid_spec():
    axis = parse_grid("control.attitude_kp = 1.5:6:4")
    assert (axis.field, axis.start, axis.stop, axis.count) == ("control.attitude_kp", 1.5, 6.0, 4)
    assert axis.values().tolist() == [1.5, 3.0, 4.5, 6.0]
    assert parse_grid("mission.start[1]=1.2:1.2:1").values().tolist() == [1.2]
    assert parse_grid("vehicle.mass=-1e-1:2E0:2").values().tolist() == [-0.1, 2.0]


def test_random_spec():
    spec = parse_random("vehicle.mass=normal(1, 0.1)")
    assert (spec.field, spec.distribution, spec.a, spec.b) == ("vehicle.mass", "normal", 1.0, 0.1)
    spec = parse_random("mission.start[0]=uniform(0.45,0.55)")
    assert (spec.distribution, spec.a, spec.b) == ("uniform", 0.45, 0.55)


BAD_SPECS = [
    (["--grid", "vehicle.mass"], r"--grid vehicle\.mass: expected FIELD=\.\.\."),
    (["--grid", "vehicle.mass=1:2"], r"expected FIELD=START:STOP:COUNT"),
    (["--grid", "vehicle.mass=1:2:0"], r"COUNT must be >= 1"),
    (["--grid", "vehicle.mass=a:2:3"], r"expected FIELD=START:STOP:COUNT"),
    (["--grid", "vehicle.mas=1:2:3"], r"vehicle\.mas: unknown field; did you mean 'vehicle\.mass'"),
    (["--grid", "mission.goal[0]=1:2:3"], r"mission\.goal\[0\]: cannot vary per vehicle"),
    (["--grid", "mission.start=1:2:3"], r"mission\.start is a pair; vary mission\.start\[0\]"),
    (["--random", "vehicle.mass=gauss(1,0.1)"], r"expected FIELD=normal\(MU,SIGMA\)"),
    (["--random", "vehicle.mass=normal(1,-0.1)"], r"SIGMA must be >= 0"),
    (["--random", "vehicle.mass=uniform(2,1)"], r"needs LO <= HI"),
    (["--random", "vehicle.mass=normal(1,0.5)", "--seed", "3"], r"^vehicle\.mass: must be > 0"),
    (["--grid", "vehicle.mass=0:1:3"], r"^vehicle\.mass: must be > 0, got 0\.0 \(vehicle 0\)"),
    (["--grid", "vehicle.mass=1:3:3"], r"two rotors \(19\.62 N\) cannot lift"),
    (["--grid", "vehicle.mass=1:2:2", "--random", "vehicle.mass=normal(1,0)"], r"varied twice"),
    (
        ["--grid", "control.position_kp=1:2:2", "--grid", "control.position_kp[1]=1:2:2"],
        r"control\.position_kp\[1\]: varied twice",
    ),
    (["--grid", "vehicle.mass=1:2:2", "--samples", "10"], r"--samples: needs a --random"),
    (["--random", "vehicle.mass=normal(1,0)", "--samples", "0"], r"--samples: must be >= 1"),
    ([], r"give at least one --grid or --random"),
    (["--grid", "vehicle.mass=1:1.2:2", "--paths", "-1"], r"--paths: must be >= 0"),
    (["--grid", "vehicle.mass=1:1.2:2", "--threads", "0"], r"threads: must be an integer"),
    (["missing.toml", "--grid", "vehicle.mass=1:1.2:2"], r"missing\.toml: no such file"),
]


@pytest.mark.parametrize(("argv", "message"), BAD_SPECS)
def test_bad_specs_exit_2_with_one_line(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["sweep", *argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    import re

    assert re.search(message, err.removeprefix("error: ")), err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_grid_is_a_product_first_axis_slowest():
    plan = plan_from_specs(["vehicle.mass=1:1.2:3", "control.attitude_kp=4:6:2"], None, None, None)
    values = plan.variations()
    assert plan.vehicles == 6 and plan.shape == (3, 2)
    assert np.allclose(values["vehicle.mass"], [1.0, 1.0, 1.1, 1.1, 1.2, 1.2])
    assert values["control.attitude_kp"].tolist() == [4.0, 6.0] * 3


def test_random_draws_per_grid_point_and_seeds_reproduce():
    specs = ["vehicle.mass=normal(1,0.05)", "mission.start[0]=uniform(0.45,0.55)"]
    plan = plan_from_specs(["control.attitude_kd=2:4:3"], specs, 500, 42)
    a = plan.variations()
    assert plan.vehicles == 1500
    assert a["control.attitude_kd"].tolist() == [2.0] * 500 + [3.0] * 500 + [4.0] * 500
    assert np.all((a["mission.start[0]"] >= 0.45) & (a["mission.start[0]"] < 0.55))
    assert abs(a["vehicle.mass"].mean() - 1.0) < 4 * 0.05 / math.sqrt(1500)
    assert abs(a["vehicle.mass"].std() - 0.05) < 0.005
    b = plan_from_specs(["control.attitude_kd=2:4:3"], specs, 500, 42).variations()
    assert all(np.array_equal(a[k], b[k]) for k in a)
    c = plan_from_specs(["control.attitude_kd=2:4:3"], specs, 500, 43).variations()
    assert not np.array_equal(a["vehicle.mass"], c["vehicle.mass"])
    # each spec has its own stream: adding a field leaves the others' draws alone
    d = plan_from_specs(["control.attitude_kd=2:4:3"], specs[:1], 500, 42).variations()
    assert np.array_equal(a["vehicle.mass"], d["vehicle.mass"])


def test_plan_refuses_nothing_to_vary():
    with pytest.raises(ScenarioError, match="at least one"):
        SweepPlan()


# -- the command -----------------------------------------------------------------------------
def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(["sweep", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_gain_grid_sweep_writes_table_summary_and_heatmap(tmp_path, capsys):
    out = tmp_path / "grid"
    argv = ["--grid", "control.attitude_kp=4:8:3", "--grid", "control.attitude_kd=0.5:3:3"]
    code, stdout, stderr = _run([*argv, "--out", str(out), "--paths", "4"], capsys)
    assert code == 0, stderr
    assert "100.0 % 9/9 vehicles" in stderr and "vehicles/s" in stderr  # the progress bar
    names = {p.name for p in out.iterdir()}
    assert {"sweep.json", "scenario.toml", "heatmap.png", "paths.png"} <= names
    table = read_table(out / ("results.parquet" if "results.parquet" in names else "results.csv"))
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["vehicles"] == 9 and sum(summary["outcomes"].values()) == 9
    assert summary["success_rate"] == summary["outcomes"]["reached"] / 9
    assert table["control.attitude_kp"].tolist() == [4.0] * 3 + [6.0] * 3 + [8.0] * 3
    # grid point (K1, K2) = (6, 3) is the seed flight: reached after 2424 steps (SPEC.md)
    seed = int(
        np.flatnonzero((table["control.attitude_kp"] == 6) & (table["control.attitude_kd"] == 3))[0]
    )
    assert table["status"][seed] == "reached" and table["steps"][seed] == 2424
    assert table["arrival_time"][seed] == 24.24
    assert abs(table["min_clearance"][seed] - 0.2619) < 5e-5
    # K2 = 0.5 is too little attitude damping for the seed route: every such flight fails
    assert all(table["status"][table["control.attitude_kd"] == 0.5] != "reached")
    failures = summary["worst_cases"]["failures"]
    assert failures and all(f["status"] != "reached" for f in failures)
    assert {"control.attitude_kp", "control.attitude_kd"} <= set(failures[0])
    assert "success rate" in stdout and f"wrote         {out}/" in stdout


def test_monte_carlo_over_mass_and_start(tmp_path, capsys):
    out = tmp_path / "mc"
    argv = [
        "--random", "vehicle.mass=uniform(0.55,1.45)",
        "--random", "mission.start[0]=uniform(0.45,0.55)",
        "--random", "mission.start[1]=normal(1.5,0.02)",
        "--samples", "400", "--seed", "1", "--format", "csv", "--paths", "3",
    ]  # fmt: skip
    code, _, stderr = _run([*argv, "--out", str(out)], capsys)
    assert code == 0, stderr
    assert {"results.csv", "sweep.json", "histograms.png", "paths.png"} <= {
        p.name for p in out.iterdir()
    }
    table = read_table(out / "results.csv")
    summary = json.loads((out / "sweep.json").read_text())
    assert len(table["status"]) == 400 == summary["vehicles"]
    reached = table["status"] == "reached"
    assert summary["success_rate"] == reached.mean()
    # Below m = 2 fmin cos(30 deg) / g = 0.65 kg the least vertical thrust the controller
    # can leave on exceeds the weight: such a vehicle can never descend to waypoint 3.
    light = table["vehicle.mass"] < 0.6
    assert light.any() and not reached[light].any()
    assert reached[table["vehicle.mass"] > 0.9].mean() > 0.8
    a = summary["arrival_time"]
    assert a["min"] <= a["p05"] <= a["median"] <= a["p95"] <= a["max"]
    assert a["median"] == float(np.median(table["arrival_time"][reached]))


def test_seed_reproduces_the_table(tmp_path, capsys):
    argv = ["--random", "vehicle.inertia=uniform(0.015,0.03)", "--samples", "50", "--seed", "9"]
    argv += ["--format", "csv", "--no-plots", "--quiet"]
    for name in ("a", "b"):
        assert _run([*argv, "--out", str(tmp_path / name)], capsys)[0] == 0
    assert (tmp_path / "a/results.csv").read_bytes() == (tmp_path / "b/results.csv").read_bytes()


def test_csv_fallback_is_noted(tmp_path, capsys, monkeypatch):
    import mav2d.batch

    monkeypatch.setattr(mav2d.batch, "parquet_available", lambda: False)
    out = tmp_path / "x"
    code, stdout, _ = _run(
        ["--grid", "vehicle.mass=1:1.1:2", "--no-plots", "--quiet", "--out", str(out)], capsys
    )
    assert code == 0
    assert (out / "results.csv").exists() and not (out / "results.parquet").exists()
    assert "pyarrow is not installed: wrote results.csv" in stdout
    assert json.loads((out / "sweep.json").read_text())["notes"]
    code, _, stderr = _run(
        ["--grid", "vehicle.mass=1:1.1:2", "--format", "parquet", "--out", str(tmp_path / "y")],
        capsys,
    )
    assert code == 2 and "--format parquet: needs pyarrow" in stderr


def test_a_failure_while_writing_leaves_no_folder(tmp_path, capsys, monkeypatch):
    import mav2d.sweep_plots

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(mav2d.sweep_plots, "save_sweep_figures", broken)
    out = tmp_path / "z"
    with pytest.raises(RuntimeError):
        main(["sweep", "--grid", "vehicle.mass=1:1.1:2", "--quiet", "--out", str(out)])
    assert list(tmp_path.iterdir()) == []


def test_progress_bar_lines_without_a_terminal():
    stream = io.StringIO()
    bar = ProgressBar(1000, stream=stream)
    for done in range(100, 1001, 100):
        bar(done, 1000)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 10
    assert lines[-1].startswith("sweep [" + "#" * 30 + "] 100.0 % 1000/1000 vehicles")
    assert "vehicles/s" in lines[0] and "left" in lines[0]


def test_sweep_on_a_dask_cluster_gives_the_local_table(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    argv = ["--random", "vehicle.mass=uniform(0.7,1.3)", "--samples", "120", "--seed", "4"]
    argv += ["--format", "csv", "--no-plots", "--quiet"]
    assert _run([*argv, "--out", str(tmp_path / "local")], capsys)[0] == 0
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        host="127.0.0.1",
        protocol="tcp",
        dashboard_address=None,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        code, _, stderr = _run(
            [*argv, "--scheduler", address, "--out", str(tmp_path / "dask")], capsys
        )
        assert code == 0, stderr
    local = Path(tmp_path / "local/results.csv").read_bytes()
    assert local == Path(tmp_path / "dask/results.csv").read_bytes()
    summary = json.loads((tmp_path / "dask/sweep.json").read_text())
    assert summary["scheduler"] == address


def test_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    import socket

    import mav2d.sweep

    monkeypatch.setattr(mav2d.sweep, "CONNECT_TIMEOUT", "1s")

    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code, _, stderr = _run(
        ["--grid", "vehicle.mass=1:1.1:2", "--scheduler", f"tcp://127.0.0.1:{port}", "--quiet",
         "--out", str(tmp_path / "o")],
        capsys,
    )  # fmt: skip
    assert code == 2 and stderr.startswith(f"error: --scheduler tcp://127.0.0.1:{port}: cannot")
    assert stderr.count("\n") == 1 and not (tmp_path / "o").exists()
