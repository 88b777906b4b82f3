"""A road-topic flood must not starve /diagnostics, the stepping or stale detection (issue 13,
item 4).

``FLOOD_PROCS`` publisher processes per road topic (``FLEXRIDE_FLOOD_PROCS``, default 1;
rclpy, best effort like the node's sensor-data subscription, publishing one pre-serialized
CDR message as bytes, a third of the cost of a ``Float64`` publish) aim at ``FLOOD_HZ``
messages/s per topic for ``FLOOD_S`` s.  While they run, an outside monitor (a process of
its own that subscribes to /diagnostics only, reliable with depth 10 as a diagnostic
aggregator) must receive every report, every gap <= 2 x ``diagnostics.period``, and the node
must keep stepping at its rate.  Then the rear flood stops while the front one goes on: the
monitor must see road/rear reported stale within the documented bound ``road.timeout +
diagnostics.period`` (sim_node module docstring), measured from the rear publishers' last
publish (CLOCK_MONOTONIC is shared by processes).

The achieved publish rates are printed (``pytest -s``; figures in
docs/measurements.md, "Road-topic flood and output checks").  A flood short of ``FLOOD_HZ`` because
other processes took the publishers' CPU (2 shared cores) makes the test xfail with the figures,
after every assertion on the node has passed; a publisher too slow with a whole core fails it.
"""

from __future__ import annotations

import os
import subprocess
import time

import pytest
from rosutil import PYTHON, REPO, NodeProcess, domain_id, have_rclpy, ros_env

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed"),
]

FLOOD_HZ = 20_000  # per topic (issue 13: 20 k msg/s on both road topics)
FLOOD_PROCS = int(os.environ.get("FLEXRIDE_FLOOD_PROCS", "1"))  # publisher processes per topic
#: what the test needs to call it a flood at all (5 x the node's rate); whether FLOOD_HZ was
#: reached is judged at the end (see STARVED_CPU)
MIN_FLOOD_HZ = 5_000
FLOOD_S = 10.0
PERIOD_S = 0.5  # diagnostics.period
TIMEOUT_S = 1.0  # road.timeout
#: a publisher behind its schedule publishes flat out; below this CPU share (of one core) it
#: was descheduled in favour of other processes (starved), not too slow
STARVED_CPU = 0.9
#: allowed on top of the stale bound: the diagnostics thread's wake-up jitter and the report's
#: delivery to the monitor (both a few ms when nothing is starved; docs/measurements.md,
#: "Road-topic flood and output checks")
JITTER_S = 0.1

#: ``python -c`` publisher: argv topic, rate (msg/s), duration (s), start (CLOCK_MONOTONIC s);
#: publishes from ``start`` on, to an absolute schedule in bursts of up to 200; prints
#: ``sent <n> in <s> s, last at <monotonic s>, cpu <process CPU s while publishing> s`` when done
FLOOD_PUB = (
    r"""
import sys, time
import rclpy
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64
topic, rate, dur, start = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
rclpy.init()
node = rclpy.create_node("flood")
pub = node.create_publisher(Float64, topic, qos_profile_sensor_data)
raw = serialize_message(Float64(data=0.001))     # the same CDR bytes every time
publish = pub.publish
time.sleep(max(0.0, start - time.monotonic()))
n, t0, c0 = 0, time.monotonic(), time.process_time()
while True:
    now = time.monotonic()
    if now - t0 >= dur:
        break
    due = int((now - t0) * rate)
    if n >= due:
        time.sleep(min(0.002, (n + 1 - due) / rate))
        continue
    k = min(200, due - n)
    for _ in range(k):
        publish(raw)
    n += k
last = time.monotonic()
print(f"sent {n} in {last - t0:.3f} s, last at {last:.6f}, """
    r"""cpu {time.process_time() - c0:.3f} s", flush=True)
node.destroy_node()
rclpy.shutdown()
"""
)


#: ``python -c`` outside monitor: a process of its own that subscribes to /diagnostics only
#: (reliable, depth 10) and prints one line per report: ``diag <callback CLOCK_MONOTONIC s>
#: <DDS receive CLOCK_REALTIME s> <report_seq> <road_rear_stale> <values as key=value;...>``
MONITOR = (
    r"""
import sys, time
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from flexride_ros.ros.node_main import with_message_info
rclpy.init()
node = rclpy.create_node("flood_monitor")
def on_diag(m, info):
    kv = {k.key: k.value for k in m.status[0].values}
    print("diag", f"{time.monotonic():.6f}", f"{info['received_timestamp'] * 1e-9:.6f}",
          ";".join(f"{k}={v}" for k, v in kv.items() if "=" not in k + v and ";" not in k + v), """
    r"""flush=True)
qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(DiagnosticArray, "/diagnostics", with_message_info(on_diag), qos)
print("monitor ready", flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
rclpy.try_shutdown()
"""
)


