"""Tests of flexride_ros.solver.roadio with real files written in tmp_path."""

from __future__ import annotations

import re

import numpy as np
import pytest

from flexride_ros.solver.roadio import (
    RoadFileError,
    RoadTable,
    read_profile_csv,
    read_road_file,
    read_table,
    resample,
    write_table,
)

FLOAT64 = ("std_msgs/msg/Float64", "float64 data")


def expect_error(path, fragment, **kwargs):
    """Read ``path`` and check the one-line RoadFileError names the file and the location."""
    with pytest.raises(RoadFileError) as info:
        read_road_file(path, **kwargs)
    msg = str(info.value)
    assert str(path) in msg, msg
    assert re.search(fragment, msg), msg
    assert "\n" not in msg
    return msg


# ------------------------------------------------------------------ CSV


def test_csv_any_order_extra_columns_comments(tmp_path):
    p = tmp_path / "road.csv"
    p.write_text(
        "# recorded road\n"
        "\n"
        " Rear , speed, time ,front  # header comment\n"
        "0.5,10,0.0,0.25\n"
        "# a comment line\n"
        "-1e-3,10,0.001,1.5e-2\n"
        "0.125,10,0.3,0.0625  # irregular spacing\n"
    )
    t = read_road_file(p)
    assert isinstance(t, RoadTable)
    np.testing.assert_array_equal(t.time, [0.0, 0.001, 0.3])
    np.testing.assert_array_equal(t.front, [0.25, 1.5e-2, 0.0625])
    np.testing.assert_array_equal(t.rear, [0.5, -1e-3, 0.125])
    np.testing.assert_array_equal(t.u, np.column_stack([t.front, t.rear]))


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("time,front\n0,1\n1,2\n", r"missing column\(s\) rear"),
        (
            "time,front,rear\n0,0,0\n0.1,abc,0\n",
            r"line 3, column 2 \(front\): non-numeric value 'abc'",
        ),
        ("time,front,rear\n0,0,0\n0.1,0,\n", r"line 3, column 3 \(rear\): non-numeric value ''"),
        ("time,front,rear\n0,0,0\n0.1,0\n", r"line 3: expected 3 fields"),
        ("#c\ntime,front,rear\n0,0,0\n0.1,nan,0\n", r"line 4, column front: non-finite value nan"),
        ("time,front,rear\n0,0,0\n0.1,0,inf\n", r"line 3, column rear: non-finite"),
        (
            "time,front,rear\n0,0,0\n0.2,0,0\n# gap\n0.1,0,0\n",
            r"line 5: time 0.1 is not greater .*line 3",
        ),
        ("time,front,rear\n0,0,0\n0,0,0\n", r"line 3: time 0.0 is not greater"),
        ("", r"empty file"),
        ("# only comments\n\n", r"empty file"),
        ("time,front,rear\n", r"no data rows"),
        ("time,front,rear\n0,0,0\n", r"at least 2 samples"),
        ("time,front,front\n0,0,0\n", r"line 1: duplicate column"),
        ("time,,rear\n0,0,0\n", r"line 1, column 2: empty column name"),
    ],
)
def test_csv_bad_input_names_file_and_location(tmp_path, text, fragment):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    expect_error(p, fragment)


def test_missing_file_and_unsupported_suffix(tmp_path):
    expect_error(tmp_path / "nope.csv", "file not found")
    expect_error(tmp_path / "nope.mcap", "file not found")
    p = tmp_path / "road.txt"
    p.write_text("time,front,rear\n")
    expect_error(p, "unsupported road file type")


def test_profile_csv(tmp_path):
    p = tmp_path / "profile.csv"
    p.write_text("z,x\n0.0,0\n0.01,0.5\n0.0,1.5\n")
    x, z = read_profile_csv(p)
    np.testing.assert_array_equal(x, [0.0, 0.5, 1.5])
    np.testing.assert_array_equal(z, [0.0, 0.01, 0.0])
    p.write_text("x,z\n0,0\n1,0\n0.5,0\n")
    with pytest.raises(RoadFileError, match=r"profile\.csv: line 4: x 0\.5 is not greater"):
        read_profile_csv(p)
    p.write_text("x,y\n0,0\n")
    with pytest.raises(RoadFileError, match=r"missing column\(s\) z"):
        read_profile_csv(p)


# ------------------------------------------------------------------ NPZ


