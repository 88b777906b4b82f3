"""The output child process: every row put reaches the MCAP file and the .rrd, in order.

Real child processes, real files read back (no ROS needed).
"""

from __future__ import annotations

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

from support import (  # noqa: E402
    RECORDER_STATIONS as STATIONS,
)
from support import (
    recorder_output_names as output_names,
)
from support import (
    recorder_synthetic as synthetic,
)

from flexride_ros.recording import McapRecorder, read_messages  # noqa: E402
from flexride_ros.recording.output_process import OutputProcess  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _record_spec(path: Path, names: list[str], **kw) -> dict:
    return {
        "path": str(path),
        "output_names": names,
        "dof_names": ["y", "theta", "eta_1", "eta_2"],
        "station_positions": STATIONS.tolist(),
        "metadata": {"flexride.test": {"a": 1.5}},
        **kw,
    }


def test_rows_reach_the_file_identical_to_an_in_process_recorder(tmp_path):
    """Same rows through the child and through McapRecorder directly: the same messages."""
    names = output_names()
    n = 5000
    u, y = synthetic(n, names)
    out = OutputProcess(len(names), 2, record=_record_spec(tmp_path / "child.mcap", names))
    for k in range(n):
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    assert out.error == "" and out.sink_errors == {}, (out.error, out.sink_errors)
    assert out.closed_report["consumed"] == n and out.backlog == 0
    with McapRecorder(
        tmp_path / "direct.mcap",
        **{k: v for k, v in _record_spec(tmp_path / "direct.mcap", names).items() if k != "path"},
    ) as rec:
        for k in range(n):
            rec.record_step(k * 1_000_000, u[k, 0], u[k, 1], y[k])
    a = list(read_messages(tmp_path / "child.mcap", decode=False))
    b = list(read_messages(tmp_path / "direct.mcap", decode=False))
    assert len(a) == 6 * n and a == b


def test_ring_wraps_and_child_keeps_up(tmp_path):
    """More rows than the ring holds, put at a steady pace: nothing lost, order kept."""
    names = output_names()
    n, cap = 3000, 256
    u, y = synthetic(n, names)
    out = OutputProcess(
        len(names),
        2,
        record=_record_spec(tmp_path / "w.mcap", names),
        capacity=cap,
        period_s=0.002,
    )
    for k in range(n):
        while out.backlog >= cap - 1:  # the producer here waits; the node never does
            time.sleep(0.001)
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    assert out.error == ""
    t = [lt for topic, lt, _ in read_messages(tmp_path / "w.mcap", ["bounce"])]
    assert t == [k * 1_000_000 for k in range(n)]
    got = np.array([m.data for _, _, m in read_messages(tmp_path / "w.mcap", ["bounce"])])
    np.testing.assert_array_equal(got, y[:, names.index("bounce")])


def test_overflow_is_reported_not_silent(tmp_path):
    names = output_names()
    out = OutputProcess(len(names), 2, record=_record_spec(tmp_path / "o.mcap", names), capacity=8)
    u, y = synthetic(100, names)
    for k in range(100):  # the child needs ~1-2 s to start: the ring of 8 overflows
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    assert "fell 8 steps behind" in out.error


def test_open_failure_is_reported_with_the_path(tmp_path):
    names = output_names()
    got = []
    bad = tmp_path / "file"
    bad.write_text("x")
    out = OutputProcess(len(names), 2, record=_record_spec(bad / "sub.mcap", names))
    out.on_sink_error = lambda name, msg, at_open: got.append((name, msg, at_open))
    u, y = synthetic(10, names)
    for k in range(10):
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    assert out.error == ""  # the child itself ran fine
    assert set(out.sink_errors) == {"record"} and str(bad) in out.sink_errors["record"]
    assert got and got[0][0] == "record" and got[0][2] is True


