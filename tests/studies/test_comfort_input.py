"""``flexride comfort --in``: Parquet tables and recorded runs (bag dir, .mcap, .db3).

The recordings here are written with ``rosbags``' own writer (not the project's recorder), so
the reader is checked against an independent encoding of ``body_acceleration``; the metrics
are compared with :func:`comfort_metrics` on the very array that was written (the reading
path must hand over the samples and the rate unchanged).  The CLI's printed units are checked
too (VDV is m/s^1.75).
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from flexride_ros.solver.comfort import comfort_metrics
from flexride_ros.studies.comfort_input import comfort_of_input, read_signal
from flexride_ros.studies.support import StudyError

FS = 1000.0


def _signal(n: int = 4000, fs: float = FS, seed: int = 3) -> np.ndarray:
    t = np.arange(n) / fs
    rng = np.random.default_rng(seed)
    return np.sin(2 * np.pi * 5.0 * t) + 0.3 * rng.standard_normal((n,))


def _write_bag(
    path,
    rows: np.ndarray,
    stamps_ns: np.ndarray,
    storage: str = "mcap",
    topic: str = "/body_acceleration",
    extra_float_topic: str | None = "/bounce",
    comfort: list[tuple[int, list[float]]] = (),
) -> None:
    """A rosbag2 bag (directory) with ``topic`` = Float64MultiArray rows, dim 'point', and
    ``comfort`` = ``[(log_time_ns, [a_w, mtvv, vdv]), ...]`` on ``/comfort``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    FMA = ts.types["std_msgs/msg/Float64MultiArray"]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    F64 = ts.types["std_msgs/msg/Float64"]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conn = w.add_connection(topic, FMA.__msgtype__, typestore=ts)
        other = (
            w.add_connection(extra_float_topic, F64.__msgtype__, typestore=ts)
            if extra_float_topic
            else None
        )
        layout = Layout(
            dim=[Dim(label="point", size=rows.shape[1], stride=rows.shape[1])], data_offset=0
        )
        for t_ns, row in zip(stamps_ns, rows):
            w.write(
                conn,
                int(t_ns),
                ts.serialize_cdr(FMA(layout=layout, data=np.asarray(row, float)), FMA.__msgtype__),
            )
            if other is not None:
                w.write(
                    other, int(t_ns), ts.serialize_cdr(F64(data=float(row[0])), F64.__msgtype__)
                )
        if comfort:
            cc = w.add_connection("/comfort", FMA.__msgtype__, typestore=ts)
            cl = Layout(dim=[Dim(label="a_w,mtvv,vdv", size=3, stride=3)], data_offset=0)
            for t_ns, values in comfort:
                w.write(
                    cc,
                    int(t_ns),
                    ts.serialize_cdr(
                        FMA(layout=cl, data=np.asarray(values, float)), FMA.__msgtype__
                    ),
                )


def _stamps(n: int, fs: float = FS, t0_ns: int = 1_797_000_000_123_456_789) -> np.ndarray:
    """Step deadlines ``t0 + k / fs`` rounded to integer ns, as the node stamps them."""
    return t0_ns + np.round(np.arange(n) * 1e9 / fs).astype(np.int64)


@pytest.fixture
def flexride(capsys):
    """``flexride ARGS`` in this process (the CLI's ``main``): ``(returncode, stdout, stderr)``."""
    from flexride_ros.cli.commands import main

    def run(*args):
        capsys.readouterr()
        rc = main([str(a) for a in args])
        out = capsys.readouterr()
        return subprocess.CompletedProcess(args, rc, out.out, out.err)

    return run


# ------------------------------------------------------------------------- Parquet


