"""MCAP recording and rerun streaming in a child process, fed through a shared-memory ring.

Why a process: encoding the per-step messages, closing chunks and logging rerun frames on a
thread of the node holds its GIL for bursts of milliseconds, and a 1 kHz stepping thread
waiting for that GIL misses deadlines (figures in docs/measurements.md). Here the
writer has its own interpreter and GIL; the stepping thread copies each step's
``(t_ns, u, y)`` into shared memory (:meth:`OutputProcess.put`: no allocation, one system
call per publication batch).

Protocol (all of it in this module):

* The parent creates an anonymous shared file (``memfd_create``, else an unlinked temp
  file) holding a header and the ring rows ``t_ns[cap]``, ``u[cap, n_inputs]``,
  ``y[cap, ny]``, and passes its descriptor to the child.
* Memory ordering, correct on weakly ordered CPUs (ARM64) by construction: no index is ever
  read from shared memory while the other side may be writing it. Every hand-over goes
  through the kernel, whose locks order memory like a mutex (release on one side, acquire
  on the other):

  - rows parent -> child: after writing rows, :meth:`OutputProcess.put` adds their number
    to a *doorbell* (an ``eventfd``, else a pipe) every ``publish_rows`` rows or
    ``publish_period_s``; the child reads the doorbell and touches only rows counted
    there, so it sees them complete;
  - rows child -> parent (slots free again) and the child's figures (CPU, comfort): JSON
    lines on the child's report pipe; the parent reuses a slot only after a report said it
    was consumed;
  - end: the parent closes the child's stdin (:meth:`OutputProcess.close`) or dies (the
    kernel closes it, even after SIGKILL). End of file on that pipe is ordered after every
    store the parent made, so the child then also drains the rows written but not yet
    published (``produced`` in the header), finishes the files and exits. A SIGKILL of the
    parent thus loses no row it had put.

* Messages that are not one per step (``record`` topics among
  :data:`~flexride_ros.recording.step_messages.MESSAGE_TOPICS`: ``beam_marker``,
  ``comfort``, ``/diagnostics``) go as their published CDR bytes through a
  :class:`~flexride_ros.recording.message_channel.MessageChannel` (bounded, never blocks,
  drops counted per topic: :meth:`OutputProcess.put_message`); the child writes them with
  :meth:`~flexride_ros.recording.mcap_recorder.McapRecorder.record_message` after each
  batch of rows, and after end of file reads the channel until it is empty.
* The child gets its configuration as one JSON line on stdin. It reports on its own pipe:
  ``open_failed`` (a sink could not be opened), ``sink_failed`` (a sink raised while
  running: disabled, the others go on), ``stats`` (rows consumed, CPU, comfort; at most
  every ``_REPORT_PERIOD_S`` or each 1/16 of the ring) and ``closed`` (rows written, errors).
  The child ignores SIGINT / SIGTERM: a Ctrl-C in a terminal reaches the whole process
  group, and the parent decides when recording ends.

Sinks: ``record`` (:class:`~flexride_ros.recording.mcap_recorder.McapRecorder`),
``rerun`` (:class:`~flexride_ros.recording.rerun_stream.RerunStreamer`) and ``foxglove``
(:class:`~flexride_ros.recording.foxglove_live.FoxgloveLive`), each given by its keyword
arguments, and ``comfort`` (a running ISO 2631-1 Wk meter on one output column whose
latest ``(a_w, MTVV, VDV)`` comes back in the ``stats`` reports; the node publishes it from
its executor). Nothing here imports ROS.
"""

from __future__ import annotations

import json
import mmap
import os
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable, Mapping

import numpy as np

from ..solver.comfort import RunningComfort
from .foxglove_live import open_foxglove
from .mcap_recorder import McapRecorder
from .message_channel import MessageChannel, MessageReader
from .rerun_stream import RerunStreamer
from .step_messages import MESSAGE_TOPICS

