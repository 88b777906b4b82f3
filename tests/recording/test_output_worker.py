"""The in-process output fallback (flexride_ros.recording.output_worker); no ROS."""

from __future__ import annotations

import threading

import numpy as np

from flexride_ros.recording.output_worker import OutputWorker


def test_output_worker_disables_a_failing_sink_only():
    got, errors = [], []

    def bad(t, u, y):
        if t >= 5:
            raise OSError(28, "No space left on device")

    w = OutputWorker(
        3,
        {"record": bad, "comfort": lambda t, u, y: got.append((t, u, y.tolist()))},
        period_s=0.001,
        n_inputs=4,
    )
    w.on_sink_error = lambda name, msg: errors.append((name, msg))
    for k in range(20):
        w.put(k, np.array([k, -k, 2.0 * k, 0.0]), np.array([k, k + 1.0, k + 2.0]))
    w.close()
    assert [g[0] for g in got] == list(range(20)) and got[7][1] == [7.0, -7.0, 14.0, 0.0]
    assert w.sinks == ("comfort",) and errors == [("record", "[Errno 28] No space left on device")]
    assert w.sink_errors == {"record": "[Errno 28] No space left on device"} and not w.error


def test_output_worker_overflow_stops_every_sink_and_keeps_a_complete_prefix():
    gate = threading.Event()
    got = []

    def slow(t, u, y):
        gate.wait(5.0)  # the worker is stuck until the ring has overflowed
        got.append(t)

    failed = []
    w = OutputWorker(1, {"record": slow}, capacity=16, period_s=0.001, n_inputs=2)
    w.on_sink_error = lambda name, msg: failed.append(name)
    for k in range(40):
        w.put(k, np.zeros(2), np.array([float(k)]))
    assert "fell 16 steps behind" in w.error and failed == ["record"]
    gate.set()
    w.close()
    assert (
        got == list(range(len(got))) and len(got) <= 16
    )  # a prefix, in order, nothing after the gap


def test_output_worker_runs_on_thread_start_on_its_own_thread():
    seen = []
    w = OutputWorker(
        1,
        {"a": lambda t, u, y: None},
        on_thread_start=lambda: seen.append(threading.current_thread().name),
    )
    w.close()
    assert seen == ["flexride-output"]
