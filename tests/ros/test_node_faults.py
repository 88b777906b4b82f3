"""Reliability of the ``flexride_sim`` node (issue 6, node side) and its actuator interface
(issue 5 item 3), with real rclpy processes over DDS and MCAP files read back.

Policy under test: the module docstring of ``flexride_ros/ros/sim_node.py``.
Each DDS test gets its own ROS_DOMAIN_ID (tests/rosutil.py).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import resource
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rosutil import (
    NodeProcess,
    TestClient,
    contiguous_steps,
    domain_id,
    first_deviation,
    free_port,
    have_rclpy,
)

pytestmark = pytest.mark.skipif(
    not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed"
)

RATE = 250
DT_NS = 1_000_000_000 // RATE
TOL = 1e-9
NODE = "flexride_sim"


def _model(overrides=None, rate=RATE):
    from flexride_ros.ros.messages import StateProjection
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping

    model = build_model(params_from_mapping(dict(overrides or {})))
    dm = discretize(model.system, model.outputs, 1.0 / rate)
    return dm, StateProjection(dm.output_names, model.outputs.Cq)


def _summary_numbers(out: str) -> dict[str, float]:
    m = re.search(
        r"flexride_sim: (\d+) steps \(([\d.]+) s sim time\) .* achieved ([\d.]+) Hz "
        r".* overruns (\d+)",
        out,
    )
    assert m, out
    return {
        "steps": int(m.group(1)),
        "sim_time_s": float(m.group(2)),
        "achieved_hz": float(m.group(3)),
        "overruns": int(m.group(4)),
    }


def _times(path, topics=None):
    from flexride_ros.recording.mcap_reader import read_messages

    # recorded names are fully qualified (/bounce): asked for and keyed by the relative name
    want = None if topics is None else ["/" + t.lstrip("/") for t in topics]
    out: dict[str, list[int]] = {}
    for topic, t, _ in read_messages(path, want, decode=False):
        out.setdefault(topic.lstrip("/"), []).append(t)
    return out


def _hogs(n: int, seconds: float) -> list[subprocess.Popen]:
    code = f"import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass\n"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]


# ----------------------------------------------------------------------------------------
# one topic-driven sim shared by the input tests
# ----------------------------------------------------------------------------------------


class TopicSim:
    def __init__(self) -> None:
        self.domain = domain_id()
        self.proc = NodeProcess(
            "flexride_ros.ros.sim_node",
            {
                "road.source": "topic",
                "rate_hz": RATE,
                "diagnostics.period": 0.25,
                "road.timeout": 0.5,
                "comfort.rate_hz": 0.0,
            },
            self.domain,
        )
        self.client = TestClient(self.domain)
        self.diag = self.client.watch_diagnostics()

    def publish(self, front: float, rear: float) -> None:
        from std_msgs.msg import Float64

        self.client.pub_front.publish(Float64(data=float(front)))
        self.client.pub_rear.publish(Float64(data=float(rear)))

    def latest_k(self) -> int:
        states, _, _, _ = self.client.snapshot()
        return max(states) if states else 0

    def wait_steps(self, n: int) -> None:
        target = self.latest_k() + n * DT_NS
        assert self.client.wait_for(
            lambda: self.client.states and max(self.client.states) >= target, 30
        ), self.proc.text()

    def wait_diag(self, pred, timeout=10.0):
        n0 = len(self.diag)
        ok = self.client.wait_for(lambda: any(pred(d) for d in self.diag[n0:]), timeout)
        return ok, (self.diag[-1] if self.diag else None)

    def mean_rate(self, windows: int = 6) -> float:
        """Mean achieved rate over the next ``windows`` diagnostics windows (one window alone
        can show a catch-up burst after a stall of the shared machine)."""
        n0 = len(self.diag)
        assert self.client.wait_for(lambda: len(self.diag) >= n0 + windows, 30)
        return float(
            np.mean([float(d[2]["achieved_rate_hz"]) for d in self.diag[n0 : n0 + windows]])
        )

    def check_exact(self, k_from: int) -> int:
        """The published state follows simulate_batch on the used inputs from k_from on."""
        dm, proj = _model()
        states, used, _, _ = self.client.snapshot()
        steps = contiguous_steps(states, used, DT_NS, k_from=k_from)
        assert len(steps) > 50, len(steps)
        assert first_deviation(dm, proj, states, used, steps, TOL) is None
        return len(steps)


@pytest.fixture(scope="module")
def tsim():
    s = TopicSim()
    try:
        assert s.proc.wait_for_line("flexible model", 60), s.proc.text()
        assert s.client.wait_for(lambda: bool(s.client.states), 30), s.proc.text()
        yield s
    finally:
        s.client.close()
        rc = s.proc.stop(signal.SIGINT)
        assert rc == 0, s.proc.text()


@pytest.mark.ros
@pytest.mark.serial
def test_bad_road_samples_rejected_held_counted(tsim):
    tsim.publish(0.01, -0.005)
    assert tsim.client.wait_for(
        lambda: any(u == (0.01, -0.005) for u in tsim.client.used.values()), 30
    )
    k0 = max(k for k, u in tsim.client.used.items() if u == (0.01, -0.005))
    bad = [math.nan, math.inf, -math.inf, 5.0, -1.5, 1e300]
    n0 = len(tsim.diag)
    for _ in range(10):
        for b in bad:
            tsim.publish(b, b)
            time.sleep(0.002)
    tsim.wait_steps(int(0.3 * RATE))
    _, used, _, _ = tsim.client.snapshot()
    after = [u for k, u in used.items() if k >= k0]
    assert len(after) > 0.25 * RATE
    assert all(u == (0.01, -0.005) for u in after), set(after)  # last good value held
    # 60 bad samples per topic were sent best effort: under load some may not arrive (all 60 are
    # counted on an idle machine); most must be, each one rejected
    ok, last = tsim.wait_diag(
        lambda d: (
            int(d[2].get("road_front_rejected", 0)) >= 30
            and int(d[2].get("road_rear_rejected", 0)) >= 30
        )
    )
    assert ok, last
    assert any(d[0] >= 1 and "input samples rejected" in d[1] for d in tsim.diag[n0:]), [
        d[:2] for d in tsim.diag[n0:]
    ]  # WARN
    out = tsim.proc.text()
    n_warn = out.count("road/front: rejected sample")
    assert 1 <= n_warn <= 3, out[-3000:]  # throttled (2 s)
    tsim.check_exact(k0 - 20 * DT_NS)  # state never corrupted


@pytest.mark.ros
@pytest.mark.serial
def test_burst_of_thousands_keeps_the_rate(tsim):
    k0 = tsim.latest_k()
    n = 5000
    t0 = time.monotonic()
    for i in range(n):
        tsim.publish(0.02 * i / n, -0.01 * i / n)
    burst_s = time.monotonic() - t0
    time.sleep(0.2)
    for _ in range(3):  # best effort may drop the burst's tail: the publisher goes on
        tsim.publish(0.02, -0.01)
        time.sleep(0.02)
    tsim.wait_steps(int(0.5 * RATE))
    _, used, _, _ = tsim.client.snapshot()
    k_last = max(used)
    assert used[k_last] == (0.02, -0.01)  # the newest sample is the one held
    # in between: samples of the burst, or the final ones (front and rear arrive independently:
    # a step can hold the final front with a burst rear, which failed this check once)
    bf = {round(0.02 * i / n, 12) for i in range(n)} | {0.02}
    br = {round(-0.01 * i / n, 12) for i in range(n)} | {-0.01}
    mid = [u for k, u in used.items() if k > k0 and u != (0.02, -0.01)]
    bad = [
        (a, b)
        for a, b in mid
        if not (
            (round(a, 12) in bf or a == used[k0][0]) and (round(b, 12) in br or b == used[k0][1])
        )
    ]
    assert not bad, (bad[:5], used[k0])
    states, used, _, _ = tsim.client.snapshot()
    steps = contiguous_steps(states, used, DT_NS, k_from=k0)
    assert (steps[-1] - steps[0]) // DT_NS + 1 == len(steps) > 0.5 * RATE
    tsim.check_exact(k0)
    rate = tsim.mean_rate()
    assert abs(rate - RATE) < 0.1 * RATE, (rate, burst_s)


@pytest.mark.ros
def test_rejected_parameters_leave_value_and_model_unchanged(tsim):
    k0 = tsim.latest_k()
    bad = [
        ("road.speed", "fast"),
        ("suspension.front.damping", "soft"),
        ("marker.exaggeration", True),
        ("road.max_abs", -1.0),
        ("actuators.timeout", 0.0),
        ("suspension.front.damping", -1.0),
        ("suspension.front.damping", math.nan),
        ("suspension.rear.damping", math.inf),
        ("model.structural_damping", -0.5),
        ("road.timeout", [1.0, 2.0]),
    ]
    names = sorted({n for n, _ in bad})
    before = tsim.client.get_parameters(NODE, names)
    for name, value in bad:
        res = tsim.client.set_parameters(NODE, {name: value})[0]
        assert not res.successful and res.reason, (name, value)
        assert name in res.reason or "type" in res.reason.lower(), (name, res.reason)
    assert tsim.client.get_parameters(NODE, names) == before
    # drive a varying road so the model check is not trivial; the old model still holds
    for i in range(60):
        tsim.publish(0.01 * math.sin(i / 5.0), 0.01 * math.cos(i / 7.0))
        time.sleep(0.01)
    tsim.wait_steps(50)
    assert tsim.check_exact(k0 - 10 * DT_NS) > 100  # stepping went on, same model
    assert tsim.proc.proc.poll() is None


@pytest.mark.ros
@pytest.mark.serial
def test_publisher_stop_restart_and_second_publisher(tsim):
    from std_msgs.msg import Float64

    # stop: no message for > road.timeout -> stale warning; the last sample is held; fixed rate
    for _ in range(3):
        tsim.publish(0.003, 0.004)
        time.sleep(0.02)
    time.sleep(0.1)
    k0 = tsim.latest_k()
    ok, last = tsim.wait_diag(lambda d: d[2].get("road_front_stale") == "True", 5)
    assert ok, last
    assert "stale" in last[1] and last[0] >= 1
    assert "road/front: no valid message" in tsim.proc.text()
    _, used, _, _ = tsim.client.snapshot()
    assert all(u == (0.003, 0.004) for k, u in used.items() if k > k0)
    rate = tsim.mean_rate()
    assert abs(rate - RATE) < 0.1 * RATE, rate
    # restart (a periodic publisher again; best effort may drop a single sample)
    for _ in range(10):
        tsim.publish(0.001, 0.002)
        time.sleep(0.02)
    ok, last = tsim.wait_diag(lambda d: d[2].get("road_front_stale") == "False", 5)
    assert ok, last
    assert "road/front: messages again" in tsim.proc.text()
    # a second publisher on the same topic
    p2 = tsim.client.node.create_publisher(Float64, "road/front", 10)
    try:
        ok, last = tsim.wait_diag(lambda d: d[2].get("road_front_publishers") == "2", 10)
        assert ok, last
        assert tsim.proc.wait_for_line("road/front: publisher count changed 1 -> 2", 5)
        p2.publish(Float64(data=0.0005))
        assert tsim.client.wait_for(
            lambda: any(u[0] == 0.0005 for u in tsim.client.used.values()), 30
        )
    finally:
        tsim.client.node.destroy_publisher(p2)
    assert tsim.proc.wait_for_line("road/front: publisher count changed 2 -> 1", 10), (
        tsim.proc.text()[-2000:]
    )


# ----------------------------------------------------------------------------------------
# actuators (issue 5 item 3) + rerun serve on loopback
# ----------------------------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except (OSError, IndexError, ValueError):
                continue
    return out


def _listening_tcp(pid: int) -> list[str]:
    """Local addresses (hex ip:port as in /proc/net/tcp*) of LISTEN sockets owned by pid
    or by its child processes (rerun runs in the node's output child process)."""
    inodes = set()
    for p in [pid] + _children(pid):
        try:
            fds = os.listdir(f"/proc/{p}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{p}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes.add(link[8:-1])
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for line in f.readlines()[1:]:
                cols = line.split()
                if cols[3] == "0A" and cols[9] in inodes:
                    out.append(cols[1])
    return out


@pytest.mark.ros
@pytest.mark.serial  # the held time is measured in wall time: a loaded CPU delays the first force
def test_actuator_step_force_matches_batch_and_times_out(tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from flexride_ros.recording.mcap_reader import read_messages
    from flexride_ros.solver.batch import simulate_batch

    path = tmp_path / "act.mcap"
    port = free_port()
    dom = domain_id()
    timeout = 0.2
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "road.source": "topic",
            "rate_hz": RATE,
            "actuators.enabled": True,
            "actuators.timeout": timeout,
            "diagnostics.period": 0.25,
            "record.path": str(path),
            "comfort.rate_hz": 0.0,  # below 413 Hz the Wk meter is off: comfort has its own test
            "rerun.mode": "serve",
            "rerun.url": f"rerun+http://127.0.0.1:{port}/proxy",
        },
        dom,
    )
    client = TestClient(dom)
    bvel = client.watch(
        JointState,
        "body_velocity",
        convert=lambda m: (
            tuple(m.name),
            (m.header.stamp.sec, m.header.stamp.nanosec),
            tuple(m.velocity),
        ),
    )
    diag = client.watch_diagnostics()
    try:
        assert proc.wait_for_line("flexible model", 60), proc.text()
        assert client.wait_for(lambda: len(bvel) > 20, 30), proc.text()
        # rerun serve listens on loopback only (the output child opens it within a few s)
        assert client.wait_for(
            lambda: any(a.endswith(f":{port:04X}") for a in _listening_tcp(proc.proc.pid)), 20
        ), _listening_tcp(proc.proc.pid)
        addrs = _listening_tcp(proc.proc.pid)
        assert all(
            a.startswith("0100007F:") or a.startswith("00000000000000000000000001000000:")
            for a in addrs
        ), addrs
        pub = client.node.create_publisher(Float64, "actuator/front", 10)
        assert client.wait_for(lambda: client.node.count_subscribers("actuator/front") >= 1, 10)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:  # a 2 kN step, 50 Hz messages, for 1 s
            pub.publish(Float64(data=2000.0))
            time.sleep(0.02)
        t_last = time.monotonic()
        assert client.wait_for(
            lambda: any(d[2].get("actuator_front_timeouts") == "1" for d in diag), 20
        ), diag[-1:]
        assert client.wait_for(
            lambda: any(
                d[2].get("actuator_front_active") == "False"
                and d[2].get("actuator_front_force_n") == "0"
                for d in diag
            ),
            20,
        )
        time.sleep(max(0.0, t_last + 0.5 - time.monotonic()))
        # the client has caught up with the steps under the force (it lags under load)
        assert client.wait_for(lambda: any(abs(d[0]) > 1e-3 for _, _, d in bvel), 20), len(bvel)
    finally:
        client.close()
        rc = proc.stop(signal.SIGINT)
    out = proc.text()
    assert rc == 0, out
    assert "actuator/front: no message for" in out, out[-2000:]
    # the recording: forces used, exact against simulate_batch with that force column
    msgs: dict[str, list] = {}
    for topic, t, m in read_messages(path):
        msgs.setdefault(topic.lstrip("/"), []).append((t, m.data if hasattr(m, "data") else m))
    n = len(msgs["bounce"])
    cols = ["road/front", "road/rear", "actuator/front", "actuator/rear"]
    assert all(len(msgs[c]) == n for c in cols)
    u = np.array([[msgs[c][i][1] for c in cols] for i in range(n)])
    f = u[:, 2]
    on = np.flatnonzero(f != 0.0)
    assert on.size and set(f[on]) == {2000.0} and np.all(u[:, 3] == 0.0)
    assert np.all(np.diff(on) == 1)  # one contiguous step
    held_s = on.size / RATE
    assert 1.0 + 0.5 * timeout < held_s < 1.0 + timeout + 0.25, (
        held_s
    )  # zero ~timeout after the last
    dm, _ = _model({"actuators.enabled": True}, rate=RATE)
    res = simulate_batch(dm, u)
    bounce = np.array([b for _, b in msgs["bounce"]])
    ib = dm.index("bounce")
    assert np.max(np.abs(res.outputs[:, ib] - bounce)) < TOL
    assert np.ptp(bounce[on[0] :]) > 1e-3  # the force moved the body
    # the published body_velocity = the batch outputs (aligned on the sequence)
    from rosutil import unmatched_in_order

    assert {names for names, _, _ in bvel} == {("front", "rear")}
    stamps = [sec * 10**9 + ns for _, (sec, ns), _ in bvel]
    assert all(b > a for a, b in zip(stamps, stamps[1:])) and stamps[0] > 0  # the steps' stamps
    ref = res.outputs[:, [dm.index("body_velocity_front"), dm.index("body_velocity_rear")]]
    got = np.array([d for _, _, d in bvel])
    # every message received is a step's pair, in step order (the client may lose some under
    # load: a contiguous alignment failed in a fresh clone's suite), and they show the force
    bad = unmatched_in_order(got, ref, TOL)
    assert bad is None, (bad, len(got), n, got[bad] if bad is not None else None)
    assert len(got) >= 20 and np.ptp(got[:, 0]) > 1e-3, (len(got), n, on[0])


#: the paper vehicle's 2 analytical bending modes (4 DOF): the node's stepper and the batch
#: solver agree on accel_cg to ~2e-13 relative there (bump road, 10 s); with the 16-mode
#: augmented default the stiff modes leave ~4e-6 relative (rounding), too coarse for the 1e-9
#: comparison below
PAPER_MODES = {"model.flexible_modes": 2, "model.basis": "analytical"}


@pytest.mark.ros
def test_comfort_snapshots_equal_the_offline_meter(tmp_path):
    """``comfort`` (2 Hz): snapshots of the running Wk metrics of accel_cg from step 0, metered
    in the output process: each equals RunningComfort offline after some step of the recorded
    run (1 kHz: the Wk meter needs >= 413 Hz), those a live subscriber receives and those the
    bag holds.  The node runs until the subscriber has seen the bump's (a 10 s run once ended
    before a loaded suite's subscriber had matched: 0 of 11 received)."""
    from std_msgs.msg import Float64MultiArray

    from flexride_ros.recording.mcap_reader import read_messages
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.comfort import RunningComfort

    path = tmp_path / "comfort.mcap"
    dom = domain_id()
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "road.source": "bump",
            "road.speed": 10.0,
            "road.bump.start": 40.0,
            "duration": 0.0,
            "rate_hz": 1000,
            "record.path": str(path),
            "comfort.rate_hz": 2.0,
            **PAPER_MODES,
        },
        dom,
    )
    client = TestClient(dom)
    comfort = client.watch(
        Float64MultiArray, "comfort", convert=lambda m: (m.layout.dim[0].label, tuple(m.data))
    )
    try:
        seen = client.wait_for(
            lambda: len(comfort) >= 3 and any(c[0] > 0.01 for _, c in comfort), 120
        )
    finally:
        client.close()
        rc = proc.stop(signal.SIGINT)
    assert rc == 0, proc.text()[-2000:]
    assert seen, (comfort, proc.text()[-2000:])
    msgs: dict[str, list] = {}
    for topic, _t, m in read_messages(path, ["/road/front", "/road/rear"]):
        msgs.setdefault(topic.lstrip("/"), []).append(m.data)
    u = np.c_[msgs["road/front"], msgs["road/rear"]]
    dm, _ = _model(PAPER_MODES, rate=1000)
    acc = simulate_batch(dm, u).outputs[:, dm.index("accel_cg")]
    rc_, ref = RunningComfort(1000, "Wk"), []
    for a in acc:
        rc_.update(float(a))
        ref.append((rc_.a_w, rc_.mtvv, rc_.vdv))
    ref = np.array(ref)
    recorded = [
        (m.layout.dim[0].label, tuple(m.data)) for _, _, m in read_messages(path, ["/comfort"])
    ]
    for snapshots in (comfort, recorded):
        assert len(snapshots) >= 3 and {lab for lab, _ in snapshots} == {"a_w,mtvv,vdv"}, snapshots
        for _, c in snapshots:
            assert np.min(np.max(np.abs(ref - np.array(c)), axis=1)) < 1e-9 * max(1.0, max(c)), c
        assert max(c[0] for _, c in snapshots) > 0.01  # the bump shook the body


