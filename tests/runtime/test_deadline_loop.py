"""The one deadline loop (flexride_ros.runtime.loop.DeadlineLoop); no ROS.

Asserted: every step once, in order, never before its deadline; the end, stop and error
paths; several wakers sharing the steps; the timer form catching up.  No timing figures.
"""

from __future__ import annotations

import threading
import time

import pytest

from flexride_ros.runtime.loop import DeadlineLoop
from flexride_ros.runtime.timing import StepTiming

PERIOD = 1_000_000  # 1 ms


class Recorder:
    def __init__(self, loop_ref):
        self.loop_ref = loop_ref
        self.calls: list[tuple[int, int, str]] = []  # (k, monotonic ns at start, thread)

    def __call__(self, k: int) -> None:
        self.calls.append((k, time.monotonic_ns(), threading.current_thread().name))


def _loop(n, step=None, **kw):
    rec = Recorder(None)
    timing = StepTiming(PERIOD, window=64)
    loop = DeadlineLoop(
        PERIOD, time.monotonic_ns() + 2 * PERIOD, step or rec, timing=timing, n_end=n, **kw
    )
    return loop, rec, timing


def test_every_step_once_in_order_never_early_and_finished():
    loop, rec, timing = _loop(200)
    loop.run_waker()
    assert [c[0] for c in rec.calls] == list(range(1, 201))
    assert all(t >= loop.deadline_ns(k) for k, t, _ in rec.calls)
    assert loop.finished.is_set() and loop.k == 200 and timing.count == 200
    assert loop.done_ns >= loop.deadline_ns(200)
    assert 0 < loop.achieved_rate_hz(200) <= 1e9 / PERIOD * 200 / 199


def test_a_stall_is_caught_up_and_counted_as_one_episode():
    def step(k):
        if k == 50:
            time.sleep(0.02)  # 20 periods

    loop, _, timing = _loop(120, step=step)
    loop.run_waker()
    assert loop.k == 120 and timing.count == 120
    assert timing.overruns >= 15 and timing.episodes >= 1 and timing.longest_episode >= 15


def test_stop_ends_the_loop_between_steps():
    stop = threading.Event()
    loop, rec, _ = _loop(0, stop=stop)  # no end: until stopped
    th = threading.Thread(target=loop.run_waker)
    th.start()
    time.sleep(0.05)
    stop.set()
    th.join(2.0)
    assert not th.is_alive() and loop.finished.is_set()
    n = loop.k
    assert n > 10 and [c[0] for c in rec.calls] == list(range(1, n + 1))


def test_an_error_goes_to_on_error_and_stops_every_waker():
    errors = []

    def step(k):
        if k == 30:
            raise RuntimeError("boom")

    loop, _, _ = _loop(0, step=step, on_error=errors.append, wakers=2)
    ths = [threading.Thread(target=loop.run_waker, args=(i, i * 300_000)) for i in range(2)]
    for t in ths:
        t.start()
    for t in ths:
        t.join(2.0)
    assert not any(t.is_alive() for t in ths)
    assert [str(e) for e in errors] == ["boom"] and loop.stop.is_set() and loop.k == 29


@pytest.mark.parametrize("stall_at", [60, 99])
def test_two_wakers_share_the_steps_and_the_backup_takes_over_a_stall(stall_at):
    """Waker 1 (0.3 ms behind) does the steps while waker 0 is stalled inside a step; every
    step runs once, in order, and the run does not end early."""
    calls = []

    def step(k):
        calls.append((k, threading.current_thread().name))
        if k == stall_at:
            time.sleep(0.01)

    loop, _, timing = _loop(100, step=step, wakers=2)
    ths = [
        threading.Thread(target=loop.run_waker, args=(i, i * 300_000), name=f"w{i}")
        for i in range(2)
    ]
    for t in ths:
        t.start()
    for t in ths:
        t.join(5.0)
    assert [k for k, _ in calls] == list(range(1, 101)) and timing.count == 100
    assert loop.finished.is_set() and len(loop.thread_cpu_s) == 2


