"""Input health and diagnostics values of the sim node (flexride_ros.runtime.health); no ROS.

A fake monotonic clock drives the timeouts, so the policy is checked step by step.
"""

from __future__ import annotations

import math

import pytest

from flexride_ros.runtime import health as H
from flexride_ros.runtime.timing import StepTiming

S = 1_000_000_000


class Clock:
    def __init__(self):
        self.ns = 10 * S

    def __call__(self):
        return self.ns

    def s(self):
        return self.ns * 1e-9


def _health(**kw):
    clock = Clock()
    warns, infos = [], []
    h = H.InputHealth(
        road_topics=kw.pop("road_topics", True),
        actuated=kw.pop("actuated", True),
        road_max_m=1.0,
        road_timeout_s=0.5,
        force_max_n=5000.0,
        force_timeout_s=0.2,
        warn=warns.append,
        info=infos.append,
        clock_ns=clock,
        throttle=H.Throttle(2.0, clock=clock.s),
    )
    return h, clock, warns, infos


def test_road_samples_rejected_counted_and_warned_with_throttling():
    h, clock, warns, _ = _health()
    assert h.accept_road(0, 0.2, held=0.0) and h.road_msgs == [1, 0]
    for z in (math.nan, math.inf, -1.5):
        assert not h.accept_road(1, z, held=0.01)
    assert h.road_rejected == [0, 3] and h.road_msgs == [1, 0]
    assert (
        len(warns) == 1 and "road/rear: rejected sample nan" in warns[0] and "+0.01 m" in warns[0]
    )
    clock.ns += int(2.1 * S)
    assert not h.accept_road(0, 2.0, held=0.2)
    assert len(warns) == 2 and "road/front" in warns[1] and "(1 rejected so far)" in warns[1]
    assert h.accept_road(1, -1.0, held=0.0)  # |z| = road.max_abs is accepted


def test_actuator_force_held_then_zero_after_the_timeout_counted_once():
    h, clock, warns, _ = _health()
    assert h.force(0, clock.ns) == 0.0  # before any message
    assert (
        h.accept_force(0, 1500.0)
        and not h.accept_force(0, math.nan)
        and not h.accept_force(1, 6000.0)
    )
    assert h.act_rejected == [1, 1]
    t_rx = clock.ns
    assert h.force(0, t_rx + int(0.2 * S)) == 1500.0  # exactly the timeout: still held
    assert h.force(0, t_rx + int(0.2 * S) + 1) == 0.0  # past it: zero, one timeout
    assert h.force(0, t_rx + S) == 0.0
    assert h.act_timeouts == [1, 0] and any("actuator/front: no message for" in w for w in warns)
    clock.ns += S
    assert h.accept_force(0, -200.0) and h.force(0, clock.ns) == -200.0
    assert h.force(0, clock.ns + S) == 0.0 and h.act_timeouts == [2, 0]


def test_report_stale_roads_publishers_and_rejections():
    h, clock, warns, infos = _health(actuated=False)
    vals: dict = {}
    assert h.report(vals, [("road/front", 1), ("road/rear", 1)], (0.0, 0.0)) == []
    assert vals["road_front_publishers"] == 1 and vals["road_front_age_s"] == math.inf
    clock.ns += S  # 1 s without messages > 0.5 s
    vals = {}
    p = h.report(vals, [("road/front", 1), ("road/rear", 2)], (0.03, -0.01))
    assert vals["road_front_stale"] is True and vals["road_front_stale_events"] == 1
    assert "2 publishers on road/rear" in p and "road/front stale (1.0 s), last sample held" in p
    assert any(
        "publisher count changed 1 -> 2; messages of all publishers interleave" in w for w in warns
    )
    assert any("holding the last sample +0.03 m" in w for w in warns)
    h.accept_road(0, 0.1, held=0.03)
    h.accept_road(0, math.nan, held=0.1)
    vals = {}
    p = h.report(vals, [("road/front", 1), ("road/rear", 1)], (0.1, -0.01))
    assert vals["road_front_stale"] is False and vals["road_rear_stale"] is True
    assert infos == ["road/front: messages again"]
    assert "1 input samples rejected (NaN, Inf or out of range)" in p
    assert vals["road_front_stale_events"] == 1 and vals["road_rear_stale_events"] == 1
    assert "actuator_front_force_n" not in vals