def test_rerun_sink_writes_a_verified_rrd(tmp_path):
    pytest.importorskip("rerun")
    names = output_names()
    rrd = tmp_path / "r.rrd"
    out = OutputProcess(
        len(names),
        2,
        rerun={
            "mode": "save",
            "path": str(rrd),
            "rate_hz": 30.0,
            "output_names": names,
            "stations_m": STATIONS.tolist(),
            "length_m": 5.0,
        },
    )
    u, y = synthetic(2000, names)
    for k in range(2000):
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    assert out.error == "" and out.sink_errors == {}
    rerun_bin = Path(sys.executable).with_name("rerun")
    r = subprocess.run(
        [str(rerun_bin), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert out.child_cpu_s > 0


_PARENT = textwrap.dedent("""
    import sys, time, numpy as np
    sys.path.insert(0, {tests!r})
    from support import (
        RECORDER_STATIONS as STATIONS,
        recorder_output_names as output_names,
        recorder_synthetic as synthetic,
    )
    from flexride_ros.recording.output_process import OutputProcess
    names = output_names()
    topics = ["road/front", "road/rear", "bounce", "pitch", "state", "deflection", "/diagnostics"]
    out = OutputProcess(len(names), 2, record={{"path": {path!r}, "output_names": names,
        "dof_names": ["y"], "station_positions": STATIONS.tolist(), "bag": {bag!r}, \
"topics": topics}})
    u, y = synthetic(3000, names)
    for k in range(3000):
        out.put(k * 1_000_000, u[k], y[k])
        if k % 100 == 99:
            assert out.put_message("/diagnostics", k * 1_000_000, \
bytes(8) + k.to_bytes(4, "little"))
            time.sleep(0.01)
    print("PUT", out.pid, flush=True)
    time.sleep(60)
""")


@pytest.mark.parametrize("bag", [False, True])
def test_parent_killed_the_child_still_finishes_the_file(tmp_path, bag):
    """SIGKILL of the parent: the child sees EOF on its stdin, drains the ring (every row put,
    published or not) and the message channel (every message sent), closes the file; a bag
    also gets its metadata.yaml."""
    path = tmp_path / ("k" if bag else "k.mcap")
    code = _PARENT.format(tests=str(REPO / "tests"), path=str(path), bag=bag)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=REPO)
    line = p.stdout.readline()
    assert line.startswith("PUT"), line
    child = int(line.split()[1])
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=10)
    for _ in range(300):  # the child finishes on its own
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("output child did not exit after its parent was killed")
    from mcap.reader import make_reader

    mcap_path = path / "k_0.mcap" if bag else path
    with open(mcap_path, "rb") as f:
        summary = make_reader(f).get_summary()  # a summary: the file was finished
    assert summary is not None and summary.statistics.message_count == 6 * 3000 + 30
    diag = [(t, raw) for _, t, raw in read_messages(mcap_path, ["/diagnostics"], decode=False)]
    assert diag == [
        (k * 1_000_000, bytes(8) + k.to_bytes(4, "little")) for k in range(99, 3000, 100)
    ]
    if bag:
        import yaml
        from rosbags.rosbag2 import Reader

        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["message_count"] == 6 * 3000 + 30
        with Reader(path) as r:
            assert r.message_count == 6 * 3000 + 30


_FULL = textwrap.dedent("""
    import json, resource, sys, time, numpy as np
    sys.path.insert(0, {tests!r})
    from support import (
        RECORDER_STATIONS as STATIONS,
        recorder_output_names as output_names,
        recorder_synthetic as synthetic,
    )
    from flexride_ros.recording.output_process import OutputProcess
    resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, 1_000_000))   # inherited by the child
    names = output_names()
    out = OutputProcess(len(names), 2, capacity=256, period_s=0.002, record={{"path": {path!r},
        "output_names": names, "dof_names": ["y"], "station_positions": STATIONS.tolist(),
        "flush_interval_s": 0.05}})
    got = []
    out.on_sink_error = lambda name, msg, at_open: got.append([name, msg, at_open])
    u, y = synthetic(40000, names)
    for k in range(40000):
        while out.backlog >= 255:
            time.sleep(0.001)
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    print(json.dumps({{"got": got, "error": out.error, "consumed": out.consumed}}))
""")


