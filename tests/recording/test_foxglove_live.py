"""FoxgloveLive: a real WebSocket client (``websockets``) subscribes on 127.0.0.1 and decodes
what it receives with mcap_ros2's decoder from the advertised ros2msg schema."""

from __future__ import annotations

import asyncio
import json
import struct
import time

import numpy as np
import pytest

from flexride_ros.recording import RecordingError
from flexride_ros.recording.foxglove_live import (
    SUBPROTOCOL,
    FoxgloveLive,
    foxglove_spec,
    open_foxglove,
)
from flexride_ros.recording.mcap_recorder import ros2msg_definition

foxglove = pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")
pytest.importorskip("websockets.exceptions")  # websockets 17 imports its submodules lazily

psutil = pytest.importorskip("psutil")


def full_model():
    """Paper vehicle with wheels, two seats and actuators (every kind of output)."""
    from flexride_ros.config import load_preset
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping, params_to_flat

    flat = params_to_flat(load_preset("paper"))
    for c in ("front", "rear"):
        flat.update(
            {
                f"wheels.{c}.mass": 40.0,
                f"wheels.{c}.tyre_stiffness": 2.0e5,
                f"wheels.{c}.tyre_damping": 100.0,
            }
        )
    flat.update({"output.seats": [1.0, 3.0], "actuators.enabled": True})
    model = build_model(params_from_mapping(flat))
    return model, discretize(model.system, model.outputs, 1e-3)


def run_rows(dm, n: int, seed: int = 3):
    from flexride_ros.solver.batch import simulate_batch

    road = np.cumsum(np.random.default_rng(seed).normal(0.0, 2e-4, n))
    m = dm.n_inputs if hasattr(dm, "n_inputs") else 4
    u = np.column_stack(
        [road, np.roll(road, 120)] + [30.0 * np.sin(np.arange(n) * 0.02)] * (m - 2)
    )
    y = simulate_batch(dm, u).outputs
    return np.arange(n, dtype=np.int64) * 1_000_000, u, y


def decoder(channel: dict):
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    schema = Schema(
        id=1,
        name=channel["schemaName"],
        encoding=channel["schemaEncoding"],
        data=channel["schema"].encode(),
    )
    return DecoderFactory().decoder_for(channel["encoding"], schema)


def listening(port: int) -> list[str]:
    return sorted(
        c.laddr.ip
        for c in psutil.Process().net_connections("all")
        if c.status == psutil.CONN_LISTEN and c.laddr.port == port
    )