def test_parquet_equals_csv_and_the_metrics_of_the_array(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    y = _signal()
    t = np.arange(y.size) / FS
    pq.write_table(pa.table({"time": t, "Accel_CG": y, "other": -y}), tmp_path / "a.parquet")
    np.savetxt(
        tmp_path / "a.csv",
        np.column_stack([t, y]),
        delimiter=",",
        header="time,accel_cg",
        comments="",
        fmt="%.17g",
    )
    ref = comfort_metrics(y, FS, "Wk", discard_s=0.5)
    got_pq = comfort_of_input(
        tmp_path / "a.parquet", "accel_cg", "Wk", discard_s=0.5
    )  # names case-insensitive
    got_csv = comfort_of_input(tmp_path / "a.csv", "accel_cg", "Wk", discard_s=0.5)
    assert got_pq.fs_hz == pytest.approx(FS, rel=1e-12)
    for k in ("a_w", "vdv", "mtvv", "crest_factor"):
        assert getattr(got_pq, k) == pytest.approx(getattr(ref, k), rel=1e-12), k
        assert getattr(got_csv, k) == pytest.approx(getattr(ref, k), rel=1e-12), k


@pytest.mark.parametrize(
    "case, fragment",
    [
        ("no_time", "no 'time' column"),
        ("no_column", "no column 'accel_cg'"),
        ("nonuniform", "not uniformly sampled"),
        ("decreasing", "strictly increasing"),
        ("nan", "non-finite"),
        ("damaged", "cannot read Parquet"),
    ],
)
def test_parquet_bad_input_is_one_line_exit_2(tmp_path, flexride, case, fragment):
    import pyarrow as pa
    import pyarrow.parquet as pq

    y = _signal(1000)
    t = np.arange(y.size) / FS
    path = tmp_path / "bad.parquet"
    if case == "no_time":
        pq.write_table(pa.table({"t": t, "accel_cg": y}), path)
    elif case == "no_column":
        pq.write_table(pa.table({"time": t, "bounce": y}), path)
    elif case == "nonuniform":
        t2 = t.copy()
        t2[500:] += 0.0004
        pq.write_table(pa.table({"time": t2, "accel_cg": y}), path)
    elif case == "decreasing":
        t2 = t.copy()
        t2[300] = t2[299]
        pq.write_table(pa.table({"time": t2, "accel_cg": y}), path)
    elif case == "nan":
        y2 = y.copy()
        y2[10] = np.nan
        pq.write_table(pa.table({"time": t, "accel_cg": y2}), path)
    else:
        path.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(StudyError, match=fragment):
        read_signal(path, "accel_cg")
    r = flexride("comfort", "--in", path, "--column", "accel_cg")
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and fragment in r.stderr and "Traceback" not in r.stderr, (
        r.stderr
    )


# ------------------------------------------------------------------------- recordings


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_directory_columns_and_rate(tmp_path, storage):
    y = _signal()
    seat = 0.5 * _signal(seed=9)
    rows = np.column_stack([y, seat])
    bag = tmp_path / "run"
    _write_bag(bag, rows, _stamps(y.size), storage=storage)
    for column, sig in (("accel_cg", y), ("accel_seat_0", seat)):
        fs, got = read_signal(bag, column)
        assert fs == pytest.approx(FS, rel=1e-9)
        np.testing.assert_array_equal(got, sig)
        m = comfort_of_input(bag, column, "Wk", discard_s=0.5)
        assert m.a_w == pytest.approx(comfort_metrics(sig, FS, "Wk", discard_s=0.5).a_w, rel=1e-12)
    # the storage file alone (.mcap or .db3) reads the same
    (storage_file,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    np.testing.assert_array_equal(read_signal(storage_file, "accel_cg")[1], y)


def test_bag_rate_from_integer_ns_stamps_at_3_khz(tmp_path):
    """1/3000 s is not a whole number of ns: the rounded stamps are still a uniform grid."""
    y = _signal(3000, fs=3000.0)
    _write_bag(tmp_path / "run", y[:, None], _stamps(y.size, fs=3000.0))
    fs, got = read_signal(tmp_path / "run", "accel_cg")
    assert fs == pytest.approx(3000.0, rel=1e-9)
    np.testing.assert_array_equal(got, y)


def test_bag_namespaced_topic(tmp_path):
    y = _signal(1000)
    _write_bag(
        tmp_path / "run",
        y[:, None],
        _stamps(y.size),
        topic="/car/body_acceleration",
        extra_float_topic="/car/bounce",
    )
    np.testing.assert_array_equal(read_signal(tmp_path / "run", "accel_cg")[1], y)


@pytest.mark.parametrize(
    "case, fragment",
    [
        ("missing_step", "not uniformly sampled"),
        ("no_topic", "no topic named /body_acceleration"),
        ("no_seat", "no column 'accel_seat_0' (columns from /body_acceleration: accel_cg)"),
        ("not_found", "file not found"),
        ("damaged", "cannot read the recording"),
    ],
)
def test_bag_bad_input_is_one_line_exit_2(tmp_path, flexride, case, fragment):
    y = _signal(1000)
    stamps = _stamps(y.size)
    path = tmp_path / "run"
    column = "accel_cg"
    if case == "missing_step":
        _write_bag(path, np.delete(y, 400)[:, None], np.delete(stamps, 400))
    elif case == "no_topic":
        _write_bag(path, y[:, None], stamps, topic="/accel")
    elif case == "no_seat":
        _write_bag(path, y[:, None], stamps)
        column = "accel_seat_0"
    elif case == "not_found":
        path = tmp_path / "nothing.mcap"
    else:
        path = tmp_path / "broken.mcap"
        path.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 40)
    with pytest.raises(StudyError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        read_signal(path, column)
    r = flexride("comfort", "--in", path, "--column", column)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and fragment in r.stderr and "Traceback" not in r.stderr, (
        r.stderr
    )


def test_cli_prints_si_units_and_json_from_a_bag(tmp_path, flexride):
    y = _signal()
    _write_bag(tmp_path / "run", y[:, None], _stamps(y.size))
    r = flexride("comfort", "--in", tmp_path / "run", "--column", "accel_cg", "--discard", "0.5")
    assert r.returncode == 0, r.stderr
    ref = comfort_metrics(y, FS, "Wk", discard_s=0.5)
    lines = {ln.split()[0]: ln for ln in r.stdout.splitlines()[1:]}
    assert lines["VDV"].split()[1:3] == [f"{ref.vdv:.6g}", "m/s^1.75"], r.stdout
    assert lines["a_w"].split()[1:3] == [f"{ref.a_w:.6g}", "m/s²"], r.stdout
    assert "//" not in r.stdout
    r = flexride(
        "comfort", "--in", tmp_path / "run", "--column", "accel_cg", "--discard", "0.5", "--json"
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["a_w"] == pytest.approx(ref.a_w, rel=1e-12)


def test_recorded_comfort_topic_is_read_and_printed(tmp_path, flexride):
    from flexride_ros.studies.comfort_input import recorded_comfort

    y = _signal()
    stamps = _stamps(y.size)
    _write_bag(
        tmp_path / "run",
        y[:, None],
        stamps,
        comfort=[(stamps[1000], [1.0, 2.0, 3.0]), (stamps[3500], [1.25, 2.5, 3.75])],
    )
    rec = recorded_comfort(tmp_path / "run")
    assert (rec.a_w, rec.mtvv, rec.vdv, rec.messages) == (1.25, 2.5, 3.75, 2)
    assert rec.time_s == pytest.approx(3.5, abs=1e-9)
    r = flexride("comfort", "--in", tmp_path / "run", "--column", "accel_cg")
    assert r.returncode == 0, r.stderr
    line = r.stdout.splitlines()[-1]
    assert "comfort topic" in line and "at 3.500 s" in line and "a_w 1.25 m/s²" in line, r.stdout
    assert "MTVV 2.5 m/s²" in line and "VDV 3.75 m/s^1.75" in line, r.stdout
    # no comfort topic, or not a recording: nothing to report, no line
    _write_bag(tmp_path / "plain", y[:, None], stamps)
    assert recorded_comfort(tmp_path / "plain") is None
    r = flexride("comfort", "--in", tmp_path / "plain", "--column", "accel_cg")
    assert r.returncode == 0 and "comfort topic" not in r.stdout, r.stdout
    assert recorded_comfort(tmp_path / "nothing.csv") is None
