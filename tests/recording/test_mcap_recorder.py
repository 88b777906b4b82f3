"""McapRecorder: real MCAP files written and read back with mcap + mcap_ros2."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("mcap_ros2")

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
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

from flexride_ros.recording import McapRecorder, RecordingError, read_messages  # noqa: E402
from flexride_ros.recording import mcap_recorder as mr  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


# -- CDR layouts against mcap_ros2 ------------------------------------------------------


@pytest.mark.parametrize(
    "joints, n_st",
    [
        (["bounce", "pitch"], 11),
        (["bounce", "pitch", "eta_1", "eta_2", "eta_3"], 7),
        (["bounce", "pitch", "eta_1"], 0),
    ],
)
def test_cdr_layouts_match_mcap_ros2(joints, n_st):
    lay = mr.CdrLayouts(joints, n_st)
    rng = np.random.default_rng(1)
    for typ in set(TOPICS.values()):
        text = mr.ros2msg_definition(typ)
        enc = serialize_dynamic(typ, text)[typ]
        dec = generate_dynamic(typ, text)[typ]
        if typ.endswith("Float64"):
            v = float(rng.standard_normal())
            mine, ref = lay.float64(v), enc({"data": v})
            assert dec(mine).data == v
        elif typ.endswith("JointState"):
            p, w = (
                rng.standard_normal(len(joints)).tolist(),
                rng.standard_normal(len(joints)).tolist(),
            )
            mine = lay.joint_state(12, 345_678_901, p, w)
            ref = enc(
                {
                    "header": {"stamp": {"sec": 12, "nanosec": 345_678_901}, "frame_id": ""},
                    "name": joints,
                    "position": p,
                    "velocity": w,
                    "effort": [],
                }
            )
            m = dec(mine)
            assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345_678_901)
            assert list(m.name) == joints and list(m.position) == p and list(m.velocity) == w
            assert list(m.effort) == []
        else:
            d = rng.standard_normal(n_st).tolist()
            mine = lay.float64_multi_array(d)
            ref = enc(
                {
                    "layout": {
                        "dim": [{"label": "station", "size": n_st, "stride": n_st}],
                        "data_offset": 0,
                    },
                    "data": d,
                }
            )
            m = dec(mine)
            assert m.layout.dim[0].label == "station" and m.layout.dim[0].size == n_st
            assert m.layout.dim[0].stride == n_st and m.layout.data_offset == 0
            assert list(m.data) == d
        assert mine == ref, typ  # byte for byte


def test_body_velocity_bytes_equal_mcap_ros2(tmp_path):
    """The recorded body_velocity (a JointState: names front, rear, velocity = outputs
    body_velocity_front, _rear, position and effort empty, stamped) byte for byte as mcap_ros2
    encodes the same values, every step."""
    names = output_names() + ["body_velocity_front", "body_velocity_rear"]
    u, y = synthetic(20, names)
    typ = "sensor_msgs/msg/JointState"
    enc = serialize_dynamic(typ, mr.ros2msg_definition(typ))[typ]
    with mr.McapRecorder(
        tmp_path / "bv.mcap",
        output_names=names,
        dof_names=["y"],
        station_positions=STATIONS,
        topics=["body_velocity"],
    ) as rec:
        for k in range(20):
            rec.record_step(1_700_000_000_000_000_000 + k * 1_000_000, u[k, 0], u[k, 1], y[k])
    got = [raw for _, _, raw in mr.read_messages(tmp_path / "bv.mcap", decode=False)]
    i = [names.index("body_velocity_front"), names.index("body_velocity_rear")]
    assert got == [
        enc(
            {
                "header": {
                    "stamp": {"sec": 1_700_000_000, "nanosec": k * 1_000_000},
                    "frame_id": "",
                },
                "name": ["front", "rear"],
                "position": [],
                "velocity": y[k, i].tolist(),
                "effort": [],
            }
        )
        for k in range(20)
    ]
    with pytest.raises(ValueError, match="body_velocity_front"):
        mr.McapRecorder(
            tmp_path / "x.mcap",
            output_names=output_names(),
            dof_names=["y"],
            station_positions=STATIONS,
            topics=["body_velocity"],
        )


def test_msg_definitions_are_complete_and_fallback_equivalent(monkeypatch):
    js = mr.ros2msg_definition("sensor_msgs/msg/JointState")
    sep = "\n" + "=" * 80 + "\nMSG: "
    assert sep + "std_msgs/Header\n" in js and sep + "builtin_interfaces/Time\n" in js
    fma = mr.ros2msg_definition("std_msgs/msg/Float64MultiArray")
    assert sep + "std_msgs/MultiArrayLayout\n" in fma
    assert sep + "std_msgs/MultiArrayDimension\n" in fma
    # depth first: the dimension follows the layout that uses it
    assert fma.index("MSG: std_msgs/MultiArrayLayout") < fma.index(
        "MSG: std_msgs/MultiArrayDimension"
    )
    # without any share directory the field-only fallbacks encode identically
    lay = mr.CdrLayouts(["bounce", "pitch", "eta_1"], 5)
    installed = {t: mr.ros2msg_definition(t) for t in set(TOPICS.values())}
    from flexride_ros.recording import ros2msg

    monkeypatch.setattr(ros2msg, "_share_dirs", lambda: [])
    monkeypatch.setattr(ros2msg, "_MSG_TEXT_CACHE", {})
    for t in set(TOPICS.values()):
        text = mr.ros2msg_definition(t)
        assert "#" not in text
        enc = serialize_dynamic(t, text)[t]
        enc_inst = serialize_dynamic(t, installed[t])[t]
        if t.endswith("Float64"):
            msg = {"data": 0.5}
        elif t.endswith("JointState"):
            msg = {
                "header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": ""},
                "name": ["bounce", "pitch", "eta_1"],
                "position": [1.0, 2.0, 3.0],
                "velocity": [4.0, 5.0, 6.0],
                "effort": [],
            }
            assert enc(msg) == lay.joint_state(1, 2, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
        else:
            msg = {
                "layout": {
                    "dim": [{"label": "station", "size": 5, "stride": 5}],
                    "data_offset": 0,
                },
                "data": [1.0] * 5,
            }
        assert enc(msg) == enc_inst(msg)


# -- full recording read back -----------------------------------------------------------


@pytest.mark.parametrize("eta_vel", [False, True])
def test_record_and_read_back(tmp_path, eta_vel):
    names = output_names(eta_vel=eta_vel)
    idx = {n: i for i, n in enumerate(names)}
    N = 1500
    u, Y = synthetic(N, names)
    t0 = 1_000_000_000 - 3_000_000  # crosses a second boundary: sec/nanosec split
    path = tmp_path / "run.mcap"
    meta = {
        "params": {"vehicle.mass": 1200.0, "model.type": "flexible"},
        "model": {"M": np.eye(2), "dof_names": "y,theta"},
    }
    with McapRecorder(
        path,
        output_names=names,
        dof_names=["y", "theta", "eta_1", "eta_2"],
        station_positions=STATIONS,
        metadata=meta,
        chunk_size=16 * 1024,
    ) as rec:
        for k in range(N):
            rec.record_step(t0 + k * 1_000_000, u[k, 0], u[k, 1], Y[k])
    assert rec.closed
    rec.close()  # idempotent

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        assert len(summary.chunk_indexes) > 1  # chunked, indexed
        assert all(ci.compression in ("lz4", "zstd") for ci in summary.chunk_indexes)
        assert summary.statistics.message_count == 6 * N
        assert {s.name for s in summary.schemas.values()} == set(TOPICS.values())
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        chans = {c.topic: c for c in summary.channels.values()}
        assert set(chans) == set(TOPICS)
        for topic, typ in TOPICS.items():
            assert chans[topic].message_encoding == "cdr"
            assert summary.schemas[chans[topic].schema_id].name == typ
        md = {m.name: m.metadata for m in reader.iter_metadata()}
        assert md["params"]["vehicle.mass"] == "1200.0"
        assert md["params"]["model.type"] == "flexible"
        assert md["model"]["M"] == "[[1.0, 0.0], [0.0, 1.0]]"
        assert json.loads(md["flexride.recording"]["station_positions_m"]) == STATIONS.tolist()

        got: dict[str, list] = {t: [] for t in TOPICS}
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            assert message.publish_time == message.log_time
            got[channel.topic].append((message.log_time, decoded))

    times = np.array([t0 + k * 1_000_000 for k in range(N)])
    for topic, msgs in got.items():
        assert len(msgs) == N, topic
        lt = np.array([m[0] for m in msgs])
        assert np.all(np.diff(lt) > 0), topic
        assert np.array_equal(lt, times)
    assert [m.data for _, m in got["road/front"]] == u[:, 0].tolist()
    assert [m.data for _, m in got["road/rear"]] == u[:, 1].tolist()
    assert [m.data for _, m in got["bounce"]] == Y[:, idx["bounce"]].tolist()
    assert [m.data for _, m in got["pitch"]] == Y[:, idx["pitch"]].tolist()
    joints = ["bounce", "pitch", "eta_1", "eta_2"]
    vel = ["bounce_velocity", "pitch_velocity", "eta_1_velocity", "eta_2_velocity"]
    for k, (_t, m) in enumerate(got["state"]):
        assert list(m.name) == joints
        assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == times[k]
        assert list(m.position) == Y[k, [idx[j] for j in joints]].tolist()
        if eta_vel:
            assert list(m.velocity) == Y[k, [idx[v] for v in vel]].tolist()
        else:  # the output table has no eta velocities: NaN, documented
            assert list(m.velocity[:2]) == Y[k, [idx[v] for v in vel[:2]]].tolist()
            assert all(math.isnan(v) for v in m.velocity[2:])
    for k, (_t, m) in enumerate(got["deflection"]):
        assert m.layout.dim[0].label == "station" and m.layout.dim[0].size == 11
        assert list(m.data) == Y[k, [idx[f"deflection_{i}"] for i in range(11)]].tolist()

    # the sequential helper reads the same thing
    seq = list(read_messages(path, topics=["bounce"]))
    assert [m.data for _, _, m in seq] == Y[:, idx["bounce"]].tolist()


def test_rigid_outputs_without_station_outputs(tmp_path):
    """Rigid model: no eta_*; deflection outputs may be absent -> zeros."""
    names = ["bounce", "pitch", "bounce_velocity", "pitch_velocity", "deflection_mid"]
    with McapRecorder(
        tmp_path / "r.mcap",
        output_names=names,
        dof_names=["z_cg", "theta"],
        station_positions=[0.0, 2.5, 5.0],
        topic_prefix="/",
    ) as rec:
        rec.record_step(5, 0.0, 0.0, np.array([1.0, 2.0, 3.0, 4.0, 0.0]))
    msgs = {t.lstrip("/"): m for t, _, m in read_messages(tmp_path / "r.mcap")}
    assert {t for t, _, _ in read_messages(tmp_path / "r.mcap")} == {"/" + t for t in TOPICS}
    assert list(msgs["state"].name) == ["bounce", "pitch"]
    assert list(msgs["state"].velocity) == [3.0, 4.0]
    assert list(msgs["deflection"].data) == [0.0, 0.0, 0.0]


# -- errors -----------------------------------------------------------------------------


def test_unwritable_path_raises_recording_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    bad = blocker / "sub" / "run.mcap"  # parent is a regular file
    with pytest.raises(RecordingError, match=str(bad).replace(".", r"\.")):
        McapRecorder(
            bad, output_names=output_names(), dof_names=["y"], station_positions=STATIONS
        ).open()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_disk_full_raises_recording_error():
    # /dev/full fails every write with ENOSPC; the first flush (at open) hits it
    with pytest.raises(RecordingError, match="/dev/full.*No space"):
        McapRecorder(
            "/dev/full", output_names=output_names(), dof_names=["y"], station_positions=STATIONS
        ).open()


def test_write_error_mid_recording(tmp_path, monkeypatch):
    """An I/O error during stepping raises RecordingError once; the recorder is then dead."""
    names = output_names()
    y = np.zeros(len(names))
    rec = McapRecorder(
        tmp_path / "a.mcap",
        output_names=names,
        dof_names=["y"],
        station_positions=STATIONS,
        flush_interval_s=0.0,
        fsync=False,
    ).open()

    def enospc(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rec._writer, "add_message", enospc)
    with pytest.raises(RecordingError, match="a.mcap.*No space"):
        rec.record_step(0, 0.0, 0.0, y)
    with pytest.raises(RecordingError, match="failed"):
        rec.record_step(1, 0.0, 0.0, y)
    rec.close()  # silent, idempotent
    rec.close()


# -- SIGKILL ----------------------------------------------------------------------------

_CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from flexride_ros.recording import McapRecorder
    names = {names!r}
    rec = McapRecorder(sys.argv[1], output_names=names, dof_names=["y", "theta"],
                       station_positions={stations!r}, flush_interval_s=0.2, fsync=False).open()
    y = np.zeros(len(names))
    start = time.monotonic()
    print(repr(start), flush=True)
    k = 0
    while True:  # 1 kHz, paced on absolute deadlines; sim time = wall time since start
        k += 1
        y[0] = k
        rec.record_step(k * 1_000_000, 0.0, 0.0, y)
        d = start + k * 1e-3 - time.monotonic()
        if d > 0:
            time.sleep(d)
""")


def test_sigkill_leaves_readable_file(tmp_path):
    path = tmp_path / "killed.mcap"
    code = _CHILD.format(names=output_names(), stations=STATIONS.tolist())
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen(
        [sys.executable, "-c", code, str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        start = float(p.stdout.readline())
        time.sleep(1.1)
        kill_time = time.monotonic()
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == -signal.SIGKILL, p.stderr.read()
    msgs = list(read_messages(path))
    counts = {t: 0 for t in TOPICS}
    last = {}
    for topic, t, _m in msgs:
        counts[topic] += 1
        last[topic] = t
    n = counts["bounce"]
    assert n > 300
    assert all(c == n for c in counts.values())  # whole steps only: a flush ends a step
    bounce = [m.data for t, _, m in msgs if t == "bounce"]
    assert bounce == [float(k) for k in range(1, n + 1)]
    lost_s = (kill_time - start) - last["bounce"] * 1e-9
    print(f"\nSIGKILL: {n} steps readable, {lost_s:.3f} s of sim time lost (flush interval 0.2 s)")
    assert lost_s < 0.2 + 0.35  # flush interval plus scheduling slack on a loaded machine