_HEADER_WORDS = 16  # int64; only word 0 is used (room for alignment / later fields)
_PRODUCED = 0  # rows written by the parent; read by the child only after EOF
_REPORT_PERIOD_S = 0.1  # the child's ``stats`` reports, at most this often (s) ...
_REPORT_FRACTION = 16  # ... or whenever a sixteenth of the ring was consumed
CHILD_NICE = 10  #: the child's nice value (at least; see lower_priority)


def _layout(capacity: int, n_inputs: int, ny: int) -> tuple[int, int, int, int]:
    """Byte offsets of t, u, y and the total size (all 8-byte aligned)."""
    o_t = _HEADER_WORDS * 8
    o_u = o_t + 8 * capacity
    o_y = o_u + 8 * capacity * n_inputs
    return o_t, o_u, o_y, o_y + 8 * capacity * ny


def _views(buf: Any, capacity: int, n_inputs: int, ny: int) -> tuple[np.ndarray, ...]:
    o_t, o_u, o_y, _ = _layout(capacity, n_inputs, ny)
    hdr = np.frombuffer(buf, dtype=np.int64, count=_HEADER_WORDS, offset=0)
    t = np.frombuffer(buf, dtype=np.int64, count=capacity, offset=o_t)
    u = np.frombuffer(buf, dtype=np.float64, count=capacity * n_inputs, offset=o_u).reshape(
        capacity, n_inputs
    )
    y = np.frombuffer(buf, dtype=np.float64, count=capacity * ny, offset=o_y).reshape(capacity, ny)
    return hdr, t, u, y


