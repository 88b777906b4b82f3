"""The node benchmark (``make bench-node`` = ``python -m bench.node``) and the machine-floor
measurement behind ``realtime.wakers``.

Timing figures are not asserted (they measure the machine); the bookkeeping is: the floor's
statistics on synthetic lateness, one loop per CPU that never runs a deadline early and
takes its full duration, and the windowing over a run.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from rosutil import REPO, domain_id, have_rclpy, ros_env

from bench.node import CpuFloor, floor_stats, sleep_loop_baseline


def test_floor_stats_on_synthetic_lateness():
    """Two loops, 10 deadlines of 1 ms: loop 0 late at deadlines 1 and 2, loop 1 at 2 and 3;
    the earliest of them is late only at deadline 2 (by loop 1's 1.5 ms)."""
    per = 1_000_000
    late = np.full((2, 10), 100_000, dtype=np.int64)
    late[0, [1, 2]] = [3_000_000, 2_000_000]
    late[1, [2, 3]] = [1_500_000, 4_000_000]
    late[:, 9] = -1  # deadline 9 not reached: left out
    f = floor_stats(late, origin_ns=0, period_ns=per, cpus=[0, 1])
    assert f["steps"] == 9
    assert f["on_time_pct"] == pytest.approx([100 * 7 / 9, 100 * 7 / 9])
    assert f["max_ms"] == pytest.approx([3.0, 4.0])
    assert f["earliest_on_time_pct"] == pytest.approx(100 * 8 / 9)
    assert f["earliest_max_ms"] == pytest.approx(1.5)
    w = floor_stats(late, 0, per, [0, 1], t0_ns=3 * per, t1_ns=5 * per)  # deadlines 3, 4, 5
    assert w["steps"] == 3 and w["on_time_pct"] == pytest.approx([100.0, 100 * 2 / 3])
    assert w["earliest_on_time_pct"] == 100.0
    with pytest.raises(ValueError, match="window"):
        floor_stats(late, 0, per, [0, 1], t0_ns=20 * per)


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity API")
def test_cpu_floor_one_pinned_loop_per_cpu_never_early_and_for_its_full_duration():
    t0 = time.monotonic()
    f = CpuFloor(1000.0, 0.3, priority=0)
    f.join(30.0)
    t_end = time.monotonic_ns()
    late = f.lateness_ns()
    assert f.cpus == sorted(os.sched_getaffinity(0)) and late.shape == (len(f.cpus), 300)
    # every deadline reached, none run before it was due; the last one is in the past
    assert np.all(late >= 0), late.min()
    assert t_end >= f.origin_ns + 299 * f.period_ns
    assert time.monotonic() - t0 >= 0.299
    s = f.stats()
    assert s["steps"] == 300 and s["cpus"] == f.cpus
    assert s["earliest_max_ms"] == pytest.approx(late.min(axis=0).max() / 1e6)


@pytest.mark.slow
def test_sleep_loop_baseline_runs_every_deadline_for_its_duration():
    t0 = time.monotonic()
    b = sleep_loop_baseline(1000.0, 0.2, priority=0)
    assert b["steps"] == 200 and time.monotonic() - t0 >= 0.199
    assert 0.0 <= b["p50_ms"] <= b["p99_ms"] <= b["max_ms"]


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity API")
def test_cpu_floor_beside_a_run_stops_when_told_and_reports_only_the_window():
    t_made = time.monotonic_ns()
    f = CpuFloor(1000.0, 60.0, priority=0)
    assert f.origin_ns > t_made  # the origin is set once every loop runs
    try:
        t_give_up = time.monotonic() + 30.0
        while time.monotonic() < t_give_up:  # until every loop has passed 300 deadlines
            try:
                if f.stats()["steps"] >= 300:
                    break
            except ValueError:
                pass
            time.sleep(0.05)
    finally:
        f.stop()
    whole = f.stats()
    assert 300 <= whole["steps"] < 60_000  # stopped long before its 60 s
    d0 = f.origin_ns + 100 * f.period_ns
    win = f.stats(d0, d0 + 99 * f.period_ns)  # exactly deadlines 100..199
    assert win["steps"] == 100 and win["cpus"] == whole["cpus"]
    with pytest.raises(ValueError, match="window"):
        f.stats(0, f.origin_ns - 1)


@pytest.mark.slow
@pytest.mark.serial  # the floor's deadline count spans the node's stepping window
@pytest.mark.ros
@pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed")
@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity API")
@pytest.mark.parametrize("executor", ["events", "single"])
def test_bench_node_command_reports_the_node_and_the_floor_beside_it(tmp_path, executor):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "bench.node",
            "--duration",
            "1",
            "--baseline",
            "0",
            "--priority",
            "0",
            "--no-rerun",
            "--executor",
            executor,
            "--floor-during",
            "--quiet",
            "--out",
            str(tmp_path),
        ],
        cwd=REPO,
        env=ros_env(domain_id()),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    text = out.stdout
    assert f"executor {executor}" in text and "steps            1000 in" in text
    assert "machine floor    during the run" in text and "the earliest of them" in text
    # the floor's figures cover the node's stepping window: its wall time (1 s of steps, more
    # when the node fell behind and caught up) at 1 kHz, about one deadline per ms
    import re

    n_floor = int(re.search(r"(\d+) deadlines: on time", text).group(1))
    wall_s = float(re.search(r"steps            1000 in ([\d.]+) s wall", text).group(1))
    assert 0.9 * wall_s * 1000 <= n_floor <= 1.1 * wall_s * 1000 + 10, text
    assert (tmp_path / "bench.mcap").stat().st_size > 0


@pytest.mark.slow
@pytest.mark.serial  # both processes must get a CPU at the deadlines to both step
@pytest.mark.ros
@pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed")
@pytest.mark.skipif(
    not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs"
)
def test_redundant_stepping_processes_run_each_step_once_in_order():
    """The alternative design measured by bench.redundant: two processes sharing the state.
    Each step is done exactly once, in order: the shared state at the end equals one stepper
    run over the same road."""
    import numpy as np

    from bench.redundant import road_m, run_redundant
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping
    from flexride_ros.solver.stepper import Stepper

    # no backup delay: both processes wake at each deadline and race for the claim, so both
    # step (measured: 180-320 steps each of 500) and the state must cross between them
    r = run_redundant(0.5, 1000, priority=0, backup_delay_s=0.0, domain=domain_id())
    assert r["steps"] == r["n"] == 500
    assert np.all(r["late_ns"] >= 0) and set(np.unique(r["who"])) == {0, 1}
    model = build_model(params_from_mapping({}))
    st = Stepper(discretize(model.system, model.outputs, 1e-3))
    for k in range(1, 501):
        st.step(*road_m(k, 1000))
    n = st._x.shape[0]
    assert np.max(np.abs(r["x"][:n] - st._x)) <= 1e-12 * max(1.0, np.max(np.abs(st._x)))
    assert np.max(np.abs(st._x)) > 1e-4  # the road moved the model
