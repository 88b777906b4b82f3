"""In-process output fallback: the recording sinks on a worker thread (no rclpy).

Used by the sim node only when no output child process
(:mod:`flexride_ros.recording.output_process`) can be started; the same row-draining loop
(:func:`~flexride_ros.recording.output_process.drain_rows`) feeds the same sinks.
"""

from __future__ import annotations

import collections
import threading
from typing import Any, Callable, Mapping

import numpy as np

from .output_process import deliver_message, drain_rows, fail_sink


class OutputWorker:
    """Runs the MCAP recorder, the rerun streamer and the comfort meter off the stepping thread.

    The stepping thread only copies each step's ``(t_ns, u, y)`` (``u``: the model inputs as
    used, ``n_inputs`` of them) into a preallocated ring (:meth:`put`, ~1 us, no allocation);
    a worker thread wakes every ``period_s`` and hands the new rows, in order, to ``sinks``
    (``{name: sink}``, callables ``sink(t_ns, u_list, y_row)``).  Why off the stepping
    thread: a recorder chunk flush or a rerun frame there made steps overrun
    (docs/measurements.md).  ``on_thread_start`` (if given) runs first on the worker thread,
    e.g. to set its scheduling policy.

    A sink that raises is *disabled* (the others go on) and its error kept in
    :attr:`sink_errors` (``{name: message}``); :attr:`on_sink_error` (if set) is called
    once with ``(name, message)`` from the worker thread.  That is how a full disk stops
    the recording cleanly while stepping continues.  If the ring overflows (the worker fell
    ``capacity`` rows behind) :attr:`error` is set, every sink is reported failed and no more
    rows are taken (nothing is dropped silently; the files hold a complete prefix).
    :meth:`close` drains the remaining rows before returning.

    Published messages that are not one per step go through :meth:`put_message` into a
    bounded queue (``message_capacity`` messages; a full queue drops and counts, never
    blocks) and from the worker thread into the ``record`` sink, as in the output child.
    """

    def __init__(
        self,
        ny: int,
        sinks: Mapping[str, Callable[[int, list, np.ndarray], Any]],
        capacity: int = 1 << 14,
        period_s: float = 0.01,
        n_inputs: int = 2,
        on_thread_start: Callable[[], Any] | None = None,
        message_capacity: int = 1024,
    ) -> None:
        self._cap = int(capacity)
        self._m = int(n_inputs)
        self._t = np.zeros(self._cap, dtype=np.int64)
        self._u = np.zeros((self._cap, self._m))
        self._y = np.zeros((self._cap, ny))
        for arr in (self._t, self._u, self._y):  # map the pages now, not on the stepping thread
            arr.fill(0)
        self._sinks = dict(sinks)
        self._period = float(period_s)
        self._on_thread_start = on_thread_start
        self.produced = 0
        self.consumed = 0
        self.error = ""
        self.sink_errors: dict[str, str] = {}
        self.on_sink_error: Callable[[str, str], Any] | None = None
        self._msgs: collections.deque = collections.deque()
        self._msg_cap = int(message_capacity)
        #: messages :meth:`put_message` dropped, per topic
        self.message_drops: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="flexride-output", daemon=True)
        self._thread.start()

    def put(self, t_ns: int, u: np.ndarray, y: np.ndarray) -> None:
        """Queue one step (stepping thread); ``u`` has ``n_inputs`` entries."""
        if self.error:
            return
        n = self.produced
        if n - self.consumed >= self._cap:
            # no more rows (the files keep a complete prefix); every sink reported failed
            self.error = (
                f"output worker fell {self._cap} steps behind; "
                f"outputs stopped at sim time {t_ns * 1e-9:.3f} s"
            )
            for name in list(self._sinks):
                fail_sink(self._sinks, name, self.error, self._failed)
            return
        i = n % self._cap
        self._t[i] = t_ns
        self._u[i] = u
        self._y[i] = y
        self.produced = n + 1

    def put_message(self, key: str, t_ns: int, data: bytes) -> bool:
        """Queue one published message for the ``record`` sink (any thread; never blocks);
        False if not queued (no recording, or the queue is full: dropped and counted)."""
        if self.error or "record" not in self._sinks:
            return False
        if len(self._msgs) >= self._msg_cap:
            self.message_drops[key] = self.message_drops.get(key, 0) + 1
            return False
        self._msgs.append((key, t_ns, data))  # deque.append: atomic
        return True

    @property
    def messages_dropped(self) -> int:
        return sum(self.message_drops.values())

    def _drain(self) -> None:
        drain_rows(
            self._t,
            self._u,
            self._y,
            self.consumed,
            self.produced,
            self._sinks,
            self._failed,
            progress=self._set_consumed,
        )
        q = self._msgs
        while q:
            key, t_ns, data = q.popleft()
            deliver_message(self._sinks, key, t_ns, data, self._failed)

    def _set_consumed(self, n: int) -> None:
        self.consumed = n

    def _failed(self, name: str, msg: str) -> None:
        self.sink_errors[name] = msg
        cb = self.on_sink_error
        if cb is not None:
            try:
                cb(name, msg)
            except Exception:
                pass

    def _run(self) -> None:
        if self._on_thread_start is not None:
            self._on_thread_start()
        try:
            while not self._stop.wait(self._period):
                self._drain()
            self._drain()
        except Exception as e:  # pragma: no cover - sinks are guarded individually
            self.error = f"{type(e).__name__}: {e}"

    @property
    def sinks(self) -> tuple[str, ...]:
        return tuple(self._sinks)

    @property
    def backlog(self) -> int:
        return self.produced - self.consumed

    def close(self, timeout_s: float = 30.0) -> None:
        """Drain everything queued, then stop the worker thread."""
        self._stop.set()
        self._thread.join(timeout=timeout_s)
