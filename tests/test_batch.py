"""The batch engine: every vehicle is the single flight of its own scenario, bit for bit;
variations are validated like scenario fields; the table reads back exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mav2d import ScenarioError, read_table, seed_scenario, simulate, simulate_batch
from mav2d.batch import parse_variations

SEED = seed_scenario()

# Hand-picked vehicles, one scenario change-set each (written as a scenario file would be),
# chosen so that every outcome occurs.
CASES = [
    {},  # the seed flight itself: reached at 24.24 s (SPEC.md)
    {"vehicle.mass": 1.3, "mission.start": [0.45, 1.55]},
    {"control.attitude_kd": 0.5},  # under-damped attitude loop: hits an obstacle
    {"vehicle.mass": 0.6},  # 2 fmin > m g: can never descend to waypoint 3
    {"simulation.max_time": 3.0},  # timeout before the first waypoint
    {"vehicle.inertia": 1e-9, "control.attitude_kd": 500.0},  # discrete AC loop blows up
    {"control.position_kp": [0.5, 0.3], "control.guidance_gain": 2.0},
    {"simulation.time_step": 0.02, "simulation.waypoint_radius": 0.15},
    {"mission.initial_pitch_deg": 10.0, "mission.initial_rate_deg_s": -30.0},
    {"mission.initial_velocity": [0.3, -0.2], "vehicle.max_tilt_deg": 10.0},
    {"vehicle.rotor_force_max": 6.0, "environment.gravity": 9.7, "vehicle.arm_length": 0.15},
    {"vehicle.rotor_force_min": 1.0, "control.position_kd": [1.6, 0.4]},
]


def _column(cases: list[dict], dotted: str, component: int | None = None) -> np.ndarray:
    """One per-vehicle array from the change-sets, the seed value where a case is silent."""
    table, key = dotted.split(".")
    base = getattr(getattr(SEED, table), key)
    out = []
    for case in cases:
        value = case.get(dotted, base)
        if component is not None:
            value = value[component] if isinstance(value, list | tuple) else value
        out.append(float(value))
    return np.array(out)


def _variations(cases: list[dict]) -> dict[str, np.ndarray]:
    fields = sorted({k for case in cases for k in case})
    variations = {}
    for dotted in fields:
        if dotted in ("mission.start", "mission.initial_velocity"):
            variations[dotted] = np.column_stack([_column(cases, dotted, c) for c in (0, 1)])
        elif dotted.startswith("control.position_k") or dotted == "control.guidance_gain":
            for c in (0, 1):
                variations[f"{dotted}[{c}]"] = _column(cases, dotted, c)
        else:
            variations[dotted] = _column(cases, dotted)
    return variations


def _bits(value) -> bytes:
    return np.ascontiguousarray(value, dtype=np.float64).tobytes()


def _flat_summary(summary: dict) -> dict:
    """Flight.summary() flattened the way the batch table documents it (None -> NaN)."""
    nan = math.nan

    def num(v):
        return nan if v is None else v

    row = {
        "status": summary["status"],
        "steps": summary["steps"],
        "duration": summary["duration"],
        "arrival_time": num(summary["arrival_time"]),
    }
    for j, t in enumerate(summary["waypoint_times"], start=1):
        row[f"waypoint_time_{j}"] = num(t)
    for key in ("max_pitch_deg", "max_pitch_command_deg", "max_angular_velocity_deg_s"):
        row[key] = summary[key]
    for k in (0, 1):
        row[f"rotor_force_min_{k + 1}"] = summary["rotor_force_min"][k]
        row[f"rotor_force_max_{k + 1}"] = summary["rotor_force_max"][k]
    for key, value in summary["saturation_steps"].items():
        row[f"saturation_steps_{key}"] = value
    row["min_clearance"] = summary["min_clearance"]
    row["collision_time"] = num(summary["collision_time"])
    row["path_length"] = summary["path_length"]
    for key, value in summary["final_state"].items():
        row[f"final_{key}"] = num(value)
    return row


@pytest.fixture(scope="module")
def batch():
    return simulate_batch(SEED, _variations(CASES), keep="telemetry", chunk_size=5)


@pytest.fixture(scope="module")
def singles():
    return [simulate(SEED.replace(case)) for case in CASES]


def test_cases_cover_every_outcome(singles):
    assert {f.status for f in singles} == {"reached", "collision", "timeout", "diverged"}
    assert singles[0].status == "reached" and singles[0].steps == 2424  # SPEC.md


def test_each_vehicle_is_its_single_flight_bit_for_bit(batch, singles):
    for i, flight in enumerate(singles):
        assert batch["status"][i] == flight.status, i
        assert batch.steps[i] == flight.steps, i
        assert _bits(batch.stats[i]) == _bits(flight.stats), i
        assert np.array_equal(batch.waypoint_steps[i], flight.waypoint_steps), i
        assert _bits(batch.final_state[i]) == _bits(flight.final_state), i


def test_table_columns_are_the_flattened_summary(batch, singles):
    for i, flight in enumerate(singles):
        for name, expected in _flat_summary(flight.summary()).items():
            got = batch[name][i]
            if isinstance(expected, str):
                assert got == expected, (i, name)
            else:
                assert _bits(got) == _bits(expected), (i, name, got, expected)


def test_varied_parameters_are_columns(batch):
    assert batch.names[:3] == ["control.attitude_kd", "control.guidance_gain[0]",
                               "control.guidance_gain[1]"]  # fmt: skip
    assert batch["mission.start[0]"][1] == 0.45 and batch["mission.start[1]"][1] == 1.55
    assert batch["vehicle.mass"][3] == 0.6
    assert len(batch) == len(CASES)
    assert sum(batch.counts().values()) == len(CASES)


def test_kept_telemetry_is_the_single_flights_telemetry(batch, singles):
    for i, flight in enumerate(singles):
        kept = batch.flight(i)
        assert np.array_equal(kept.t, flight.t)
        assert _bits(kept.state) == _bits(flight.state)
        assert _bits(kept.commands) == _bits(flight.commands)
        assert np.array_equal(kept.waypoint, flight.waypoint)
        assert kept.summary() == flight.summary()


def test_flight_without_telemetry_flies_again():
    result = simulate_batch(SEED, {"vehicle.mass": [0.9, 1.1]})
    assert result.telemetry is None
    flight = result.flight(1)
    assert flight.scenario.vehicle.mass == 1.1
    assert flight.steps == result.steps[1]


def test_chunks_and_threads_do_not_change_results():
    rng = np.random.default_rng(5)
    n = 61
    variations = {
        "vehicle.mass": rng.uniform(0.8, 1.5, n),
        "control.position_kp": rng.uniform(0.1, 0.6, n),  # both axes
        "mission.start[1]": rng.uniform(1.3, 1.7, n),
    }
    one = simulate_batch(SEED, variations, threads=1, chunk_size=n)
    many = simulate_batch(SEED, variations, chunk_size=4)
    for name in one.names:
        assert np.array_equal(one[name], many[name], equal_nan=one[name].dtype.kind == "f"), name
    # a diagonal gain given once sets both axes
    i = 7
    flight = simulate(
        SEED.replace(
            {
                "vehicle.mass": float(variations["vehicle.mass"][i]),
                "control.position_kp": float(variations["control.position_kp"][i]),
                "mission.start": [0.5, float(variations["mission.start[1]"][i])],
            }
        )
    )
    assert _bits(one.stats[i]) == _bits(flight.stats) and one.steps[i] == flight.steps


def test_shared_settings_come_from_the_scenario():
    base = SEED.replace({"simulation.integrator": "euler", "simulation.on_collision": "continue"})
    kd = [0.5, 3.0]  # the first one touches an obstacle and flies on
    result = simulate_batch(base, {"control.attitude_kd": kd})
    for i, value in enumerate(kd):
        flight = simulate(base.replace({"control.attitude_kd": value}))
        assert _bits(result.stats[i]) == _bits(flight.stats) and result.steps[i] == flight.steps
    assert not math.isnan(result["collision_time"][0])


def test_telemetry_over_budget_is_refused_with_one_line():
    with pytest.raises(ScenarioError, match=r"^keep: 'telemetry' for 3 flights needs") as info:
        simulate_batch(
            SEED, {"vehicle.mass": [1.0, 1.1, 1.2]}, keep="telemetry", memory_budget=10**5
        )
    assert "\n" not in str(info.value)


# -- validation -------------------------------------------------------------------------------
BAD = [
    ({"vehicle.mas": [1.0]}, r"^vehicle\.mas: unknown field; did you mean 'vehicle\.mass'\?$"),
    ({"control.atitude_kp": [1.0]}, r"did you mean 'control\.attitude_kp'"),
    ({"mission.goal": [[1, 1]]}, r"^mission\.goal: cannot vary per vehicle \(the route"),
    ({"obstacles[0].bounds": [1]}, r"^obstacles\[0\]\.bounds: cannot vary per vehicle"),
    ({"simulation.integrator": [1]}, r"^simulation\.integrator: cannot vary"),
    ({"vehicle.mass[0]": [1.0]}, r"^vehicle\.mass\[0\]: vehicle\.mass is a single number"),
    ({"mission.start[2]": [1.0]}, r"^mission\.start\[2\]: the component must be"),
    ({"mission.start": [0.5, 0.6]}, r"^mission\.start: a pair: give an \(N, 2\) array"),
    ({"mission.start": np.ones((2, 3))}, r"^mission\.start: an \(N, 2\) array needs 2 columns"),
    ({"vehicle.mass": [[1.0]]}, r"^vehicle\.mass: must be a 1-D array"),
    ({"vehicle.mass": [True]}, r"^vehicle\.mass: must be numbers, got true or false"),
    ({"vehicle.mass": ["1"]}, r"^vehicle\.mass: must be numbers"),
    ({"vehicle.mass": []}, r"^vehicle\.mass: no values"),
    ({"vehicle.mass": [1.0, 2.0], "vehicle.inertia": [0.02]}, r"^vehicle\.inertia: has 1 values"),
    (
        {"vehicle.mass": [1.0, -1.0, 0.0]},
        r"^vehicle\.mass: must be > 0, got -1\.0 \(vehicle 1 and 1 more\)$",
    ),
    (
        {"vehicle.mass": [1.0, math.nan]},
        r"^vehicle\.mass: must be a finite number, got nan \(vehicle 1\)$",
    ),
    ({"vehicle.max_tilt_deg": [90.0]}, r"^vehicle\.max_tilt_deg: must be < 90"),
    ({"control.attitude_kp": [-1.0]}, r"^control\.attitude_kp: must be >= 0"),
    ({"control.position_kd[1]": [-0.1]}, r"^control\.position_kd\[1\]: must be >= 0"),
    (
        {"control.guidance_gain": [[1.0, -2.0]]},
        r"^control\.guidance_gain: must be >= 0, got \[1\.0, -2\.0\]",
    ),
    (
        {"vehicle.rotor_force_min": [10.0]},
        r"^vehicle\.rotor_force_min: must be < rotor_force_max \(9\.81\)",
    ),
    (
        {"vehicle.mass": [1.0, 2.5]},
        r"^vehicle\.rotor_force_max: two rotors \(19\.62 N\) cannot lift .* \(vehicle 1\)$",
    ),
    (
        {"simulation.time_step": [1e-7]},
        r"^simulation\.max_time: max_time / time_step = 1\.2e\+09 steps",
    ),
    ({"mission.start[0]": [5.0]}, r"^mission\.start: \[5\.0, 1\.5\] is not inside the arena"),
    ({"mission.start": [[1.2, 1.5]]}, r"^mission\.start: \[1\.2, 1\.5\] is inside obstacles\[0\]"),
    (
        {"mission.start[0]": [0.1]},
        r"^mission\.start: the vehicle's footprint touches the arena border",
    ),
    (
        {"vehicle.arm_length": [0.6]},
        r"^mission\.start: the vehicle's footprint touches the arena border",
    ),
    (
        {"mission.start[0]": [0.85]},
        r"^mission\.start: the vehicle's footprint touches obstacles\[0\]",
    ),
    ({"mission.initial_pitch_deg": [math.inf]}, r"must be a finite number"),
]


@pytest.mark.parametrize(("variations", "message"), BAD)
def test_bad_variations_are_one_line_errors(variations, message):
    with pytest.raises(ScenarioError, match=message) as info:
        simulate_batch(SEED, variations)
    assert "\n" not in str(info.value)


def test_bad_keep_and_threads():
    with pytest.raises(ScenarioError, match=r"^keep: must be"):
        simulate_batch(SEED, {"vehicle.mass": [1.0]}, keep="everything")
    with pytest.raises(ScenarioError, match=r"^threads: must be an integer"):
        simulate_batch(SEED, {"vehicle.mass": [1.0]}, threads=0)
    with pytest.raises(ScenarioError, match=r"^variations: give at least one field"):
        simulate_batch(SEED, {})


def _scenario_accepts(changes: dict) -> bool:
    try:
        SEED.replace(changes)
    except ScenarioError:
        return False
    return True


FIELDS = {  # field -> values that straddle its rules
    "vehicle.mass": st.sampled_from([-1.0, 0.0, 0.3, 1.0, 1.9, 1.99, 2.0, 2.01, 3.0]),
    "vehicle.arm_length": st.sampled_from([0.0, 0.05, 0.2, 0.39, 0.4, 0.41, 0.5, 0.9]),
    "vehicle.rotor_force_min": st.sampled_from([-1.0, 0.0, 1.0, 3.67875, 9.81, 12.0]),
    "vehicle.rotor_force_max": st.sampled_from([1.0, 3.67875, 4.9, 4.905, 4.91, 9.81, 20.0]),
    "vehicle.max_tilt_deg": st.sampled_from([0.0, 1.0, 45.0, 89.99, 90.0, 120.0]),
    "environment.gravity": st.sampled_from([-9.81, 0.0, 1.62, 9.81, 19.62, 25.0]),
    "simulation.time_step": st.sampled_from([0.0, 1e-7, 1.2e-6, 0.01, 0.5]),
    "mission.start[0]": st.floats(-0.5, 4.5),
    "mission.start[1]": st.floats(-0.5, 3.5),
    "mission.initial_pitch_deg": st.floats(-180, 180),
    "control.position_kd[0]": st.sampled_from([-0.5, -1e-300, 0.0, 0.8]),
}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.fixed_dictionaries({}, optional=FIELDS))
def test_vectorised_checks_agree_with_the_scenario(values):
    """A batch accepts a vehicle exactly when its scenario validates (pydantic + rules)."""
    if not values:
        return
    changes: dict = {}
    for key, value in values.items():
        dotted, _, index = key.partition("[")
        if index:
            table, name = dotted.split(".")
            pair = changes.setdefault(dotted, list(getattr(getattr(SEED, table), name)))
            pair[int(index[0])] = value
        else:
            changes[dotted] = value
    try:
        parse_variations(SEED, {k: [v] for k, v in values.items()})
        batch_accepts = True
    except ScenarioError:
        batch_accepts = False
    assert batch_accepts == _scenario_accepts(changes), values


# -- the table -------------------------------------------------------------------------------
def _equal_columns(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for name in a:
        x, y = np.asarray(a[name]), np.asarray(b[name])
        if x.dtype.kind == "f":
            assert y.dtype.kind == "f" and _bits(np.nan_to_num(x, nan=7.0)) == _bits(
                np.nan_to_num(y, nan=7.0)
            ), name
            assert np.array_equal(np.isnan(x), np.isnan(y)), name
        else:
            assert x.tolist() == y.tolist(), name


def test_csv_reads_back_exactly(batch, tmp_path):
    path = batch.write_csv(tmp_path / "results.csv")
    _equal_columns(batch.columns(), read_table(path))
    header = path.read_text().splitlines()[0].split(",")
    assert header[:1] == ["control.attitude_kd"] and "arrival_time" in header


def test_parquet_reads_back_exactly(batch, tmp_path):
    pytest.importorskip("pyarrow")
    path = batch.write_parquet(tmp_path / "results.parquet")
    _equal_columns(batch.columns(), read_table(path))


def test_to_pandas(batch):
    pd = pytest.importorskip("pandas")
    frame = batch.to_pandas()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == batch.names and len(frame) == len(CASES)
    assert frame.loc[0, "arrival_time"] == 24.24


def test_unknown_column_suggests_a_name(batch):
    with pytest.raises(KeyError, match="did you mean 'arrival_time'"):
        batch["arival_time"]


# -- Dask ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        host="127.0.0.1",
        protocol="tcp",
        dashboard_address=None,
    )
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_dask_gives_the_local_table(dask_client):
    rng = np.random.default_rng(11)
    n = 300
    variations = {
        "vehicle.mass": rng.uniform(0.6, 1.6, n),
        "mission.start": np.column_stack([rng.uniform(0.4, 0.6, n), rng.uniform(1.4, 1.6, n)]),
    }
    local = simulate_batch(SEED, variations)
    remote = simulate_batch(SEED, variations, client=dask_client, chunk_size=37)
    _equal_columns(local.columns(), remote.columns())
    assert len(set(local["status"])) > 1  # not a trivial table
    kept = simulate_batch(
        SEED, {"vehicle.mass": [0.9, 1.2]}, keep="telemetry", client=dask_client, chunk_size=1
    )
    flight = simulate(SEED.replace({"vehicle.mass": 1.2}))
    assert _bits(kept.flight(1).state) == _bits(flight.state)
