"""Chunked simulation (solver/streaming.py) and the streaming ``flexride simulate`` (CLI, writers).

Reference: one ``simulate_batch`` call over the whole road (itself tested against the Stepper
and lsim elsewhere). The chunked run must give the same rows to 1e-12 of the output scale for
chunk sizes that divide N, that do not, of one sample, and larger than N; with wheels too.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from flexride_ros.config import load_preset
from flexride_ros.recording.table_stream import open_table_writer, round_significant
from flexride_ros.solver import (
    build_model,
    discretize,
    make_road_source,
    params_from_mapping,
    simulate_batch,
)
from flexride_ros.solver.streaming import iter_simulate, road_steps, simulate_chunked

WHEELS = {
    "wheels.front.mass": 45.0,
    "wheels.front.tyre_stiffness": 2.0e5,
    "wheels.front.tyre_damping": 150.0,
    "wheels.rear.mass": 38.0,
    "wheels.rear.tyre_stiffness": 1.8e5,
    "wheels.rear.tyre_damping": 120.0,
}


def _road(n, seed=5):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(n, 2)), axis=0) * 1e-4


#: the 1e-12 check needs a model whose own rounding level is below it: the analytical bending basis
#: (the solver's modal and blocked methods differ by ~1e-12 there, by ~2e-11 with the augmented
#: basis)
TWO_MODES = {"model.flexible_modes": 2, "model.basis": "analytical"}


@pytest.mark.parametrize(
    "params",
    [params_from_mapping(TWO_MODES), params_from_mapping({**WHEELS, **TWO_MODES})],
    ids=["paper2", "wheels2"],
)
@pytest.mark.parametrize("chunk", [1, 7, 250, 1000, 1333, 4096, 10_000])
@pytest.mark.parametrize("mode", ["triangle", "mean", "instant"])
def test_chunked_equals_one_shot(params, chunk, mode):
    dm = discretize(build_model(params), 1e-3, acceleration_output=mode)
    u = _road(4000)
    whole = simulate_batch(dm, u)
    parts = list(iter_simulate(dm, u, chunk))
    assert len(parts) == -(-len(u) // chunk)
    got = np.concatenate([p.outputs for p in parts])
    # scale of a column: its own peak, but at least 0.1 of the largest peak of the same unit (a
    # restart rounds relative to the state's norm, so a tiny modal coordinate such as
    # eta_2_velocity or the zero deflection at the support carries the rounding of the large ones)
    peak = np.abs(whole.outputs).max(axis=0)
    units = np.array(whole.units)
    scale = np.array([max(p, 0.1 * peak[units == u].max()) for p, u in zip(peak, units)])
    worst = np.max(np.abs(got - whole.outputs) / scale, axis=0)
    # every chunk restart converts the state (physical -> modal coordinates) once more, rounding at
    # ~cond(V) eps: with one-sample chunks (4000 restarts) that adds up to ~3e-11 of the state;
    # realistic chunks (a few restarts) stay below 1e-12
    tol = np.full(len(worst), 1e-10 if chunk == 1 else 1e-12)
    # an acceleration amplifies the restart's rounding of the state: a step-mean one differences
    # two velocities and divides by dt (the rounding grows by v / (a dt), ~300 for the wheeled body
    # here); an instantaneous one is C x + D u with C entries of order omega^2 of the stiffest
    # mode, whose terms cancel to a small a (pitch_acceleration of the wheeled body: 4e-13 with
    # numpy 2.4 / scipy 1.17, 1.6e-12 with numpy 2.5 / scipy 1.18 on Python 3.12)
    accel = [j for j, unit in enumerate(whole.units) if unit.endswith("/s^2")]
    tol[sorted(set(accel) | set(dm.mean_rows))] *= 5
    # a triangle one takes the second difference of displacements over dt^2: the carried history
    # is relative to the last sample, so the restart's rounding of the slow displacement cancels,
    # but its share in the fast modes (a free response within a few steps) passes the kernel with
    # a weight of up to 20/3 / dt^2 (the wheeled body's bounce_acceleration: 2e-11 with 7-sample
    # chunks)
    tol[list(dm.triangle_rows)] *= 20
    assert np.all(worst <= tol), dict(zip(whole.names, worst))
    np.testing.assert_allclose(
        np.concatenate([p.time for p in parts]), whole.time, rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        parts[-1].final_state,
        whole.final_state,
        rtol=0,
        atol=tol.min() * np.abs(whole.final_state).max(),
    )


@pytest.mark.parametrize(
    "params", [load_preset("paper"), params_from_mapping(WHEELS)], ids=["paper", "wheels"]
)
def test_chunked_default_model_within_the_solvers_own_rounding(params):
    """The default models (augmented basis, large stiffness terms in the accelerations): each
    restart converts the state to modal coordinates once more, rounding at ~cond(V) eps of the
    state, and a step-mean acceleration divides a velocity difference by dt. The chunked run must
    stay within 10 cond(V) eps of each output's scale (its peak, floored at a tenth of the largest
    peak of the same unit, as above: a modal coordinate with a tiny peak is not held to its own
    scale)."""
    dm = discretize(build_model(params), 1e-3)
    u = _road(4000)
    modal = simulate_batch(dm, u, method="modal")
    peak, units = np.abs(modal.outputs).max(axis=0), np.array(modal.units)
    scale = np.array([max(p, 0.1 * peak[units == un].max(), 1e-300) for p, un in zip(peak, units)])
    bound = 10 * np.linalg.cond(np.linalg.eig(dm.Phi)[1]) * np.finfo(float).eps
    for chunk in (1333, 4096):
        got = simulate_chunked(dm, u, chunk, method="modal").outputs
        worst = np.abs(got - modal.outputs).max(axis=0) / scale
        assert worst.max() <= bound, (chunk, modal.names[int(worst.argmax())], worst.max(), bound)


def test_chunked_from_source_and_iterable_and_names():
    model = build_model(params_from_mapping(WHEELS))
    dm = discretize(model, 1e-3)
    src = make_road_source(
        "iso8608", road_class="D", seed=2, length=500.0, speed=15.0, wheelbase=model.wheelbase
    )
    n = 3333
    t = np.arange(n) * dm.dt
    u = np.column_stack(src.sample(t))
    whole = simulate_batch(dm, u, names=["bounce", "tyre_load_rear"])
    a = simulate_chunked(dm, src, 1000, n_steps=n, names=["bounce", "tyre_load_rear"])
    b = simulate_chunked(
        dm, (u[i : i + 777] for i in range(0, n, 777)), names=["bounce", "tyre_load_rear"]
    )
    for res in (a, b):
        assert res.names == ("bounce", "tyre_load_rear")
        np.testing.assert_allclose(
            res.outputs, whole.outputs, rtol=0, atol=1e-12 * np.abs(whole.outputs).max()
        )
    # the chunk sizes are honoured
    sizes = [len(r.outputs) for r in iter_simulate(dm, src, 1000, n_steps=n)]
    assert sizes == [1000, 1000, 1000, 333]


def test_road_steps_needs_a_duration_for_unbounded_roads():
    src = make_road_source("iso8608", speed=10.0, wheelbase=3.0)
    with pytest.raises(ValueError, match="duration"):
        road_steps(src, 1e-3)
    assert road_steps(src, 1e-3, 2.0) == 2001


def test_round_significant_prints_short():
    x = np.array([1 / 3, -2 / 3 * 1e-7, 123456.789123, 0.0, 1e-300, np.pi * 1e5])
    r = round_significant(x, 9)
    np.testing.assert_allclose(r, x, rtol=5.1e-9)
    # shortest round-trip text of the rounded value has at most 10 significant digits
    for v in r[x != 0]:
        digits = repr(float(v)).split("e")[0].replace("-", "").replace(".", "").strip("0")
        assert len(digits) <= 10, repr(float(v))


# ------------------------------------------------------------------------- CLI


def flexride(*args, check=True):
    """The CLI in a child; build_model's accuracy RuntimeWarning (a second stderr line) is
    silenced."""
    res = subprocess.run(
        [
            sys.executable,
            "-W",
            "ignore::RuntimeWarning",
            "-m",
            "flexride_ros.cli",
            *map(str, args),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check:
        assert res.returncode == 0, res.stderr
    return res


def test_simulate_outputs_and_formats_agree(tmp_path):
    """--road-kind: the same job to .parquet, .csv and .npz; the chosen columns only;
    values = batch."""
    cols = "bounce,accel_cg,road_rear,susp_defl_front"
    common = [
        "simulate",
        "--preset",
        "paper",
        "--road-kind",
        "iso8608",
        "--road-opt",
        "road_class=C,speed=20,seed=4",
        "--road-opt",
        "length=400",
        "--duration",
        "12.5",
        "--rate",
        "800",
        "--outputs",
        cols,
    ]
    for ext in ("parquet", "csv", "npz"):
        flexride(*common, "--out", tmp_path / f"o.{ext}")
    table = pq.read_table(tmp_path / "o.parquet")
    assert table.column_names == ["time", "bounce", "accel_cg", "road_rear", "susp_defl_front"]
    assert b"units" in table.schema.metadata
    pa_cols = {n: table.column(n).to_numpy() for n in table.column_names}
    n = 10001
    assert len(pa_cols["time"]) == n
    np.testing.assert_allclose(pa_cols["time"], np.arange(n) / 800.0, rtol=0, atol=1e-12)
    # reference: the road source sampled in one go, one batch run
    model = build_model(load_preset("paper"))
    dm = discretize(model, 1 / 800.0)
    src = make_road_source(
        "iso8608", road_class="C", speed=20.0, seed=4, length=400.0, wheelbase=model.wheelbase
    )
    u = np.column_stack(src.sample(np.arange(n) / 800.0))
    # the road sampled at the CLI's times k dt (the step-mean accelerations see the road's
    # last-digit differences between k / rate and k dt through the damper feed-through, ~1e-11 of
    # their peak)
    ref = simulate_batch(dm, np.column_stack(src.sample(np.arange(n) * dm.dt)))
    for name in ("bounce", "accel_cg", "susp_defl_front"):
        np.testing.assert_allclose(
            pa_cols[name], ref[name], rtol=0, atol=1e-12 * np.abs(ref[name]).max()
        )
    # the CLI samples at k dt, the reference at k / rate: the same times to rounding
    np.testing.assert_allclose(pa_cols["road_rear"], u[:, 1], rtol=0, atol=1e-13 * np.abs(u).max())
    csv = np.genfromtxt(tmp_path / "o.csv", delimiter=",", names=True)
    npz = np.load(tmp_path / "o.npz")
    assert list(csv.dtype.names) == table.column_names == npz.files
    for name in table.column_names:
        np.testing.assert_array_equal(npz[name], pa_cols[name])
        np.testing.assert_allclose(
            csv[name], pa_cols[name], rtol=5.1e-9 if name != "time" else 1e-12, atol=0
        )
    # CSV text is short: at most 10 significant digits per value
    line = (tmp_path / "o.csv").read_text().splitlines()[500]
    assert all(
        len(v.split("e")[0].replace("-", "").replace(".", "").lstrip("0")) <= 10
        for v in line.split(",")
    )


def test_simulate_road_file_parquet_roundtrip(tmp_path):
    t = np.linspace(0.0, 2.0, 401)
    np.savez(
        tmp_path / "road.npz",
        time=t,
        front=0.01 * np.sin(5 * t),
        rear=0.01 * np.sin(5 * (t - 0.2)),
    )
    flexride(
        "simulate",
        "--road",
        tmp_path / "road.npz",
        "--out",
        tmp_path / "r.parquet",
        "--outputs",
        "pitch",
    )
    table = pq.read_table(tmp_path / "r.parquet")
    assert table.column_names == ["time", "pitch"] and table.num_rows == 2001


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--outputs", "bounce,nope"], "'nope'"),
        (["--outputs", ","], "--outputs"),
        (["--duration", "nan"], "--duration"),
        (["--duration", "-3"], "--duration"),
    ],
)
def test_simulate_bad_options_one_line_exit_2(tmp_path, args, needle):
    res = flexride(
        "simulate",
        "--road-kind",
        "iso8608",
        "--road-opt",
        "speed=20",
        "--out",
        tmp_path / "x.parquet",
        *args,
        check=False,
    )
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1 and needle in lines[0], res.stderr
    assert "Traceback" not in res.stderr
    if "nope" in needle:
        assert "valid names: time, road_front, road_rear, bounce" in lines[0]
    assert not (tmp_path / "x.parquet").exists()


def test_simulate_unbounded_road_without_duration_and_bad_road_opt(tmp_path):
    res = flexride(
        "simulate",
        "--road-kind",
        "iso8608",
        "--road-opt",
        "speed=20",
        "--out",
        tmp_path / "x.csv",
        check=False,
    )
    assert res.returncode == 2 and "--duration" in res.stderr and "Traceback" not in res.stderr
    res = flexride(
        "simulate",
        "--road-kind",
        "iso8608",
        "--road-opt",
        "speed=-1",
        "--duration",
        "1",
        "--out",
        tmp_path / "x.csv",
        check=False,
    )
    assert res.returncode == 2 and "road.speed" in res.stderr and "Traceback" not in res.stderr
    res = flexride(
        "simulate",
        "--road-kind",
        "iso8608",
        "--road-opt",
        "speed",
        "--duration",
        "1",
        "--out",
        tmp_path / "x.csv",
        check=False,
    )
    assert res.returncode == 2 and "KEY=VALUE" in res.stderr


@pytest.mark.parametrize(
    "opt,needle",
    [
        (
            "speed=1_0",
            "road.speed must be a number, got '1_0'",
        ),  # YAML 1.1 read 10; ROS 2 a string
        (
            "speed='20'",
            "road.speed must be a number, got '20'",
        ),  # quoted: a string, as in a params file
        ("speed=", "--road-opt 'speed=': no value"),
    ],
)
def test_road_opt_values_are_typed_as_ros_2_types_them(tmp_path, opt, needle):
    """--road-opt values mean what the same text means in a -p or a params file (rcl's typing):
    one line naming the setting, exit 2, nothing written; 4e1 and 0x10 are numbers."""
    res = flexride(
        "simulate",
        "--road-kind",
        "iso8608",
        "--road-opt",
        opt,
        "--duration",
        "0.2",
        "--out",
        tmp_path / "x.csv",
        check=False,
    )
    assert res.returncode == 2 and needle in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert not (tmp_path / "x.csv").exists()


def test_road_opt_numbers_as_ros_2_reads_them(tmp_path):
    """4e1 (a string to YAML 1.1) and 0x10 are numbers, as rcl reads them: the same run as
    speed=40.0 and speed=16.0."""

    def bounce(text: str) -> np.ndarray:
        out = tmp_path / f"{text}.csv"
        res = flexride(
            "simulate",
            "--road-kind",
            "bump",
            "--road-opt",
            f"speed={text}",
            "--duration",
            "0.3",
            "--outputs",
            "bounce",
            "--out",
            out,
            check=False,
        )
        assert res.returncode == 0, (text, res.stderr)
        return np.loadtxt(out, delimiter=",", skiprows=1)[:, 1]

    b40, b16 = bounce("40.0"), bounce("16.0")
    assert np.max(np.abs(b40 - b16)) > 1e-4  # the speed matters here
    assert np.array_equal(bounce("4e1"), b40) and np.array_equal(bounce("0x10"), b16)


def test_writer_removes_partial_file_on_error(tmp_path):
    path = tmp_path / "p.parquet"
    with pytest.raises(RuntimeError):
        with open_table_writer(path, ["time", "a"]) as w:
            w.write(np.zeros((10, 2)))
            raise RuntimeError("interrupted")
    assert not path.exists()