def test_write_failure_in_the_child_disables_the_sink_and_is_reported(tmp_path):
    """A file size limit (EFBIG, like a full disk) hit mid-run: reported once, rows still
    drained."""
    import json

    path = tmp_path / "f.mcap"
    r = subprocess.run(
        [sys.executable, "-c", _FULL.format(tests=str(REPO / "tests"), path=str(path))],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["error"] == "" and d["consumed"] == 40000  # the ring kept draining
    assert len(d["got"]) == 1 and d["got"][0][0] == "record" and d["got"][0][2] is False
    assert "File too large" in d["got"][0][1]
    b = [t for _, t, _ in read_messages(path, ["bounce"])]  # readable up to its last flush
    assert len(b) > 1000 and b == [k * 1_000_000 for k in range(len(b))]


def test_comfort_metered_in_the_child_equals_the_offline_meter(tmp_path):
    """The child's running Wk comfort meter on one output column: the snapshot the child
    reports after its last drain equals RunningComfort fed the same column."""
    from flexride_ros.solver.comfort import RunningComfort

    names = output_names()
    n, i = 4000, names.index("accel_cg")
    _, y = synthetic(n, names)
    y[:, i] = 2.0 * np.sin(2 * np.pi * 5.0 * np.arange(n) / 1000.0)  # 5 Hz, in the Wk band
    out = OutputProcess(len(names), 2, comfort={"fs_hz": 1000.0, "index": i})
    assert out.comfort() is None  # nothing drained yet
    for k in range(n):
        out.put(k * 1_000_000, np.zeros(2), y[k])
    out.close()
    ref = RunningComfort(1000.0, "Wk")
    for v in y[:, i]:
        ref.update(float(v))
    got = out.comfort()
    assert got is not None and out.error == ""
    np.testing.assert_allclose(got, (ref.a_w, ref.mtvv, ref.vdv), rtol=1e-12)
    assert got[0] > 0.5


def test_child_death_is_reported_and_put_stops(tmp_path):
    """The child killed mid-run: every sink is reported failed (not at open), put() becomes a
    no-op (it never raises), close() returns and names the death."""
    names = output_names()
    got = []
    out = OutputProcess(
        len(names),
        2,
        record=_record_spec(tmp_path / "d.mcap", names),
        comfort={"fs_hz": 1000.0, "index": names.index("accel_cg")},
    )
    out.on_sink_error = lambda name, msg, at_open: got.append((name, msg, at_open))
    u, y = synthetic(400, names)
    for k in range(200):
        out.put(k * 1_000_000, u[k], y[k])
    for _ in range(200):  # until the child has opened its sinks and drained
        if out.consumed == 200:
            break
        time.sleep(0.05)
    os.kill(out.pid, signal.SIGKILL)
    for _ in range(200):
        if got:
            break
        time.sleep(0.05)
    for k in range(200, 400):
        out.put(k * 1_000_000, u[k], y[k])  # no exception, nothing written
    assert out.produced == 200
    out.close()
    assert sorted(n for n, _, _ in got) == ["comfort", "record"]
    assert all(not at_open and "died" in msg for _, msg, at_open in got), got
    assert "died" in out.error


def test_every_row_arrives_whole_through_a_small_fast_ring(tmp_path):
    """Publication ordering: rows written at the highest rate the child sustains into a
    64-row ring (each slot reused thousands of times) for ~3 s; every recorded value must be
    the one written for its step. A row read before it is complete, or a slot the parent
    reuses before the child has read it, shows up as a value of another step."""
    import struct

    names = output_names()
    cap, S = 64, len(STATIONS)
    i_b, i_p = names.index("bounce"), names.index("pitch")
    i_d = [names.index(f"deflection_{j}") for j in range(S)]
    out = OutputProcess(
        len(names),
        2,
        capacity=cap,
        period_s=0.0002,
        record=_record_spec(tmp_path / "o.mcap", names, compression="none"),
    )
    col = np.arange(len(names), dtype=float)
    u, y = np.empty(2), np.empty(len(names))
    k, t_end = 0, None
    while True:
        if out.backlog >= cap - 16:  # the producer here waits; the node never does
            time.sleep(0.0001)
            continue
        u[0], u[1] = k + 0.25, -float(k)
        np.multiply(col, 1e-3, out=y)
        y += 1e3 * k  # y[j] = 1000 k + j / 1000: exact in float64
        out.put(k, u, y)
        k += 1
        if t_end is None and out.consumed > 0:
            t_end = time.monotonic() + 3.0  # 3 s after the child started draining
        if t_end is not None and time.monotonic() > t_end:
            break
    out.close()
    assert out.error == "" and out.sink_errors == {}, (out.error, out.sink_errors)
    assert out.closed_report["consumed"] == k and k > 10_000, k
    seen = {"road/front": [], "road/rear": [], "bounce": [], "pitch": [], "deflection": []}
    for topic, t, raw in read_messages(tmp_path / "o.mcap", decode=False):
        name = topic.lstrip("/")
        if name not in seen:
            continue
        if name == "deflection":
            seen[name].append((t, struct.unpack_from(f"<{S}d", raw, len(raw) - 8 * S)))
        else:
            seen[name].append((t, struct.unpack_from("<d", raw, 4)[0]))
    steps = np.arange(k)
    for name, expected in (
        ("road/front", steps + 0.25),
        ("road/rear", -steps.astype(float)),
        ("bounce", 1e3 * steps + 1e-3 * i_b),
        ("pitch", 1e3 * steps + 1e-3 * i_p),
    ):
        t, v = (np.array(a) for a in zip(*seen[name]))
        np.testing.assert_array_equal(t, steps, err_msg=name)
        bad = np.flatnonzero(v != expected)
        assert bad.size == 0, (
            f"{name}: {bad.size} rows hold another step's value, first at step {bad[:1]}"
        )
    t, v = zip(*seen["deflection"])
    np.testing.assert_array_equal(np.array(t), steps)
    np.testing.assert_array_equal(
        np.array(v), 1e3 * steps[:, None] + 1e-3 * np.array(i_d)[None, :]
    )


@pytest.mark.parametrize("kind", ["eventfd", "pipe"])
def test_doorbell_counts_add_up_and_take_clears(kind):
    """ring(n) adds, take() returns the sum since the last take and 0 when nothing is waiting,
    for the eventfd and for the pipe fallback (non-Linux)."""
    from flexride_ros.recording.output_process import Doorbell

    if kind == "eventfd":
        if not hasattr(os, "eventfd"):
            pytest.skip("no eventfd here")
        bell = Doorbell()
        assert bell.eventfd
    else:
        r, w = os.pipe()
        bell = Doorbell.from_fds((r, w))
        assert not bell.eventfd
    try:
        assert bell.take() == 0
        for n in (1, 63, 64, 1000):
            assert bell.ring(n)
        assert bell.take() == 1128 and bell.take() == 0
    finally:
        bell.close()


def test_pipe_doorbell_carries_every_row(tmp_path, monkeypatch):
    """The whole parent/child protocol with the pipe fallback instead of an eventfd."""
    names = output_names()
    monkeypatch.delattr(os, "eventfd")
    n = 2000
    u, y = synthetic(n, names)
    out = OutputProcess(
        len(names),
        2,
        record=_record_spec(tmp_path / "p.mcap", names),
        capacity=256,
        period_s=0.002,
    )
    assert not out._bell.eventfd
    for k in range(n):
        while out.backlog >= 200:
            time.sleep(0.001)
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    assert out.error == "" and out.closed_report["consumed"] == n
    got = np.array([m.data for _, _, m in read_messages(tmp_path / "p.mcap", ["bounce"])])
    np.testing.assert_array_equal(got, y[:, names.index("bounce")])


def test_foxglove_sink_runs_in_the_child_and_its_open_failure_is_reported(tmp_path):
    """foxglove: served from the child on a free loopback port (opened, fed, closed without
    error); a spec the SDK refuses is an open failure of that sink only."""
    pytest.importorskip("foxglove")
    from flexride_ros.recording.foxglove_live import foxglove_spec

    names = output_names()
    spec = foxglove_spec(
        {"foxglove.mode": "serve", "foxglove.host": "127.0.0.1", "foxglove.port": 0},
        names,
        STATIONS.tolist(),
        n_inputs=2,
        rate_hz=1000.0,
    )
    u, y = synthetic(500, names)
    out = OutputProcess(
        len(names), 2, foxglove=spec, record=_record_spec(tmp_path / "f.mcap", names)
    )
    for k in range(500):
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    assert out.error == "" and out.sink_errors == {} and out.closed_report["consumed"] == 500
    bad = dict(spec, mode="nonsense")
    out = OutputProcess(
        len(names), 2, foxglove=bad, record=_record_spec(tmp_path / "g.mcap", names)
    )
    for k in range(10):
        out.put(k * 1_000_000, u[k], y[k])
    out.close()
    assert set(out.sink_errors) == {"foxglove"} and out.error == ""
    assert len(list(read_messages(tmp_path / "g.mcap", ["bounce"]))) == 10  # the others go on


_MSG_TOPICS = ["bounce", "beam_marker", "comfort", "/diagnostics"]


def _message(k: int, size: int = 64) -> bytes:
    """A distinct payload per k (the bytes are carried, not decoded)."""
    return k.to_bytes(8, "little") * (size // 8)


def test_messages_reach_the_file_through_the_channel(tmp_path):
    """Rows and published messages interleaved: every message is in the file on its channel,
    at its log_time, byte for byte, none dropped; the closing report counts them; a key
    that is not recorded is refused."""
    names = output_names()
    n = 2000
    u, y = synthetic(n, names)
    out = OutputProcess(
        len(names),
        2,
        record=_record_spec(tmp_path / "m.mcap", names, topics=_MSG_TOPICS, rate_hz=1000.0),
    )
    assert out.message_topics == ("beam_marker", "comfort", "/diagnostics")
    sent: dict[str, list] = {k: [] for k in out.message_topics}
    for k in range(n):
        t = k * 1_000_000
        out.put(t, u[k], y[k])
        if k % 33 == 0:
            assert out.put_message("beam_marker", t, _message(k, 1200))
            sent["beam_marker"].append((t, _message(k, 1200)))
        if k % 500 == 7:
            assert out.put_message("comfort", t + 1, _message(k))
            sent["comfort"].append((t + 1, _message(k)))
            assert out.put_message("/diagnostics", t + 2, _message(k, 3000))
            sent["/diagnostics"].append((t + 2, _message(k, 3000)))
    with pytest.raises(ValueError, match="'pitch' is not carried"):
        out.put_message("pitch", 0, b"")
    out.close()
    assert out.error == "" and out.sink_errors == {} and out.messages_dropped == 0
    assert out.closed_report["messages"] == {k: len(v) for k, v in sent.items()}
    got: dict[str, list] = {}
    for topic, t, raw in read_messages(tmp_path / "m.mcap", decode=False):
        got.setdefault(topic, []).append((t, raw))
    assert {k: got[k] for k in sent} == sent
    assert len(got["bounce"]) == n


def test_a_full_message_channel_drops_and_counts_and_never_blocks(tmp_path):
    """The child reads the channel once a second here; 300 messages of 64 kB sent at once
    overflow the socket buffer: send returns False without waiting, every drop is counted
    per topic, and the file holds exactly the messages that were queued, in order."""
    names = output_names()
    out = OutputProcess(
        len(names),
        2,
        period_s=1.0,
        record=_record_spec(tmp_path / "f.mcap", names, topics=_MSG_TOPICS),
    )
    u, y = synthetic(1, names)
    out.put(0, u[0], y[0])
    ok = [out.put_message("beam_marker", k, _message(k, 65536)) for k in range(300)]
    assert not all(ok) and any(ok)
    assert (
        out.message_drops
        == {"beam_marker": ok.count(False)}
        == {"beam_marker": out.messages_dropped}
    )
    out.close()
    kept = [t for _, t, _ in read_messages(tmp_path / "f.mcap", ["beam_marker"], decode=False)]
    assert kept == [k for k in range(300) if ok[k]]
    assert out.closed_report["messages"] == {"beam_marker": ok.count(True)}


def test_worker_fallback_carries_messages_and_drops_when_full(tmp_path):
    """The in-process worker (no child): messages reach the recorder through its bounded
    queue; a full queue drops and counts."""
    from flexride_ros.recording.output_process import open_sinks
    from flexride_ros.recording.output_worker import OutputWorker

    names = output_names()
    u, y = synthetic(10, names)
    sinks, closers = open_sinks(
        _record_spec(tmp_path / "w.mcap", names, topics=_MSG_TOPICS),
        None,
        lambda n, m: pytest.fail(m),
    )
    w = OutputWorker(len(names), sinks, period_s=10.0, message_capacity=5)  # drains only at close
    for k in range(10):
        w.put(k, u[k], y[k])
    ok = [w.put_message("/diagnostics", k, _message(k)) for k in range(8)]
    assert ok == [True] * 5 + [False] * 3 and w.message_drops == {"/diagnostics": 3}
    w.close()
    closers["record"]()
    got = [
        (t, raw)
        for _, t, raw in read_messages(tmp_path / "w.mcap", ["/diagnostics"], decode=False)
    ]
    assert got == [(k, _message(k)) for k in range(5)]


def test_message_channel_without_a_reader_drops():
    from flexride_ros.recording.message_channel import MessageChannel

    ch = MessageChannel(["a", "b"])
    assert ch.buffer_bytes > 64 * 1024
    ch.close_receiver()
    assert ch.send("b", 1, b"x") is False and ch.drops() == {"b": 1}
    with pytest.raises(ValueError, match="'c' is not carried"):
        ch.send("c", 1, b"x")
    ch.close()


def test_child_runs_below_the_node_from_its_first_instruction(tmp_path):
    """The child's start-up imports take a CPU for about a second: the parent lowers its
    priority at once (nice CHILD_NICE), before the child could do it itself, and every thread
    the child starts later has it too."""
    from flexride_ros.recording.output_process import CHILD_NICE

    names = output_names()
    t0 = time.monotonic()
    out = OutputProcess(len(names), 2, record=_record_spec(tmp_path / "n.mcap", names))
    try:
        nice_now = os.getpriority(os.PRIO_PROCESS, out.pid)
        started = time.monotonic() - t0
        threads = os.listdir(f"/proc/{out.pid}/task")
        assert nice_now >= CHILD_NICE, (nice_now, started)
        for _ in range(100):  # its threads, once it has opened the recording
            threads = os.listdir(f"/proc/{out.pid}/task")
            if len(threads) > 1:
                break
            time.sleep(0.05)
        nices = [os.getpriority(os.PRIO_PROCESS, int(t)) for t in threads]
        assert len(threads) > 1 and min(nices) >= CHILD_NICE, nices
        if os.getpriority(os.PRIO_PROCESS, 0) < CHILD_NICE:  # never lowered further than asked
            assert max(nices) == CHILD_NICE, nices
    finally:
        out.close()
    assert out.error == "" and out.sink_errors == {}