def _shared_fd(size: int) -> int:
    """An anonymous file descriptor of ``size`` bytes that a child can inherit."""
    if hasattr(os, "memfd_create"):
        # close-on-exec: only the output child gets it (pass_fds), no other program we start
        fd = os.memfd_create("flexride-output-ring", os.MFD_CLOEXEC)
    else:  # pragma: no cover - non-Linux POSIX
        f = tempfile.TemporaryFile(dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
        fd = os.dup(f.fileno())
        f.close()
    os.ftruncate(fd, size)
    return fd


class Doorbell:
    """A row counter handed from one process to another through the kernel.

    ``ring(n)`` adds ``n`` (a ``write`` system call), ``take()`` returns the sum added since
    the last ``take`` and clears it (non-blocking, 0 if nothing). The kernel takes the same
    lock in both calls, so everything the ringing thread stored before ``ring`` is visible to
    the thread after its ``take`` returned the count, on any CPU. An ``eventfd`` (Linux),
    else a non-blocking pipe of 8-byte counts. ``fds`` go to the other process (pass_fds);
    :meth:`from_fds` rebuilds it there.
    """

    _COUNT = struct.Struct("<Q")

    def __init__(self, fds: tuple[int, int] | None = None) -> None:
        if fds is not None:
            self.rfd, self.wfd = fds
        elif hasattr(os, "eventfd"):
            self.rfd = self.wfd = os.eventfd(0, os.EFD_CLOEXEC | os.EFD_NONBLOCK)
        else:  # pragma: no cover - non-Linux POSIX
            self.rfd, self.wfd = os.pipe()
            os.set_blocking(self.rfd, False)
            os.set_blocking(self.wfd, False)
        self.eventfd = self.rfd == self.wfd

    @classmethod
    def from_fds(cls, fds: Any) -> "Doorbell":
        r, w = (int(x) for x in fds)
        for fd in {r, w}:
            os.set_blocking(fd, False)
        return cls((r, w))

    @property
    def fds(self) -> tuple[int, int]:
        return self.rfd, self.wfd

    def ring(self, n: int) -> bool:
        """Add ``n``; False if the kernel refused (a full fallback pipe): ring again later."""
        try:
            if self.eventfd:
                os.eventfd_write(self.wfd, n)
            else:
                os.write(self.wfd, self._COUNT.pack(n))  # 8 bytes < PIPE_BUF: never torn
        except BlockingIOError:
            return False
        return True

    def take(self) -> int:
        try:
            if self.eventfd:
                return os.eventfd_read(self.rfd)
            data = os.read(self.rfd, 8 * 4096)
        except BlockingIOError:
            return 0
        return sum(c for (c,) in self._COUNT.iter_unpack(data))

    def close(self) -> None:
        for fd in {self.rfd, self.wfd}:
            try:
                os.close(fd)
            except OSError:
                pass


class OutputProcess:
    """The parent's handle on the output child process (same interface as the node's worker).

    Parameters
    ----------
    ny : number of model outputs per step (the row ``y`` of :meth:`put`).
    n_inputs : number of model inputs per step (road front, rear[, actuator forces]).
    record : keyword arguments of ``McapRecorder`` (``path`` included), or None.
    rerun : keyword arguments of ``RerunStreamer`` (``mode`` included), or None.
    foxglove : keyword arguments of :class:`~flexride_ros.recording.foxglove_live.FoxgloveLive`
        (:func:`~flexride_ros.recording.foxglove_live.foxglove_spec`), or None.
    comfort : ``{"fs_hz": rate, "index": column of y}``: the child also runs an ISO 2631-1
        Wk :class:`~flexride_ros.solver.comfort.RunningComfort` on that output, read with
        :meth:`comfort`; or None.
    capacity : ring rows; at 1 kHz the default 2**15 lets the child fall 32 s behind (its
        start, ~2 s, included) before :attr:`error` is set.
    period_s : how often the child looks for new rows (s).
    publish_rows, publish_period_s : :meth:`put` rings the doorbell once ``publish_rows``
        rows are waiting (at most a quarter ring) or ``publish_period_s`` (s) after the last
        ring, whichever comes first (at 1 kHz: one system call per 2 ms by default). Rows not
        yet published reach the child at the next ring, at :meth:`close` or when the parent
        dies.

    Attributes
    ----------
    sink_errors : ``{name: message}`` of the sinks that failed (at open or while running).
    on_sink_error : called as ``f(name, message, at_open)`` from a reader thread when a sink
        fails; ``at_open`` tells an open failure from a failure while running.
    messages_dropped : messages :meth:`put_message` could not queue (channel full, too
        large, child gone), all topics; :attr:`message_drops` per topic.
    error : set when the ring overflowed or the child died unexpectedly (nothing dropped
        silently). Either way every sink is reported failed through :attr:`on_sink_error`
        (``at_open`` False) and :meth:`put` stops writing, so the files hold a complete prefix
        of the run; :meth:`put` never raises.
    """

    def __init__(
        self,
        ny: int,
        n_inputs: int,
        *,
        record: Mapping[str, Any] | None = None,
        rerun: Mapping[str, Any] | None = None,
        comfort: Mapping[str, Any] | None = None,
        capacity: int = 1 << 15,
        period_s: float = 0.05,
        publish_rows: int = 64,
        publish_period_s: float = 0.002,
        foxglove: Mapping[str, Any] | None = None,
    ) -> None:
        self._cap, self._m, self._ny = int(capacity), int(n_inputs), int(ny)
        self._publish_rows = max(1, min(int(publish_rows), self._cap // 4))
        self._publish_period_ns = max(0, int(publish_period_s * 1e9))
        size = _layout(self._cap, self._m, self._ny)[3]
        self._fd = _shared_fd(size)
        self._bell: Doorbell | None = None
        self._msgs: Any = None
        try:
            keys = [k for k in (record or {}).get("topics") or () if k in MESSAGE_TOPICS]
            if keys:
                self._msgs = MessageChannel(keys)
            self._bell = Doorbell()
            self._mm = mmap.mmap(self._fd, size)
            self._start(record, rerun, comfort, period_s, foxglove)
        except BaseException:
            self._abandon()
            raise

    def _abandon(self) -> None:
        """Release what a failed start left (the caller falls back to in-process sinks)."""
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        for f in (getattr(self, "_reports", None), getattr(proc, "stdin", None)):
            try:
                if f is not None:
                    f.close()
            except OSError:
                pass
        mm = getattr(self, "_mm", None)
        if mm is not None:
            self._hdr = self._t = self._u = self._y = None  # type: ignore[assignment]
            try:
                mm.close()
            except BufferError:
                pass
        if self._bell is not None:
            self._bell.close()
        if self._msgs is not None:
            self._msgs.close()
        os.close(self._fd)

    def _start(
        self,
        record: Mapping[str, Any] | None,
        rerun: Mapping[str, Any] | None,
        comfort: Mapping[str, Any] | None,
        period_s: float,
        foxglove: Mapping[str, Any] | None = None,
    ) -> None:
        self._hdr, self._t, self._u, self._y = _views(self._mm, self._cap, self._m, self._ny)
        for a in (self._t, self._u, self._y):  # fault every page in now: a flat RSS from the
            a.fill(0)  # start, no page faults on the stepping thread
        self.produced = 0
        self._published = 0
        self._next_publish_ns = 0
        self._consumed = 0  # as last reported by the child (a slot is reused only after)
        self._child_cpu_ns = 0
        self.error = ""
        self.sink_errors: dict[str, str] = {}
        self.on_sink_error: Callable[[str, str, bool], Any] | None = None
        self.closed_report: dict[str, Any] = {}
        self._last_comfort: tuple[float, float, float] | None = None
        self._stopped = False  # overflow or child death: put() writes no more
        self._closing = False
        self._sinks = [
            name
            for name, spec in (
                ("record", record),
                ("rerun", rerun),
                ("comfort", comfort),
                ("foxglove", foxglove),
            )
            if spec
        ]
        assert self._bell is not None
        spec = {
            "fd": self._fd,
            "doorbell": list(self._bell.fds),
            "capacity": self._cap,
            "n_inputs": self._m,
            "ny": self._ny,
            "period_s": float(period_s),
            "record": dict(record) if record else None,
            "rerun": dict(rerun) if rerun else None,
            "comfort": dict(comfort) if comfort else None,
            "foxglove": dict(foxglove) if foxglove else None,
        }
        fds = {self._fd, *self._bell.fds}
        if self._msgs is not None:
            spec["messages"] = {"fd": self._msgs.receiver_fd, "topics": list(self._msgs.topics)}
            fds.add(self._msgs.receiver_fd)
        r_fd, w_fd = os.pipe()
        self._reports = os.fdopen(r_fd, "rb")
        spec["report_fd"] = w_fd
        env = dict(os.environ)
        # the child imports this package from wherever the parent did (venv, colcon install)
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env["PYTHONPATH"] = os.pathsep.join(
            [root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
        )
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "flexride_ros.recording.output_process"],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            pass_fds=tuple(fds | {w_fd}),
            env=env,
            close_fds=True,
            start_new_session=True,
        )  # a terminal's Ctrl-C reaches the node only
        os.close(w_fd)
        lower_priority(self._proc.pid)  # before its imports, which take a CPU for a second
        if self._msgs is not None:
            self._msgs.close_receiver()  # the child's copy is the only reader now
        assert self._proc.stdin is not None
        self._proc.stdin.write((json.dumps(spec) + "\n").encode())
        self._proc.stdin.flush()
        self._reader = threading.Thread(
            target=self._read_reports, name="flexride-output-reports", daemon=True
        )
        self._reader.start()

    # ---- stepping thread -----------------------------------------------------------------
    def put(self, t_ns: int, u: np.ndarray, y: np.ndarray) -> None:
        """Queue one step (stepping thread): no allocation; a system call per publication."""
        if self._stopped:
            return
        n = self.produced
        if n - self._consumed >= self._cap:
            self._stop_all(
                f"output process fell {self._cap} steps behind; recording stopped at "
                f"t = {t_ns * 1e-9:.3f} s (the files end there)"
            )
            return
        i = n % self._cap
        self._t[i] = t_ns
        self._u[i] = u
        self._y[i] = y
        n += 1
        self.produced = n
        self._hdr[_PRODUCED] = n  # read by the child only after EOF (module docstring)
        if (
            n - self._published >= self._publish_rows
            or time.monotonic_ns() >= self._next_publish_ns
        ):
            self._publish(n)

    def put_message(self, key: str, t_ns: int, data: bytes) -> bool:
        """Queue one published message of ``key`` (a recorded key of ``MESSAGE_TOPICS``) with
        ``log_time`` ``t_ns``; ``data``: its serialized CDR. Any thread (one per topic);
        never blocks; False if not queued (dropped and counted, or not recorded)."""
        if self._msgs is None or self._stopped or self._closing or "record" in self.sink_errors:
            return False
        return self._msgs.send(key, t_ns, data)

    @property
    def message_topics(self) -> tuple[str, ...]:
        """The keys :meth:`put_message` carries."""
        return self._msgs.topics if self._msgs is not None else ()

    @property
    def messages_dropped(self) -> int:
        return sum(self._msgs.dropped) if self._msgs is not None else 0

    @property
    def message_drops(self) -> dict[str, int]:
        return self._msgs.drops() if self._msgs is not None else {}

    def _publish(self, n: int) -> None:
        assert self._bell is not None
        if self._bell.ring(n - self._published):  # the rows before n are complete
            self._published = n
            self._next_publish_ns = time.monotonic_ns() + self._publish_period_ns

    def _stop_all(self, message: str) -> None:
        """Overflow or child death: no more rows; every live sink reported failed, once."""
        if self._stopped:
            return
        self._stopped = True
        self.error = self.error or message
        for name in self._sinks:
            if name not in self.sink_errors:
                self._sink_failed(name, message, False)

    def _sink_failed(self, name: str, message: str, at_open: bool) -> None:
        self.sink_errors[name] = message
        cb = self.on_sink_error
        if cb is not None:
            try:
                cb(name, message, at_open)
            except Exception:
                pass

    # ---- status --------------------------------------------------------------------------
    @property
    def consumed(self) -> int:
        """Rows the child has handed to its sinks, as of its last report (at most
        ``_REPORT_PERIOD_S`` old while it runs; exact after :meth:`close`)."""
        return self._consumed

    @property
    def backlog(self) -> int:
        return self.produced - self._consumed

    @property
    def sinks(self) -> tuple[str, ...]:
        return tuple(s for s in self._sinks if s not in self.sink_errors)

    @property
    def child_cpu_s(self) -> float:
        """CPU time the child has used since it opened its sinks (s; the one-off imports,
        ~2 s, are not counted, as the node's own start-up is not), as of its last report."""
        return self._child_cpu_ns * 1e-9

    def comfort(self) -> tuple[float, float, float] | None:
        """``(a_w, MTVV, VDV)`` after the last reported drain (one report: a consistent
        snapshot), or None before the first one (or without ``comfort``)."""
        return self._last_comfort

    @property
    def pid(self) -> int:
        return self._proc.pid

    def _read_reports(self) -> None:
        for line in self._reports:
            try:
                ev = json.loads(line)
            except ValueError:
                continue
            kind = ev.get("event")
            if kind in ("stats", "closed"):
                self._child_cpu_ns = int(ev.get("cpu_ns", self._child_cpu_ns))
                c = ev.get("comfort")
                if c is not None:
                    self._last_comfort = (float(c[0]), float(c[1]), float(c[2]))
                self._consumed = int(ev.get("consumed", self._consumed))
                if kind == "closed":
                    self.closed_report = ev
            elif kind in ("open_failed", "sink_failed"):
                self._sink_failed(
                    str(ev.get("name")), str(ev.get("message")), kind == "open_failed"
                )
        # the report pipe ended: the child exited. Before close() asked it to, that is a death.
        if not self._closing and not self.closed_report:
            rc = self._proc.wait()
            self._stop_all(f"output process died (exit code {rc}); recording stopped")

    def close(self, timeout_s: float = 60.0) -> None:
        """Let the child drain the ring and finish its files, wait for it (idempotent)."""
        self._closing = True
        if self._proc.stdin is not None and not self._proc.stdin.closed:
            try:
                self._proc.stdin.close()  # EOF: drain, finish, exit
            except OSError:
                pass
        try:
            rc = self._proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            rc = self._proc.wait()
            self.error = (
                self.error or f"output process did not finish within {timeout_s:g} s (killed)"
            )
        self._reader.join(timeout=5.0)
        try:
            self._reports.close()
        except OSError:
            pass
        if rc != 0 and not self.error:
            self.error = f"output process exited with code {rc}"
        if not self.closed_report and not self.error:
            self.error = "output process ended without its closing report"
        if self._mm is not None:
            self._hdr = self._t = self._u = self._y = None  # type: ignore[assignment]
            self._mm.close()
            self._mm = None
            os.close(self._fd)
            if self._bell is not None:
                self._bell.close()
                self._bell = None
            if self._msgs is not None:
                self._msgs.close()


# ---------------------------------------------------------------------------------------
# Child side
# ---------------------------------------------------------------------------------------


def drain_rows(
    t: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    start: int,
    end: int,
    sinks: dict[str, Callable[[int, list, np.ndarray], Any]],
    on_failed: Callable[[str, str], Any],
    progress: Callable[[int], Any] | None = None,
    every: int = 256,
) -> int:
    """Hand the ring rows ``start .. end-1`` (row ``n`` at index ``n % len(t)``), in order, to
    every sink as ``sinks[name](t_ns, u_list, y_row)``. ``y_row`` is a view of the ring,
    valid only during the call (a sink copies what it keeps).

    A sink that raises is removed from ``sinks`` and reported once as ``on_failed(name,
    message)``; the others go on. Another thread may remove sinks meanwhile (``fail_sink``).
    ``progress(n)``, if given, is told the rows done every ``every`` rows and at the end.
    Used by the output child and by the node's in-process fallback. Returns ``end``.
    """
    cap = len(t)
    for n in range(start, end):
        i = n % cap
        tn, ui, yi = int(t[i]), u[i].tolist(), y[i]
        for name in list(sinks):
            sink = sinks.get(name)
            if sink is None:
                continue
            try:
                sink(tn, ui, yi)
            except Exception as e:
                fail_sink(sinks, name, str(e) or type(e).__name__, on_failed)
        if progress is not None and n % every == every - 1:
            progress(n + 1)
    if progress is not None:
        progress(end)
    return end


def fail_sink(
    sinks: dict[str, Any], name: str, message: str, on_failed: Callable[[str, str], Any]
) -> None:
    """Remove sink ``name`` and report it once (``on_failed`` must not raise)."""
    if sinks.pop(name, None) is not None:
        on_failed(name, message)


def deliver_message(
    sinks: dict[str, Any], key: str, t_ns: int, data: bytes, on_failed: Callable[[str, str], Any]
) -> bool:
    """Write one published message into the ``record`` sink (its ``message`` method:
    :meth:`McapRecorder.record_message`); False if there is none (disabled). A sink that
    raises is failed as in :func:`drain_rows`."""
    sink = sinks.get("record")
    write = getattr(sink, "message", None)
    if write is None:
        return False
    try:
        write(key, t_ns, data)
    except Exception as e:
        fail_sink(sinks, "record", str(e) or type(e).__name__, on_failed)
        return False
    return True


def _record_sink(rec: Any) -> Callable[[int, list, np.ndarray], None]:
    """The ``record`` sink of a McapRecorder: a step per call; ``.message`` writes a message."""
    if rec.actuator_topics:

        def sink(t, u, y):
            rec.record_step(t, u[0], u[1], y, (u[2], u[3]))
    else:

        def sink(t, u, y):
            rec.record_step(t, u[0], u[1], y)

    sink.message = rec.record_message  # type: ignore[attr-defined]
    return sink


def open_sinks(
    record: Mapping[str, Any] | None,
    rerun: Mapping[str, Any] | None,
    on_open_failed: Callable[[str, str], Any],
) -> tuple[dict[str, Callable], dict[str, Callable]]:
    """Open the ``record`` / ``rerun`` sinks from their keyword arguments.

    Returns ``(sinks, closers)``: ``sinks[name](t_ns, u_list, y_row)`` writes one step,
    ``closers[name]()`` finishes the file. A sink that cannot be opened is left out and
    reported as ``on_open_failed(name, message)``. Used by the child, and by the node
    in-process when no child can be started.
    """
    sinks: dict[str, Callable[[int, list, np.ndarray], Any]] = {}
    closers: dict[str, Callable[[], Any]] = {}
    if record:
        try:
            kw = dict(record)
            rec = McapRecorder(kw.pop("path"), **kw).open()
            sinks["record"] = _record_sink(rec)
            closers["record"] = rec.close
        except Exception as e:
            on_open_failed("record", str(e) or type(e).__name__)
    if rerun:
        try:
            kw = dict(rerun)
            rr = RerunStreamer(kw.pop("mode"), **kw).open()
            first_ns: list[int] = []

            def rerun_sink(t, u, y):
                # rows carry the step's stamp on the node's ROS clock; rerun's sim_time timeline
                # is the time since the first step (a duration), actuator forces included
                if not first_ns:
                    first_ns.append(int(t))
                return rr.write(int(t) - first_ns[0], u, y)

            sinks["rerun"] = rerun_sink
            closers["rerun"] = rr.close
        except Exception as e:  # rerun raises assorted errors (ImportError, RuntimeError...)
            on_open_failed("rerun", str(e) or type(e).__name__)
    return sinks, closers


def lower_priority(pid: int = 0) -> None:
    """Give process ``pid`` (0: this one) at least nice :data:`CHILD_NICE`.  Its writing can
    wait (the ring holds seconds); the node's normal-priority threads (the stepping threads
    when SCHED_FIFO is refused, DDS, whose mutexes the publishing stepping thread takes)
    should not wait for it.  Applied to the child's only thread, it holds for every thread
    the child starts later."""
    try:
        if os.getpriority(os.PRIO_PROCESS, pid) < CHILD_NICE:
            os.setpriority(os.PRIO_PROCESS, pid, CHILD_NICE)
    except OSError:
        pass


class _OutputChild:
    """The output child's side of the protocol: the ring, the sinks, the report pipe.

    Built from the configuration line; :meth:`open` takes the pipes, maps the ring and opens
    the sinks, :meth:`run` drains rows and messages until EOF on stdin, :meth:`finish`
    closes the sinks and sends the ``closed`` report.
    """

    def __init__(self, spec: Mapping[str, Any]) -> None:
        self.spec = spec
        self._lock = threading.Lock()
        self.stop = threading.Event()
        self.cap = int(spec["capacity"])
        self.step = max(1, self.cap // _REPORT_FRACTION)
        self.sinks: dict[str, Callable[[int, list, np.ndarray], Any]] = {}
        self.closers: dict[str, Callable[[], Any]] = {}
        self.errors: dict[str, str] = {}
        self.written: dict[str, int] = {}
        self.meter: Any = None
        self.reader: Any = None
        self._sent_n = 0
        self._sent_at = 0.0
        self._cpu0 = 0

    def report(self, **ev: Any) -> None:
        """One JSON line on the report pipe (from any thread)."""
        with self._lock:
            try:
                self.out.write(json.dumps(ev) + "\n")
            except OSError:
                pass

    def _wait_eof(self) -> None:
        try:
            while sys.stdin.buffer.read(4096):
                pass
        except OSError:
            pass
        self.stop.set()

    def open_failed(self, name: str, msg: str) -> None:
        self.report(event="open_failed", name=name, message=msg)

    def failed(self, name: str, msg: str) -> None:
        self.errors[name] = msg
        self.report(event="sink_failed", name=name, message=msg)

    def open(self) -> None:
        """Take the doorbell and the report pipe, watch stdin for EOF, map the ring, open the
        sinks and the message reader."""
        spec = self.spec
        self.bell = Doorbell.from_fds(spec["doorbell"])
        for fd in {int(spec["fd"]), int(spec["report_fd"]), *self.bell.fds}:
            os.set_inheritable(fd, False)  # not into a rerun viewer this child may spawn
        self.out = os.fdopen(int(spec["report_fd"]), "w", buffering=1)
        threading.Thread(target=self._wait_eof, name="stdin-eof", daemon=True).start()
        m, ny = int(spec["n_inputs"]), int(spec["ny"])
        size = _layout(self.cap, m, ny)[3]
        self._mm = mmap.mmap(int(spec["fd"]), size)
        self.hdr, self.t, self.u, self.y = _views(self._mm, self.cap, m, ny)
        _ = int(self.t.sum()) + float(self.u.sum()) + float(self.y.sum())  # map every page now
        self.sinks, self.closers = open_sinks(
            spec.get("record"), spec.get("rerun"), self.open_failed
        )
        if spec.get("foxglove"):
            open_foxglove(spec["foxglove"], self.sinks, self.closers, self.open_failed)
        if spec.get("comfort"):
            self.meter = RunningComfort(float(spec["comfort"]["fs_hz"]), "Wk")
            self._i_acc = int(spec["comfort"]["index"])
            self.sinks["comfort"] = self._meter_row
        self._cpu0 = time.process_time_ns()  # report the running cost, not the start-up imports
        self._sent_at = time.monotonic()
        if spec.get("messages"):
            self.reader = MessageReader(spec["messages"]["fd"], spec["messages"]["topics"])
            os.set_inheritable(int(spec["messages"]["fd"]), False)

    def _meter_row(self, tn: int, ui: list, yi: np.ndarray) -> None:
        self.meter.update(yi.item(self._i_acc))

    def stats(self, n: int, event: str = "stats", force: bool = False, **extra: Any) -> None:
        """Tell the parent rows ``< n`` are consumed (their slots are free again): sent after
        the rows were handed over, through a pipe (ordered, see the module docstring)."""
        now = time.monotonic()
        if not force and n - self._sent_n < self.step and now - self._sent_at < _REPORT_PERIOD_S:
            return
        self._sent_n, self._sent_at = n, now
        rc = self.meter
        comfort = (
            [rc.a_w, rc.mtvv, rc.vdv] if rc is not None and "comfort" in self.sinks and n else None
        )
        self.report(
            event=event,
            consumed=n,
            cpu_ns=time.process_time_ns() - self._cpu0,
            comfort=comfort,
            **extra,
        )

    def on_message(self, key: str, t_ns: int, data: bytes) -> None:
        if deliver_message(self.sinks, key, t_ns, data, self.failed):
            self.written[key] = self.written.get(key, 0) + 1

    def run(self) -> int:
        """Drain the rows as the doorbell counts them (and the messages) until EOF on stdin,
        then the rest; returns the rows consumed."""
        period = float(self.spec["period_s"])
        consumed = published = 0
        while True:
            stopping = self.stop.is_set()
            published += self.bell.take()
            if stopping:
                # EOF on stdin: the parent closed it or died, after all its stores; the rows
                # written but not yet published count too
                published = max(published, int(self.hdr[_PRODUCED]))
            consumed = drain_rows(
                self.t,
                self.u,
                self.y,
                consumed,
                published,
                self.sinks,
                self.failed,
                progress=self.stats,
                every=min(256, self.step),
            )
            if self.reader is not None:
                # after EOF: everything the parent sent, it sent before
                self.reader.read(self.on_message)
            if stopping:
                return consumed
            self.stop.wait(period)

    def finish(self, consumed: int) -> bool:
        """Close every sink and send the ``closed`` report; True if a viewer did not take
        the stream's end (the SDK's thread would then hold the exit)."""
        stuck = False
        for name, close in self.closers.items():
            try:
                close()
            except Exception as e:
                self.errors.setdefault(name, str(e) or type(e).__name__)
                stuck = stuck or type(e).__name__ == "ViewerTimeout"
        self.stats(consumed, event="closed", force=True, errors=self.errors, messages=self.written)
        return stuck


def child_main() -> int:
    """Entry point of the child (``python -m flexride_ros.recording.output_process``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    lower_priority()  # again, in case the parent could not (it does so at once)
    child = _OutputChild(json.loads(sys.stdin.buffer.readline() or b"{}"))
    child.open()
    consumed = child.run()
    if child.finish(consumed):  # every file is finished: leave without waiting for the viewer
        child.out.flush()
        os._exit(0)
    return 0


if __name__ == "__main__":
    sys.exit(child_main())