def test_road_freshness_counts_from_the_receive_time_not_the_handling_time():
    """A message handled late (an executor backlog under a flood) counts from when the
    middleware received it: the wall clock maps the receive stamp to the monotonic clock."""
    mono, wall = Clock(), Clock()
    wall.ns = 1_800_000_000 * S  # CLOCK_REALTIME is far from CLOCK_MONOTONIC
    h = H.InputHealth(
        road_topics=True,
        actuated=False,
        road_max_m=1.0,
        road_timeout_s=0.5,
        force_max_n=1.0,
        force_timeout_s=0.2,
        warn=[].append,
        info=[].append,
        clock_ns=mono,
        wall_ns=wall,
    )
    received = wall.ns
    mono.ns += int(0.4 * S)  # handled 0.4 s after it arrived
    wall.ns += int(0.4 * S)
    assert h.accept_road(1, 0.01, held=0.0, received_ns=received)
    assert h.road_rx[1] == mono.ns - int(0.4 * S)
    h.accept_road(0, 0.02, held=0.0)  # no receive time: counts as now
    mono.ns += int(0.2 * S)  # 0.6 s after road/rear arrived, 0.2 s after it was handled
    wall.ns += int(0.2 * S)
    vals: dict = {}
    p = h.report(vals, [], (0.0, 0.0))
    assert vals["road_rear_stale"] is True and vals["road_rear_age_s"] == pytest.approx(
        0.6, abs=1e-9
    )
    assert vals["road_front_stale"] is False and vals["road_front_age_s"] == pytest.approx(
        0.2, abs=1e-9
    )
    assert (
        vals["road_rear_queue_max_ms"] == pytest.approx(400.0)
        and vals["road_front_queue_max_ms"] == 0.0
    )
    assert p == ["road/rear stale (0.6 s), last sample held"]
    # an older message handled after a newer one does not move the receive time back;
    # a stamp in the future counts as now; the queue maximum restarts every report
    h.accept_road(1, 0.0, held=0.01, received_ns=wall.ns + S)
    rx = h.road_rx[1]
    assert rx == mono.ns
    h.accept_road(1, 0.0, held=0.01, received_ns=wall.ns - int(0.3 * S))
    assert h.road_rx[1] == rx
    vals = {}
    h.report(vals, [], (0.0, 0.0))
    assert vals["road_rear_queue_max_ms"] == pytest.approx(300.0)
    vals = {}
    h.report(vals, [], (0.0, 0.0))
    assert vals["road_rear_queue_max_ms"] == 0.0


def test_report_actuator_values():
    h, clock, _, _ = _health(road_topics=False)
    h.accept_force(1, 700.0)
    vals: dict = {}
    h.report(vals, [], (0.0, 0.0))
    assert vals["actuator_rear_force_n"] == 700.0 and vals["actuator_rear_active"] is True
    assert vals["actuator_front_active"] is False and "road_front_stale" not in vals
    clock.ns += S
    vals = {}
    h.report(vals, [], (0.0, 0.0))
    assert vals["actuator_rear_force_n"] == 0.0 and vals["actuator_rear_active"] is False


def test_rate_window_stepping_and_overall_status():
    r = H.RateWindow()
    assert r.update(1.0, 0, 0.0) is None
    assert r.update(2.0, 1000, 0.2) == pytest.approx((1000.0, 20.0))
    t = StepTiming(1_000_000, window=16)
    for late in [100_000] * 20:
        t.add(late)
    level, msg, vals = H.stepping_status(
        t, rate_hz=1000, achieved_rate_hz=999.0, cpu_pct=20.0, sim_time_s=0.02
    )
    assert (
        (level, msg) == (H.OK, "stepping on time")
        and vals["on_time_pct"] == 100.0
        and vals["steps"] == 20
    )
    t.add(3_000_000)
    level, msg, vals = H.stepping_status(
        t, rate_hz=1000, achieved_rate_hz=999.0, cpu_pct=20.0, sim_time_s=0.02
    )
    assert (level, msg) == (H.WARN, "overruns in the last window") and vals["overruns"] == 1
    assert H.overall_status(H.OK, "stepping on time", [], []) == (H.OK, "stepping on time")
    assert H.overall_status(H.OK, "stepping on time", ["road/front stale"], []) == (
        H.WARN,
        "road/front stale",
    )
    assert H.overall_status(H.WARN, "overruns in the last window", ["x"], []) == (
        H.WARN,
        "x; overruns in the last window",
    )
    assert H.overall_status(H.WARN, "m", ["x"], ["record disabled: full"]) == (
        H.ERROR,
        "record disabled: full; x",
    )


def test_outputs_values():
    vals: dict = {}
    errs = H.outputs_values(vals, {"record": "disk full"}, True, 12, (0.1, 0.2, 0.3))
    assert errs == ["record disabled: disk full"] and vals["recording"] == "disabled: disk full"
    assert vals["output_backlog_steps"] == 12 and vals["comfort_vdv_m_s175"] == 0.3
    vals = {}
    assert H.outputs_values(vals, {}, False, None, None) == [] and vals == {"recording": "off"}
