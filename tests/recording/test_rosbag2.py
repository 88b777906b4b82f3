"""Recordings as rosbag2 bags: read back with rosbags (independent of our code), the
metadata checked field by field against the file, pymcap-cli doctor, reindex, and replay
input read through recording.bag_reader (also from a sqlite3 bag written by rosbags)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("mcap")
pytest.importorskip("mcap_ros2")
pytest.importorskip("rosbags")

from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from support import (  # noqa: E402
    RECORDER_STATIONS as STATIONS,
)
from support import (
    RECORDER_TOPICS as TOPICS,
)
from support import (
    recorder_output_names as output_names,
)
from support import (
    recorder_synthetic as synthetic,
)

from flexride_ros.recording import McapRecorder, read_messages  # noqa: E402
from flexride_ros.recording import rosbag2 as rb  # noqa: E402
from flexride_ros.recording.bag_reader import read_bag  # noqa: E402

T0_NS = 1_765_000_000_123_456_789  # a wall-clock stamp (Dec 2025), not 1970
N = 400
PARAMS = {"suspension.front.stiffness": 60000.0, "rate_hz": 1000, "road.source": "iso8608"}
NAMES = {key: f"/veh1/{key}" for key in TOPICS}  # as a namespaced node resolves them
NAMES["bounce"] = "/veh1/body/bounce_remapped"  # a remap
QOS = {
    "deflection": rb.qos_profile(depth=1, reliability="best_effort", deadline_ns=5_000_000),
    "road/front": {"durability": "transient_local", "depth": 3},
}
TS = get_typestore(Stores.ROS2_JAZZY)


def _record(path: Path, bag: bool = True, **kw) -> tuple[np.ndarray, np.ndarray]:
    names = output_names()
    u, y = synthetic(N, names)
    with McapRecorder(
        path,
        output_names=names,
        dof_names=["y", "theta", "eta_1", "eta_2"],
        station_positions=STATIONS,
        bag=bag,
        topic_names=NAMES,
        qos=QOS,
        rate_hz=1000.0,
        metadata={"flexride.parameters": PARAMS},
        compression="zstd",
        **kw,
    ) as rec:
        for k in range(N):
            rec.record_step(T0_NS + k * 1_000_000, u[k, 0], u[k, 1], y[k])
    return u, y


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> tuple[Path, np.ndarray, np.ndarray]:
    d = tmp_path_factory.mktemp("bags") / "run_2025"
    u, y = _record(d)
    return d, u, y


def test_bag_layout_is_a_directory_with_metadata_and_name_0(bag):
    d, _, _ = bag
    assert sorted(p.name for p in d.iterdir()) == ["metadata.yaml", "run_2025_0.mcap"]


def _expected_qos(key: str) -> dict:
    q = QOS.get(key, rb.DEFAULT_QOS)
    return q if "deadline" in q else rb.qos_profile(**q)


def test_metadata_yaml_field_by_field_against_the_file(bag):
    d, _, _ = bag
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert list(info) == [
        "version",
        "storage_identifier",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "relative_file_paths",
        "files",
        "custom_data",
        "ros_distro",
    ]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    with open(d / "run_2025_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    st = summary.statistics
    assert info["message_count"] == st.message_count == 6 * N
    assert (
        info["starting_time"] == {"nanoseconds_since_epoch": st.message_start_time}
        and st.message_start_time == T0_NS
    )
    assert info["duration"] == {"nanoseconds": st.message_end_time - st.message_start_time}
    assert info["duration"]["nanoseconds"] == (N - 1) * 1_000_000
    assert info["relative_file_paths"] == ["run_2025_0.mcap"]
    assert info["files"] == [
        {
            "path": "run_2025_0.mcap",
            "starting_time": info["starting_time"],
            "duration": info["duration"],
            "message_count": 6 * N,
        }
    ]
    assert (
        info["compression_format"] == "" and info["compression_mode"] == ""
    )  # chunk compression only
    assert json.loads(info["custom_data"]["flexride.parameters"]) == PARAMS
    assert info["ros_distro"]
    per_channel = {summary.channels[c].topic: n for c, n in st.channel_message_counts.items()}
    got = {}
    for t in info["topics_with_message_count"]:
        m = t["topic_metadata"]
        assert set(m) == {
            "name",
            "type",
            "serialization_format",
            "offered_qos_profiles",
            "type_description_hash",
        }
        got[m["name"]] = m
        assert t["message_count"] == per_channel[m["name"]] == N
    assert set(got) == set(NAMES.values())
    for key, name in NAMES.items():
        m = got[name]
        assert m["type"] == TOPICS[key] and m["serialization_format"] == "cdr"
        assert m["offered_qos_profiles"] == [_expected_qos(key)]
        # the hash from the installed type description file equals rosbags' own RIHS01 computation
        assert m["type_description_hash"] == TS.hash_rihs01(TOPICS[key])
        assert m["type_description_hash"].startswith("RIHS01_")


def test_mcap_records_as_rosbag2_writes_them(bag):
    d, _, _ = bag
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    with open(d / "run_2025_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert header.profile == "ros2"
    assert len(records) == 2  # at open and at close
    assert yaml.safe_load(records[-1].metadata["serialized_metadata"]) == info
    opening = yaml.safe_load(records[0].metadata["serialized_metadata"])
    # as Jazzy's SequentialWriter::open writes it (init_metadata): no topics, no messages,
    # starting time std::chrono::nanoseconds::max(); the same files, custom_data, distro
    assert opening["message_count"] == 0 and opening["topics_with_message_count"] == []
    assert opening["starting_time"] == {"nanoseconds_since_epoch": 2**63 - 1}
    assert [f["path"] for f in opening["files"]] == info["relative_file_paths"]
    assert (
        opening["custom_data"] == info["custom_data"]
        and opening["ros_distro"] == info["ros_distro"]
    )
    for ch in summary.channels.values():
        key = next(k for k, v in NAMES.items() if v == ch.topic)
        assert yaml.safe_load(ch.metadata["offered_qos_profiles"]) == [_expected_qos(key)]
        assert ch.metadata["topic_type_hash"] == TS.hash_rihs01(TOPICS[key])
        assert summary.schemas[ch.schema_id].name == TOPICS[key]


def test_rosbags_reads_the_directory_and_every_message_equals_mcap_ros2(bag):
    d, _, _ = bag
    with Reader(d) as r:
        assert r.message_count == 6 * N and r.start_time == T0_NS
        assert {c.topic for c in r.connections} == set(NAMES.values())
    ref = {}
    for topic, t, m in read_messages(d / "run_2025_0.mcap"):
        ref[(topic, t)] = m
    n = 0
    with AnyReader([d], default_typestore=TS) as r:
        for conn, t, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            want = ref[(conn.topic, t)]
            if conn.msgtype == "std_msgs/msg/Float64":
                assert msg.data == want.data
            elif conn.msgtype == "sensor_msgs/msg/JointState":
                assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(t, 1_000_000_000)
                assert list(msg.name) == list(want.name)
                np.testing.assert_array_equal(msg.position, want.position)
                np.testing.assert_array_equal(np.isnan(msg.velocity), np.isnan(want.velocity))
                np.testing.assert_array_equal(
                    np.nan_to_num(msg.velocity), np.nan_to_num(want.velocity)
                )
            else:
                assert msg.layout.dim[0].label == want.layout.dim[0].label == "station"
                np.testing.assert_array_equal(msg.data, want.data)
            n += 1
    assert n == len(ref) == 6 * N


def _doctor(path: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("pymcap-cli", path=str(Path(sys.executable).parent)) or shutil.which(
        "pymcap-cli"
    )
    if exe is None:
        pytest.skip("pymcap-cli not installed")
    import os

    return subprocess.run(
        [exe, "doctor", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COLUMNS": "200"},
    )


def _doctor_out(path: Path) -> str:
    r = _doctor(path)
    return r.stdout + r.stderr


def _doctor_errors(out: str) -> int:
    import re

    if re.search(r"passed MCAP doctor checks", out):
        return 0
    m = re.search(r"(\d+)\s+errors,", out)
    assert m, out
    return int(m.group(1))


def test_pymcap_cli_doctor_reports_no_error(bag, tmp_path):
    d, _, _ = bag
    r = _doctor(d / "run_2025_0.mcap")
    assert _doctor_errors(r.stdout + r.stderr) == 0, r.stdout
    # the check can fail: the mcap writer's default (an empty attachment index group) is an error
    import mcap.writer as mw

    p = tmp_path / "default.mcap"
    with open(p, "wb") as f:
        w = mw.Writer(f)
        w.start(profile="ros2", library="test")
        w.add_message(
            w.register_channel(
                "/x",
                "cdr",
                w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n"),
            ),
            1,
            b"\0\1\0\0" + bytes(8),
            1,
        )
        w.finish()
    r = _doctor(p)
    assert _doctor_errors(r.stdout + r.stderr) >= 1, r.stdout


def test_a_single_mcap_file_carries_the_same_records(bag, tmp_path):
    """record.path ending in .mcap (for Foxglove drag-and-drop): one file, and inside it what
    the bag's storage file holds: the rosbag2 record at open and at close, each channel's
    offered QoS and RIHS01 type hash, the same messages; pymcap-cli doctor finds no error."""
    d, _, _ = bag
    single = tmp_path / "single.mcap"
    _record(single, bag=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["single.mcap"]

    def contents(path):
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
            chans = {ch.topic: dict(ch.metadata) for ch in summary.channels.values()}
            f.seek(0)
            msgs = [
                (ch.topic, m.log_time, m.sequence, m.data)
                for _, ch, m in make_reader(f).iter_messages()
            ]
        return records, chans, msgs

    records, chans, msgs = contents(single)
    b_records, b_chans, b_msgs = contents(d / "run_2025_0.mcap")
    assert len(records) == 2 and chans == b_chans and msgs == b_msgs
    closing = yaml.safe_load(records[-1].metadata["serialized_metadata"])
    assert closing["message_count"] == 6 * N and closing["starting_time"] == {
        "nanoseconds_since_epoch": T0_NS
    }
    assert all(set(m) >= {"offered_qos_profiles", "topic_type_hash"} for m in chans.values()), (
        chans
    )
    r = _doctor(single)
    assert _doctor_errors(r.stdout + r.stderr) == 0, r.stdout


def test_a_bag_with_both_inputs_on_one_topic_replays_it_for_both_wheels(bag, tmp_path):
    """The node with road/rear remapped onto road/front records /road/front once and names
    both inputs after it: read_bag gives that series to both wheels; a hand-given pair of one
    topic is still refused."""
    from flexride_ros.solver.roadio import RoadFileError

    names = output_names()
    u, y = synthetic(N, names)
    path = tmp_path / "one"
    with McapRecorder(
        path,
        output_names=names,
        dof_names=["y", "theta", "eta_1", "eta_2"],
        station_positions=STATIONS,
        bag=True,
        topics=["road/front", "bounce"],
        topic_names={"road/front": "/road/front", "road/rear": "/road/front", "bounce": "/bounce"},
        rate_hz=1000.0,
        metadata={"flexride.parameters": PARAMS},
    ) as rec:
        for k in range(N):
            rec.record_step(T0_NS + k * 1_000_000, u[k, 0], u[k, 1], y[k])
    run = read_bag(path)
    assert len(run.road.time) == N and np.array_equal(run.road.front, u[:, 0])
    assert np.array_equal(run.road.rear, run.road.front)
    # only the rear input named after the topic (road/front left relative): the same
    with McapRecorder(
        tmp_path / "rear",
        output_names=names,
        dof_names=["y", "theta", "eta_1", "eta_2"],
        station_positions=STATIONS,
        bag=True,
        topics=["road/front", "bounce"],
        topic_names={"road/rear": "/road/front", "bounce": "/bounce"},
        rate_hz=1000.0,
        metadata={"flexride.parameters": PARAMS},
    ) as rec:
        for k in range(N):
            rec.record_step(T0_NS + k * 1_000_000, u[k, 0], u[k, 1], y[k])
    rear = read_bag(tmp_path / "rear")
    assert np.array_equal(rear.road.front, u[:, 0]) and np.array_equal(
        rear.road.rear, rear.road.front
    )
    with pytest.raises(RoadFileError, match="front and rear topic are the same"):
        read_bag(bag[0], rear_topic=NAMES["road/front"])  # two topics recorded: one given twice


def test_reindex_rebuilds_the_same_metadata(bag, tmp_path):
    d, _, _ = bag
    copy = tmp_path / d.name
    shutil.copytree(d, copy)
    (copy / "metadata.yaml").unlink()
    r = subprocess.run(
        [sys.executable, "-m", "flexride_ros.recording.rosbag2", "reindex", str(copy)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert yaml.safe_load((copy / "metadata.yaml").read_text()) == yaml.safe_load(
        (d / "metadata.yaml").read_text()
    )
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "flexride_ros.recording.rosbag2",
            "reindex",
            str(tmp_path / "nope"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "nope" in r.stderr


def test_bag_reader_returns_the_recorded_road_and_parameters(bag, tmp_path):
    d, u, _ = bag
    t = np.arange(N) * 1e-3
    single = tmp_path / "single.mcap"
    _record(single, bag=False)  # the single-file mode carries the same
    for path in (d, d / "run_2025_0.mcap", single):
        run = read_bag(path)
        np.testing.assert_allclose(run.road.time, t, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(run.road.front, u[:, 0])
        np.testing.assert_array_equal(run.road.rear, u[:, 1])
        assert run.parameters == PARAMS and run.start_ns == T0_NS
        assert run.topics[NAMES["road/front"]] == "std_msgs/msg/Float64"


def test_sqlite3_bag_written_by_rosbags_reads_back(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    Float64 = TS.types["std_msgs/msg/Float64"]
    d = tmp_path / "drive_log"
    front = 0.01 * np.sin(np.arange(50) * 0.3)
    rear = 0.02 * np.cos(np.arange(50) * 0.2)
    with Writer(d, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        w.set_custom_data("flexride.parameters", json.dumps({"vehicle.speed_mps": 12.5}))
        cf = w.add_connection("/road/front", "std_msgs/msg/Float64", typestore=TS)
        cr = w.add_connection("/road/rear", "std_msgs/msg/Float64", typestore=TS)
        for k in range(50):
            w.write(
                cf,
                T0_NS + k * 10_000_000,
                TS.serialize_cdr(Float64(data=float(front[k])), Float64.__msgtype__),
            )
            w.write(
                cr,
                T0_NS + k * 10_000_000,
                TS.serialize_cdr(Float64(data=float(rear[k])), Float64.__msgtype__),
            )
    db3 = next(d.glob("*.db3"))
    for path in (d, db3):
        run = read_bag(path)
        np.testing.assert_allclose(run.road.time, np.arange(50) * 0.01, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(run.road.front, front)
        np.testing.assert_array_equal(run.road.rear, rear)
        assert run.parameters == {"vehicle.speed_mps": 12.5}


def test_bag_reader_bad_input_is_one_line_naming_the_file(tmp_path):
    from flexride_ros.solver.roadio import RoadFileError

    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap at all")
    for p in (bad, tmp_path / "missing.db3"):
        with pytest.raises(RoadFileError) as e:
            read_bag(p)
        assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_selected_topics_and_unknown_keys(tmp_path):
    names = output_names()
    u, y = synthetic(5, names)
    with McapRecorder(
        tmp_path / "sel",
        output_names=names,
        dof_names=["y"],
        station_positions=STATIONS,
        bag=True,
        topics=["road/front", "road/rear"],
    ) as rec:
        for k in range(5):
            rec.record_step(T0_NS + k, u[k, 0], u[k, 1], y[k])
    with Reader(tmp_path / "sel") as r:
        assert (
            sorted(c.topic for c in r.connections) == ["road/front", "road/rear"]
            and r.message_count == 10
        )
    with pytest.raises(ValueError, match="unknown recorded topic 'bogus'"):
        McapRecorder(
            tmp_path / "x",
            output_names=names,
            dof_names=["y"],
            station_positions=STATIONS,
            bag=True,
            topics=["bogus"],
        )


def test_extra_per_step_topics_decode_to_what_the_node_publishes(tmp_path):
    """body_acceleration, road/used and /clock: their values against y, u and the stamp,
    decoded by rosbags (not by our encoder's inverse)."""
    names = output_names() + ["accel_seat_0", "accel_seat_1"]
    n, rate = 50, 500.0
    u, y = synthetic(n, names)
    i_acc = names.index("accel_cg")
    keys = list(TOPICS) + ["body_acceleration", "road/used", "/clock"]
    with McapRecorder(
        tmp_path / "x",
        output_names=names,
        dof_names=["y"],
        station_positions=STATIONS,
        bag=True,
        topics=keys,
        rate_hz=rate,
        topic_names={"body_acceleration": "/ns/body_acceleration"},
    ) as rec:
        for k in range(n):
            rec.record_step(T0_NS + k * 2_000_000, u[k, 0], u[k, 1], y[k])
    got: dict[str, list] = {}
    with AnyReader([tmp_path / "x"], default_typestore=TS) as r:
        assert {c.topic for c in r.connections} >= {"/ns/body_acceleration", "road/used", "/clock"}
        for conn, t, raw in r.messages():
            got.setdefault(conn.topic, []).append((t, r.deserialize(raw, conn.msgtype)))
    for k, (t, m) in enumerate(got["/ns/body_acceleration"]):
        assert t == T0_NS + k * 2_000_000 and m.layout.dim[0].label == "point"
        np.testing.assert_array_equal(m.data, y[k, i_acc : i_acc + 3])
    prev = np.zeros(2)
    for k, (_t, m) in enumerate(got["road/used"]):
        assert list(m.name) == ["front", "rear"]
        np.testing.assert_array_equal(m.position, u[k])
        np.testing.assert_allclose(m.velocity, (u[k] - prev) * rate, rtol=1e-12, atol=0)
        prev = u[k]
    for k, (t, m) in enumerate(got["/clock"]):
        assert m.clock.sec * 1_000_000_000 + m.clock.nanosec == t == T0_NS + k * 2_000_000
    with pytest.raises(ValueError, match="rate_hz"):
        McapRecorder(
            tmp_path / "y",
            output_names=names,
            dof_names=["y"],
            station_positions=STATIONS,
            bag=True,
            topics=["road/used"],
        )


_KILLED = """
import sys, time, numpy as np
sys.path.insert(0, {tests!r})
from support import RECORDER_STATIONS as STATIONS, recorder_output_names as output_names
from flexride_ros.recording import McapRecorder
names = output_names()
rec = McapRecorder(sys.argv[1], output_names=names, dof_names=["y"], station_positions=STATIONS,
                   bag=True, flush_interval_s=0.05, fsync=False).open()
y = np.zeros(len(names))
for k in range(100000):
    y[0] = k
    rec.record_step({t0} + k * 1_000_000, 0.0, 0.0, y)
    if k == 300:
        print("GO", flush=True)
    time.sleep(0.0005)
"""


def test_writer_killed_bag_without_metadata_is_recovered_by_reindex(tmp_path):
    """The recording process itself SIGKILLed (no metadata.yaml): reindex rebuilds it from
    the complete records of the torn MCAP, and rosbags then opens the bag."""
    import signal
    import time

    d = tmp_path / "torn"
    p = subprocess.Popen(
        [
            sys.executable,
            "-c",
            _KILLED.format(tests=str(Path(__file__).parents[1]), t0=T0_NS),
            str(d),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline().startswith("GO")
    time.sleep(0.3)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=10)
    assert not (d / "metadata.yaml").exists()
    readable = [(t_, ts) for t_, ts, _ in read_messages(d / "torn_0.mcap", decode=False)]
    assert len(readable) > 6 * 300
    rb.reindex(d)
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == len(readable)
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0_NS
    assert info["duration"]["nanoseconds"] == max(ts for _, ts in readable) - T0_NS
    assert sorted(p.name for p in d.iterdir()) == ["metadata.yaml", "torn_0.mcap"]
    assert (tmp_path / "torn.torn" / "torn_0.mcap").exists() and _doctor_errors(
        _doctor_out(d / "torn_0.mcap")
    ) == 0
    with Reader(d) as r:
        assert r.message_count == len(readable)
    assert [(t_, ts) for t_, ts, _ in read_messages(d / "torn_0.mcap", decode=False)] == readable
    run = read_bag(d)
    assert len(run.road.time) == len(readable) // 6


def test_recorded_ride_params_and_their_differences(tmp_path):
    """The solver keys of a bag's parameters build the RideParams the run used; the node's
    own keys are ignored; the differences to a preset are exactly the changed keys."""
    from flexride_ros.config import load_preset
    from flexride_ros.recording.bag_reader import differing_parameters, recorded_ride_params
    from flexride_ros.solver.params import params_to_flat

    preset = load_preset("paper")
    flat = dict(params_to_flat(preset))
    flat["suspension.front.stiffness"] = 60000.0
    recorded = {**flat, "rate_hz": 1000, "record.path": "runs/x", "road.source": "iso8608"}
    run = type("R", (), {"parameters": recorded})()
    got = recorded_ride_params(run, source="bag x")
    assert got.suspension.front.stiffness == 60000.0
    k_preset = params_to_flat(preset)["suspension.front.stiffness"]
    assert k_preset != 60000.0
    assert differing_parameters(got, preset) == {"suspension.front.stiffness": (60000.0, k_preset)}
    assert differing_parameters(got, got) == {}
    assert recorded_ride_params(type("R", (), {"parameters": {}})()) is None


@pytest.mark.filterwarnings("ignore:model.basis:RuntimeWarning")  # the solver's truncation note
def test_replay_with_the_recorded_parameters_reproduces_the_run(tmp_path):
    """A run with a non-default stiffness, recorded as a bag; reading the bag back (road and
    parameters, nothing else given) and simulating again gives the recorded bounce to 1e-9
    of its peak, while the preset's parameters do not."""
    from flexride_ros.config import load_preset
    from flexride_ros.recording.bag_reader import differing_parameters, recorded_ride_params
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping, params_to_flat

    preset = load_preset("paper")
    flat = dict(params_to_flat(preset))
    flat["suspension.front.stiffness"] = 60000.0
    params = params_from_mapping(flat, source="test")
    rate, n = 1000.0, 1500
    k = np.arange(n)
    u = np.column_stack(
        [
            0.01 * np.sin(2 * np.pi * 1.3 * k / rate),
            0.008 * np.sin(2 * np.pi * 1.3 * k / rate - 0.7),
        ]
    )

    def run(p):
        dm = discretize(build_model(p), 1.0 / rate)
        return dm, simulate_batch(dm, u)

    dm, res = run(params)
    y = res.outputs
    names = list(dm.output_names)
    with McapRecorder(
        tmp_path / "rec",
        output_names=names,
        dof_names=list(build_model(params).system.dof_names),
        station_positions=build_model(params).stations,
        bag=True,
        rate_hz=rate,
        metadata={"flexride.parameters": {**flat, "rate_hz": 1000}},
    ) as rec:
        for i in range(n):
            rec.record_step(T0_NS + i * 1_000_000, u[i, 0], u[i, 1], y[i])
    back = read_bag(tmp_path / "rec")
    p_back = recorded_ride_params(back, source="rec")
    assert differing_parameters(p_back, preset) == {
        "suspension.front.stiffness": (
            60000.0,
            params_to_flat(preset)["suspension.front.stiffness"],
        )
    }
    np.testing.assert_array_equal(back.road.u, u)  # inputs replayed as recorded
    np.testing.assert_allclose(back.road.time, k / rate, rtol=0, atol=1e-12)
    recorded_bounce = np.array(
        [m.data for _, _, m in read_messages(tmp_path / "rec" / "rec_0.mcap", ["bounce"])]
    )
    i_b = names.index("bounce")
    _, again = run(p_back)
    y2 = again.outputs
    peak = np.abs(recorded_bounce).max()
    assert np.abs(y2[:, i_b] - recorded_bounce).max() <= 1e-9 * peak
    _, preset_run = run(preset)
    y3 = preset_run.outputs
    assert np.abs(y3[:, i_b] - recorded_bounce).max() > 1e-3 * peak  # the parameters matter


def test_qos_from_rclpy_profiles():
    """Rclpy profiles as the node's publishers hold them, in rosbag2's version-9 spelling."""
    qos = pytest.importorskip("rclpy.qos")
    from rclpy.duration import Duration

    p = rb.qos_from_rclpy(qos.qos_profile_sensor_data)
    assert (p["history"], p["depth"], p["reliability"], p["durability"]) == (
        "keep_last",
        5,
        "best_effort",
        "volatile",
    )
    q = qos.QoSProfile(
        depth=1,
        durability=qos.DurabilityPolicy.TRANSIENT_LOCAL,
        deadline=Duration(seconds=2, nanoseconds=5),
        liveliness=qos.LivelinessPolicy.MANUAL_BY_TOPIC,
    )
    p = rb.qos_from_rclpy(q)
    assert p["durability"] == "transient_local" and p["liveliness"] == "manual_by_topic"
    assert p["deadline"] == {"sec": 2, "nsec": 5} and p["lifespan"] == {"sec": 0, "nsec": 0}
    assert rb.qos_from_rclpy(qos.QoSProfile(depth=10)) == rb.DEFAULT_QOS
    with pytest.raises(ValueError, match="reliability"):
        rb.qos_profile(reliability="sometimes")


def test_a_recording_without_steps_is_still_a_valid_bag(tmp_path):
    """Closed before the first step: the channels are kept (outside chunks), doctor passes,
    rosbags opens it, the metadata counts 0 messages."""
    with McapRecorder(
        tmp_path / "empty",
        output_names=output_names(),
        dof_names=["y"],
        station_positions=STATIONS,
        bag=True,
        topic_names=NAMES,
        metadata={"flexride.parameters": PARAMS},
    ):
        pass
    r = _doctor(tmp_path / "empty" / "empty_0.mcap")
    assert _doctor_errors(r.stdout + r.stderr) == 0, r.stdout
    with Reader(tmp_path / "empty") as rd:
        assert rd.message_count == 0 and {c.topic for c in rd.connections} == set(NAMES.values())
    info = yaml.safe_load((tmp_path / "empty" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]
    assert (
        info["message_count"] == 0
        and json.loads(info["custom_data"]["flexride.parameters"]) == PARAMS
    )
    with open(tmp_path / "empty" / "empty_0.mcap", "rb") as f:
        assert {m.name for m in make_reader(f).iter_metadata()} >= {
            "rosbag2",
            "flexride.recording",
            "flexride.parameters",
        }


def _doctor_findings(path: Path) -> list[dict]:
    r = _doctor_jsonl(path)
    return [json.loads(line) for line in r.stdout.splitlines() if line.startswith("{")]


def _doctor_jsonl(path: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("pymcap-cli", path=str(Path(sys.executable).parent)) or shutil.which(
        "pymcap-cli"
    )
    if exe is None:
        pytest.skip("pymcap-cli not installed")
    return subprocess.run(
        [exe, "doctor", "--format", "jsonl", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )


MSG_EVERY = 37  # a message topic every 37 steps (not a per-step rate)


@pytest.fixture(scope="module")
def msg_bag(tmp_path_factory):
    """A bag with the per-step body_velocity and the three message topics (beam_marker,
    comfort, /diagnostics), their bytes serialized by rosbags (not by our encoders); the
    last /diagnostics after the last step."""
    names = output_names() + ["body_velocity_front", "body_velocity_rear"]
    u, y = synthetic(N, names)
    Header, Time = TS.types["std_msgs/msg/Header"], TS.types["builtin_interfaces/msg/Time"]
    Marker, Point = TS.types["visualization_msgs/msg/Marker"], TS.types["geometry_msgs/msg/Point"]
    Diag, Status, KV = (
        TS.types[f"diagnostic_msgs/msg/{n}"]
        for n in ("DiagnosticArray", "DiagnosticStatus", "KeyValue")
    )
    F64MA, Layout, Dim = (
        TS.types[f"std_msgs/msg/{n}"]
        for n in ("Float64MultiArray", "MultiArrayLayout", "MultiArrayDimension")
    )
    T = TS.types
    marker_rest = dict(
        pose=T["geometry_msgs/msg/Pose"](
            position=Point(x=0.0, y=0.0, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
        scale=T["geometry_msgs/msg/Vector3"](x=0.02, y=0.0, z=0.0),
        color=T["std_msgs/msg/ColorRGBA"](r=0.1, g=0.4, b=0.9, a=1.0),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        frame_locked=False,
        colors=[],
        texture_resource="",
        texture=T["sensor_msgs/msg/CompressedImage"](
            header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""),
            format="",
            data=np.zeros(0, np.uint8),
        ),
        uv_coordinates=[],
        text="",
        mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False,
    )
    sent: dict[str, list] = {"beam_marker": [], "comfort": [], "/diagnostics": []}
    d = tmp_path_factory.mktemp("msgbags") / "msgs"
    keys = ["bounce", "body_velocity", "beam_marker", "comfort", "/diagnostics"]
    with McapRecorder(
        d,
        output_names=names,
        dof_names=["y"],
        station_positions=STATIONS,
        bag=True,
        rate_hz=1000.0,
        topics=keys,
        topic_names={"beam_marker": "/veh1/beam_marker", "comfort": "/veh1/comfort"},
        qos={"/diagnostics": {"depth": 1}},
    ) as rec:
        assert rec.message_topics == ("beam_marker", "comfort", "/diagnostics")
        for k in range(N):
            t = T0_NS + k * 1_000_000
            rec.record_step(t, u[k, 0], u[k, 1], y[k])
            if k % MSG_EVERY == 0:
                sec, nsec = divmod(t, 1_000_000_000)
                m = Marker(
                    header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="base_link"),
                    ns="flexride_beam",
                    id=0,
                    type=4,
                    action=0,
                    points=[Point(x=float(i), y=0.0, z=float(y[k, 0]) * i) for i in range(5)],
                    **marker_rest,
                )
                data = bytes(TS.serialize_cdr(m, "visualization_msgs/msg/Marker"))
                rec.record_message("beam_marker", t, data)
                sent["beam_marker"].append((t, data))
                c = F64MA(
                    layout=Layout(
                        dim=[Dim(label="a_w,mtvv,vdv", size=3, stride=3)], data_offset=0
                    ),
                    data=np.array([k * 1e-3, k * 2e-3, k * 3e-3]),
                )
                data = bytes(TS.serialize_cdr(c, "std_msgs/msg/Float64MultiArray"))
                rec.record_message("comfort", t + 300_000, data)
                sent["comfort"].append((t + 300_000, data))
        t_end = T0_NS + N * 1_000_000 + 5_000_000
        dg = Diag(
            header=Header(stamp=Time(sec=t_end // 10**9, nanosec=t_end % 10**9), frame_id=""),
            status=[
                Status(
                    level=b"\x01"[0],
                    name="flexride_sim: stepping",
                    message="ok",
                    hardware_id="/x",
                    values=[KV(key="rate_hz", value="1000")],
                )
            ],
        )
        data = bytes(TS.serialize_cdr(dg, "diagnostic_msgs/msg/DiagnosticArray"))
        rec.record_message("/diagnostics", t_end, data)
        sent["/diagnostics"].append((t_end, data))
        with pytest.raises(ValueError, match="no recorded channel 'bogus'"):
            rec.record_message("bogus", t_end, data)
    return d, u, y, names, sent


def test_message_topics_and_body_velocity_in_a_bag(msg_bag):
    """Message topics hold exactly the bytes given at their log_time (rosbags' Reader and
    AnyReader on the directory; mcap_ros2 decodes the same values); body_velocity is the two
    outputs each step; metadata.yaml counts each topic's own messages and spans them all."""
    d, u, y, names, sent = msg_bag
    n_msg = len(range(0, N, MSG_EVERY))
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts == {
        "bounce": N,
        "body_velocity": N,
        "/veh1/beam_marker": n_msg,
        "/veh1/comfort": n_msg,
        "/diagnostics": 1,
    }
    assert info["message_count"] == 2 * N + 2 * n_msg + 1
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0_NS
    assert (
        info["duration"]["nanoseconds"] == sent["/diagnostics"][0][0] - T0_NS
    )  # the last message
    qos = {
        t["topic_metadata"]["name"]: t["topic_metadata"] for t in info["topics_with_message_count"]
    }
    assert qos["/diagnostics"]["offered_qos_profiles"] == [rb.qos_profile(depth=1)]
    assert qos["/veh1/beam_marker"]["type_description_hash"] == TS.hash_rihs01(
        "visualization_msgs/msg/Marker"
    )
    with open(d / "msgs_0.mcap", "rb") as f:
        st = make_reader(f).get_summary()
    assert {
        st.channels[c].topic: n for c, n in st.statistics.channel_message_counts.items()
    } == counts
    with Reader(d) as r:
        assert {c.topic: c.msgcount for c in r.connections} == counts
    got: dict[str, list] = {}
    i_bv = [names.index("body_velocity_front"), names.index("body_velocity_rear")]
    with AnyReader([d], default_typestore=TS) as r:
        for conn, t, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            got.setdefault(conn.topic, []).append((t, bytes(raw), msg))
    for k, (t, _, m) in enumerate(got["body_velocity"]):
        assert (
            t == T0_NS + k * 1_000_000
            and list(m.name) == ["front", "rear"]
            and len(m.position) == 0
        )
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
        np.testing.assert_array_equal(m.velocity, y[k, i_bv])
    for key, name in (
        ("beam_marker", "/veh1/beam_marker"),
        ("comfort", "/veh1/comfort"),
        ("/diagnostics", "/diagnostics"),
    ):
        assert [(t, raw) for t, raw, _ in got[name]] == sent[key], key
    ref = {
        (topic, t): m
        for topic, t, m in read_messages(d / "msgs_0.mcap", ["/veh1/beam_marker", "/diagnostics"])
    }
    for t, _, m in got["/veh1/beam_marker"]:
        assert [p.z for p in ref[("/veh1/beam_marker", t)].points] == [p.z for p in m.points]
    ((t, _, m),) = got["/diagnostics"]
    assert (
        ref[("/diagnostics", t)].status[0].values[0].value == m.status[0].values[0].value == "1000"
    )


def test_doctor_only_warns_of_the_two_rosbag2_records(msg_bag):
    """pymcap-cli doctor: no error; its one warning is METADATA_NAME_DUPLICATE, the second
    ``rosbag2`` record, which Jazzy's rosbag2 writes the same way (open and close)."""
    d = msg_bag[0]
    found = _doctor_findings(d / "msgs_0.mcap")
    summary = next(f for f in found if f.get("type") == "summary")
    assert summary["errors"] == 0 and summary["complete"], found
    warnings = [f for f in found if f.get("severity") == "warning"]
    assert [w["code"] for w in warnings] == ["METADATA_NAME_DUPLICATE"], warnings
    with open(d / "msgs_0.mcap", "rb") as f:
        assert sum(m.name == "rosbag2" for m in make_reader(f).iter_metadata()) == 2


def _steps_only_bag(path: Path, steps: int = 5) -> None:
    """Steps recorded but no message written: only a message topic (comfort) selected and
    nothing handed to record_message."""
    names = output_names()
    u, y = synthetic(steps, names)
    with McapRecorder(
        path,
        output_names=names,
        dof_names=["y"],
        station_positions=STATIONS,
        bag=True,
        topics=["comfort"],
        metadata={"flexride.parameters": PARAMS},
    ) as rec:
        for k in range(steps):
            rec.record_step(T0_NS + k * 1_000_000, u[k, 0], u[k, 1], y[k])
        assert rec.steps == steps


def test_steps_without_any_message_are_a_valid_mcap(tmp_path):
    """Steps but no message in the file (no per-step channel selected, no message arrived):
    doctor finds no error (the schema and channel are kept outside chunks, as for a
    recording without steps), rosbags opens the bag and lists the channel."""
    d = tmp_path / "empty_bag"
    _steps_only_bag(d)
    found = _doctor_findings(d / "empty_bag_0.mcap")
    summary = next(f for f in found if f.get("type") == "summary")
    assert summary["errors"] == 0, [f for f in found if f.get("severity") == "error"]
    with Reader(d) as r:
        assert r.message_count == 0 and [c.topic for c in r.connections] == ["comfort"]
        assert list(r.messages()) == []
    with AnyReader([d], default_typestore=TS) as r:
        assert r.message_count == 0 and list(r.messages()) == []
    with open(d / "empty_bag_0.mcap", "rb") as f:
        assert {m.name for m in make_reader(f).iter_metadata()} >= {
            "rosbag2",
            "flexride.recording",
            "flexride.parameters",
        }


def test_a_bag_without_messages_has_rosbag2s_empty_metadata(tmp_path):
    """No message written: metadata.yaml (and the closing rosbag2 record) hold what Jazzy's
    SequentialWriter leaves then (init_metadata, never updated by a write): the starting
    times at std::chrono::nanoseconds::max(), durations 0; rosbags still opens it; reindex
    rebuilds the same."""
    d = tmp_path / "empty_bag"
    _steps_only_bag(d)
    with Reader(d) as r:
        assert r.message_count == 0 and r.duration == 0
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["starting_time"] == {"nanoseconds_since_epoch": 2**63 - 1}
    assert info["duration"] == {"nanoseconds": 0} and info["message_count"] == 0
    assert info["files"] == [
        {
            "path": "empty_bag_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": 2**63 - 1},
            "duration": {"nanoseconds": 0},
            "message_count": 0,
        }
    ]
    with open(d / "empty_bag_0.mcap", "rb") as f:
        rec = [m for m in make_reader(f).iter_metadata() if m.name == "rosbag2"][-1]
    assert yaml.safe_load(rec.metadata["serialized_metadata"]) == info
    # reindex rebuilds the same metadata (no torn file, nothing else left in the directory)
    (d / "metadata.yaml").rename(tmp_path / "metadata.orig")
    rb.reindex(d)
    assert yaml.safe_load((d / "metadata.yaml").read_text()) == yaml.safe_load(
        (tmp_path / "metadata.orig").read_text()
    )
    assert sorted(p.name for p in d.iterdir()) == ["empty_bag_0.mcap", "metadata.yaml"]


def test_reindex_takes_the_mcap_files_whatever_their_names(bag, tmp_path):
    """``cp -r bag bag_copy``: the storage file keeps its name (run_2025_0.mcap), reindex takes
    it as ``ros2 bag reindex`` does (every <name>_<N>.mcap, ordered by N), and writes it in
    relative_file_paths / files."""
    d, _, _ = bag
    copy = tmp_path / "bag_copy"
    shutil.copytree(d, copy)
    (copy / "metadata.yaml").unlink()
    (copy / "notes.txt").write_text("not a storage file")
    r = subprocess.run(
        [sys.executable, "-m", "flexride_ros.recording.rosbag2", "reindex", str(copy)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert yaml.safe_load((copy / "metadata.yaml").read_text()) == yaml.safe_load(
        (d / "metadata.yaml").read_text()
    )
    with Reader(copy) as rd:
        assert rd.message_count == 6 * N
    # a storage file that is not an MCAP: one line naming it, nothing written
    (copy / "metadata.yaml").unlink()
    for junk in (b"", b"garbage\n"):
        (copy / "junk_7.mcap").write_bytes(junk)
        r = subprocess.run(
            [sys.executable, "-m", "flexride_ros.recording.rosbag2", "reindex", str(copy)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert (
            r.returncode == 2
            and r.stderr.count("\n") == 1
            and "junk_7.mcap: not an MCAP file" in r.stderr
        ), r.stderr
        assert sorted(p.name for p in copy.iterdir()) == [
            "junk_7.mcap",
            "notes.txt",
            "run_2025_0.mcap",
        ]
    # no storage file at all: one line naming the bag
    empty = tmp_path / "no_storage"
    empty.mkdir()
    (empty / "x.mcap").write_bytes(b"")
    r = subprocess.run(
        [sys.executable, "-m", "flexride_ros.recording.rosbag2", "reindex", str(empty)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "no_storage" in r.stderr, r.stderr


def test_reindex_of_split_files_orders_them_by_index(tmp_path):
    """Several storage files (as a split recording leaves them, named after another bag):
    ordered by their index suffix (10 after 2, not before), counts and times from all."""
    import mcap.writer as mw

    d = tmp_path / "split"
    d.mkdir()
    spans = {"old_0.mcap": (100, 3), "old_2.mcap": (300, 2), "old_10.mcap": (500, 4)}
    for name, (t0, n) in spans.items():
        with open(d / name, "wb") as f:
            w = mw.Writer(
                f, index_types=mw.IndexType.CHUNK | mw.IndexType.MESSAGE | mw.IndexType.METADATA
            )
            w.start(profile="ros2", library="test")
            ch = w.register_channel(
                "/x",
                "cdr",
                w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n"),
                {"offered_qos_profiles": rb.qos_yaml([rb.DEFAULT_QOS]), "topic_type_hash": ""},
            )
            for i in range(n):
                w.add_message(ch, t0 + i, b"\0\1\0\0" + bytes(8), t0 + i, i)
            w.finish()
    info = yaml.safe_load(rb.reindex(d).read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == ["old_0.mcap", "old_2.mcap", "old_10.mcap"]
    assert [
        (
            f["path"],
            f["starting_time"]["nanoseconds_since_epoch"],
            f["duration"]["nanoseconds"],
            f["message_count"],
        )
        for f in info["files"]
    ] == [("old_0.mcap", 100, 2, 3), ("old_2.mcap", 300, 1, 2), ("old_10.mcap", 500, 3, 4)]
    assert (
        info["message_count"] == 9 and info["topics_with_message_count"][0]["message_count"] == 9
    )
    assert (
        info["starting_time"]["nanoseconds_since_epoch"] == 100
        and info["duration"]["nanoseconds"] == 403
    )
    with Reader(d) as r:
        assert r.message_count == 9 and [t for _, t, _ in r.messages()] == [
            100,
            101,
            102,
            300,
            301,
            500,
            501,
            502,
            503,
        ]


def test_reindex_keeps_torn_originals_beside_the_bag_and_never_overwrites_them(tmp_path):
    """A torn storage file is repaired in place; its original bytes go to the sibling
    directory NAME.torn/ (not into the bag directory, whose listing is then the bag's own
    files only). A second reindex run changes nothing; a second torn original of the same
    name is kept beside the first (suffix .1), not written over it."""
    d = tmp_path / "whole"
    _record(d, chunk_size=4096)  # many chunks: a cut keeps some of them
    src = d / "whole_0.mcap"
    size = src.stat().st_size
    copy = tmp_path / "bags" / "cut"
    copy.mkdir(parents=True)
    originals = []
    for cut in (size // 2, size // 3):
        data = src.read_bytes()[:cut]
        originals.append(data)
        (copy / "cut_0.mcap").write_bytes(data)
        info = yaml.safe_load(rb.reindex(copy).read_text())["rosbag2_bagfile_information"]
        assert sorted(p.name for p in copy.iterdir()) == ["cut_0.mcap", "metadata.yaml"]
        assert 0 < info["message_count"] < 6 * N and info["relative_file_paths"] == ["cut_0.mcap"]
        assert _doctor_errors(_doctor_out(copy / "cut_0.mcap")) == 0
        with Reader(copy) as r:
            assert r.message_count == info["message_count"]
    kept = tmp_path / "bags" / "cut.torn"
    assert sorted(p.name for p in kept.iterdir()) == ["cut_0.mcap", "cut_0.mcap.1"]
    assert [(kept / n).read_bytes() for n in ("cut_0.mcap", "cut_0.mcap.1")] == originals
    before = (copy / "cut_0.mcap").read_bytes(), (copy / "metadata.yaml").read_text()
    rb.reindex(copy)  # not torn any more: nothing moved, the same metadata
    assert ((copy / "cut_0.mcap").read_bytes(), (copy / "metadata.yaml").read_text()) == before
    assert sorted(p.name for p in kept.iterdir()) == ["cut_0.mcap", "cut_0.mcap.1"]


def _cut_bag(tmp_path, name="cut"):
    """A bag directory whose one storage file was cut in half (its writer killed)."""
    d = tmp_path / "whole"
    if not d.exists():
        _record(d, chunk_size=4096)
    data = (d / "whole_0.mcap").read_bytes()
    bag_dir = tmp_path / "bags" / name
    bag_dir.mkdir(parents=True)
    (bag_dir / f"{name}_0.mcap").write_bytes(data[: len(data) // 2])
    return bag_dir


def test_reindex_never_writes_through_a_planted_link(tmp_path):
    """Links planted at the temporary names reindex used to write (.metadata.yaml.tmp,
    NAME_0.mcap.tmp) and at metadata.yaml itself: the files they point at are unchanged."""
    victim = tmp_path / "victim.txt"
    victim.write_text("the user's file\n")
    d = _cut_bag(tmp_path)
    for n in (".metadata.yaml.tmp", "cut_0.mcap.tmp"):
        (d / n).symlink_to(victim)
    info = yaml.safe_load(rb.reindex(d).read_text())["rosbag2_bagfile_information"]
    assert (
        info["relative_file_paths"] == ["cut_0.mcap"] and victim.read_text() == "the user's file\n"
    )
    assert not [p for p in d.iterdir() if p.name.endswith(".tmp") and not p.is_symlink()]
    (d / "metadata.yaml").unlink()
    (d / "metadata.yaml").symlink_to(victim)
    with pytest.raises(ValueError, match="metadata.yaml is a symbolic link; nothing changed"):
        rb.reindex(d)
    assert victim.read_text() == "the user's file\n"


def test_reindex_changes_nothing_when_metadata_is_a_directory_or_the_bag_is_sqlite(tmp_path):
    d = _cut_bag(tmp_path)
    before = (d / "cut_0.mcap").read_bytes()
    (d / "metadata.yaml").mkdir()
    with pytest.raises(ValueError, match="metadata.yaml is a directory; nothing changed"):
        rb.reindex(d)
    assert (d / "cut_0.mcap").read_bytes() == before and not (
        tmp_path / "bags" / "cut.torn"
    ).exists()
    s = _cut_bag(tmp_path, "lite")
    (s / "lite_0.db3").write_bytes(b"SQLite format 3\x00")
    (s / "metadata.yaml").write_text(
        "rosbag2_bagfile_information: {storage_identifier: sqlite3}\n"
    )
    stray = (s / "lite_0.mcap").read_bytes()
    with pytest.raises(ValueError, match="a sqlite3 bag .*lite_0.db3.*nothing changed"):
        rb.reindex(s)
    assert (
        (s / "metadata.yaml")
        .read_text()
        .startswith("rosbag2_bagfile_information: {storage_identifier: sqlite3")
    )
    assert (s / "lite_0.mcap").read_bytes() == stray and (s / "lite_0.db3").exists()


@pytest.mark.parametrize("content", [b"", b"abc", b"\x89MCA"])
def test_reindex_of_a_storage_file_shorter_than_the_magic_is_one_line(tmp_path, content):
    """A storage file of fewer than 8 bytes (it raised struct.error): one line, exit 2, the
    file and the folder as they were."""
    d = tmp_path / "tiny"
    d.mkdir()
    (d / "tiny_0.mcap").write_bytes(content)
    r = subprocess.run(
        [sys.executable, "-m", "flexride_ros.recording.rosbag2", "reindex", str(d)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "not an MCAP file" in lines[0], r.stderr
    assert (
        sorted(p.name for p in d.iterdir()) == ["tiny_0.mcap"]
        and (d / "tiny_0.mcap").read_bytes() == content
    )
