"""The sim node's recordings as rosbag2 bags (issue 12): layout from `flexride run`, fully
qualified names that follow namespace and remaps, stamps on the ROS clock, replay through
`flexride simulate --road BAG` with the recorded parameters, and a sqlite3 bag replayed.

Every test runs real node processes over DDS (fresh ROS_DOMAIN_ID, localhost discovery).
"""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from rosutil import PYTHON, REPO, NodeProcess, TestClient, domain_id, have_rclpy, ros_env

pytestmark = [pytest.mark.ros, pytest.mark.skipif(not have_rclpy(), reason="rclpy not available")]

NS_PER_MS = 1_000_000
SIM = [PYTHON, "-m", "flexride_ros.ros.sim_node"]


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _read_bag(path: Path) -> dict[str, list]:
    """``{topic: [(log_time, msg), ...]}`` through rosbags' AnyReader on the bag directory."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([Path(path)], default_typestore=_typestore()) as r:
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, []).append((int(t), r.deserialize(raw, conn.msgtype)))
    return out


def _fields(msg):
    """A decoded message (mcap_ros2's or rosbags') as plain nested lists / dicts of its fields."""
    import dataclasses

    import numpy as np

    if isinstance(msg, (bool, int, float, str)) or msg is None:
        return msg
    if isinstance(
        msg, (bytes, bytearray, list, tuple, np.ndarray)
    ):  # uint8[]: bytes in one, a list in the other
        return [_fields(x) for x in msg]
    if dataclasses.is_dataclass(msg):  # rosbags: fields, not the constants
        names = [f.name for f in dataclasses.fields(msg)]
    else:  # mcap_ros2's dynamic classes
        names = getattr(msg, "__slots__", None) or vars(msg)
    # ROS 2 field names are lower case; upper-case names are constants (rosbags keeps them as
    # fields)
    return {
        n: _fields(getattr(msg, n)) for n in names if not n.startswith("_") and not n.isupper()
    }


def _check_bag_dir(bag: Path) -> dict[str, int]:
    """A rosbag2 directory that rosbags' Reader opens with no extra file; ``{topic: count}``."""
    from rosbags.rosbag2 import Reader

    files = sorted(p.name for p in bag.iterdir())
    assert files == sorted(["metadata.yaml", f"{bag.name}_0.mcap"]), files
    with Reader(bag) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        assert r.message_count == sum(counts.values())
    return counts


def _graph_names(
    client: TestClient, proc: NodeProcess | subprocess.Popen, want: set[str]
) -> set[str]:
    """Topic names in the live graph (the test client's view) while ``proc`` runs, until
    all of ``want`` were seen (or the process ended, or 60 s)."""
    seen: set[str] = set()
    end = time.monotonic() + 60
    poll = proc.proc.poll if isinstance(proc, NodeProcess) else proc.poll
    while time.monotonic() < end and poll() is None:
        seen |= {n for n, _ in client.node.get_topic_names_and_types()}
        if want <= seen:
            break
        time.sleep(0.1)
    return seen


def _start_stamp_ns(text: str) -> int:
    """ROS (system) time of the node's start-up log line (rcutils stamps it on the wall clock)."""
    m = re.search(r"\[INFO\] \[(\d+)\.(\d+)\] \[[^\]]*flexride_sim\]: \S+ model", text)
    assert m, text
    return int(m.group(1)) * 1_000_000_000 + int(m.group(2).ljust(9, "0")[:9])


def _watch_raw(client: TestClient, msg_type, topic: str) -> list[bytes]:
    """Every message on ``topic`` as the serialized bytes the live subscriber received."""
    from rclpy.qos import QoSProfile

    out: list[bytes] = []
    client.node.create_subscription(msg_type, topic, out.append, QoSProfile(depth=1000), raw=True)
    return out


#: the make_run run (s) and its steps at 1 kHz: 3 s, so that the live subscriber has matched the
#: publishers for most of it (with 2 s it once received no beam_marker at all under load)
RUN_S = 3
RUN_STEPS = 1000 * RUN_S


