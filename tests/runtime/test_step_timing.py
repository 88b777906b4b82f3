"""StepTiming, RunMeter and RunSummary (flexride_ros.runtime.timing); no ROS."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from flexride_ros.runtime.timing import RunMeter, RunSummary, StepTiming


def test_step_timing():
    t = StepTiming(1_000_000, window=100)
    for late in [100_000] * 990 + [2_000_000] * 10:
        t.add(late)
    assert t.overruns == 10 and t.count == 1000 and t.max_ns == 2_000_000
    assert t.run_percentile_ms(50) == pytest.approx(0.11)
    assert t.window_stats()["max_ms"] == pytest.approx(2.0)
    assert t.episodes == 1 and t.longest_episode == 10


def test_step_timing_counts_runs_of_consecutive_overruns_as_episodes():
    t = StepTiming(1_000_000, window=16)
    late, ok, edge = 1_000_001, 999_999, 1_000_000  # one period exactly is on time
    for x in [ok, late, late, ok, edge] + [late] * 5 + [ok, late, edge, late]:
        t.add(x)
    assert t.overruns == 9 and t.episodes == 4 and t.longest_episode == 5


def test_step_timing_percentiles_against_numpy():
    rng = np.random.default_rng(4)
    late = rng.integers(0, 3_000_000, 5000)
    t = StepTiming(1_000_000, window=1000)
    for x in late:
        t.add(int(x))
    # run percentiles: upper edge of the 10 us bin holding numpy's (lower) order statistic
    for q in (50, 99):
        ref = np.sort(late)[math.ceil(q / 100 * late.size) - 1]
        assert ref / 1e6 < t.run_percentile_ms(q) <= ref / 1e6 + 0.01
    w = t.window_stats()  # the last 1000 steps exactly
    assert w["p50_ms"] == pytest.approx(np.percentile(late[-1000:], 50) / 1e6)
    assert w["max_ms"] == pytest.approx(late[-1000:].max() / 1e6)
    assert t.overruns == int(np.sum(late > 1_000_000))
    assert t.on_time_pct() == pytest.approx(100 * np.mean(late <= 1_000_000))


def test_run_meter_summary_counts_wall_and_cpu_including_the_child():
    m = RunMeter(child_cpu_s=lambda: 0.25)
    t = StepTiming(1_000_000, window=16)
    s0 = m.summary(
        t,
        steps_done=0,
        dt_s=1e-3,
        rate_hz=1000,
        achieved_rate_hz=0.0,
        thread_cpu_s=None,
        has_child=True,
        files=[],
        error="",
    )
    assert s0.wall_time_s == 0.0 and math.isnan(s0.monotonic_start_s) and s0.on_time_pct == 100.0
    m.start()
    c0 = time.thread_time()
    while time.thread_time() - c0 < 0.1:  # 0.1 s of CPU on this thread (so >= 0.1 s of wall;
        pass  # process_time also counts other threads of pytest)
    for _ in range(100):
        t.add(2_000_000)
    m.end()
    s = m.summary(
        t,
        steps_done=100,
        dt_s=1e-3,
        rate_hz=1000,
        achieved_rate_hz=999.0,
        thread_cpu_s=[0.05],
        has_child=True,
        files=["a.mcap"],
        error="",
    )
    wall = s.monotonic_end_s - s.monotonic_start_s
    assert s.wall_time_s == pytest.approx(wall, rel=1e-12) and wall >= 0.1
    # cpu: this process's (>= the 0.1 s burned) + the child's 0.25 s, over the wall time
    assert s.cpu_pct >= 100 * 0.1 / wall
    assert s.output_process_cpu_pct == pytest.approx(100 * 0.25 / wall)
    assert s.step_thread_cpu_pct == pytest.approx(100 * 0.05 / wall)
    assert (
        s.steps == 100 and s.overruns == 100 and s.overrun_episodes == 1 and s.on_time_pct == 0.0
    )
    assert s.sim_time_s == pytest.approx(0.1) and s.late_max_ms == 2.0
    assert (
        m.summary(
            t,
            steps_done=100,
            dt_s=1e-3,
            rate_hz=1000,
            achieved_rate_hz=0,
            thread_cpu_s=None,
            has_child=False,
            files=[],
            error="",
        ).wall_time_s
        == s.wall_time_s
    )  # frozen by end()


def test_run_summary_text_carries_every_figure():
    s = RunSummary(
        steps=30000,
        sim_time_s=30.0,
        wall_time_s=30.01,
        rate_hz=1000,
        achieved_rate_hz=999.94,
        overruns=42,
        overrun_episodes=3,
        longest_overrun_steps=20,
        on_time_pct=99.86,
        late_p50_ms=0.1,
        late_p99_ms=0.9,
        late_max_ms=12.0,
        cpu_pct=20.0,
        step_thread_cpu_pct=12.0,
        output_process_cpu_pct=5.5,
        files=["a.mcap"],
        error="x",
    )
    txt = s.text()
    for part in (
        "30000 steps (30.000 s sim time)",
        "achieved 999.9 Hz of 1000 Hz",
        "overruns 42 in 3 episodes",
        "longest 20 steps (99.860 % on time)",
        "CPU 20.0 %",
        "output process 5.5 %",
        "files written: a.mcap.",
        "ERROR: x",
    ):
        assert part in txt, (part, txt)


def test_summary_of_a_run_without_steps_prints_no_nan():
    """A run stopped before its first step has nothing to measure: the line says n/a, never nan."""
    from flexride_ros.runtime.timing import RunSummary

    text = RunSummary(steps=0, sim_time_s=0.0, wall_time_s=0.0, rate_hz=1000.0).text()
    assert "nan" not in text.lower() and "n/a" in text
    assert "lateness p50 n/a" in text


def test_a_percentile_beyond_the_histogram_top_is_not_reported_as_its_bound():
    """Steps 300 ms late sit in the histogram's last bin: p99 is 'beyond 199.99 ms', not an
    exact 200.000 ms; the max stays exact."""
    t = StepTiming(1_000_000, window=100)
    for _ in range(10):
        t.add(100_000)
    for _ in range(90):
        t.add(300_000_000)
    assert t.run_percentile_ms(99) == math.inf and t.run_percentile_ms(5) == pytest.approx(0.11)
    s = RunSummary(
        steps=100,
        late_p50_ms=t.run_percentile_ms(50),
        late_p99_ms=t.run_percentile_ms(99),
        late_max_ms=t.max_ns / 1e6,
    )
    assert "p50 > 199.990 ms, p99 > 199.990 ms, max 300.000 ms" in s.text()