# ----------------------------------------------------------------------------------------
# CPU hog, SIGINT, SIGKILL, full disk
# ----------------------------------------------------------------------------------------


@pytest.mark.ros
@pytest.mark.serial
def test_cpu_hog_overruns_counted_no_drift_sigint_finishes(tmp_path):
    """Busy loops on every core, and one certain stall: the node process stopped (SIGSTOP) for
    0.2 s.  The ~200 steps due meanwhile finish more than a period late: they must be counted
    as overruns in one episode; the stepping then catches up (sim time locked to wall time)."""
    path = tmp_path / "hog.mcap"
    proc = NodeProcess(
        "flexride_ros.ros.sim_node", {"record.path": str(path), "rate_hz": 1000}, domain_id()
    )
    assert proc.wait_for_line("flexible model", 60), proc.text()
    time.sleep(0.5)
    hogs = _hogs(4, 4.0)  # 4 busy loops on the 2 cores
    time.sleep(1.0)
    os.kill(proc.proc.pid, signal.SIGSTOP)
    time.sleep(0.2)
    os.kill(proc.proc.pid, signal.SIGCONT)
    for h in hogs:
        h.wait(timeout=30)
    time.sleep(1.0)  # let the stepping catch up
    rc = proc.stop(signal.SIGINT)
    out = proc.text()
    assert rc == 0, out
    s = _summary_numbers(out)
    m = re.search(r"overruns (\d+) in (\d+) episodes, longest (\d+) steps", out)
    assert m, out
    overruns, episodes, longest = map(int, m.groups())
    # steps due in [stop, continue - 1 ms] end after the continue: >= 199 in a row
    assert overruns >= 190 and longest >= 190 and 1 <= episodes <= overruns, m.group(0)
    assert s["achieved_hz"] > 0.99 * 1000  # sim time locked to wall time (catch-up)
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        assert make_reader(fh).get_summary() is not None  # SIGINT finished the file
    times = _times(path)
    # the last step may be computed (and recorded) while SIGINT shuts the context down under
    # its publish, before it is timed: the recording ends at the summary's sim time
    n = int(round(s["sim_time_s"] * 1000))
    assert s["steps"] in (n, n - 1) and n > 5000, s
    k = np.arange(n + 1, dtype=np.int64) * 1_000_000
    for topic in ("road/front", "road/rear", "bounce", "pitch", "state", "deflection"):
        t = np.array(times[topic])
        assert np.array_equal(t - t[0], k), topic  # log time (ROS clock) == start + k dt exactly


