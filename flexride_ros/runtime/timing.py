"""Timing of a stepping loop: lateness statistics and the run summary (ROS-free).

*Lateness* is the time from a step's deadline to the end of its work; a step whose lateness
exceeds one period is an *overrun*.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np


class StepTiming:
    """Lateness statistics of the stepping loop (lateness in ns, >= 0 normally).

    A window ring (the last ``window`` steps) gives the diagnostics percentiles; a
    cumulative 10 us histogram gives the run's percentiles; the maximum and the overrun
    count (lateness > one period) are exact.  An *episode* is a run of consecutive overruns:
    one stall of S seconds makes about S x rate_hz overruns in one episode, so ``episodes`` and
    ``longest_episode`` (steps) tell a few long stalls from many isolated late steps.
    """

    BIN_NS = 10_000
    NBINS = 20_000  # 200 ms

    def __init__(self, period_ns: int, window: int) -> None:
        self.period_ns = int(period_ns)
        self.window = np.zeros(max(16, int(window)), dtype=np.int64)
        self.count = 0
        self.overruns = 0
        self.episodes = 0
        self.longest_episode = 0
        self._run = 0  # overruns in a row so far
        self.max_ns = 0
        self.hist = np.zeros(self.NBINS, dtype=np.int64)

    def add(self, late_ns: int) -> None:
        c = self.count
        self.window[c % self.window.shape[0]] = late_ns
        self.count = c + 1
        if late_ns > self.period_ns:
            self.overruns += 1
            r = self._run = self._run + 1
            if r == 1:
                self.episodes += 1
            if r > self.longest_episode:
                self.longest_episode = r
        else:
            self._run = 0
        if late_ns > self.max_ns:
            self.max_ns = late_ns
        b = late_ns // self.BIN_NS
        self.hist[b if 0 <= b < self.NBINS else (0 if b < 0 else self.NBINS - 1)] += 1

    def window_stats(self) -> dict[str, float]:
        """p50/p99/max lateness (ms) over the last window of steps."""
        n = min(self.count, self.window.shape[0])
        if n == 0:
            return {"p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
        w = self.window[:n] if n < self.window.shape[0] else self.window
        p50, p99 = np.percentile(w, [50, 99])
        return {"p50_ms": p50 / 1e6, "p99_ms": p99 / 1e6, "max_ms": float(w.max()) / 1e6}

    def on_time_pct(self) -> float:
        """Share of the steps so far that were not overruns (%; 100 before the first step)."""
        return 100.0 * (1.0 - self.overruns / self.count) if self.count else 100.0

    #: the lateness (ms) from which the run's histogram only counts: a percentile there is
    #: reported as infinite ("> 199.99 ms"), not as that bound
    TOP_MS = (NBINS - 1) * BIN_NS / 1e6

    def run_percentile_ms(self, q: float) -> float:
        """Percentile ``q`` (0-100) of the whole run (upper edge of the 10 us bin); ``inf``
        when it lies in the top bin (lateness of :attr:`TOP_MS` or more)."""
        total = int(self.hist.sum())
        if total == 0:
            return math.nan
        i = int(np.searchsorted(np.cumsum(self.hist), math.ceil(q / 100.0 * total)))
        return math.inf if i >= self.NBINS - 1 else (i + 1) * self.BIN_NS / 1e6


@dataclass
class RunSummary:
    """What a finished run reports (also returned by :func:`run`)."""

    steps: int = 0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    rate_hz: float = 0.0
    achieved_rate_hz: float = 0.0
    overruns: int = 0
    overrun_episodes: int = 0  # runs of consecutive overruns
    longest_overrun_steps: int = 0  # the longest such run
    on_time_pct: float = 100.0
    late_p50_ms: float = math.nan
    late_p99_ms: float = math.nan
    late_max_ms: float = math.nan
    cpu_pct: float = math.nan
    step_thread_cpu_pct: float = math.nan
    output_process_cpu_pct: float = math.nan  # the MCAP / rerun child (included in cpu_pct)
    #: the stepping window on the monotonic clock (time.monotonic(), s): start and stop
    monotonic_start_s: float = math.nan
    monotonic_end_s: float = math.nan
    files: list[str] = field(default_factory=list)
    error: str = ""
    #: the closed loop (actuated models): the run's loop delay (``DelayStats.text()``), or ""
    loop_delay: str = ""

    def text(self) -> str:
        """One line for the log; a figure with nothing to measure (no step ran) reads ``n/a``."""
        files = ", ".join(self.files) if self.files else "none"
        f = _figure
        return (
            f"flexride_sim: {self.steps} steps ({self.sim_time_s:.3f} s sim time) in "
            f"{self.wall_time_s:.3f} s wall, achieved {f(self.achieved_rate_hz, '.1f', ' Hz')} of "
            f"{self.rate_hz:g} Hz; lateness p50 {_late(self.late_p50_ms)}, p99 "
            f"{_late(self.late_p99_ms)}, max {f(self.late_max_ms, '.3f', ' ms')}; overruns "
            f"{self.overruns} in {self.overrun_episodes} episodes, "
            f"longest {self.longest_overrun_steps} "
            f"steps ({f(self.on_time_pct, '.3f', ' %')} on time); "
            f"CPU {f(self.cpu_pct, '.1f', ' %')} of "
            f"one core (stepping threads {f(self.step_thread_cpu_pct, '.1f', ' %')}, "
            f"output process "
            f"{f(self.output_process_cpu_pct, '.1f', ' %')}); "
            + (f"loop delay {self.loop_delay}; " if self.loop_delay else "")
            + f"files written: {files}."
            + (f" ERROR: {self.error}" if self.error else "")
        )


def _late(value_ms: float) -> str:
    """A run percentile of lateness: ``> 199.990 ms`` beyond the histogram's top."""
    return (
        f"> {StepTiming.TOP_MS:.3f} ms"
        if value_ms == math.inf
        else _figure(value_ms, ".3f", " ms")
    )


