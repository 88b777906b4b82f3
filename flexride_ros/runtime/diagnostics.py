"""The sim node's periodic report: /diagnostics level, message and values, and the progress line.

:class:`DiagnosticsReporter` runs on a thread of its own (not an executor timer: a flood of
road messages queues the executor's events and would starve it; tests/ros/test_flood.py), every
``diagnostics.period`` s on absolute deadlines.  Each report computes, ROS-free, the
stepping figures of the last window (rate, lateness, overruns, CPU:
:func:`~flexride_ros.runtime.health.stepping_status`), the input health (stale road topics,
rejections, publisher counts: :class:`~flexride_ros.runtime.health.InputHealth`), the
actuator loop delay, the ``/clock`` times refused (sim time), the report's sequence number
and monotonic time, the recording state and comfort, and hands ``(stamp_ns, level,
message, values)`` to an injected ``publish`` (the node converts them to
``diagnostic_msgs/DiagnosticArray``) and the one-line status to ``progress``.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable, Sequence

from . import health, node_tasks


class DiagnosticsReporter:
    """Reports of one :class:`~flexride_ros.runtime.sim_runtime.SimRuntime` (``runtime``).

    ``outputs``: its :class:`~flexride_ros.runtime.outputs.NodeOutputs` (``errors``,
    ``record``, ``backlog``, ``comfort_now()``); ``tap``: its
    :class:`~flexride_ros.runtime.message_tap.MessageTap` (``topics``, ``dropped``);
    ``publishers()``: ``[(topic label, publisher count)]`` of the watched input topics now (a
    topic whose count cannot be read is left out); ``publish(stamp_ns, level, message,
    values)``: one report (level as ``diagnostic_msgs``: 0 OK, 1 WARN, 2 ERROR; stamp = the
    latest step's, ns on the node's ROS clock); ``progress(line)`` or None; ``i_bounce``: the
    ``bounce`` column of the stepper's outputs; ``error(text)``: where a failure of the
    reports is said (once; the reports end); ``ok()``: False once the node shuts down (a
    failure then is not said).
    """

    def __init__(
        self,
        runtime: Any,
        outputs: Any,
        tap: Any,
        *,
        period_s: float,
        publishers: Callable[[], Sequence[tuple[str, int]]],
        publish: Callable[[int, int, str, dict[str, Any]], Any],
        progress: Callable[[str], Any] | None,
        i_bounce: int,
        error: Callable[[str], Any],
        ok: Callable[[], bool] = lambda: True,
    ) -> None:
        self._rt, self._out, self._tap = runtime, outputs, tap
        self.period_s = float(period_s)
        self._publishers, self._publish, self._progress = publishers, publish, progress
        self._i_bounce = int(i_bounce)
        self._error, self._ok = error, ok
        self._rates = health.RateWindow()
        #: reports published so far (``report_seq``: lets a monitor tell lost reports from late)
        self.seq = 0
        self.thread: threading.Thread | None = None

    def start(self) -> None:
        """Start the reporting thread (it ends when the runtime's ``stop`` is set)."""
        self.thread = threading.Thread(target=self.run, daemon=True, name="flexride-diag")
        self.thread.start()

    def run(self) -> None:
        """The reporting loop: :meth:`report` every ``period_s`` until stop; an error is said
        once and ends the reports."""
        rt = self._rt
        self._rates.update(time.monotonic(), rt.k, rt.meter.process_cpu_s())  # the first window

        def failed(e: Exception) -> None:  # shutdown under a publish, or a bug: say it once
            if not rt.stop.is_set() and self._ok():
                self._error(f"diagnostics stopped: {type(e).__name__}: {e}")

        node_tasks.run_periodic(self.period_s, rt.stop, self.report, failed)

    def report(self) -> tuple[int, str, dict[str, Any]] | None:
        """One report: published (and the progress line given); returns ``(level, message,
        values)``, or None on the first call (it starts the first window) and before the
        runtime started."""
        rt = self._rt
        k = rt.k
        rates = self._rates.update(time.monotonic(), k, rt.meter.process_cpu_s())
        if rates is None or not rt.started:
            return None
        rate, cpu_pct = rates
        level, msg, vals = health.stepping_status(
            rt.timing,
            rate_hz=rt.rate_hz,
            achieved_rate_hz=rate,
            cpu_pct=cpu_pct,
            sim_time_s=k * rt.dt,
        )
        feed = rt.feed
        problems = rt.health.report(vals, self._publishers(), (feed.topic_front, feed.topic_rear))
        if rt.act_in is not None:
            rt.act_in.report(vals)
        if rt.sim_time:
            vals["clock_refused"] = rt.clock_refused
        self.seq += 1
        vals["report_seq"] = self.seq
        # a string: %g formatting would keep 0.1 s
        vals["report_monotonic_s"] = f"{time.monotonic():.6f}"
        out = self._out
        if self._tap.topics:
            vals["record_messages_dropped"] = self._tap.dropped
        errors = health.outputs_values(
            vals, dict(out.errors), out.record is not None, out.backlog, out.comfort_now()
        )
        level, msg = health.overall_status(level, msg, problems, errors)
        self._publish(rt.stamp_ns, level, msg, vals)
        if self._progress is not None:
            self._progress(
                node_tasks.progress_line(
                    t_s=k * rt.dt,
                    total_s=rt.n_steps * rt.dt,
                    rate_hz=rate,
                    vals=vals,
                    overruns=rt.timing.overruns,
                    cpu_pct=cpu_pct,
                    bounce_m=float(rt.stepper.outputs[self._i_bounce]),
                )
            )
        return level, msg, vals
