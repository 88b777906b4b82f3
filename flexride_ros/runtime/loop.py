"""The deadline loop: steps ``k = 1, 2, ...`` due at ``origin_ns + floor(k * period_ns)``
(ROS-free).

One loop for every periodic job of the project: the sim node's stepping threads
(:meth:`DeadlineLoop.run_waker`) and its timer scheduler (:meth:`DeadlineLoop.run_due`),
the road node's publishing thread and the benchmarks' empty sleep loops.

Contract:

* Deadlines are absolute on the monotonic clock (``time.monotonic_ns``): no drift.
  ``period_ns`` may be a :class:`fractions.Fraction` (``Fraction(10**9, rate_hz)`` for a rate
  that does not divide 1 s, e.g. 60 Hz): deadline ``k`` is then exact to the ns below, so
  consecutive deadlines differ by ``floor`` or ``ceil`` of the period and never drift.
* Every step runs exactly once, in order, whatever thread runs it: a late step is still
  run (catch-up), and a step is never run before its deadline.
* After each step ``timing.add(done_ns - deadline_ns)`` (its lateness, ns) is called and
  :attr:`k` (the last step done) and :attr:`done_ns` are updated.
* With ``n_end`` > 0 the loop ends after step ``n_end`` and sets ``finished``; it also ends
  when ``stop`` is set (between steps).  An exception from ``step`` ends the loop: it is
  passed to ``on_error`` and ``stop`` is set.
* ``now_ns`` (default ``time.monotonic_ns``) is the clock the deadlines are on. Another one
  (e.g. the latest ``/clock`` time of a node on sim time) is for :meth:`run_due` only, called
  whenever that clock advances; lateness is then measured on that clock.
* Several wakers (:meth:`run_waker` on several threads, waker ``i`` waking ``i x delay``
  after each deadline) share a step lock: the first to get it runs every due step, the
  others go back to sleep.  Why several wakers: docs/measurements.md.
"""

from __future__ import annotations

import threading
import time
from fractions import Fraction
from typing import Any, Callable, Protocol


class LatenessSink(Protocol):
    def add(self, late_ns: int) -> None: ...


class DeadlineLoop:
    """See the module docstring.  ``stop`` and ``finished`` are ``threading.Event``-like
    (``is_set()``; ``finished`` also ``set()``); new Events when not given."""

    def __init__(
        self,
        period_ns: int | Fraction,
        origin_ns: int,
        step: Callable[[int], Any],
        *,
        timing: LatenessSink,
        n_end: int = 0,
        stop: Any = None,
        finished: Any = None,
        on_error: Callable[[Exception], Any] | None = None,
        wakers: int = 1,
        now_ns: Callable[[], int] | None = None,
    ) -> None:
        period = Fraction(period_ns)
        if period <= 0:
            raise ValueError(f"period_ns must be positive, got {period_ns!r}")
        #: the period (ns): an int, or a Fraction when it is not a whole number of ns
        self.period_ns = int(period) if period.denominator == 1 else period
        self._num, self._den = period.numerator, period.denominator
        self.origin_ns = int(origin_ns)
        self.now_ns = time.monotonic_ns if now_ns is None else now_ns
        self.step = step
        self.timing = timing
        self.n_end = int(n_end)
        self.stop = threading.Event() if stop is None else stop
        self.finished = threading.Event() if finished is None else finished
        self.on_error = on_error
        #: the last step done (0 before the first)
        self.k = 0
        #: monotonic time (ns) at the end of the last step
        self.done_ns = 0
        #: CPU time (s) of each waker thread, sampled every 1000 steps and at its end
        self.thread_cpu_s = [0.0] * max(1, int(wakers))
        self._step_lock = threading.Lock()

    def deadline_ns(self, k: int) -> int:
        """Deadline of step ``k`` (monotonic ns): ``origin_ns + floor(k * period_ns)``."""
        return self.origin_ns + k * self._num // self._den

    def achieved_rate_hz(self, steps: int) -> float:
        """``steps`` per second of wall time from the origin to the end of the last step."""
        span = self.done_ns - self.origin_ns
        return steps / (span * 1e-9) if steps and span > 0 else 0.0

    def _run_due_steps(self, index: int) -> bool:
        """Every step whose deadline has passed (caller holds the step lock); True when the
        last step (``n_end``) is done."""
        num, den, origin, n_end = self._num, self._den, self.origin_ns, self.n_end
        step, add, stop, mono = self.step, self.timing.add, self.stop, self.now_ns
        while not stop.is_set():
            k = self.k + 1
            deadline = origin + k * num // den
            if deadline > mono() or (n_end and k > n_end):
                return False
            step(k)
            done = mono()
            add(done - deadline)
            self.k = k
            self.done_ns = done
            if k % 1000 == 0:
                self.thread_cpu_s[index] = time.thread_time()
            if n_end and k >= n_end:
                self.finished.set()
                return True
        return False

    def run_due(self) -> None:
        """Run every step whose deadline has passed, on the calling thread (a timer callback)."""
        if self.finished.is_set():
            return
        try:
            self._run_due_steps(0)
        except Exception as e:
            self._failed(e)
            self.finished.set()

    def run_waker(self, index: int = 0, delay_ns: int = 0) -> None:
        """A stepping thread: sleep to the next due step (+ ``delay_ns``), run every due step;
        return on ``stop``, an error, or with the last step done (then ``finished`` is set).
        The deadlines must be on the monotonic clock (the default ``now_ns``)."""
        if self.now_ns is not time.monotonic_ns:
            raise ValueError(
                "run_waker sleeps on the monotonic clock; with another now_ns call run_due"
            )
        num, den, origin, n_end = self._num, self._den, self.origin_ns, self.n_end
        mono, sleep = time.monotonic_ns, time.sleep
        step_lock, stop = self._step_lock, self.stop
        target = 1
        try:
            while not stop.is_set():
                if n_end and self.k >= n_end:
                    break
                k_next = max(self.k + 1, target)
                last = bool(n_end) and k_next >= n_end
                if last:
                    k_next = n_end  # never aim past the end while steps remain
                wake = origin + k_next * num // den + delay_ns
                now = mono()
                if wake > now:
                    sleep((wake - now) * 1e-9)
                if stop.is_set():
                    break
                # another waker is stepping: aim at the next step, or (for the last one) wait
                # for it, so that no waker ends the run while steps remain
                if not (
                    step_lock.acquire(timeout=0.05) if last else step_lock.acquire(blocking=False)
                ):
                    target = k_next + 1
                    continue
                try:
                    if self._run_due_steps(index):
                        break
                finally:
                    step_lock.release()
                target = self.k + 1
        except Exception as e:  # surfaced by on_error
            self._failed(e)
        self.thread_cpu_s[index] = time.thread_time()
        self.finished.set()  # a waker ends only on stop, an error, or with the last step done

    def _failed(self, e: Exception) -> None:
        if self.on_error is not None:
            self.on_error(e)
        if hasattr(self.stop, "set"):
            self.stop.set()  # the other wakers stop too