@pytest.mark.ros
def test_sigkill_of_the_node_the_output_process_still_finishes_the_mcap(tmp_path):
    """SIGKILL cannot be caught, but the bag is written by the node's output child process:
    it sees end of file on its stdin, drains the ring and finishes the bag (MCAP summary and
    metadata.yaml: a complete rosbag2 bag, no reindex needed). Nothing the node stepped
    before the kill is lost (/clock = the step stamps, the same as the recorded log_time)."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    from rosgraph_msgs.msg import Clock

    bag = tmp_path / "kill"
    path = bag / "kill_0.mcap"
    dom = domain_id()
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {"record.path": str(bag), "rate_hz": 1000, "publish_clock": True},
        dom,
    )
    client = TestClient(dom)
    last = [0]
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    client.node.create_subscription(
        Clock,
        "/clock",
        lambda m: last.__setitem__(0, m.clock.sec * 1_000_000_000 + m.clock.nanosec),
        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    try:
        assert proc.wait_for_line("flexible model", 60), proc.text()
        assert client.wait_for(lambda: last[0] > 0, 30)
        time.sleep(2.3)
        children = _children(proc.proc.pid)
        assert children, "no output child process"
        proc.proc.send_signal(signal.SIGKILL)
        assert proc.proc.wait(timeout=10) == -signal.SIGKILL
        t_kill = last[0]
        deadline = time.monotonic() + 30
        while any(os.path.exists(f"/proc/{c}") and not _zombie(c) for c in children):
            assert time.monotonic() < deadline, "output child did not finish"
            time.sleep(0.05)
    finally:
        client.close()
        proc.stop()
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None  # finished: summary and indexes written
    times = _times(path)
    b = np.array(times["bounce"])
    assert b.size > 100 and np.array_equal(b - b[0], np.arange(b.size, dtype=np.int64) * 1_000_000)
    for topic in ("road/front", "state", "deflection", "clock"):
        assert len(times[topic]) == b.size
    with Reader(bag) as r:  # metadata.yaml written at close
        assert {c.topic: c.msgcount for c in r.connections}["/bounce"] == b.size
        assert r.end_time - 1 == int(b[-1])
    lost = (t_kill - int(b[-1])) * 1e-9
    print(
        f"\nSIGKILL at sim t >= {(t_kill - b[0]) * 1e-9:.3f} s: bag finished, "
        f"last step {(b[-1] - b[0]) * 1e-9:.3f} s"
    )
    assert lost <= 0.0, lost  # every step published before the kill was recorded


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def _recording_disabled(diag):
    """The first /diagnostics report whose ``recording`` value says disabled, or None."""
    return next((d for d in diag if d[2].get("recording", "").startswith("disabled")), None)


def _flushed_bounce(path) -> int:
    """Bounce messages readable in a growing MCAP so far (0 before the first flush)."""
    try:
        return len(_times(path, ["bounce"]).get("bounce", []))
    except Exception:
        return 0


@contextlib.contextmanager
def _running_with_diagnostics(proc: NodeProcess, dom: int):
    """A test client watching /diagnostics beside ``proc``, once the node has started;
    client closed and node stopped on the way out."""
    client = TestClient(dom)
    diag = client.watch_diagnostics()
    try:
        assert proc.wait_for_line("flexible model", 60), proc.text()
        yield client, diag
    finally:
        client.close()
        proc.stop()


def _fsize_limit(nbytes: int):
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return limit


@pytest.mark.ros
def test_disk_full_mid_run_disables_recording_stepping_continues(tmp_path):
    """RLIMIT_FSIZE makes the MCAP writes fail (EFBIG, like ENOSPC) after ~1 s of data."""
    path = tmp_path / "full.mcap"
    dom = domain_id()
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {"record.path": str(path), "duration": 3.0, "diagnostics.period": 0.25},
        dom,
        preexec_fn=_fsize_limit(400_000),
    )
    with _running_with_diagnostics(proc, dom) as (client, diag):
        ok = client.wait_for(lambda: _recording_disabled(diag) is not None, 30)
        rc = proc.wait(timeout=30)
    out = proc.text()
    assert ok, (diag[-1:], out)
    d = _recording_disabled(diag)
    assert d[0] == 2 and "File too large" in d[2]["recording"], d  # level ERROR
    assert "failed and is disabled, stepping continues" in out, out
    # the 400 kB limit is below the output ring's size: the in-process fallback writes
    assert "output process unavailable" in out, out
    assert rc == 1 and _summary_numbers(out)["steps"] == 3000, out  # stepping went on
    assert "ERROR: record disabled" in out
    b = np.array(_times(path, ["bounce"])["bounce"])  # readable up to its last flush
    assert b.size > 100 and np.array_equal(b - b[0], np.arange(b.size, dtype=np.int64) * 1_000_000)


@pytest.mark.ros
def test_device_record_path_is_refused_at_start():
    """A device (here /dev/full) is never taken for the recording file: one line, exit 2.
    (A write failure while running is reported and stepping continues: the output child's
    death below, and the recorder's own ENOSPC test on /dev/full)."""
    proc = NodeProcess(
        "flexride_ros.ros.sim_node", {"record.path": "/dev/full", "duration": 1.0}, domain_id()
    )
    rc = proc.wait(timeout=60)
    out = proc.text()
    assert rc == 2, out
    assert "record.path = '/dev/full' is a device; give a regular file's name" in out, out


#: the run whose output child is killed: long enough that the kill falls mid-run even when the
#: child took most of 6 s to flush its first 200 rows (a fresh clone under load once did)
KILL_RUN_S = 12.0


@pytest.mark.ros
def test_output_process_killed_recording_disabled_stepping_continues(tmp_path):
    """The node's output child dies mid-run (SIGKILL): recording is reported disabled (log,
    /diagnostics ERROR, exit code 1), stepping goes on to the end, the MCAP written so far
    stays readable, and the summary lists neither it nor the .rrd as written (both unfinished)."""
    path, rrd = tmp_path / "dead.mcap", tmp_path / "dead.rrd"
    dom = domain_id()
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "record.path": str(path),
            "rerun.mode": "save",
            "rerun.path": str(rrd),
            "duration": KILL_RUN_S,
            "diagnostics.period": 0.25,
        },
        dom,
    )
    with _running_with_diagnostics(proc, dom) as (client, diag):
        # the child needs a few s to start (more on a fresh clone: .pyc compilation)
        assert client.wait_for(lambda: _flushed_bounce(path) > 200, 40), (
            diag[-1:],
            proc.text()[-2000:],
        )
        n_before = _flushed_bounce(path)
        children = _children(proc.proc.pid)
        assert len(children) == 1, children
        os.kill(children[0], signal.SIGKILL)
        # 30 s: the TestClient, also subscribed to 4 k msg/s, can lag seconds under load
        # (test_flood)
        ok = client.wait_for(lambda: _recording_disabled(diag) is not None, 30)
        rc = proc.wait(timeout=30)
    out = proc.text()
    assert ok, (diag[-1:], out[-2000:])
    d = _recording_disabled(diag)
    assert d[0] == 2 and "output process died" in d[2]["recording"], d
    assert rc == 1 and _summary_numbers(out)["steps"] == int(KILL_RUN_S * 1000), out[-2000:]
    b = np.array(_times(path, ["bounce"])["bounce"])  # readable up to its last flush
    assert b.size >= n_before and np.array_equal(
        b - b[0], np.arange(b.size, dtype=np.int64) * 1_000_000
    )
    from flexride_ros.recording.verify import verify_mcap, verify_rrd

    summary = _summary_line(out)
    assert (
        "files written: none." in summary and f"{path} failed: output process died" in summary
    ), summary
    assert f"{rrd} failed: output process died" in summary, summary
    assert verify_mcap(str(path)) is not None and (
        not rrd.exists() or verify_rrd(str(rrd)) is not None
    )


