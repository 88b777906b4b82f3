"""Small ROS-free pieces of the sim node's run: its periodic report loop, its progress line,
the input settings a parameter change updates at run time, the real-time settings of its
threads (reported through ``info`` / ``warn`` callables) and the wait for a started clock.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable, Collection, Mapping

from . import realtime

NS_PER_S = 1_000_000_000


def run_periodic(
    period_s: float,
    stop: threading.Event,
    tick: Callable[[], Any],
    on_error: Callable[[Exception], Any],
) -> None:
    """Call ``tick()`` every ``period_s`` (s) on absolute monotonic deadlines (no drift) until
    ``stop`` is set; an exception from ``tick`` is given to ``on_error`` and ends the loop."""
    due = time.monotonic()
    while True:
        due += period_s
        if stop.wait(max(0.0, due - time.monotonic())):
            return
        try:
            tick()
        except Exception as e:  # noqa: BLE001 - the caller says it once
            on_error(e)
            return


def progress_line(
    *,
    t_s: float,
    total_s: float,
    rate_hz: float,
    vals: Mapping[str, Any],
    overruns: int,
    cpu_pct: float,
    bounce_m: float,
) -> str:
    """The ``[flexride_sim]`` status line of ``diagnostics.period`` (``vals``: the
    /diagnostics values with the ``lateness_*_ms`` figures; ``total_s`` 0 = no duration)."""
    total = f" / {total_s:g} s" if total_s else ""
    return (
        f"[flexride_sim] t = {t_s:8.2f} s{total}  rate {rate_hz:7.1f} Hz  "
        f"late p50 {vals['lateness_p50_ms']:.3f} p99 {vals['lateness_p99_ms']:.3f} max "
        f"{vals['lateness_max_ms']:.3f} ms  overruns {overruns}  cpu {cpu_pct:.1f} %  "
        f"bounce {bounce_m * 1e3:+.2f} mm"
    )


def apply_input_settings(
    values: Mapping[str, Any], names: Collection[str], feed: Any, health: Any
) -> None:
    """The run-time changes of ``road.speed`` (``feed``: a RoadFeed), ``road.max_abs``,
    ``road.timeout``, ``actuators.timeout`` and ``actuators.max_force`` (``health``: an
    InputHealth) among the changed parameter ``names``."""
    v = values
    if "road.speed" in names:
        feed.set_speed(float(v["road.speed"]))
    if "road.max_abs" in names:
        health.road_max_m = float(v["road.max_abs"])
    if "road.timeout" in names:
        health.road_timeout_s = float(v["road.timeout"])
    if "actuators.timeout" in names:
        health.force_timeout_ns = int(float(v["actuators.timeout"]) * NS_PER_S)
    if "actuators.max_force" in names:
        health.force_max_n = float(v["actuators.max_force"])


class FifoRequest:
    """SCHED_FIFO for the threads of one node; the first refusal is warned once, with how to
    grant the right, later ones are only counted (``refusals``)."""

    def __init__(self, warn: Callable[[str], Any]) -> None:
        self._warn = warn
        self._lock = threading.Lock()
        self.refusals = 0

    def apply(self, prio: int, what: str) -> bool:
        """SCHED_FIFO ``prio`` for the calling thread (``what`` names it); True if granted."""
        why = realtime.sched_fifo(prio)
        if why is None:
            return True
        with self._lock:
            self.refusals += 1
            first = self.refusals == 1
        if first:
            self._warn(
                f"realtime.priority: SCHED_FIFO {prio} refused for the {what} ({why}); "
                "this node runs with normal scheduling. To grant it: an rtprio limit "
                "(/etc/security/limits.conf: '<user> - rtprio 98', then log in again) or "
                "CAP_SYS_NICE; -p realtime.priority:=0 does not ask"
            )
        return False


def realtime_process(prio: int, fifo: FifoRequest) -> list[realtime.ThreadScheduling]:
    """Every thread of this process now: SCHED_FIFO ``prio`` if > 0 and granted, else normal
    scheduling with a short time slice.  Returns what each thread had (restore them when the
    node ends: it may run inside a larger process)."""
    saved = [realtime.ThreadScheduling(tid) for tid in realtime.process_threads()]
    if prio > 0 and fifo.apply(prio, "controller's threads"):
        for s in saved:
            realtime.sched_fifo(prio, s.tid)
    else:
        for s in saved:
            realtime.fair_slice(tid=s.tid)
    return saved


def realtime_thread(
    prio: int, cpu: int | None, fifo: FifoRequest, warn: Callable[[str], Any]
) -> None:
    """On a stepping thread: the GIL switch interval, SCHED_FIFO ``prio`` (if > 0, through
    ``fifo``), pinned to ``cpu`` (if given); a refused pinning warned."""
    realtime.set_gil_switch_interval()
    if not (prio > 0 and fifo.apply(prio, "stepping thread")):
        realtime.fair_slice()  # normal scheduling: picked sooner on each wake-up
    if cpu is not None:
        why = realtime.pin_to_cpu(cpu)
        if why is not None:
            warn(f"realtime.wakers: cannot pin a stepping thread to CPU {cpu} ({why})")


def lock_memory(info: Callable[[str], Any], warn: Callable[[str], Any]) -> None:
    """``realtime.lock_memory``: mlockall, said in one line either way."""
    why = realtime.lock_memory()
    if why is None:
        resident_mb = realtime.status_kb("VmRSS") / 1024
        info(f"realtime.lock_memory: memory locked (resident {resident_mb:.0f} MB)")
    else:
        warn(f"realtime.lock_memory: {why}; memory stays pageable")


class ClockGuard:
    """Which ``/clock`` times a node on sim time takes (any participant on the domain may
    publish one).  Refused: a negative time, and a jump more than ``max_jump_ns`` ahead of the
    last time taken (a far-future time would make every step up to it due at once: a burst of
    billions of steps, or no end).  The first time taken sets no bound.  ``why(sec, nanosec)``
    is None for a time taken (and remembers it), else the reason; it may be asked twice for
    one message (the ROS clock's subscription and the node's own), with the same answer."""

    def __init__(self, max_jump_ns: int = 60 * 10**9) -> None:
        self.max_jump_ns = int(max_jump_ns)
        self.last_ns: int | None = None

    def why(self, sec: int, nanosec: int) -> str | None:
        if sec < 0:
            return "negative: no time"
        t_ns = int(sec) * 10**9 + int(nanosec)
        if self.last_ns is not None and t_ns - self.last_ns > self.max_jump_ns:
            return (
                f"{(t_ns - self.last_ns) * 1e-9:.6g} s ahead of the last /clock taken (more than "
                f"{self.max_jump_ns * 1e-9:g} s in one message)"
            )
        if self.last_ns is None or t_ns > self.last_ns:
            self.last_ns = t_ns
        return None


class ClockStart:
    """Waits for a node's clock to start before stepping: with ``use_sim_time`` the ROS time
    is 0 until the first ``/clock`` message (rclcpp's ``Clock::wait_until_started`` uses the
    same test: started = time not 0), and steps stamped before it would all be 0.
    ``now_ns()`` reads the clock; :meth:`poll` (called periodically on the thread that
    will start stepping) calls ``begin()`` once, the first time the clock is not 0."""

    def __init__(self, now_ns: Callable[[], int], begin: Callable[[], Any]) -> None:
        self._now_ns, self._begin = now_ns, begin
        self.started = False

    def poll(self) -> bool:
        """True once started (``begin`` was called, here or earlier)."""
        if not self.started and self._now_ns() != 0:
            self.started = True
            self._begin()
        return self.started
