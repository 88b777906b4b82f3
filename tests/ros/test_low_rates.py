"""The sim node at the lowest documented step rates (``rate_hz`` 1, 2, 5, 10; range [1, 10000]),
and at rates whose period is not a whole number of ns (3 and 60 Hz: step ``k`` is due and
stamped at ``floor(k * 1e9 / rate_hz)`` ns from the first, so the stamps never drift).

At these rates the ISO 2631-1 Wk comfort meter cannot be built (its 0.5-80 Hz band does not
fit below the Nyquist frequency; see :func:`flexride_ros.solver.comfort.low_rate_reason`):
it used to raise in the output child, which aborted and recorded nothing.  Here the node must
run its duration, exit 0, record every step in the MCAP (log time ``floor(k * 1e9 / rate_hz)`` ns),
and the recording must read back and replay: the batch solver at ``dt = 1 / rate_hz`` over the
recorded road inputs gives the recorded bounce.  The four runs start at once (module fixture
``runs``, one DDS domain each): at these rates a node steps a few times in seconds of wall time.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from rosutil import NodeProcess, TestClient, domain_id, have_rclpy

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed"),
]

TOL = 1e-9  # m: replay of the recorded inputs, same discretisation, rounding only
#: duration (s) per rate: at least 4 steps, a few seconds of wall time
DURATION_S = {1: 4.0, 2: 3.0, 3: 2.0, 5: 2.0, 10: 2.0, 60: 1.0}
TOPICS = ("road/front", "road/rear", "bounce", "pitch", "state", "deflection")


def _read_mcap(path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None, "MCAP without summary (not finished)"
        for _schema, channel, message, ros in reader.iter_decoded_messages():
            out.setdefault(channel.topic.lstrip("/"), []).append(
                (message.log_time, ros)
            )  # /bounce -> bounce
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The four low-rate runs, started at once in their own domains (each lasts seconds of
    wall time doing almost nothing): ``{rate_hz: (NodeProcess, mcap path)}``; a test waits
    for its own run.  Started before the first test of this file, so they run beside it."""
    tmp = tmp_path_factory.mktemp("low_rates")
    procs: dict[int, tuple[NodeProcess, object]] = {}
    try:
        for rate_hz, duration in sorted(DURATION_S.items()):
            path = tmp / f"rate{rate_hz}.mcap"
            # the default road (ISO 8608 class C) and the default comfort topic (comfort.rate_hz 2)
            procs[rate_hz] = (
                NodeProcess(
                    "flexride_ros.ros.sim_node",
                    {"rate_hz": rate_hz, "duration": duration, "record.path": str(path)},
                    domain_id(),
                ),
                path,
            )
        yield procs
    finally:
        for p, _ in procs.values():
            if p.proc.poll() is None:
                p.stop()


def test_low_rate_has_no_comfort_topic_and_nothing_non_finite(runs):
    """What the node should do when the meter cannot run: no ``comfort`` publisher (rather
    than a topic that is silent or carries NaN), and no non-finite ``comfort_*`` value in
    /diagnostics.  First in this file: it runs while the ``runs`` nodes step."""
    from std_msgs.msg import Float64MultiArray

    rate_hz, duration = 2, 6.0
    dom = domain_id()
    client = TestClient(dom)
    p = None
    try:
        comfort = client.watch(Float64MultiArray, "comfort", convert=lambda m: list(m.data))
        diags = client.watch_diagnostics()
        p = NodeProcess(
            "flexride_ros.ros.sim_node",
            {"rate_hz": rate_hz, "duration": duration, "diagnostics.period": 0.5},
            dom,
        )
        assert p.wait_for_line("flexible model", 60), p.text()
        assert client.wait_for(lambda: len(diags) >= 2, 10.0), p.text()  # discovery is done
        publishers = client.node.count_publishers("/comfort")
        rc = p.wait(timeout=60 + 2 * duration)
        assert rc == 0, p.text()
    finally:
        if p is not None and p.proc.poll() is None:
            p.stop()
        client.close()
    assert all(math.isfinite(v) for vals in comfort for v in vals), comfort[:3]
    for _level, _msg, kv in diags:
        for key, value in kv.items():
            if key.startswith("comfort"):
                assert value.lower() not in ("nan", "inf", "-inf"), (key, value)
    assert publishers == 0, f"{publishers} comfort publisher(s) at rate_hz {rate_hz}"