def _arrivals(text: str) -> list[tuple[float, float, dict]]:
    """The monitor's ``(callback monotonic s, DDS receive wall s, {key: value})`` lines."""
    out = []
    for ln in text.splitlines():
        if ln.startswith("diag "):
            _, t, rx, kv = ln.split(" ", 3)
            out.append((float(t), float(rx), dict(p.split("=", 1) for p in kv.split(";"))))
    return out


def _wait(predicate, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def _floods(topic: str, duration_s: float, start: float, domain: int) -> list[subprocess.Popen]:
    return [
        subprocess.Popen(
            [
                PYTHON,
                "-c",
                FLOOD_PUB,
                topic,
                str(FLOOD_HZ / FLOOD_PROCS),
                str(duration_s),
                str(start),
            ],
            cwd=str(REPO),
            env=ros_env(domain),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for _ in range(FLOOD_PROCS)
    ]


def _sent(procs: list[subprocess.Popen], timeout: float) -> tuple[float, float, float]:
    """``(msg/s over the group, last publish CLOCK_MONOTONIC s, CPU share of the busiest
    publisher (1 = a whole core))`` once all of ``procs`` ended."""
    n, dur, last, cpu = 0, 0.0, 0.0, 0.0
    for p in procs:
        out = p.communicate(timeout=timeout)[0]
        lines = [ln for ln in out.splitlines() if ln.startswith("sent ")]
        assert lines, out
        f = lines[-1].replace(",", "").split()
        n, dur, last = n + int(f[1]), max(dur, float(f[3])), max(last, float(f[7]))
        cpu = max(cpu, float(f[9]) / float(f[3]))
    return n / dur, last, cpu


@pytest.mark.serial
def test_flood_keeps_diagnostics_stepping_and_stale_detection():
    dom = domain_id()
    monitor = NodeProcess("", {}, dom, cmd=[PYTHON, "-c", MONITOR])
    node = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "road.source": "topic",
            "rate_hz": 1000,
            "duration": 60.0,
            "diagnostics.period": PERIOD_S,
            "road.timeout": TIMEOUT_S,
        },
        dom,
    )
    floods: list[subprocess.Popen] = []

    def rear_stale_seen() -> bool:
        return any(
            kv.get("road_rear_stale") == "True"
            for t, _, kv in _arrivals(monitor.text())
            if t > t_rear_last
        )

    try:
        assert monitor.wait_for_line("monitor ready", 30), monitor.text()
        assert node.wait_for_line("flexible model", 60), node.text()
        assert _wait(lambda: len(_arrivals(monitor.text())) >= 2, 15.0), (
            node.text(),
            monitor.text(),
        )
        start = time.monotonic() + 1.5  # publishers' start-up and discovery
        front = _floods("road/front", FLOOD_S + 3.0, start, dom)
        rear = _floods("road/rear", FLOOD_S, start, dom)
        floods = front + rear
        rate_rear, t_rear_last, cpu_rear = _sent(rear, FLOOD_S + 30)
        # the front flood still runs: wait until the monitor sees road/rear reported stale
        assert _wait(rear_stale_seen, 3 * (TIMEOUT_S + PERIOD_S)), (node.text(), monitor.text())
        rate_front, _, cpu_front = _sent(front, 30)
        assert node.proc.poll() is None, node.text()
    finally:
        for f in floods:
            if f.poll() is None:
                f.kill()
                f.wait(timeout=5)
        node.stop()
        monitor.stop()
    diag = _arrivals(monitor.text())
    load1 = os.getloadavg()[0]
    flood = [a for a in diag if start + 1.0 < a[0] <= t_rear_last]  # both floods running
    gaps = [b[0] - a[0] for a, b in zip(flood, flood[1:])]
    rx_gaps = [b[1] - a[1] for a, b in zip(flood, flood[1:])]
    # node side: each report carries its sequence number and CLOCK_MONOTONIC when made
    seq = [int(kv["report_seq"]) for _, _, kv in flood]
    made = [float(kv["report_monotonic_s"]) for _, _, kv in flood]
    made_count, span = seq[-1] - seq[0], made[-1] - made[0]
    made_gaps = [(b - a) / (sb - sa) for a, b, sa, sb in zip(made, made[1:], seq, seq[1:])]
    lost = made_count - (len(flood) - 1)
    first_stale = next(
        (t, kv) for t, _, kv in diag if t > t_rear_last and kv.get("road_rear_stale") == "True"
    )
    stale_made = float(first_stale[1]["report_monotonic_s"]) - t_rear_last
    stale_seen = first_stale[0] - t_rear_last
    # stepping keeps real time over the flood (late steps are caught up, none is skipped)
    steps = [int(kv["steps"]) for _, _, kv in flood]
    step_rate = (steps[-1] - steps[0]) / (made[-1] - made[0])
    rx = [int(kv["road_front_messages"]) for _, _, kv in flood]
    rx_rate = (rx[-1] - rx[0]) / (made[-1] - made[0])
    queue_ms = max(float(kv["road_front_queue_max_ms"]) for _, _, kv in flood)
    late_p99_ms = max(float(kv["lateness_p99_ms"]) for _, _, kv in flood)  # worst window
    on_time = float(flood[-1][2]["on_time_pct"])  # since the start
    print(
        f"\nflood ({FLOOD_PROCS} process(es) per topic, aim {FLOOD_HZ} msg/s): "
        "published road/front "
        f"{rate_front:.0f} msg/s, road/rear {rate_rear:.0f} msg/s; "
        f"node handled road/front {rx_rate:.0f} msg/s, "
        f"receive-to-handling max {queue_ms:.1f} ms; stepping {step_rate:.1f} Hz "
        f"(lateness p99 <= {late_p99_ms:.2f} ms, "
        f"{on_time:.1f} % on time); {made_count} reports made in "
        f"{span:.2f} s (mean gap {span / made_count:.3f} s, max {max(made_gaps):.3f} s), "
        f"{len(flood) - 1} received, "
        f"{lost} lost; monitor gaps max {max(gaps):.3f} s (callback), "
        f"{max(rx_gaps):.3f} s (DDS receive), period "
        f"{PERIOD_S} s; stale made {stale_made:.3f} s, "
        f"seen {stale_seen:.3f} s after the last rear message "
        f"(bound {TIMEOUT_S + PERIOD_S} s); "
        f"publishers' CPU {cpu_front:.0%} / {cpu_rear:.0%} of a core, "
        f"load average {load1:.1f}"
    )
    assert rate_front >= MIN_FLOOD_HZ and rate_rear >= MIN_FLOOD_HZ, (rate_front, rate_rear)
    assert abs(step_rate - 1000) <= 0.02 * 1000, step_rate
    # the node: a report every period, none delayed (the diagnostics thread is not starved) ...
    assert abs(span / made_count - PERIOD_S) <= 0.02 * PERIOD_S, (
        span,
        made_count,
    )  # absolute deadlines
    assert max(made_gaps) <= 2 * PERIOD_S, made_gaps
    # ... the monitor gets every one of them, at the period (within 2x) ...
    assert lost == 0, (lost, seq)
    assert max(gaps) <= 2 * PERIOD_S, gaps
    # ... and a stopped publisher is reported stale within the documented bound
    # (as the monitor sees it: the report's DDS delivery is inside the jitter allowance)
    assert TIMEOUT_S < stale_seen <= TIMEOUT_S + PERIOD_S + JITTER_S, (stale_seen, stale_made)
    # the 20 k msg/s per topic: a publisher that fell short while it had a whole core
    # is too slow (fail); one that fell short with less was starved by other processes on the
    # 2 shared cores, which the project cannot help: said, not hidden (xfail with the figures)
    short = [
        (topic, rate, cpu)
        for topic, rate, cpu in (
            ("road/front", rate_front, cpu_front),
            ("road/rear", rate_rear, cpu_rear),
        )
        if rate < 0.95 * FLOOD_HZ
    ]
    assert all(cpu < STARVED_CPU for _, _, cpu in short), f"publisher too slow: {short}"
    if short:
        pytest.xfail(
            "flood short of 20 k msg/s because its publishers were starved of CPU: "
            + ", ".join(f"{t} {r:.0f} msg/s with {c:.0%} of a core" for t, r, c in short)
            + f" (load average {load1:.1f})"
        )