async def connect(url: str, subscribe: list[str]):
    """Connect, read serverInfo + advertise, subscribe to ``subscribe`` (topic names).
    Returns ``(ws, {topic: channel}, {subscription id: topic})``.

    ``close_timeout`` 1 s: a server that is still streaming (the node's, the child's) does not
    answer the client's close frame, so ``ws.close()`` waits out the timeout (websockets'
    default 10 s) whatever the test checked; nothing here is about the closing handshake."""
    ws = await websockets.connect(
        url, subprotocols=[SUBPROTOCOL], max_size=None, close_timeout=1.0
    )
    assert ws.subprotocol == SUBPROTOCOL
    info = json.loads(await asyncio.wait_for(ws.recv(), 5))
    assert info["op"] == "serverInfo" and "time" in info["capabilities"]
    channels: dict[str, dict] = {}
    while True:
        msg = json.loads(await asyncio.wait_for(ws.recv(), 5))
        if msg["op"] == "advertise":
            channels.update({c["topic"]: c for c in msg["channels"]})
            break
    subs = {i + 1: t for i, t in enumerate(subscribe)}
    await ws.send(
        json.dumps(
            {
                "op": "subscribe",
                "subscriptions": [
                    {"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()
                ],
            }
        )
    )
    return ws, channels, subs


async def receive(ws, until, timeout_s: float = 20.0) -> dict[int, list[tuple[int, bytes]]]:
    """Binary messageData frames ``{subscription id: [(log_time ns, payload)]}`` until
    ``until(got)`` or the timeout."""
    got: dict[int, list[tuple[int, bytes]]] = {}
    deadline = time.monotonic() + timeout_s
    while not until(got) and time.monotonic() < deadline:
        try:
            m = await asyncio.wait_for(ws.recv(), max(0.05, deadline - time.monotonic()))
        except asyncio.TimeoutError:
            break
        if isinstance(m, (bytes, bytearray)) and m[0] == 0x01:  # messageData
            sub, t = struct.unpack_from("<IQ", m, 1)
            got.setdefault(sub, []).append((t, bytes(m[13:])))
    return got


def wait_subscribed(live: FoxgloveLive, topics: list[str], timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not all(live._ch[t.lstrip("/")].has_sinks() for t in topics):
        assert time.monotonic() < deadline, "subscription did not reach the server"
        time.sleep(0.01)


def test_client_on_loopback_receives_and_decodes_every_step():
    model, dm = full_model()
    N = 600
    t_ns, u, y = run_rows(dm, N)
    names = list(dm.output_names)
    live = FoxgloveLive(
        "serve",
        port=0,
        output_names=names,
        station_positions=model.stations.tolist(),
        n_inputs=4,
        comfort_fs_hz=1000.0,
        comfort_rate_hz=10.0,
    ).open()
    try:
        assert live.port and live.url == f"ws://127.0.0.1:{live.port}"
        assert listening(live.port) == ["127.0.0.1"]  # nothing else
        topics = [
            "/bounce",
            "/state",
            "/deflection",
            "/body_acceleration",
            "/road/used",
            "/actuator/rear",
            "/body_velocity",
            "/comfort",
            "/road/front",
        ]

        async def client():
            ws, channels, subs = await connect(live.url, topics)
            try:
                assert set(channels) == {"/" + t for t in live.topics}
                for t, typ in live.topics.items():
                    c = channels["/" + t]
                    assert (c["encoding"], c["schemaName"], c["schemaEncoding"]) == (
                        "cdr",
                        typ,
                        "ros2msg",
                    )
                    assert c["schema"] == ros2msg_definition(typ)
                await asyncio.get_running_loop().run_in_executor(
                    None, wait_subscribed, live, topics
                )
                live.write_rows(t_ns[:300], u[:300], y[:300])
                for k in range(300, N):
                    live.write(int(t_ns[k]), u[k], y[k])
                want = {i: (6 if t == "/comfort" else N) for i, t in subs.items()}
                got = await receive(
                    ws, lambda g: all(len(g.get(i, [])) >= n for i, n in want.items())
                )
                return channels, subs, got
            finally:
                await ws.close()

        channels, subs, got = asyncio.run(client())
    finally:
        live.close()
    dec = {sid: decoder(channels[t]) for sid, t in subs.items()}
    col = {n: y[:, i] for i, n in enumerate(names)}

    def msgs(topic):
        sid = next(i for i, t in subs.items() if t == topic)
        return [(t, dec[sid](p)) for t, p in got.get(sid, [])]

    bounce = msgs("/bounce")
    assert [t for t, _ in bounce] == t_ns.tolist()  # every step, in order
    np.testing.assert_array_equal([m.data for _, m in bounce], col["bounce"])
    state = msgs("/state")
    assert len(state) == N
    k = 417
    t, m = state[k]
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == divmod(int(t_ns[k]), 1_000_000_000)
    from flexride_ros.solver.model import state_joint_names

    assert list(m.name) == list(state_joint_names(names))
    assert {"bounce", "pitch", "eta_1", "wheel_front", "wheel_rear"} <= set(m.name)
    np.testing.assert_array_equal(m.position, [col[n][k] for n in m.name])
    np.testing.assert_array_equal(m.velocity, [col[f"{n}_velocity"][k] for n in m.name])
    d = msgs("/deflection")[k][1]
    assert d.layout.dim[0].label == "station" and d.layout.dim[0].size == len(model.stations)
    np.testing.assert_array_equal(
        d.data, [col[f"deflection_{i}"][k] for i in range(len(model.stations))]
    )
    a = msgs("/body_acceleration")[k][1]
    assert a.layout.dim[0].label == "point"
    np.testing.assert_array_equal(
        a.data, [col["accel_cg"][k], col["accel_seat_0"][k], col["accel_seat_1"][k]]
    )
    used = msgs("/road/used")[k][1]
    assert list(used.name) == ["front", "rear"]
    np.testing.assert_array_equal(used.position, u[k, :2])
    np.testing.assert_allclose(used.velocity, (u[k, :2] - u[k - 1, :2]) / 1e-3, rtol=1e-9)
    assert [m.data for _, m in msgs("/actuator/rear")] == u[:, 3].tolist()
    bv = msgs("/body_velocity")[k][1]
    assert list(bv.name) == ["front", "rear"] and len(bv.position) == 0 and len(bv.effort) == 0
    assert (bv.header.stamp.sec, bv.header.stamp.nanosec) == divmod(
        msgs("/body_velocity")[k][0], 10**9
    )
    np.testing.assert_array_equal(
        bv.velocity, [col["body_velocity_front"][k], col["body_velocity_rear"][k]]
    )
    assert [m.data for _, m in msgs("/road/front")] == u[:, 0].tolist()
    # comfort at 10 Hz of sim time: the running ISO meter on accel_cg up to that step
    from flexride_ros.solver.comfort import comfort_metrics

    comfort = msgs("/comfort")
    assert len(comfort) == 6  # 0.6 s at 10 Hz
    t_c, c = comfort[-1]
    kc = int(np.searchsorted(t_ns, t_c))
    ref = comfort_metrics(col["accel_cg"][: kc + 1], 1000.0, "Wk")
    assert c.layout.dim[0].label == "a_w,mtvv,vdv"
    np.testing.assert_allclose(c.data, [ref.a_w, ref.mtvv, ref.vdv], rtol=1e-9)
    assert listening(live.port) == []  # close stopped it


def test_same_cdr_bytes_as_the_mcap_recording(tmp_path):
    """The payloads served are byte for byte those the MCAP recorder writes."""
    pytest.importorskip("mcap")
    from flexride_ros.recording import McapRecorder, read_messages

    model, dm = full_model()
    t_ns, u, y = run_rows(dm, 40)
    names = list(dm.output_names)
    rec = McapRecorder(
        tmp_path / "r.mcap",
        output_names=names,
        dof_names=list(model.system.dof_names),
        station_positions=model.stations.tolist(),
        actuator_topics=True,
    ).open()
    for k in range(len(t_ns)):
        rec.record_step(int(t_ns[k]), u[k, 0], u[k, 1], y[k], (u[k, 2], u[k, 3]))
    rec.close()
    mcap = {}
    for topic, t, data in read_messages(tmp_path / "r.mcap", decode=False):
        mcap.setdefault("/" + topic, []).append((t, bytes(data)))
    live = FoxgloveLive(
        "serve", port=0, output_names=names, station_positions=model.stations.tolist(), n_inputs=4
    ).open()
    topics = sorted(mcap)
    assert set(topics) <= {"/" + t for t in live.topics}
    try:

        async def client():
            ws, _, subs = await connect(live.url, topics)
            try:
                await asyncio.get_running_loop().run_in_executor(
                    None, wait_subscribed, live, topics
                )
                live.write_rows(t_ns, u, y)
                got = await receive(
                    ws, lambda g: all(len(g.get(i, [])) >= len(t_ns) for i in subs)
                )
                return subs, got
            finally:
                await ws.close()

        subs, got = asyncio.run(client())
    finally:
        live.close()
    for sid, topic in subs.items():
        assert got[sid] == mcap[topic], topic


@pytest.mark.serial
def test_slow_client_loses_the_oldest_messages_not_the_newest(caplog):
    """What the SDK does with a client that does not read: per-client queue of
    ``message_backlog_size``; the oldest data messages are dropped, the newest arrive, in order.
    Serial: beside the parallel phase's load the 100 000 writes take long enough that the SDK
    closes the silent client (1005) instead."""
    names = ["bounce", "pitch", "deflection_mid"]
    live = FoxgloveLive(
        "serve", port=0, output_names=names, station_positions=[], message_backlog_size=64
    ).open()
    N = 100_000
    try:

        async def client():
            ws, _, subs = await connect(live.url, ["/bounce"])
            try:
                await asyncio.get_running_loop().run_in_executor(
                    None, wait_subscribed, live, ["/bounce"]
                )
                y = np.zeros(3)
                for k in range(N):  # the client reads nothing meanwhile
                    y[0] = k
                    live.write(k * 1_000_000, (0.0, 0.0), y)
                last = (N - 1) * 1_000_000
                return await receive(
                    ws, lambda g: bool(g.get(1)) and g[1][-1][0] == last, timeout_s=30.0
                )
            finally:
                await ws.close()

        got = asyncio.run(client())
    finally:
        live.close()
    times = [t for t, _ in got.get(1, [])]
    assert 0 < len(times) < N  # some were dropped
    assert live.slow_client_reports >= 1  # and it was said
    assert any("drops that client's oldest" in r.getMessage() for r in caplog.records)
    assert times == sorted(times)  # in order
    assert times[-1] == (N - 1) * 1_000_000  # the newest arrived


def test_old_subprotocol_name_is_refused_by_this_sdk():
    live = FoxgloveLive(
        "serve", port=0, output_names=["bounce", "pitch"], station_positions=[]
    ).open()
    try:

        async def old():
            async with websockets.connect(live.url, subprotocols=["foxglove.websocket.v1"]):
                pass

        with pytest.raises(websockets.exceptions.InvalidStatus, match="400"):
            asyncio.run(old())
    finally:
        live.close()


def test_errors_name_the_parameter():
    kw = dict(output_names=["bounce", "pitch"], station_positions=[])
    with pytest.raises(ValueError, match="foxglove.mode"):
        FoxgloveLive("bogus", **kw)
    with pytest.raises(ValueError, match="foxglove.port"):
        FoxgloveLive("serve", port=70000, **kw)
    with pytest.raises(ValueError, match="foxglove.host"):
        FoxgloveLive("serve", host="", **kw)
    first = FoxgloveLive("serve", port=0, **kw).open()
    try:
        with pytest.raises(RecordingError, match=f"foxglove.port {first.port}"):
            FoxgloveLive("serve", port=first.port, **kw).open()  # in use
    finally:
        first.close()
    acc = dict(output_names=["bounce", "pitch", "accel_cg"], station_positions=[])
    assert "comfort" in FoxgloveLive("off", comfort_fs_hz=1000.0, **acc).topics
    assert (
        "comfort" not in FoxgloveLive("off", comfort_fs_hz=200.0, **acc).topics
    )  # Wk disabled there
    off = FoxgloveLive("off", **kw)
    off.write(0, (0.0, 0.0), np.zeros(2))
    assert off.url is None and off.port is None
    off.close()


_CHILD = r"""
import json, sys, time
import numpy as np
from flexride_ros.recording.foxglove_live import open_foxglove
spec = json.loads(sys.stdin.readline())
sinks, closers, failed = {}, {}, []
live = open_foxglove(spec, sinks, closers, lambda n, m: failed.append((n, m)))
print(json.dumps({"port": live.port if live else None, "failed": failed}), flush=True)
names = spec["output_names"]
y = np.zeros(len(names))
k = 0
t0 = time.monotonic()
while time.monotonic() - t0 < 20:            # rows as the output child hands them (every 50 ms)
    for _ in range(50):
        y[names.index("bounce")] = 1e-3 * k
        sinks["foxglove"](k * 1_000_000, [0.0, 0.0], y)
        k += 1
    time.sleep(0.05)
closers["foxglove"]()
"""


def test_spec_from_node_parameters_and_a_child_process_sink():
    """``foxglove_spec`` (node parameters -> JSON) and ``open_foxglove`` in a child process,
    as the output process runs it: a client on 127.0.0.1 decodes bounce; the child listens
    on 127.0.0.1 only."""
    import subprocess
    import sys

    names = ["bounce", "pitch", "deflection_mid", "accel_cg"]
    assert foxglove_spec({"foxglove.mode": "off"}, names, [], n_inputs=2, rate_hz=1000.0) is None
    assert foxglove_spec({}, names, [], n_inputs=2, rate_hz=1000.0) is None
    with pytest.raises(ValueError, match="foxglove.port"):
        foxglove_spec(
            {"foxglove.mode": "serve", "foxglove.port": "80"}, names, [], n_inputs=2, rate_hz=1e3
        )
    with pytest.raises(ValueError, match="foxglove.mode"):
        foxglove_spec({"foxglove.mode": "on"}, names, [], n_inputs=2, rate_hz=1e3)
    spec = foxglove_spec(
        {"foxglove.mode": "serve", "foxglove.port": 0, "comfort.rate_hz": 2.0},
        names,
        [],
        n_inputs=2,
        rate_hz=1000.0,
    )
    assert spec["host"] == "127.0.0.1" and spec["comfort_fs_hz"] == 1000.0
    assert json.loads(json.dumps(spec)) == spec
    failed = []
    assert open_foxglove({**spec, "port": 70000}, {}, {}, lambda n, m: failed.append(n)) is None
    assert failed == ["foxglove"]
    p = subprocess.Popen(
        [sys.executable, "-c", _CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        p.stdin.write(json.dumps(spec) + "\n")
        p.stdin.flush()
        hello = json.loads(p.stdout.readline())
        assert hello["failed"] == [] and hello["port"]
        port = hello["port"]
        listen = [
            c.laddr.ip
            for c in psutil.Process(p.pid).net_connections("all")
            if c.status == psutil.CONN_LISTEN
        ]
        assert listen == ["127.0.0.1"]

        async def client():
            ws, channels, subs = await connect(f"ws://127.0.0.1:{port}", ["/bounce", "/comfort"])
            try:
                got = await receive(
                    ws, lambda g: len(g.get(1, [])) >= 200 and len(g.get(2, [])) >= 1
                )
                return channels, got
            finally:
                await ws.close()

        channels, got = asyncio.run(client())
    finally:
        p.kill()
        p.wait()
    dec = decoder(channels["/bounce"])
    vals = [(t, dec(b).data) for t, b in got[1]]
    assert len(vals) >= 200
    for t, v in vals:  # value = 1e-3 * step index
        assert v == pytest.approx(1e-3 * (t // 1_000_000), abs=1e-12)
    assert np.all(np.diff([t for t, _ in vals]) == 1_000_000)  # consecutive steps, none lost
    c = decoder(channels["/comfort"])(got[2][0][1])
    assert c.layout.dim[0].label == "a_w,mtvv,vdv" and list(c.data) == [0.0, 0.0, 0.0]  # accel 0


@pytest.mark.ros
@pytest.mark.slow
def test_node_serves_bounce_to_a_loopback_client():
    """While the sim node runs (``foxglove.mode: serve``, port 0), a client on 127.0.0.1
    decodes ``/bounce`` for consecutive steps; the node's processes listen on 127.0.0.1 only
    (the rerun / Foxglove sinks run in its output child)."""
    import re
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1]))
    from rosutil import NodeProcess, domain_id, have_rclpy

    if not have_rclpy():
        pytest.skip("rclpy not available")
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {"rate_hz": 1000, "duration": 60.0, "foxglove.mode": "serve", "foxglove.port": 0},
        domain_id(),
    )
    try:
        assert proc.wait_for_line("flexible model", 60), proc.text()
        node = psutil.Process(proc.proc.pid)

        def listeners() -> list[tuple[str, int]]:
            out = []
            for p in [node, *node.children(recursive=True)]:
                try:
                    out += [
                        (c.laddr.ip, c.laddr.port)
                        for c in p.net_connections("tcp")
                        if c.status == psutil.CONN_LISTEN
                    ]
                except psutil.Error:
                    pass
            return out

        deadline = time.monotonic() + 30
        port = None
        while port is None and time.monotonic() < deadline:
            for _ip, p in listeners():  # the Foxglove server answers the handshake
                try:

                    async def probe(p=p):
                        ws = await websockets.connect(
                            f"ws://127.0.0.1:{p}", subprotocols=[SUBPROTOCOL], open_timeout=2
                        )
                        await ws.close()

                    asyncio.run(probe())
                    port = p
                    break
                except Exception:
                    continue
            time.sleep(0.2)
        assert port, (listeners(), proc.text())
        assert {ip for ip, _ in listeners()} == {"127.0.0.1"}, listeners()

        async def client():
            ws, channels, subs = await connect(f"ws://127.0.0.1:{port}", ["/bounce"])
            try:
                return channels, await receive(ws, lambda g: len(g.get(1, [])) >= 500)
            finally:
                await ws.close()

        channels, got = asyncio.run(client())
    finally:
        rc = proc.stop()
    dec = decoder(channels["/bounce"])
    msgs = [(t, dec(b).data) for t, b in got[1]]
    assert len(msgs) >= 500
    assert np.all(np.diff([t for t, _ in msgs]) == 1_000_000)  # consecutive 1 kHz steps
    assert all(np.isfinite(v) and abs(v) < 0.5 for _, v in msgs)  # a bounce in m, not garbage
    assert any(v != 0.0 for _, v in msgs)
    assert rc == 0, proc.text()
    assert not re.search(r"foxglove.*(failed|disabled)", proc.text(), re.I), proc.text()


@pytest.mark.parametrize(
    "host, beyond",
    [
        ("127.0.0.1", False),
        ("127.5.0.9", False),
        ("localhost", False),
        ("::1", False),
        ("[::1]", False),
        ("0.0.0.0", True),
        ("::", True),
        ("192.0.2.7", True),
        ("myhost.example", True),
    ],
)
def test_a_bind_beyond_loopback_is_recognised(host, beyond):
    from flexride_ros.recording.foxglove_live import beyond_loopback

    assert beyond_loopback(host) is beyond