@pytest.mark.parametrize("rate_hz", sorted(DURATION_S))
def test_low_rate_runs_and_records(runs, rate_hz):
    duration = DURATION_S[rate_hz]
    n_steps = int(round(duration * rate_hz))
    p, mcap_path = runs[rate_hz]
    rc = p.wait(timeout=60 + 2 * duration)
    out = p.text()
    assert rc == 0, out
    assert "Traceback" not in out and "Fatal Python error" not in out, out
    assert f"flexride_sim: {n_steps} steps" in out, out
    assert str(mcap_path) in out, out  # listed as written
    # the comfort meter is off at this rate, said once, with the rate and the reason
    assert out.count(f"sample rate {rate_hz} Hz is too low for Wk") == 1, out

    msgs = _read_mcap(mcap_path)
    for topic in TOPICS:
        times = [t for t, _ in msgs[topic]]
        assert [t - times[0] for t in times] == [
            k * 1_000_000_000 // rate_hz for k in range(n_steps + 1)
        ], (topic, times)
    # the sim time of each step is recoverable: the message sequence is k, rate_hz recorded
    import json

    from mcap.reader import make_reader

    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        seqs: dict[str, list[int]] = {}
        for _, channel, message in reader.iter_messages():
            seqs.setdefault(channel.topic.lstrip("/"), []).append(message.sequence)
        f.seek(0)
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert all(seqs[topic] == list(range(n_steps + 1)) for topic in TOPICS), {
        t: seqs[t][:5] for t in TOPICS
    }
    assert json.loads(meta["flexride.recording"]["rate_hz"]) == rate_hz

    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping

    model = build_model(params_from_mapping({}))  # the node's defaults
    dm = discretize(model.system, model.outputs, 1.0 / rate_hz)
    u = np.array(
        [[f.data, r.data] for (_, f), (_, r) in zip(msgs["road/front"], msgs["road/rear"])]
    )
    assert np.all(np.isfinite(u)) and np.ptp(u[:, 0]) > 1e-4  # a real road, not zeros
    bounce = np.array([m.data for _, m in msgs["bounce"]])
    pitch = np.array([m.data for _, m in msgs["pitch"]])
    assert np.all(np.isfinite(bounce)) and np.ptp(bounce) > 0.0
    res = simulate_batch(dm, u)
    np.testing.assert_allclose(res.outputs[:, dm.index("bounce")], bounce, rtol=0, atol=TOL)
    np.testing.assert_allclose(res.outputs[:, dm.index("pitch")], pitch, rtol=0, atol=TOL)


@pytest.mark.parametrize("rate_hz", [3, 60])
def test_a_recording_at_a_rate_that_is_not_whole_ns_replays_at_its_rate(runs, rate_hz, tmp_path):
    """``flexride simulate --road REC`` without ``--rate`` steps at the recorded ``rate_hz``
    (its stamps are floor(k * 1e9 / rate_hz) ns apart, 1 ns jitter) and reproduces the
    recorded bounce to rounding; ``--rate 1000`` replays at 1 kHz and says so."""
    import subprocess
    import sys

    p, mcap_path = runs[rate_hz]
    assert p.wait(timeout=60 + 2 * DURATION_S[rate_hz]) == 0, p.text()
    bounce = np.array([m.data for _, m in _read_mcap(mcap_path)["bounce"]])
    out = tmp_path / "replay.npz"
    cmd = [
        sys.executable,
        "-m",
        "flexride_ros.cli",
        "simulate",
        "--road",
        str(mcap_path),
        "--outputs",
        "bounce",
    ]
    r = subprocess.run(cmd + ["--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert f"at {rate_hz} Hz" in r.stderr and "replaying at" not in r.stderr, r.stderr
    replay = np.load(out)
    np.testing.assert_allclose(replay["bounce"], bounce, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.diff(replay["time"]), 1.0 / rate_hz, rtol=1e-12)
    r = subprocess.run(
        cmd + ["--rate", "1000", "--out", str(tmp_path / "r1k.npz")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert f"was recorded at rate_hz {rate_hz}; replaying at --rate 1000" in r.stderr, r.stderr


def test_the_road_node_plays_a_recording_at_its_recorded_rate(runs):
    """The road node given the 60 Hz recording and no road.rate_hz publishes at 60 Hz (the
    recorded rate_hz; its default is 1000 Hz): about 60 samples in 1 s of road, not 1000."""
    p, mcap_path = runs[60]
    assert p.wait(timeout=60 + 2 * DURATION_S[60]) == 0, p.text()
    road = NodeProcess(
        "flexride_ros.ros.road_node",
        {"road.source": "mcap", "road.file": str(mcap_path), "road.duration": 1.0},
        domain_id(),
    )
    assert road.wait(timeout=60) == 0, road.text()
    assert "road mcap at 60 Hz, 1 s" in road.text(), road.text()
    n = int(re.search(r"published (\d+) samples per topic", road.text()).group(1))
    assert 55 <= n <= 62, road.text()
