"""Health of a running sim node: input bookkeeping and the /diagnostics values (ROS-free).

The node's input policy (module docstring of :mod:`flexride_ros.ros.sim_node`) lives here:
:class:`InputHealth` validates each road / actuator sample, holds the actuator force until
its timeout, counts rejections, timeouts, stale road topics and publisher-count changes,
and fills the key/value pairs of the node's diagnostics; :func:`stepping_status` and
:func:`overall_status` give the level and message.  Warnings go to a ``warn(message)``
callable, throttled here to one per kind every :data:`WARN_THROTTLE_S`.

Levels are those of ``diagnostic_msgs/DiagnosticStatus``: :data:`OK`, :data:`WARN`,
:data:`ERROR`.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Sequence

OK, WARN, ERROR = 0, 1, 2
#: minimum period of repeated warnings of one kind (s)
WARN_THROTTLE_S = 2.0
NS_PER_S = 1_000_000_000
SIDES = ("front", "rear")


class Throttle:
    """At most one event per key every ``period_s`` of monotonic time."""

    def __init__(
        self, period_s: float = WARN_THROTTLE_S, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.period_s = float(period_s)
        self._clock = clock
        self._last: dict[str, float] = {}

    def ready(self, key: str) -> bool:
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self.period_s:
            return False
        self._last[key] = now
        return True


class InputHealth:
    """Input bookkeeping of the sim node; index ``j`` is 0 for front, 1 for rear.

    Thread model: :meth:`accept_road` runs on the executor thread, :meth:`accept_force` on
    the stepping thread (:class:`~flexride_ros.runtime.actuator_input.ActuatorInput`),
    :meth:`report` on the diagnostics thread, :meth:`force` on the stepping thread (an
    accepted force is stored as one ``(N, ns)`` tuple: a single reference assignment).  The
    limits (``road_max_m``, ``road_timeout_s``, ``force_max_n``, ``force_timeout_ns``) may be
    changed at any time.

    Freshness of a road topic is judged from when the middleware *received* its last valid
    message (``received_ns`` of :meth:`accept_road`, the ``received_timestamp`` of rclpy's
    message info, CLOCK_REALTIME ns), not from when the executor got to it: a flood queues
    the executor's events, and a message handled late must not make a stopped publisher look
    alive (tests/ros/test_flood.py).  The receive time is mapped to the monotonic clock through
    ``wall_ns`` at the moment of handling (a stamp in the future counts as now).  The largest
    receive-to-handling delay of each window is reported (``road_<side>_queue_max_ms``).
    """

    def __init__(
        self,
        *,
        road_topics: bool,
        actuated: bool,
        road_max_m: float,
        road_timeout_s: float,
        force_max_n: float,
        force_timeout_s: float,
        warn: Callable[[str], Any],
        info: Callable[[str], Any],
        clock_ns: Callable[[], int] = time.monotonic_ns,
        wall_ns: Callable[[], int] = time.time_ns,
        throttle: Throttle | None = None,
    ) -> None:
        self.road_topics = bool(road_topics)
        self.actuated = bool(actuated)
        self.road_max_m = float(road_max_m)
        self.road_timeout_s = float(road_timeout_s)
        self.force_max_n = float(force_max_n)
        self.force_timeout_ns = int(float(force_timeout_s) * NS_PER_S)
        self._warn, self._info, self._clock_ns, self._wall_ns = warn, info, clock_ns, wall_ns
        self._throttle = throttle or Throttle()
        # per input topic j: when the last accepted message was received (ns, monotonic)
        self.road_rx: list[int | None] = [None, None]
        # per input topic j: largest receive-to-handling delay since the last report (ns)
        self.road_queue_ns = [0, 0]
        self.road_msgs = [0, 0]
        self.road_rejected = [0, 0]
        self.road_stale = [False, False]
        self.road_stale_events = [0, 0]
        self.act: list[tuple[float, int] | None] = [None, None]  # (force N, rx ns)
        self.act_live = [False, False]
        self.act_msgs = [0, 0]
        self.act_rejected = [0, 0]
        self.act_timeouts = [0, 0]
        self.pub_counts: dict[str, int] = {}
        self._counts_prev: tuple[int, ...] = (0, 0, 0, 0)
        self._t_init_ns = clock_ns()

    def warn_throttled(self, kind: str, message: str) -> None:
        if self._throttle.ready(kind):
            self._warn(message)

    # ---- samples -------------------------------------------------------------------------
    def accept_road(self, j: int, z: float, held: float, received_ns: int | None = None) -> bool:
        """A road/<side> sample ``z`` (m): True if accepted; else counted and warned
        (``held``: the value kept instead).  ``received_ns``: when the middleware received it
        (CLOCK_REALTIME ns; None: now)."""
        if not abs(z) <= self.road_max_m:  # also False for NaN
            self.road_rejected[j] += 1
            self.warn_throttled(
                "road_rejected",
                (
                    f"road/{SIDES[j]}: rejected sample {z!r} (NaN, Inf or |z| > road.max_abs = "
                    f"{self.road_max_m:g} m); holding the last good value {held:+.6g} m "
                    f"({self.road_rejected[j]} rejected so far)"
                ),
            )
            return False
        now = self._clock_ns()
        lag = 0 if received_ns is None else min(max(0, self._wall_ns() - int(received_ns)), now)
        if lag > self.road_queue_ns[j]:
            self.road_queue_ns[j] = lag
        rx = now - lag
        if self.road_rx[j] is None or rx > self.road_rx[j]:
            self.road_rx[j] = rx
        self.road_msgs[j] += 1
        return True

    def accept_force(self, j: int, f: float) -> bool:
        """An actuator/<side> force ``f`` (N): True if accepted (held until the timeout)."""
        if not abs(f) <= self.force_max_n:
            self.act_rejected[j] += 1
            self.warn_throttled(
                "actuator_rejected",
                (
                    f"actuator/{SIDES[j]}: rejected force {f!r} (NaN, Inf or |F| > "
                    f"actuators.max_force = {self.force_max_n:g} N); holding the last good value"
                ),
            )
            return False
        self.act[j] = (f, self._clock_ns())
        self.act_msgs[j] += 1
        return True

    def force(self, j: int, t_wall_ns: int) -> float:
        """Actuator force (N) for the step due at monotonic time ``t_wall_ns``: the last
        accepted one, or zero before any message and after the timeout (counted once per loss)."""
        a = self.act[j]
        if a is None:
            return 0.0
        if t_wall_ns - a[1] > self.force_timeout_ns:
            if self.act_live[j]:
                self.act_live[j] = False
                self.act_timeouts[j] += 1
                self.warn_throttled(
                    "actuator_timeout",
                    (
                        f"actuator/{SIDES[j]}: no message for {(t_wall_ns - a[1]) * 1e-9:.3f} s > "
                        f"actuators.timeout: force set to zero ({self.act_timeouts[j]} timeouts)"
                    ),
                )
            return 0.0
        self.act_live[j] = True
        return a[0]

    # ---- diagnostics ---------------------------------------------------------------------
    def report(
        self,
        vals: dict[str, Any],
        publishers: Sequence[tuple[str, int]],
        held: tuple[float, float],
    ) -> list[str]:
        """Add the input keys to ``vals``; return the warnings (empty: inputs healthy).

        ``publishers``: ``(topic label, publisher count)`` of each watched input topic;
        ``held``: the road values (m) held now (front, rear).
        """
        problems: list[str] = []
        now = self._clock_ns()
        for label, n in publishers:
            vals[f"{label.replace('/', '_')}_publishers"] = n
            old = self.pub_counts.get(label)
            self.pub_counts[label] = n
            if old is not None and n != old:
                self._warn(
                    f"{label}: publisher count changed {old} -> {n}"
                    + (
                        "; messages of all publishers interleave (the last one received wins)"
                        if n > 1
                        else ""
                    )
                )
            if n > 1:
                problems.append(f"{n} publishers on {label}")
        prev = self._counts_prev
        cur = tuple(self.road_rejected + self.act_rejected)
        self._counts_prev = cur
        if self.road_topics:
            for j, side in enumerate(SIDES):
                rx = self.road_rx[j]
                age = (now - (rx if rx is not None else self._t_init_ns)) * 1e-9
                vals[f"road_{side}_messages"] = self.road_msgs[j]
                vals[f"road_{side}_rejected"] = self.road_rejected[j]
                vals[f"road_{side}_age_s"] = age if rx is not None else math.inf
                # the executor's backlog: how long the slowest message waited to be handled
                vals[f"road_{side}_queue_max_ms"] = self.road_queue_ns[j] * 1e-6
                self.road_queue_ns[j] = 0
                stale = age > self.road_timeout_s
                if stale and not self.road_stale[j]:
                    self.road_stale_events[j] += 1
                    self._warn(
                        f"road/{side}: no valid message for {age:.2f} s (road.timeout = "
                        f"{self.road_timeout_s:g} s); holding the last sample {held[j]:+.6g} m"
                    )
                elif not stale and self.road_stale[j]:
                    self._info(f"road/{side}: messages again")
                self.road_stale[j] = stale
                vals[f"road_{side}_stale"] = stale
                vals[f"road_{side}_stale_events"] = self.road_stale_events[j]
                if stale:
                    problems.append(f"road/{side} stale ({age:.1f} s), last sample held")
        if self.actuated:
            for j, side in enumerate(SIDES):
                a = self.act[j]
                live = a is not None and now - a[1] <= self.force_timeout_ns
                vals[f"actuator_{side}_force_n"] = a[0] if live else 0.0
                vals[f"actuator_{side}_messages"] = self.act_msgs[j]
                vals[f"actuator_{side}_rejected"] = self.act_rejected[j]
                vals[f"actuator_{side}_timeouts"] = self.act_timeouts[j]
                vals[f"actuator_{side}_active"] = live
        if cur != prev:
            problems.append(
                f"{sum(cur) - sum(prev)} input samples rejected (NaN, Inf or out of range)"
            )
        return problems


class RateWindow:
    """Achieved step rate and CPU share between two diagnostics reports."""

    def __init__(self) -> None:
        self._prev: tuple[float, int, float] | None = None

    def update(self, now_s: float, steps: int, cpu_s: float) -> tuple[float, float] | None:
        """``(steps per s, CPU % of one core)`` since the last call; None on the first."""
        prev, self._prev = self._prev, (now_s, steps, cpu_s)
        if prev is None:
            return None
        wall = now_s - prev[0]
        if wall <= 0:
            return math.nan, math.nan
        return (steps - prev[1]) / wall, 100.0 * (cpu_s - prev[2]) / wall


def stepping_status(
    timing: Any, *, rate_hz: float, achieved_rate_hz: float, cpu_pct: float, sim_time_s: float
) -> tuple[int, str, dict[str, Any]]:
    """Level, message and values of the stepping part of the diagnostics.

    ``timing`` is a :class:`~flexride_ros.runtime.timing.StepTiming`; WARN when the last
    window holds an overrun.
    """
    ws = timing.window_stats()
    t = timing
    level, msg = OK, "stepping on time"
    if t.overruns and ws["max_ms"] > 1e3 / rate_hz:
        level, msg = WARN, "overruns in the last window"
    vals = {
        "rate_hz": float(rate_hz),
        "achieved_rate_hz": achieved_rate_hz,
        "lateness_p50_ms": ws["p50_ms"],
        "lateness_p99_ms": ws["p99_ms"],
        "lateness_max_ms": ws["max_ms"],
        "overruns": t.overruns,
        "steps": t.count,
        "overrun_episodes": t.episodes,
        "longest_overrun_steps": t.longest_episode,
        "on_time_pct": t.on_time_pct(),
        "cpu_pct_one_core": cpu_pct,
        "sim_time_s": sim_time_s,
    }
    return level, msg, vals


def overall_status(
    level: int, msg: str, problems: Sequence[str], errors: Sequence[str]
) -> tuple[int, str]:
    """Combine the stepping status with input warnings and output errors: any error makes
    the level ERROR, any warning at least WARN; the message lists them."""
    if errors:
        return ERROR, "; ".join([*errors, *problems])
    if problems:
        return WARN, "; ".join([*problems, *([msg] if msg != "stepping on time" else [])])
    return level, msg


def outputs_values(
    vals: dict[str, Any],
    output_errors: dict[str, str],
    recording_on: bool,
    backlog: int | None,
    comfort: tuple[float, float, float] | None,
) -> list[str]:
    """Add the output keys (recording state, backlog, comfort) to ``vals``; return the errors."""
    errors = [f"{name} disabled: {m}" for name, m in output_errors.items()]
    vals["recording"] = (
        "disabled: " + output_errors["record"]
        if "record" in output_errors
        else ("on" if recording_on else "off")
    )
    if backlog is not None:
        vals["output_backlog_steps"] = backlog
    if comfort is not None:
        vals.update(
            {
                "comfort_a_w_m_s2": comfort[0],
                "comfort_mtvv_m_s2": comfort[1],
                "comfort_vdv_m_s175": comfort[2],
            }
        )
    return errors