def test_run_due_runs_every_passed_deadline_and_nothing_early():
    loop, rec, _ = _loop(50)
    loop.run_due()
    assert rec.calls == []  # the first deadline is 2 periods ahead
    time.sleep(0.02)
    t_call = time.monotonic_ns()
    loop.run_due()
    n = loop.k
    assert n >= 15 and [c[0] for c in rec.calls] == list(range(1, n + 1))
    assert loop.deadline_ns(n) <= time.monotonic_ns() and loop.deadline_ns(n + 1) > t_call
    time.sleep(0.05)
    loop.run_due()
    assert loop.k == 50 and loop.finished.is_set()
    loop.run_due()
    assert len(rec.calls) == 50  # finished: nothing more


@pytest.mark.parametrize("rate_hz", [3, 60, 600, 3000, 7919])
def test_a_period_that_is_not_whole_ns_gives_exact_deadlines_without_drift(rate_hz):
    """``period_ns = Fraction(1e9, rate_hz)``: deadline k is origin + floor(k * 1e9 / rate_hz)
    (so consecutive deadlines are floor or ceil of the period and step N lands on the exact
    time N / rate_hz to the ns below), and the loop runs every step at or after it."""
    from fractions import Fraction

    period = Fraction(1_000_000_000, rate_hz)
    origin = time.monotonic_ns() + 1_000_000
    rec = Recorder(None)
    n = min(3 * rate_hz // 100 + 3, 200)  # a few steps, at most ~0.2 s of wall time
    loop = DeadlineLoop(period, origin, rec, timing=StepTiming(round(period), window=8), n_end=n)
    assert loop.period_ns == period
    for k in (0, 1, 2, rate_hz, 10**6 * rate_hz + 1):
        assert loop.deadline_ns(k) == origin + (k * 1_000_000_000) // rate_hz
    assert loop.deadline_ns(10**6 * rate_hz) == origin + 10**15  # 1e6 s later, to the ns
    gaps = {loop.deadline_ns(k + 1) - loop.deadline_ns(k) for k in range(3 * rate_hz)}
    assert gaps <= {int(period), int(period) + 1}
    loop.run_waker()
    assert [c[0] for c in rec.calls] == list(range(1, n + 1))
    assert all(t >= loop.deadline_ns(k) for k, t, _ in rec.calls)


def test_a_whole_ns_period_stays_an_int_and_a_bad_one_is_refused():
    from fractions import Fraction

    assert (
        DeadlineLoop(Fraction(10**9, 500), 0, lambda k: None, timing=StepTiming(1, 1)).period_ns
        == 2_000_000
    )
    assert (
        type(
            DeadlineLoop(
                Fraction(10**9, 500), 0, lambda k: None, timing=StepTiming(1, 1)
            ).period_ns
        )
        is int
    )
    for bad in (0, -1, Fraction(-1, 3)):
        with pytest.raises(ValueError, match="period_ns"):
            DeadlineLoop(bad, 0, lambda k: None, timing=StepTiming(1, 1))


def test_another_clock_drives_run_due_and_run_waker_refuses_it():
    """``now_ns`` = a sim clock advanced by hand (as /clock would): run_due runs exactly the
    steps whose deadline the clock has passed, each once, lateness on that clock."""
    now = [5_000]
    rec = Recorder(None)
    timing = StepTiming(1_000, window=16)
    loop = DeadlineLoop(1_000, 5_000, rec, timing=timing, n_end=25, now_ns=lambda: now[0])
    loop.run_due()
    assert rec.calls == []  # nothing due at the origin
    for t, k_done in ((5_999, 0), (6_000, 1), (9_500, 4), (9_500, 4), (40_000, 25)):
        now[0] = t
        loop.run_due()
        assert [c[0] for c in rec.calls] == list(range(1, k_done + 1)), t
    assert loop.finished.is_set() and timing.count == 25
    with pytest.raises(ValueError, match="run_due"):
        DeadlineLoop(1_000, 0, rec, timing=timing, now_ns=lambda: 0).run_waker()