# ----------------------------------------------------------------------------------------
# a file reported as written is verified finished; a failed sink is reported when it fails
# (issue 13, item 9)
# ----------------------------------------------------------------------------------------


def _summary_line(out: str) -> str:
    return next(
        ln for ln in out.splitlines() if ln.startswith("flexride_sim: ") and " steps " in ln
    )


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One short node run recording a bag directory and an .rrd: (bag dir, .rrd, output)."""
    d = tmp_path_factory.mktemp("recorded")
    bag, rrd = d / "bag", d / "run.rrd"
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "record.path": str(bag),
            "rerun.mode": "save",
            "rerun.path": str(rrd),
            "duration": 1.0,
            "diagnostics.period": 0.25,
        },
        domain_id(),
    )
    rc = proc.wait(timeout=90)
    out = proc.text()
    assert rc == 0, out
    return bag, rrd, out


@pytest.mark.ros
def test_files_listed_as_written_are_verified_finished(recorded, tmp_path):
    """The summary lists the bag and the .rrd, and each passes the checks the node made
    before listing it: a copy broken in each way the checks know is refused, with its reason."""
    import shutil

    from flexride_ros.recording import verify as V

    bag, rrd, out = recorded
    assert f"files written: {bag}, {rrd}." in _summary_line(out), out
    mcap = bag / "bag_0.mcap"
    assert V.verify_record(str(bag), None) is None and V.verify_rrd(str(rrd)) is None
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        s = make_reader(f).get_summary()
    counts = {s.channels[c].topic: n for c, n in s.statistics.channel_message_counts.items()}
    assert (
        counts["/bounce"] == 1001 and V.verify_mcap(str(mcap), counts) is None
    )  # step 0 + 1000 steps
    assert "holds 1001 messages, 1002 were written" in V.verify_mcap(
        str(mcap), {**counts, "/bounce": 1002}
    )
    # a truncated MCAP (a killed writer: no summary, no footer)
    data = mcap.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    assert "not a finished MCAP file" in V.verify_mcap(str(tmp_path / "cut.mcap"))
    # a bag whose metadata.yaml is missing, unparsable or counts other messages
    for name, meta in (
        ("nometa", None),
        ("badyaml", "rosbag2_bagfile_information: [\n"),
        (
            "count",
            (bag / "metadata.yaml")
            .read_text()
            .replace(f"message_count: {s.statistics.message_count}\n", "message_count: 7\n", 1),
        ),
    ):
        b = tmp_path / name
        shutil.copytree(bag, b)
        if meta is None:
            (b / "metadata.yaml").unlink()
        else:
            (b / "metadata.yaml").write_text(meta)
        why = V.verify_record(str(b), None)
        assert why is not None and "metadata.yaml" in why, (name, why)
    assert "its files hold" in V.verify_record(str(tmp_path / "count"), None)
    # a truncated .rrd (no footer): rerun rrd verify refuses it
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(rrd.read_bytes()[: rrd.stat().st_size // 2])
    assert V.verify_rrd(str(cut)).startswith("rerun rrd verify failed: ")


def _tmpfs(path, size: str):
    """A tmpfs of ``size`` at ``path`` (root only; the test skips where mounting is refused)."""
    path.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode(errors='replace').strip()}")

    @contextlib.contextmanager
    def mounted():
        try:
            yield path
        finally:
            subprocess.run(["umount", "-l", str(path)], capture_output=True)

    return mounted()


@pytest.mark.ros
def test_rerun_disk_full_reported_when_it_happens_and_the_rrd_not_listed(tmp_path):
    """Rerun's file writer only logs a full disk (its first write, a few s into the run or
    later when the output child is behind, fills the 256 kB); the node sees it while running
    (log line, /diagnostics ERROR), stepping goes on, and after SIGINT the summary names the
    .rrd as failed, exit code 1."""
    with _tmpfs(tmp_path / "fs", "256k") as fs:
        rrd = fs / "run.rrd"
        dom = domain_id()
        proc = NodeProcess(
            "flexride_ros.ros.sim_node",
            {
                "rerun.mode": "save",
                "rerun.path": str(rrd),
                "duration": 120.0,
                "diagnostics.period": 0.25,
            },
            dom,
        )
        with _running_with_diagnostics(proc, dom) as (client, diag):
            ok = client.wait_for(
                lambda: any(d[0] == 2 and "rerun disabled" in d[1] for d in diag), 90
            )
            first = next(
                (int(d[2]["steps"]) for d in diag if d[0] == 2 and "rerun disabled" in d[1]), None
            )
            # stepping goes on: a later ERROR report with more steps than the first one
            assert client.wait_for(
                lambda: diag[-1][0] == 2 and int(diag[-1][2]["steps"]) > (first or 0), 10
            )
            rc = proc.stop(signal.SIGINT)
        out = proc.text()
    assert ok, (diag[-1:], out[-3000:])
    d = next(d for d in diag if d[0] == 2 and "rerun disabled" in d[1])
    assert "No space left on device" in d[1], d
    assert (
        "rerun (save) failed and is disabled, stepping continues: No space left on device" in out
    ), out
    summary = _summary_line(out)
    assert rc == 1 and _summary_numbers(out)["steps"] > int(d[2]["steps"]), out[
        -3000:
    ]  # reported before the end
    assert (
        "files written: none." in summary and f"{rrd} failed: No space left on device" in summary
    ), summary


@pytest.mark.ros
def test_rerun_serve_on_a_busy_port_reported_at_start(tmp_path):
    """Rerun's gRPC server reports a busy port only in its own log: the node refuses it at
    open (one error line, /diagnostics ERROR from the first report), steps on, exit code 1."""
    import socket

    with socket.socket() as squatter:
        squatter.bind(("127.0.0.1", 0))
        squatter.listen(1)
        port = squatter.getsockname()[1]
        dom = domain_id()
        proc = NodeProcess(
            "flexride_ros.ros.sim_node",
            {
                "rerun.mode": "serve",
                "rerun.url": f"rerun+http://127.0.0.1:{port}/proxy",
                "duration": 3.0,
                "diagnostics.period": 0.25,
            },
            dom,
        )
        with _running_with_diagnostics(proc, dom) as (client, diag):
            ok = client.wait_for(lambda: bool(diag), 30)
            rc = proc.wait(timeout=60)
        out = proc.text()
    assert ok, out
    why = f"cannot serve on 127.0.0.1:{port}: Address already in use"
    assert all(d[0] == 2 and why in d[1] for d in diag), diag[:2]
    assert f"rerun.mode = serve: {why}; rerun is disabled, stepping continues" in out, out
    assert out.index(why) < out.index("flexible model"), out  # at open, before stepping
    assert rc == 1 and _summary_numbers(out)["steps"] == 3000, (
        out
    )  # 3 s: the live client gets reports under load
    assert f"ERROR: rerun disabled: rerun.mode = serve: {why}" in _summary_line(out)


def test_with_message_info_gets_msg_and_info_under_both_executor_conventions():
    """Rclpy chooses the two-argument form from the signature; the SingleThreadedExecutor
    calls ``cb(msg, info)``, rclpy 7.1's EventsExecutor ``cb((msg, info))``: both arrive."""
    from rclpy.subscription import Subscription

    from flexride_ros.ros.node_main import with_message_info

    got = []
    cb = with_message_info(lambda m, info: got.append((m, info["received_timestamp"])))
    sub = Subscription.__new__(Subscription)
    sub.callback = cb  # rclpy's own signature inspection
    assert sub._callback_type is Subscription.CallbackType.WithMessageInfo
    cb("a", {"received_timestamp": 1})
    cb(("b", {"received_timestamp": 2}))
    assert got == [("a", 1), ("b", 2)]
