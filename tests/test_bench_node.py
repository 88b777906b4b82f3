"""``flexride bench-node --floor``: the machine-floor measurement behind ``realtime.wakers``.

Timing figures are not asserted (they measure the machine); the bookkeeping is: one loop per
CPU on the same deadlines, and the earliest of them is never later than any one of them.
"""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from rosutil import domain_id, have_rclpy, ros_env

from flexride_ros.ros.bench_node import CpuFloor, cpu_floor


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity API")
def test_cpu_floor_one_pinned_loop_per_cpu_and_the_earliest_of_them():
    f = cpu_floor(1000.0, 0.3, priority=0)
    cpus = sorted(os.sched_getaffinity(0))
    assert f["cpus"] == cpus and f["steps"] == 300
    assert len(f["on_time_pct"]) == len(f["max_ms"]) == len(cpus)
    assert all(0.0 <= x <= 100.0 for x in f["on_time_pct"])
    assert f["earliest_on_time_pct"] >= max(f["on_time_pct"])
    assert 0.0 <= f["earliest_max_ms"] <= min(f["max_ms"])


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity API")
def test_cpu_floor_beside_a_run_stops_when_told_and_reports_only_the_window():
    import time
    t_made = time.monotonic_ns()
    f = CpuFloor(1000.0, 60.0, priority=0)
    assert f.origin_ns > t_made          # the origin is set once every loop runs
    try:
        t_give_up = time.monotonic() + 30.0
        while time.monotonic() < t_give_up:        # until every loop has passed 300 deadlines
            try:
                if f.stats()["steps"] >= 300:
                    break
            except ValueError:
                pass
            time.sleep(0.05)
    finally:
        f.stop()
    whole = f.stats()
    assert 300 <= whole["steps"] < 60_000            # stopped long before its 60 s
    d0 = f.origin_ns + 100 * f.period_ns
    win = f.stats(d0, d0 + 99 * f.period_ns)           # exactly deadlines 100..199
    assert win["steps"] == 100 and win["cpus"] == whole["cpus"]
    assert win["earliest_on_time_pct"] >= max(win["on_time_pct"])
    with pytest.raises(ValueError, match="window"):
        f.stats(0, f.origin_ns - 1)


@pytest.mark.ros
@pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed")
@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity API")
@pytest.mark.parametrize("executor", ["events", "single"])
def test_bench_node_command_reports_the_node_and_the_floor_beside_it(tmp_path, executor):
    out = subprocess.run(
        [sys.executable, "-m", "flexride_ros.cli", "bench-node", "--duration", "1", "--baseline", "0",
         "--priority", "0", "--no-rerun", "--executor", executor, "--floor-during", "--quiet",
         "--out", str(tmp_path)],
        env=ros_env(domain_id()), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    text = out.stdout
    assert f"executor {executor}" in text and "steps            1000 in" in text
    assert "machine floor    during the run" in text and "the earliest of them" in text
    # the floor's figures cover the node's stepping window: 1 s, about 1000 deadlines
    import re
    n_floor = int(re.search(r"(\d+) deadlines: on time", text).group(1))
    assert 900 <= n_floor <= 1100, text
    assert (tmp_path / "bench.mcap").stat().st_size > 0


@pytest.mark.ros
@pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed")
@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs 2 CPUs")
def test_redundant_stepping_processes_run_each_step_once_in_order():
    """The alternative design measured by bench_redundant: two processes sharing the state.
    Each step is done exactly once, in order: the shared state at the end equals one stepper
    run over the same road."""
    import numpy as np
    from flexride_ros.ros.bench_redundant import road_m, run_redundant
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
    assert np.max(np.abs(st._x)) > 1e-4          # the road moved the model