def _figure(value: float, spec: str, unit: str) -> str:
    """``value`` formatted with ``spec`` and ``unit``, or ``n/a`` when it is not finite."""
    return f"{value:{spec}}{unit}" if math.isfinite(value) else "n/a"


class RunMeter:
    """Wall and CPU time of a run, from :meth:`start` (stepping starts) to :meth:`end`.

    CPU is this process's (``time.process_time``, every thread) plus ``child_cpu_s()``, the
    CPU of a helper process (the output child), in s.
    """

    def __init__(self, child_cpu_s: Callable[[], float] = lambda: 0.0) -> None:
        self.child_cpu_s = child_cpu_s
        self.started = False
        self.wall0 = self.cpu0 = 0.0
        self.wall1: float | None = None
        self.cpu1 = 0.0

    def process_cpu_s(self) -> float:
        return time.process_time() + self.child_cpu_s()

    def start(self) -> None:
        self.started = True
        self.wall0 = time.monotonic()
        self.cpu0 = self.process_cpu_s()

    def end(self) -> None:
        """The run is over (call once the stepping threads have stopped)."""
        if self.wall1 is None:
            self.wall1 = time.monotonic()
            self.cpu1 = time.process_time()  # + the child's, read when summarizing

    def summary(
        self,
        timing: StepTiming,
        *,
        steps_done: int,
        dt_s: float,
        rate_hz: float,
        achieved_rate_hz: float,
        thread_cpu_s: Sequence[float] | None,
        has_child: bool,
        files: Sequence[str],
        error: str,
        loop_delay: str = "",
    ) -> RunSummary:
        """The :class:`RunSummary` so far (final once :meth:`end` was called)."""
        t = timing
        end = self.wall1 if self.wall1 is not None else time.monotonic()
        cpu_end = (
            (self.cpu1 + self.child_cpu_s()) if self.wall1 is not None else self.process_cpu_s()
        )
        wall = max(end - self.wall0, 1e-9) if self.started else 0.0
        return RunSummary(
            steps=t.count,
            sim_time_s=steps_done * dt_s,
            wall_time_s=wall,
            rate_hz=rate_hz,
            monotonic_start_s=self.wall0 if self.started else math.nan,
            monotonic_end_s=end if self.started else math.nan,
            achieved_rate_hz=achieved_rate_hz,
            overruns=t.overruns,
            overrun_episodes=t.episodes,
            longest_overrun_steps=t.longest_episode,
            on_time_pct=t.on_time_pct(),
            late_p50_ms=t.run_percentile_ms(50),
            late_p99_ms=t.run_percentile_ms(99),
            late_max_ms=t.max_ns / 1e6 if t.count else math.nan,
            cpu_pct=100.0 * (cpu_end - self.cpu0) / wall if wall else math.nan,
            step_thread_cpu_pct=100.0 * sum(thread_cpu_s) / wall
            if wall and thread_cpu_s
            else math.nan,
            output_process_cpu_pct=100.0 * self.child_cpu_s() / wall
            if wall and has_child
            else math.nan,
            files=list(files),
            error=error,
            loop_delay=loop_delay,
        )
