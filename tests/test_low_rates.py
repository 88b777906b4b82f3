"""The sim node at the lowest documented step rates (``rate_hz`` 1, 2, 5, 10; range [1, 10000]).

At these rates the ISO 2631-1 Wk comfort meter cannot be built (its 0.5-80 Hz band does not
fit below the Nyquist frequency; see :func:`flexride_ros.solver.comfort.low_rate_reason`):
it used to raise in the output child, which aborted and recorded nothing.  Here the node must
run its duration, exit 0, record every step in the MCAP (log time ``k / rate_hz``), and the
recording must read back and replay: the batch solver at ``dt = 1 / rate_hz`` over the
recorded road inputs gives the recorded bounce.  The four runs start at once (module fixture
``runs``, one DDS domain each): at these rates a node steps a few times in seconds of wall time.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rosutil import NodeProcess, TestClient, domain_id, have_rclpy

pytestmark = [pytest.mark.ros, pytest.mark.slow,
              pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed")]

TOL = 1e-9                  # m: replay of the recorded inputs, same discretisation, rounding only
#: duration (s) per rate: at least 4 steps, a few seconds of wall time
DURATION_S = {1: 4.0, 2: 3.0, 5: 2.0, 10: 2.0}
TOPICS = ("road/front", "road/rear", "bounce", "pitch", "state", "deflection")


def _read_mcap(path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None, "MCAP without summary (not finished)"
        for _schema, channel, message, ros in reader.iter_decoded_messages():
            out.setdefault(channel.topic.lstrip("/"), []).append((message.log_time, ros))   # /bounce -> bounce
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
            procs[rate_hz] = (NodeProcess("flexride_ros.ros.sim_node",
                                          {"rate_hz": rate_hz, "duration": duration, "record.path": str(path)},
                                          domain_id()), path)
        yield procs
    finally:
        for p, _ in procs.values():
            if p.proc.poll() is None:
                p.stop()


def test_low_rate_has_no_comfort_topic_and_nothing_non_finite(runs):
    """What the node should do when the meter cannot run: no ``comfort`` publisher (rather
    than a topic that is silent or carries NaN), and no non-finite ``comfort_*`` value in
    /diagnostics.  (First in this file: it runs while the ``runs`` nodes step.)"""
    from std_msgs.msg import Float64MultiArray
    rate_hz, duration = 2, 6.0
    dom = domain_id()
    client = TestClient(dom)
    p = None
    try:
        comfort = client.watch(Float64MultiArray, "comfort", convert=lambda m: list(m.data))
        diags = client.watch_diagnostics()
        p = NodeProcess("flexride_ros.ros.sim_node",
                        {"rate_hz": rate_hz, "duration": duration, "diagnostics.period": 0.5}, dom)
        assert p.wait_for_line("flexible model", 60), p.text()
        assert client.wait_for(lambda: len(diags) >= 2, 10.0), p.text()   # discovery is done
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
    dt_ns = 1_000_000_000 // rate_hz
    p, mcap_path = runs[rate_hz]
    rc = p.wait(timeout=60 + 2 * duration)
    out = p.text()
    assert rc == 0, out
    assert "Traceback" not in out and "Fatal Python error" not in out, out
    assert f"flexride_sim: {n_steps} steps" in out, out
    assert str(mcap_path) in out, out                     # listed as written
    # the comfort meter is off at this rate, said once, with the rate and the reason
    assert out.count(f"sample rate {rate_hz} Hz is too low for Wk") == 1, out

    msgs = _read_mcap(mcap_path)
    for topic in TOPICS:
        times = [t for t, _ in msgs[topic]]
        assert [t - times[0] for t in times] == [k * dt_ns for k in range(n_steps + 1)], (topic, times)

    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping
    model = build_model(params_from_mapping({}))           # the node's defaults
    dm = discretize(model.system, model.outputs, 1.0 / rate_hz)
    u = np.array([[f.data, r.data] for (_, f), (_, r) in zip(msgs["road/front"], msgs["road/rear"])])
    assert np.all(np.isfinite(u)) and np.ptp(u[:, 0]) > 1e-4   # a real road, not zeros
    bounce = np.array([m.data for _, m in msgs["bounce"]])
    pitch = np.array([m.data for _, m in msgs["pitch"]])
    assert np.all(np.isfinite(bounce)) and np.ptp(bounce) > 0.0
    res = simulate_batch(dm, u)
    np.testing.assert_allclose(res.outputs[:, dm.index("bounce")], bounce, rtol=0, atol=TOL)
    np.testing.assert_allclose(res.outputs[:, dm.index("pitch")], pitch, rtol=0, atol=TOL)