def test_npz_roundtrip(tmp_path):
    p = tmp_path / "road.npz"
    time = np.array([0.0, 0.01, 0.05])
    np.savez(
        p,
        time=time,
        front=np.array([1.0, 2.0, 3.0]),
        rear=np.array([-1.0, 0.5, 0.0]),
        extra=np.zeros(2),
    )
    t = read_road_file(p)
    np.testing.assert_array_equal(t.time, time)
    np.testing.assert_array_equal(t.front, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(t.rear, [-1.0, 0.5, 0.0])


@pytest.mark.parametrize(
    "arrays, fragment",
    [
        (dict(time=[0, 1.0], front=[0, 1.0]), r"missing array\(s\) rear"),
        (
            dict(time=[0, 1.0], front=[0, np.nan], rear=[0, 0.0]),
            r"index 1, column front: non-finite",
        ),
        (
            dict(time=[0, 1.0, 0.5], front=[0, 0, 0.0], rear=[0, 0, 0.0]),
            r"index 2: time 0.5 is not greater",
        ),
        (dict(time=[0, 1.0], front=[0, 1.0, 2.0], rear=[0, 0.0]), r"array front has 3 elements"),
        (dict(time=[[0, 1.0]], front=[0, 1.0], rear=[0, 0.0]), r"array time must be 1-D"),
    ],
)
def test_npz_bad_input(tmp_path, arrays, fragment):
    p = tmp_path / "bad.npz"
    np.savez(p, **{k: np.asarray(v) for k, v in arrays.items()})
    expect_error(p, fragment)


def test_npz_corrupt(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"PK\x03\x04 definitely not a zip archive")
    expect_error(p, "not a readable .npz")


# ------------------------------------------------------------------ MCAP


def write_mcap(path, streams, schemas=None):
    """Write a real ROS 2 MCAP. ``streams``: topic -> list of (log_time_ns, value)."""
    from mcap_ros2.writer import Writer

    schemas = schemas or {}
    with open(path, "wb") as fh:
        writer = Writer(fh)
        registered = {}
        for topic, msgs in streams.items():
            name, text = schemas.get(topic, FLOAT64)
            if name not in registered:
                registered[name] = writer.register_msgdef(name, text)
            for log_time, value in msgs:
                writer.write_message(topic, registered[name], {"data": value}, log_time=log_time)
        writer.finish()


T0 = 1_700_000_000_123_456_789  # realistic UNIX ns: float s would lose ns precision


def test_mcap_same_stamps_roundtrip(tmp_path):
    p = tmp_path / "road.mcap"
    n = 50
    stamps = [T0 + k * 1_000_000 for k in range(n)]  # 1 kHz
    front = np.sin(np.arange(n) * 0.1) * 0.01
    rear = np.cos(np.arange(n) * 0.1) * 0.01
    write_mcap(
        p,
        {
            "/road/front": list(zip(stamps, front.tolist())),
            "/road/rear": list(zip(stamps, rear.tolist())),
            "/other": [(T0, 1.0)],
        },
    )
    t = read_road_file(p)  # default topics match with or without the leading '/'
    np.testing.assert_allclose(t.time, np.arange(n) * 1e-3, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(t.front, front)
    np.testing.assert_array_equal(t.rear, rear)


def test_mcap_different_stamps_linear_merge_and_custom_topics(tmp_path):
    # front = 1 + 2 t and rear = -3 t are linear in t, so linear interpolation onto the union of
    # the stamps reproduces them exactly (up to rounding) inside each topic's own time span, and
    # each topic is held at its end value outside it.
    p = tmp_path / "road.mcap"
    ft = np.array([0, 10, 20, 30, 40]) * 1_000_000
    rt = np.array([5, 15, 25, 35, 45, 55]) * 1_000_000
    write_mcap(
        p,
        {
            "wheel_f": [(T0 + int(s), 1 + 2 * s / 1e9) for s in ft],
            "wheel_r": [(T0 + int(s), -3 * s / 1e9) for s in rt],
        },
    )
    t = read_road_file(p, front_topic="wheel_f", rear_topic="/wheel_r")
    expected_time = np.union1d(ft, rt) / 1e9
    np.testing.assert_allclose(t.time, expected_time, rtol=0, atol=1e-15)
    np.testing.assert_allclose(t.front, 1 + 2 * np.minimum(t.time, 0.040), rtol=0, atol=1e-14)
    np.testing.assert_allclose(t.rear, -3 * np.maximum(t.time, 0.005), rtol=0, atol=1e-14)


def test_mcap_missing_topic_lists_existing_topics(tmp_path):
    p = tmp_path / "road.mcap"
    write_mcap(p, {"/road/front": [(T0, 0.0), (T0 + 1, 0.0)], "/imu": [(T0, 0.0)]})
    msg = expect_error(p, r"topic road/rear \(rear\) has no messages")
    assert "/imu" in msg and "/road/front" in msg


def test_mcap_wrong_schema(tmp_path):
    p = tmp_path / "road.mcap"
    write_mcap(
        p,
        {"/road/front": [(T0, "x"), (T0 + 1, "y")], "/road/rear": [(T0, 0.0), (T0 + 1, 0.0)]},
        schemas={"/road/front": ("std_msgs/msg/String", "string data")},
    )
    expect_error(
        p, r"topic /road/front: schema 'std_msgs/msg/String'.*expected std_msgs/msg/Float64"
    )


def test_mcap_nan_and_repeated_stamp(tmp_path):
    p = tmp_path / "nan.mcap"
    write_mcap(
        p,
        {
            "/road/front": [(T0, 0.0), (T0 + 10, float("nan"))],
            "/road/rear": [(T0, 0.0), (T0 + 10, 0.0)],
        },
    )
    expect_error(p, r"topic road/front, message 1 .*non-finite value nan")
    p = tmp_path / "dup.mcap"
    write_mcap(
        p, {"/road/front": [(T0, 0.0), (T0 + 10, 0.0)], "/road/rear": [(T0, 0.0), (T0, 1.0)]}
    )
    expect_error(p, r"topic road/rear, message 1 \(in file order\): log_time .* repeats")


def test_mcap_truncated_corrupt_and_empty(tmp_path):
    good = tmp_path / "good.mcap"
    stamps = [T0 + k * 1_000_000 for k in range(200)]
    write_mcap(
        good, {"/road/front": [(s, 0.1) for s in stamps], "/road/rear": [(s, 0.2) for s in stamps]}
    )
    data = good.read_bytes()
    assert read_road_file(good).time.size == 200
    for cut in (len(data) // 2, len(data) - 20, 12):
        p = tmp_path / f"cut{cut}.mcap"
        p.write_bytes(data[:cut])
        expect_error(p, "corrupt or truncated MCAP")
    # Damage the middle of the (zstd) chunk holding the messages, located from the summary.
    from mcap.reader import make_reader

    with open(good, "rb") as fh:
        (chunk,) = make_reader(fh).get_summary().chunk_indexes
    flipped = bytearray(data)
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2
    flipped[mid : mid + 8] = bytes(b ^ 0xFF for b in flipped[mid : mid + 8])
    p = tmp_path / "flipped.mcap"
    p.write_bytes(bytes(flipped))
    expect_error(p, "corrupt or truncated MCAP")
    p = tmp_path / "notmcap.mcap"
    p.write_bytes(b"hello, I am a text file, not an mcap\n")
    expect_error(p, "corrupt or truncated MCAP")
    p = tmp_path / "empty.mcap"
    p.write_bytes(b"")
    expect_error(p, "empty file")


def test_mcap_through_factory(tmp_path):
    from flexride_ros.solver.road import make_road_source

    p = tmp_path / "road.mcap"
    stamps = [T0 + k * 100_000_000 for k in range(11)]  # 10 Hz for 1 s
    write_mcap(
        p,
        {
            "/road/front": [(s, k * 0.01) for k, s in enumerate(stamps)],
            "/road/rear": [(s, -k * 0.01) for k, s in enumerate(stamps)],
        },
    )
    src = make_road_source("mcap", path=str(p))
    assert src.duration_s == pytest.approx(1.0, abs=1e-12)
    f, r = src.sample(np.array([0.05, 0.95, 2.0]))
    np.testing.assert_allclose(f, [0.005, 0.095, 0.1], atol=1e-14)
    np.testing.assert_allclose(r, [-0.005, -0.095, -0.1], atol=1e-14)
    with pytest.raises(RoadFileError, match="topic nope"):
        make_road_source("mcap", path=str(p), front_topic="nope")


# ------------------------------------------------------------------ resample


def test_resample_grid_and_values():
    table = RoadTable(
        np.array([0.5, 0.8, 2.0]), np.array([0.0, 0.3, -0.9]), np.array([1.0, 1.0, 0.0])
    )
    t, u = resample(table, 10.0)
    # From 0.5 to 2.0 at 0.1 s: 16 samples, the last exactly on 2.0 (slack absorbs rounding).
    assert t.size == 16 and u.shape == (16, 2)
    np.testing.assert_allclose(t, 0.5 + 0.1 * np.arange(16), rtol=0, atol=1e-15)
    # Independent piecewise-linear formula: front slope 1 then -1; rear 1 then falls 1/1.2 per s.
    front = np.where(t <= 0.8, t - 0.5, 0.3 - (t - 0.8))
    rear = np.where(t <= 0.8, 1.0, 1.0 - (t - 0.8) / 1.2)
    np.testing.assert_allclose(u[:, 0], front, atol=1e-14)
    np.testing.assert_allclose(u[:, 1], rear, atol=1e-14)
    t3, _ = resample(table, 3.0)  # 1.5 s span at 1/3 s: 0.5 .. 1.8333, 5 samples
    assert t3.size == 5 and t3[-1] <= 2.0
    with pytest.raises(ValueError, match="rate_hz"):
        resample(table, 0.0)


# ------------------------------------------------------------------ tables


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_write_read_table_roundtrip_exact(tmp_path, suffix):
    rng = np.random.default_rng(0)
    cols = {
        "time": np.arange(7) / 3.0,  # repeating binary fractions
        "bounce": rng.normal(size=7) * 1e-3,
        "tiny": np.array([5e-324, 1e-300, -2.2250738585072014e-308, 0.0, -0.0, 1e300, np.pi]),
    }
    p = tmp_path / f"out{suffix}"
    write_table(p, cols)
    back = read_table(p)
    assert list(back) == list(cols)
    for k in cols:
        np.testing.assert_array_equal(back[k], cols[k])  # %.17g round-trips every float64
    if suffix == ".csv":
        assert p.read_text().splitlines()[0] == "time,bounce,tiny"


def test_write_table_rejects_bad_columns(tmp_path):
    with pytest.raises(ValueError, match="column b has 2 rows"):
        write_table(tmp_path / "a.csv", {"a": np.zeros(3), "b": np.zeros(2)})
    with pytest.raises(ValueError, match="invalid column name"):
        write_table(tmp_path / "a.csv", {"a,b": np.zeros(3)})
    with pytest.raises(ValueError, match="must be 1-D"):
        write_table(tmp_path / "a.npz", {"a": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="unsupported suffix"):
        write_table(tmp_path / "a.txt", {"a": np.zeros(3)})


def test_read_table_errors(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("a,b\n1,2\n3,x\n")
    with pytest.raises(RoadFileError, match=r"t\.csv: line 3, column 2 \(b\): non-numeric"):
        read_table(p)
    with pytest.raises(RoadFileError, match="unsupported table file type"):
        read_table(tmp_path / "t.json")


def test_write_table_csv_is_short_and_round_trips(tmp_path):
    """Times like 3 * 0.001 print as 0.003 (not 0.0030000000000000001), and every value reads back
    bit for bit, random doubles included."""
    from flexride_ros.solver.roadio import read_road_file, write_table

    rng = np.random.default_rng(3)
    t = np.arange(500) * 1e-3
    front, rear = rng.normal(size=500) * 1e-2, rng.standard_cauchy(size=500) * 1e-3
    path = tmp_path / "r.csv"
    write_table(path, {"time": t, "front": front, "rear": rear})
    lines = path.read_text().splitlines()
    assert lines[0] == "time,front,rear" and lines[4].split(",")[0] == "0.003"
    back = read_road_file(path)
    assert (
        np.array_equal(back.time, t)
        and np.array_equal(back.front, front)
        and np.array_equal(back.rear, rear)
    )


def test_mcap_out_of_order_message_is_named_by_its_own_index(tmp_path):
    """One front message (index 500) stamped back at the start: it was reported as 'message 1:
    log_time ... repeats the previous message' (the index after sorting by log_time). Now the
    message's own index in the file, its time and the previous one's; a message merely earlier
    than its predecessor is refused too (it was sorted in silently, moving a value 5 s)."""
    stamps = [T0 + k * 10_000_000 for k in range(1000)]
    for bad_stamp, how in (
        (stamps[499], "repeats the previous message's"),
        (T0, r"is 4\.99 s before"),
    ):
        front = [(s, 0.001 * k) for k, s in enumerate(stamps)]
        front[500] = (bad_stamp, 0.5)
        p = tmp_path / "ooo.mcap"
        write_mcap(p, {"/road/front": front, "/road/rear": [(s, 0.0) for s in stamps]})
        expect_error(
            p,
            rf"topic road/front, message 500 \(in file order\): log_time {bad_stamp} ns {how}.* "
            rf"\({stamps[499]} ns, message 499\); log_time must be strictly increasing",
        )