@pytest.fixture(scope="module")
def make_run(tmp_path_factory):
    """One `flexride run --duration 3` (what `make run` runs), a live subscriber watching the
    graph and /diagnostics, /comfort, /beam_marker as serialized bytes."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import Log, ParameterEvent
    from std_msgs.msg import Float64MultiArray
    from visualization_msgs.msg import Marker

    tmp_path = tmp_path_factory.mktemp("make_run")
    dom = domain_id()
    client = TestClient(dom)
    live = {
        "/diagnostics": _watch_raw(client, DiagnosticArray, "/diagnostics"),
        "/comfort": _watch_raw(client, Float64MultiArray, "comfort"),
        "/beam_marker": _watch_raw(client, Marker, "beam_marker"),
        "/rosout": _watch_raw(client, Log, "/rosout"),
        "/parameter_events": _watch_raw(client, ParameterEvent, "/parameter_events"),
    }
    t_launch = time.time_ns()
    proc = subprocess.Popen(
        [
            PYTHON,
            "-m",
            "flexride_ros.cli",
            "run",
            "--duration",
            str(RUN_S),
            "--out-dir",
            str(tmp_path),
        ],
        cwd=str(REPO),
        env=ros_env(dom),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        graph = _graph_names(client, proc, PER_STEP | AT_OWN_RATE)
        out, _ = proc.communicate(timeout=120)
        time.sleep(0.2)  # the last messages reach the live subscriber
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    bags = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert len(bags) == 1 and (tmp_path / f"{bags[0].name}.rrd").is_file(), list(
        tmp_path.iterdir()
    )
    return {
        "bag": bags[0],
        "out": out,
        "graph": graph,
        "live": {k: [x for x in v if _mine(k, x)] for k, v in live.items()},
        "t_launch": t_launch,
        "t_end": time.time_ns(),
    }


PER_STEP = {"/bounce", "/pitch", "/state", "/deflection", "/body_acceleration", "/road/used"}
AT_OWN_RATE = {"/beam_marker", "/comfort", "/diagnostics", "/rosout", "/parameter_events"}


def _mine(topic: str, raw: bytes) -> bool:
    """A live message the sim node published (the graph's /rosout and /parameter_events
    carry every node's; the node records its own)."""
    if topic == "/rosout":
        return _typestore().deserialize_cdr(raw, "rcl_interfaces/msg/Log").name == "flexride_sim"
    if topic == "/parameter_events":
        return (
            _typestore().deserialize_cdr(raw, "rcl_interfaces/msg/ParameterEvent").node
            == "/flexride_sim"
        )
    return True


def test_make_run_bag_opens_with_rosbags_and_stamps_are_wall_time(make_run):
    """`flexride run` writes runs/<stamp>/ as a rosbag2 bag: Reader and AnyReader open the
    directory, every message deserializes with the Jazzy typestore, topic names are the
    fully qualified ones a live subscriber sees, and the first log_time is within 1 s of the
    wall clock when the node started."""
    bag, out, graph = make_run["bag"], make_run["out"], make_run["graph"]
    counts = _check_bag_dir(bag)
    msgs = _read_bag(bag)
    published = PER_STEP | AT_OWN_RATE
    assert set(counts) == published | {"/road/front", "/road/rear"}, counts
    assert published <= graph, (published - graph, graph)  # names as the graph has them
    assert all(counts[k] == RUN_STEPS + 1 for k in PER_STEP), counts  # step 0 + the steps
    t_launch = make_run["t_launch"]
    t = np.array([m[0] for m in msgs["/bounce"]], dtype=np.int64)
    assert np.all(np.diff(t) == NS_PER_MS)
    start = _start_stamp_ns(out)
    assert abs(int(t[0]) - start) < 1_000_000_000, (t[0], start)
    assert t_launch < t[0] < make_run["t_end"]
    st = msgs["/state"][5]
    assert st[1].header.stamp.sec * 1_000_000_000 + st[1].header.stamp.nanosec == st[0]


def _stamp(m) -> int:
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


#: the parameters rclpy's Node declares itself, before the node's own /parameter_events
#: subscription exists (so never in its recording)
RCLPY_OWN_PARAMETERS = {"use_sim_time", "start_type_description_service"}


def _rclpy_own_declaration(data: bytes) -> bool:
    """A serialized ParameterEvent that only declares rclpy's own parameters."""
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.serialization import deserialize_message

    m = deserialize_message(data, ParameterEvent)
    names = {p.name for p in m.new_parameters}
    return (
        bool(names)
        and names <= RCLPY_OWN_PARAMETERS
        and not m.changed_parameters
        and not m.deleted_parameters
    )


def test_message_topics_are_recorded_as_published(make_run):
    """beam_marker, comfort, /diagnostics and the node's own /rosout and /parameter_events,
    which are not one per step, are in the bag as `ros2 bag record -a` would catch them
    (the node's share of them): every message the live subscriber received is in
    the bag byte for byte (up to the transport's padding to 4 bytes); none is missing (beam_marker:
    every 33rd step, at that step's stamp; /diagnostics: report_seq 1, 2, ... without a gap);
    log_time is the stamp of the latest step at publication (the header stamp where there is
    one)."""
    bag, live = make_run["bag"], make_run["live"]
    from rosbags.highlevel import AnyReader

    raw: dict[str, list] = {}
    with AnyReader([bag], default_typestore=_typestore()) as r:
        for conn, t, data in r.messages():
            if conn.topic in AT_OWN_RATE | {"/bounce"}:
                raw.setdefault(conn.topic, []).append(
                    (int(t), bytes(data), r.deserialize(data, conn.msgtype))
                )
    for topic in AT_OWN_RATE:
        got = {d for _, d, _ in raw.get(topic, [])}
        # comfort comes from the output child's first reports, after its ~2 s start with
        # rerun: maybe none in this short run (the namespaced run below counts it); the
        # node's parameter events are all at its start, before the live client matched
        # (/rosout: its start-up lines may also all come before the live client matched)
        assert live[topic] or topic in ("/comfort", "/parameter_events", "/rosout"), topic
        # the DDS transport pads what it delivers to a multiple of 4 bytes (what rosbag2
        # would store); the bag holds the bytes as published
        padded = {d + bytes(-len(d) % 4) for d in got}
        missing = [x for x in live[topic] if x not in got and x not in padded]
        if (
            topic == "/parameter_events"
        ):  # rclpy's own declarations precede the node's subscription
            missing = [x for x in missing if not _rclpy_own_declaration(x)]
        assert not missing, (topic, len(missing), len(live[topic]), len(got))
    steps = [t for t, _, _ in raw["/bounce"]]
    marker = raw["/beam_marker"]
    assert [steps.index(t) for t, _, _ in marker] == list(
        range(0, RUN_STEPS + 1, 33)
    )  # marker.rate_hz 30, from step 0
    assert all(t == _stamp(m) for t, _, m in marker)
    diag = raw["/diagnostics"]
    seq = [int({kv.key: kv.value for kv in m.status[0].values}["report_seq"]) for _, _, m in diag]
    assert seq == list(range(1, len(seq) + 1)) and len(seq) >= 1
    assert all(t == _stamp(m) and t in steps for t, _, m in diag)
    assert all(
        {kv.key: kv.value for kv in m.status[0].values}["record_messages_dropped"] == "0"
        for _, _, m in diag
    )
    logs = [m for _, _, m in raw["/rosout"]]
    assert any(" model" in m.msg and " DOF, " in m.msg for m in logs) and all(
        m.name == "flexride_sim" for m in logs
    )  # start-up line
    events = [
        m for _, _, m in raw["/parameter_events"]
    ]  # the declaration's (not rclpy's own use_sim_time)
    assert {p.name for m in events for p in m.new_parameters} >= {
        "rate_hz",
        "record.topics",
        "suspension.front.stiffness",
    }
    comfort = raw.get("/comfort", [])
    assert all(t in steps and m.layout.dim[0].label == "a_w,mtvv,vdv" for t, _, m in comfort)


def test_node_bag_passes_doctor_and_mcap_ros2_decodes_the_same(make_run):
    """pymcap-cli doctor: no error, and its one warning is the second `rosbag2` record
    (rosbag2 writes it at open and close too); mcap_ros2 decodes every message, the message
    topics to the same values as rosbags."""
    import json
    import shutil

    from flexride_ros.recording import read_messages

    bag = make_run["bag"]
    mcap = bag / f"{bag.name}_0.mcap"
    exe = shutil.which("pymcap-cli", path=str(Path(sys.executable).parent)) or shutil.which(
        "pymcap-cli"
    )
    assert exe is not None, "pymcap-cli (a test dependency in requirements.txt) is not installed"
    if True:
        r = subprocess.run(
            [exe, "doctor", "--format", "jsonl", str(mcap)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        found = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
        summary = next(f for f in found if f.get("type") == "summary")
        assert summary["errors"] == 0 and summary["complete"], found
        assert [f["code"] for f in found if f.get("severity") == "warning"] == [
            "METADATA_NAME_DUPLICATE"
        ], found
    ours = {}
    for topic, t, m in read_messages(mcap):
        ours.setdefault(topic, []).append((t, m))
    theirs = _read_bag(bag)
    assert {k: len(v) for k, v in ours.items()} == {k: len(v) for k, v in theirs.items()}
    for topic in ours:  # every message of every topic: the same fields and values in both readers
        for (t, a), (t2, b) in zip(ours[topic], theirs[topic]):
            assert t == t2 and _fields(a) == _fields(b), (topic, t)
    for (t, a), (t2, b) in zip(ours["/beam_marker"], theirs["/beam_marker"]):
        assert (
            t == t2
            and [p.z for p in a.points] == [p.z for p in b.points]
            and a.header.frame_id == b.header.frame_id
        )
    for (t, a), (t2, b) in zip(ours["/diagnostics"], theirs["/diagnostics"]):
        assert t == t2 and [(v.key, v.value) for v in a.status[0].values] == [
            (v.key, v.value) for v in b.status[0].values
        ]


NAMESPACED = {
    "/car/body/bounce",
    "/car/pitch",
    "/car/state",
    "/car/deflection",
    "/car/body_acceleration",
    "/car/road/used",
    "/car/body_velocity",
    "/car/beam_marker",
    "/car/comfort",
    "/diagnostics",
    "/rosout",
    "/parameter_events",
    "/car/road/front",
    "/car/road/rear",
    "/car/actuator/front",
    "/car/actuator/rear",
}  # + the inputs


def test_namespaced_remapped_node_records_the_names_it_publishes(tmp_path):
    """__ns:=/car, bounce:=/car/body/bounce and actuators: the bag's names equal the live
    graph's (the message topics and body_velocity included), the inputs as the node's
    subscriptions resolve them; record.topics selects among all of them."""
    dom = domain_id()
    bag = tmp_path / "car"
    cmd = SIM + ["--ros-args", "-r", "__ns:=/car", "-r", "bounce:=/car/body/bounce"]
    client = TestClient(dom)
    # 3 s: the live client's graph query must see the publishers while the node runs (under load
    # it saw none within a 1.5 s run once)
    proc = NodeProcess(
        "",
        {
            "road.source": "topic",
            "duration": 3.0,
            "record.path": str(bag),
            "actuators.enabled": True,
            "diagnostics.period": 0.5,
        },
        dom,
        cmd=cmd,
    )
    try:
        graph = _graph_names(client, proc, NAMESPACED)
        # the QoS each of the node's publishers offers, as the live graph reports it
        from flexride_ros.recording.rosbag2 import qos_from_rclpy

        live_qos: dict = {}
        end = time.monotonic() + 10
        while (
            proc.proc.poll() is None and time.monotonic() < end and len(live_qos) < len(NAMESPACED)
        ):
            for name in NAMESPACED - set(live_qos):
                infos = [
                    i
                    for i in client.node.get_publishers_info_by_topic(name)
                    if i.node_namespace == "/car"
                ]
                if infos:
                    live_qos[name] = qos_from_rclpy(infos[0].qos_profile)
            time.sleep(0.05)
        assert proc.wait(timeout=90) == 0, proc.text()
    finally:
        client.close()
        proc.stop()
    counts = _check_bag_dir(bag)
    assert set(counts) == NAMESPACED, counts
    # the recorded offered_qos_profiles are what the live graph reports for the node's
    # publishers, as `ros2 bag record` stores them (history 'unknown', depth 0, the rmw's
    # resolved durations and liveliness included)
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    recorded = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in meta["topics_with_message_count"]
    }
    assert {"/car/body/bounce", "/car/beam_marker", "/diagnostics"} <= set(live_qos), sorted(
        live_qos
    )
    for name, live in live_qos.items():
        rec = recorded[name]
        rec = yaml.safe_load(rec) if isinstance(rec, str) else rec
        assert rec == [live], (name, rec, live)
    assert NAMESPACED <= graph, (NAMESPACED - graph, sorted(graph))
    assert counts["/car/body_velocity"] == 3001 and counts["/diagnostics"] >= 2, counts
    _read_bag(bag)  # every message deserializes

    sel = tmp_path / "sel"
    # names as the node uses them, and as resolved (the remap's target, the namespaced marker)
    topics = [
        "/car/body/bounce",
        "/clock",
        "body_velocity",
        "/car/beam_marker",
        "comfort",
        "/diagnostics",
        "/parameter_events",
    ]
    # 4 s: the first comfort report comes from the output child after its start-up, 1.2-1.8 s
    # into a run on an idle machine (a 1.2 s run recorded none at times; a 2.5 s run none in a
    # fresh clone's suite beside two other jobs)
    proc = NodeProcess(
        "",
        {
            "duration": 4.0,
            "record.path": str(sel),
            "record.topics": repr(topics).replace("'", ""),
            "publish_clock": True,
            "actuators.enabled": True,
            "diagnostics.period": 0.5,
        },
        domain_id(),
        cmd=cmd,
    )
    assert proc.wait(timeout=90) == 0, proc.text()
    counts = _check_bag_dir(sel)
    assert set(counts) == {
        "/car/body/bounce",
        "/clock",
        "/car/body_velocity",
        "/car/beam_marker",
        "/car/comfort",
        "/diagnostics",
        "/parameter_events",
    }, counts
    assert all(n > 0 for n in counts.values()), sorted(counts.items())
    clk = _read_bag(sel)["/clock"]
    assert all(m.clock.sec * 1_000_000_000 + m.clock.nanosec == t for t, m in clk)


@pytest.mark.parametrize(
    "topics, why",
    [
        ("[bounce, bogus]", "'bogus'"),
        ("[actuator/front]", "not a topic of this node"),
        ("[/car/bounce]", "or as resolved: /road/front"),
    ],
)
def test_unknown_record_topic_is_one_line_exit_2(tmp_path, topics, why):
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {"duration": 0.2, "record.path": str(tmp_path / "x"), "record.topics": topics},
        domain_id(),
    )
    rc = proc.wait(timeout=60)
    text = proc.text()
    assert rc == 2 and why in text and "valid" in text and "Traceback" not in text, text


def test_record_topics_follow_remaps_of_inputs_and_clock(tmp_path):
    """Both road inputs remapped onto one topic: the default records that topic once, as
    ``ros2 bag record -a`` would, and names both inputs after it for replays; both given by
    name are refused (a bag holds a topic once: one line, exit 2), but only when recording;
    the one chosen by name is recorded; on sim time a remapped /clock is selected by its
    resolved name (it was refused)."""
    from flexride_ros.recording.bag_reader import _recorded_topic_names

    cmd = SIM + ["--ros-args", "-r", "road/rear:=road/front"]
    dflt = NodeProcess(
        "",
        {"road.source": "topic", "duration": 0.2, "record.path": str(tmp_path / "d")},
        domain_id(),
        cmd=cmd,
    )
    assert dflt.wait(timeout=60) == 0, dflt.text()
    topics = _check_bag_dir(tmp_path / "d")
    assert "/road/front" in topics and "/road/rear" not in topics and "/bounce" in topics, topics
    names = _recorded_topic_names(tmp_path / "d")
    assert names["road/front"] == names["road/rear"] == "/road/front", names
    res = _simulate("--road", str(tmp_path / "d"), "--out", str(tmp_path / "d.npz"))  # it replays
    assert res.returncode == 0 and "using the parameters recorded" in res.stderr, res.stderr
    given = {
        "road.source": "topic",
        "duration": 0.2,
        "record.topics": "[road/front, road/rear, bounce]",
    }
    both = NodeProcess("", {**given, "record.path": str(tmp_path / "b")}, domain_id(), cmd=cmd)
    rc, text = both.wait(timeout=60), both.text()
    assert (
        rc == 2
        and "road/front and road/rear both resolve to /road/front" in text
        and "Traceback" not in text
    ), text
    assert not (tmp_path / "b").exists()
    unrecorded = NodeProcess("", {**given, "record.path": ""}, domain_id(), cmd=cmd)
    assert unrecorded.wait(timeout=60) == 0, unrecorded.text()
    one = NodeProcess(
        "",
        {
            "road.source": "topic",
            "duration": 0.3,
            "record.path": str(tmp_path / "one"),
            "record.topics": "[road/rear, bounce]",
        },
        domain_id(),
        cmd=cmd,
    )
    assert one.wait(timeout=60) == 0, one.text()
    assert set(_check_bag_dir(tmp_path / "one")) == {"/road/front", "/bounce"}
    clk = NodeProcess(
        "",
        {
            "use_sim_time": True,
            "duration": 0.2,
            "record.path": str(tmp_path / "c"),
            "record.topics": "[bounce, /sim_clock]",
        },
        domain_id(),
        cmd=SIM + ["--ros-args", "-r", "/clock:=/sim_clock"],
    )
    try:
        assert clk.wait_for_line("waiting for /clock", 60), clk.text()  # accepted: it waits
    finally:
        clk.stop()


def _end_clock_run(stop: threading.Event, clock_thread: threading.Thread, client, proc) -> None:
    """Stop a test's /clock publishing thread, its client and the node."""
    stop.set()
    if clock_thread.is_alive():
        clock_thread.join()
    client.close()
    proc.stop()


def test_sim_time_waits_for_clock_then_stamps_follow_it(tmp_path):
    """use_sim_time: the node says once that it waits for /clock and does not step before
    it (no step stamped 0); then its steps follow /clock: step k is due and stamped at the
    first /clock time received + k dt (a 10 ms /clock drives 1 ms steps: ten per tick, each
    with its own stamp), every step of `duration` is recorded, no step is stamped after the
    /clock time that made it due, and the bag replays through `flexride simulate`."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    dom = domain_id()
    client = TestClient(dom)
    pub = client.node.create_publisher(
        Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    )
    sent: list[int] = []
    base = 1_234_000_000_000
    stop = threading.Event()

    def clock_loop():
        n = 0
        while not stop.is_set():
            t = base + n * 10 * NS_PER_MS
            m = Clock()
            m.clock.sec, m.clock.nanosec = divmod(t, 1_000_000_000)
            sent.append(t)
            pub.publish(m)
            n += 1
            time.sleep(0.01)

    th = threading.Thread(target=clock_loop, daemon=True)
    bag = tmp_path / "sim"
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {"duration": 1.5, "record.path": str(bag), "use_sim_time": True},
        dom,
    )
    try:
        assert proc.wait_for_line("waiting for /clock", 60), proc.text()
        assert client.wait_for(
            lambda: pub.get_subscription_count() > 0, 30
        )  # the node's /clock subscription
        time.sleep(1.0)
        assert (
            client.snapshot()[0] == {} and not client.bounce
        )  # nothing stepped, nothing published
        th.start()
        assert proc.wait(timeout=90) == 0, proc.text()
    finally:
        _end_clock_run(stop, th, client, proc)
    assert proc.text().count("waiting for /clock") == 1, proc.text()
    msgs = _read_bag(bag)
    t = np.array([m[0] for m in msgs["/bounce"]], dtype=np.int64)
    assert t.size == 1501 and t[0] >= base, (t.size, t[:3])  # step 0 + every step of duration
    assert t[0] in set(sent)  # the origin: a /clock time received
    np.testing.assert_array_equal(
        t - t[0], np.arange(1501) * NS_PER_MS
    )  # on /clock: exact, no repeats
    assert t[-1] <= max(sent)  # never ahead of /clock
    states, used = client.snapshot()[:2]
    assert t[0] in states and t[0] in used, (
        t[0],
        min(states, default=None),
    )  # step 0 published too
    stamps = set(t.tolist())
    assert all(_stamp(m) in stamps for _, m in msgs["/diagnostics"])
    # the /clock the node stepped on, recorded as received (what `ros2 bag record -a` catches)
    clk = [(lt, m.clock.sec * 1_000_000_000 + m.clock.nanosec) for lt, m in msgs["/clock"]]
    assert (
        len(clk) >= 100 and all(lt == c for lt, c in clk) and {c for _, c in clk} <= set(sent)
    ), clk[:3]
    assert all(b > a for (a, _), (b, _) in zip(clk, clk[1:]))
    r = _simulate("--road", str(bag), "--outputs", "bounce", "--out", str(tmp_path / "replay.npz"))
    assert r.returncode == 0, r.stderr
    np.testing.assert_allclose(
        np.load(tmp_path / "replay.npz")["bounce"],
        [m[1].data for m in msgs["/bounce"]],
        rtol=0,
        atol=1e-9,
    )


def test_a_negative_or_far_future_clock_from_another_participant_is_refused_and_counted(tmp_path):
    """A /clock with a negative time (which rclpy's own /clock subscription cannot hold: it
    raised in the executor and ended the node) or one ~2e9 s ahead (it made every step up to
    it due at once) from a second participant, among the good ones: dropped and counted, the
    node steps on the good clock to the end, stamps on it, exits 0."""
    from rosgraph_msgs.msg import Clock

    dom = domain_id()
    client = TestClient(dom, sim_topics=False)
    good = client.node.create_publisher(Clock, "/clock", 10)
    evil = client.node.create_publisher(Clock, "/clock", 10)
    stop = threading.Event()

    def clock_loop():
        n = 0
        while not stop.is_set():
            m = Clock()
            m.clock.sec, m.clock.nanosec = divmod(
                1_000_000_000 + n * 10 * NS_PER_MS, 1_000_000_000
            )
            good.publish(m)
            if n % 5 == 0:
                bad = Clock()
                bad.clock.sec, bad.clock.nanosec = (2_000_000_000, 0) if n % 10 == 5 else (-7, 5)
                evil.publish(bad)
            n += 1
            time.sleep(0.01)

    th = threading.Thread(target=clock_loop, daemon=True)
    bag = tmp_path / "sim"
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "duration": 1.0,
            "record.path": str(bag),
            "use_sim_time": True,
            "diagnostics.period": 0.2,
        },
        dom,
    )
    try:
        assert proc.wait_for_line("waiting for /clock", 60), proc.text()
        deadline = time.monotonic() + 30  # both matched: the first time taken is a good one
        while min(good.get_subscription_count(), evil.get_subscription_count()) < 1:
            assert time.monotonic() < deadline, "the node's /clock subscription never matched"
            time.sleep(0.01)
        th.start()
        assert proc.wait(timeout=90) == 0, proc.text()
    finally:
        _end_clock_run(stop, th, client, proc)
    out = proc.text()
    assert "Traceback" not in out and "ignoring -7.000000005 s (negative: no time)" in out, out[
        -3000:
    ]
    assert re.search(
        r"ignoring 2000000000\.000000000 s \(2e\+09 s ahead of the last /clock taken", out
    ), out[-3000:]
    msgs = _read_bag(bag)
    assert len(msgs["/bounce"]) == 1001
    stamps = np.array([t for t, _ in msgs["/bounce"]])
    assert stamps[-1] - stamps[0] == 1000 * NS_PER_MS and stamps[-1] < 100 * 1_000_000_000, stamps[
        [0, -1]
    ]
    refused = [
        int(v)
        for _, m in msgs["/diagnostics"]
        for kv in m.status[0].values
        if kv.key == "clock_refused"
        for v in [kv.value]
    ]
    assert refused and max(refused) > 0, refused


def test_publish_clock_with_use_sim_time_is_refused():
    proc = NodeProcess(
        "flexride_ros.ros.sim_node", {"publish_clock": True, "use_sim_time": True}, domain_id()
    )
    assert proc.wait(timeout=60) == 2
    assert "publish_clock" in proc.text() and "Traceback" not in proc.text(), proc.text()


def _simulate(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "flexride_ros.cli", "simulate", *args],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=str(REPO),
    )


def test_replay_uses_the_recorded_parameters(tmp_path):
    """A bag recorded with suspension.front.stiffness 60000 replays to 1e-9 without --params
    (the preset alone differs by far more); --params and --preset name the differing key."""
    bag = tmp_path / "stiff"
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "road.source": "bump",
            "road.speed": 10.0,
            "road.bump.start": 0.2,
            "duration": 1.0,
            "suspension.front.stiffness": 60000.0,
            "record.path": str(bag),
        },
        domain_id(),
    )
    assert proc.wait(timeout=90) == 0, proc.text()
    msgs = _read_bag(bag)
    rec = {k: np.array([m[1].data for m in msgs[f"/{k}"]]) for k in ("bounce", "pitch")}
    res = _simulate("--road", str(bag), "--out", str(tmp_path / "a.npz"))
    assert res.returncode == 0 and "using the parameters recorded" in res.stderr, res.stderr
    a = np.load(tmp_path / "a.npz")
    for k in rec:
        assert len(a[k]) == len(rec[k]) and np.max(np.abs(a[k] - rec[k])) < 1e-9, k
    res = _simulate(
        "--road",
        str(bag),
        "--params",
        str(REPO / "config" / "paper.yaml"),
        "--out",
        str(tmp_path / "b.npz"),
    )
    assert res.returncode == 0, res.stderr
    assert "differs from the parameters recorded" in res.stderr
    assert "suspension.front.stiffness (recorded 60000.0, given 35000.0)" in res.stderr, res.stderr
    b = np.load(tmp_path / "b.npz")
    assert np.max(np.abs(b["bounce"] - rec["bounce"])) > 1e-5  # the stiffness matters
    # --preset overrides as well, and says so the same way
    res = _simulate("--road", str(bag), "--preset", "paper", "--out", str(tmp_path / "c.npz"))
    assert res.returncode == 0, res.stderr
    assert "--preset paper differs from the parameters recorded" in res.stderr, res.stderr
    assert "suspension.front.stiffness (recorded 60000.0, given 35000.0)" in res.stderr, res.stderr
    assert np.array_equal(
        np.load(tmp_path / "c.npz")["bounce"], b["bounce"]
    )  # the same parameters


def test_sqlite3_bag_replays_through_simulate(tmp_path):
    """A rosbag2 sqlite3 bag written with rosbags' writer (no recorded parameters): simulate
    replays its road on the preset, equal to the batch solver on the same samples."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from flexride_ros.config import load_preset
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model

    ts = _typestore()
    Float64 = ts.types["std_msgs/msg/Float64"]
    rate, n = 1000, 800
    t = np.arange(n) / rate
    front = 0.03 * np.sin(2 * np.pi * 2.0 * t) * (t > 0.1)
    rear = 0.02 * np.sin(2 * np.pi * 3.0 * t + 0.5)
    bag = tmp_path / "drive"
    t0 = 1_700_000_000_000_000_000
    with Writer(bag, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        cf = w.add_connection("/road/front", "std_msgs/msg/Float64", typestore=ts)
        cr = w.add_connection("/road/rear", "std_msgs/msg/Float64", typestore=ts)
        for k in range(n):
            w.write(
                cf,
                t0 + k * NS_PER_MS,
                ts.serialize_cdr(Float64(data=float(front[k])), Float64.__msgtype__),
            )
            w.write(
                cr,
                t0 + k * NS_PER_MS,
                ts.serialize_cdr(Float64(data=float(rear[k])), Float64.__msgtype__),
            )
    assert any(p.suffix == ".db3" for p in bag.iterdir())
    params = load_preset("paper")
    model = build_model(params)
    dm = discretize(model, 1.0 / rate)
    ref = simulate_batch(dm, np.column_stack([front, rear]))
    db3 = next(p for p in bag.iterdir() if p.suffix == ".db3")
    for road in (bag, db3):
        out = tmp_path / f"r_{road.suffix or 'dir'}.npz"
        res = _simulate("--road", str(road), "--out", str(out))
        assert res.returncode == 0 and "no recorded parameters" in res.stderr, res.stderr
        r = np.load(out)
        assert np.allclose(r["road_front"], front, atol=1e-15, rtol=0)
        assert np.max(np.abs(r["bounce"] - ref.outputs[:, dm.index("bounce")])) < 1e-9


def test_bad_bag_is_one_line_exit_2(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "metadata.yaml").write_text("not: a bag\n")
    res = _simulate("--road", str(tmp_path / "empty"), "--out", str(tmp_path / "x.npz"))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "empty" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow
def test_road_node_plays_a_bag_into_a_live_sim(tmp_path):
    """Road node (road.source mcap on a bag directory) -> sim (road.source topic): the sim
    used the recorded road samples."""
    src = tmp_path / "src"
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "road.source": "bump",
            "road.speed": 10.0,
            "road.bump.start": 0.2,
            "duration": 1.0,
            "record.path": str(src),
        },
        domain_id(),
    )
    assert proc.wait(timeout=90) == 0, proc.text()
    rec_bag = _read_bag(src)
    rec_series = [m[1].data for m in rec_bag["/road/front"]]
    rec_front = np.sort(rec_series)
    rec_rear = np.sort([m[1].data for m in rec_bag["/road/rear"]])
    n_bump = int(np.count_nonzero(np.abs(rec_front) > 1e-6))
    dom = domain_id()
    # a client of road/front only (best effort as published, deep): with the sim's four 1 kHz
    # topics as well it fell seconds behind under load and lost samples to its history depth
    client = TestClient(dom, sim_topics=False)
    from std_msgs.msg import Float64

    heard = client.watch(
        Float64, "road/front", depth=20000, reliable=False, convert=lambda m: m.data
    )
    live = tmp_path / "live"
    sim = NodeProcess(
        "flexride_ros.ros.sim_node",
        {"road.source": "topic", "rate_hz": 1000, "record.path": str(live)},
        dom,
    )
    road = None
    try:
        assert sim.wait_for_line("flexible model", 60), sim.text()
        road = NodeProcess(
            "flexride_ros.ros.road_node",
            {"road.source": "mcap", "road.file": str(src), "road.loop": True},
            dom,
        )
        # once the bump is on the wire, about 4 more passes of the 1 s bag (the sim may match
        # the road node later than the client did: in a loaded suite its bag held only 2)
        ok = client.wait_for(lambda: any(abs(f) > 1e-6 for f in heard), 60)
        assert ok, road.text() + sim.text()
        time.sleep(4.5)
        assert "1000 Hz" in road.text(), road.text()  # the recorded rate_hz
    finally:
        client.close()
        if road is not None:
            assert road.stop() == 0, road.text()
        sim.stop()
    # on the wire: each pass over the bump is the recording's bump samples, each once, in
    # order (a 10x fast replay: 1 in 10 of them; a 10x slow one: each 10 times); a pass is a
    # run of non-zero samples, and under load the client can lose some, so: the best pass
    runs, cur = [], []
    for x in list(heard) + [0.0]:
        if abs(x) > 1e-6:
            cur.append(x)
        elif cur:
            runs, cur = runs + [cur], []
    rec_bump = [x for x in rec_series if abs(x) > 1e-6]
    assert any(len(r) == n_bump and np.allclose(r, rec_bump, rtol=0, atol=1e-9) for r in runs), (
        [len(r) for r in runs],
        n_bump,
    )
    # what the sim used at every step, from its own bag: recorded samples, and passes one bag
    # loop apart in sim step stamps
    used = {
        t: (float(m.position[0]), float(m.position[1])) for t, m in _read_bag(live)["/road/used"]
    }
    for side, rec in ((0, rec_front), (1, rec_rear)):  # both wheels: the recorded samples
        vals = [u[side] for u in used.values() if abs(u[side]) > 1e-6]
        i = np.clip(np.searchsorted(rec, vals), 1, len(rec) - 1)
        near = np.minimum(np.abs(rec[i] - vals), np.abs(rec[i - 1] - vals))
        assert near.max() < 1e-9 and max(vals) > 0.5 * rec.max() > 0, side
    # the sim's bump steps (1 ms apart), split where they stop for over 300 ms (under load one
    # pass comes in pieces, [57, 49, 17, 15] ms once: the sim holds the last sample through a
    # stall and misses samples that arrive in a burst)
    stamps = np.array(sorted(used))
    on = stamps[[abs(used[k][0]) > 1e-6 for k in stamps]]
    groups = np.split(on, np.flatnonzero(np.diff(on) > 300e6) + 1)
    # the bag loops every len(rec_series) samples (1.001 s at 1 kHz): the passes start that far
    # apart, to within a stall of 150 ms (a 10x fast replay: 0.1 s, its passes merge into one; a
    # 10x slow one: one in 10 s; 1.2x fast or slow: 0.83 s, 1.2 s)
    loop_s = len(rec_series) / 1000.0
    periods = np.diff([g[0] for g in groups]) / 1e9
    # (the mean period, first to last pass start: a start found late in a stall moves it by
    # that stall over the number of periods, not by the whole stall as a median of two could)
    assert len(periods) >= 1 and 0.85 * loop_s <= periods.mean() <= 1.15 * loop_s, (
        periods,
        loop_s,
    )
    # and a pass lasts about as many sim steps as the recording has bump samples (a stalled
    # publisher stretches one, hence the slack)
    spans = [(g[-1] - g[0]) / 1e6 + 1 for g in groups]
    assert any(0.7 * n_bump <= x <= 3.0 * n_bump for x in spans), (spans, n_bump)


def test_own_rosout_filter_reads_the_logger_name_from_the_cdr():
    """The /rosout echo keeps this node's logger and its children, nothing else (the name
    read from the serialized Log; big-endian CDR decoded instead)."""
    from rcl_interfaces.msg import Log
    from rclpy.serialization import serialize_message

    from flexride_ros.ros.own_topics import OwnTopics

    own = OwnTopics.__new__(OwnTopics)
    own._logger = b"car.flexride_sim"

    def raw(name: str) -> bytes:
        m = Log()
        m.level, m.name, m.msg = 20, name, "x"
        return bytes(serialize_message(m))

    assert own._my_log(raw("car.flexride_sim")) and own._my_log(raw("car.flexride_sim.rt"))
    assert not any(
        own._my_log(raw(n)) for n in ("car.flexride_sim2", "flexride_sim", "car", "", "road")
    )
    be = _typestore().serialize_cdr(
        _typestore().deserialize_cdr(raw("car.flexride_sim"), "rcl_interfaces/msg/Log"),
        "rcl_interfaces/msg/Log",
        little_endian=False,
    )
    assert bytes(be)[1] == 0 and own._my_log(bytes(be))
