"""``flexride bench-node --floor``: the machine-floor measurement behind ``realtime.wakers``.

Timing figures are not asserted (they measure the machine); the bookkeeping is: one loop per
CPU on the same deadlines, and the earliest of them is never later than any one of them.
"""
from __future__ import annotations

import os

import pytest

from flexride_ros.ros.bench_node import cpu_floor


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity API")
def test_cpu_floor_one_pinned_loop_per_cpu_and_the_earliest_of_them():
    f = cpu_floor(1000.0, 0.3, priority=0)
    cpus = sorted(os.sched_getaffinity(0))
    assert f["cpus"] == cpus and f["steps"] == 300
    assert len(f["on_time_pct"]) == len(f["max_ms"]) == len(cpus)
    assert all(0.0 <= x <= 100.0 for x in f["on_time_pct"])
    assert f["earliest_on_time_pct"] >= max(f["on_time_pct"])
    assert 0.0 <= f["earliest_max_ms"] <= min(f["max_ms"])
