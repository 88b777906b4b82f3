"""MCAP recording and rerun streaming in a child process, fed through a shared-memory ring.

Why a process: the stepping thread of the sim node runs at 1 kHz, a period of 1 ms.
Encoding ~6 MCAP messages per step, closing 1 MiB chunks and logging rerun frames on a
thread of the same process holds the GIL for bursts of 1-6 ms, and every burst that meets a
deadline delays a step (``flexride bench-node``: 99.24 % of the steps on time with the
writer thread, 99.54 % with recording off, on the 2-vCPU machine of the README). Here the
writer has its own interpreter and GIL; the stepping thread only copies each step's
``(t_ns, u, y)`` into shared memory (:meth:`OutputProcess.put`, ~1 us, no allocation, no
system call).

Protocol (all of it in this module):

* The parent creates an anonymous shared file (``memfd_create``, else an unlinked temp
  file) holding a header (``produced``, ``consumed``, child CPU time) and the ring rows
  ``t_ns[cap]``, ``u[cap, n_inputs]``, ``y[cap, ny]``, and passes its descriptor to the child.
  The parent is the only writer of ``produced`` (after writing the row), the child the only
  writer of ``consumed`` (after handing the row to every sink).  The ordering relies on
  aligned 8-byte stores becoming visible in program order (x86-TSO); on weakly ordered CPUs
  (ARM) a row could be read before it is complete (not tested there).
* The child gets its configuration as one JSON line on stdin. End of file on stdin means
  "drain the ring, finish the files, exit"; the parent closes stdin in :meth:`close`, and a
  parent that dies (even by SIGKILL) closes it too, so the files are finished either way.
* The child reports on its own pipe (JSON lines): ``open_failed`` (a sink could not be
  opened), ``sink_failed`` (a sink raised while running: disabled, the others go on) and
  ``closed`` (rows written, errors). The child ignores SIGINT / SIGTERM: a Ctrl-C in a
  terminal reaches the whole process group, and the parent decides when recording ends.

Sinks: ``record`` (:class:`~flexride_ros.recording.mcap_recorder.McapRecorder`) and
``rerun`` (:class:`~flexride_ros.recording.rerun_stream.RerunStreamer`), each given by its
keyword arguments, and ``comfort`` (a running ISO 2631-1 Wk meter on one output column,
whose latest ``(a_w, MTVV, VDV)`` the child writes to the header under a sequence lock after
each drain; the node publishes it from its executor). Nothing here imports ROS.
"""
from __future__ import annotations

import json
import mmap
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable, Mapping

import numpy as np

_HEADER_WORDS = 16         # int64: produced, consumed, child CPU ns, comfort seq; float64 comfort
_PRODUCED, _CONSUMED, _CHILD_CPU_NS, _COMFORT_SEQ = 0, 1, 2, 3
_COMFORT = slice(4, 7)     # a_w, MTVV, VDV (float64 view of the header), guarded by the seq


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
    u = np.frombuffer(buf, dtype=np.float64, count=capacity * n_inputs, offset=o_u).reshape(capacity, n_inputs)
    y = np.frombuffer(buf, dtype=np.float64, count=capacity * ny, offset=o_y).reshape(capacity, ny)
    return hdr, t, u, y


def _shared_fd(size: int) -> int:
    """An anonymous file descriptor of ``size`` bytes that a child can inherit."""
    if hasattr(os, "memfd_create"):
        # close-on-exec: only the output child gets it (pass_fds), no other program we start
        fd = os.memfd_create("flexride-output-ring", os.MFD_CLOEXEC)
    else:   # pragma: no cover - non-Linux POSIX
        f = tempfile.TemporaryFile(dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
        fd = os.dup(f.fileno())
        f.close()
    os.ftruncate(fd, size)
    return fd


class OutputProcess:
    """The parent's handle on the output child process (same interface as the node's worker).

    Parameters
    ----------
    ny : number of model outputs per step (the row ``y`` of :meth:`put`).
    n_inputs : number of model inputs per step (road front, rear[, actuator forces]).
    record : keyword arguments of ``McapRecorder`` (``path`` included), or None.
    rerun : keyword arguments of ``RerunStreamer`` (``mode`` included), or None.
    comfort : ``{"fs_hz": rate, "index": column of y}``: the child also runs an ISO 2631-1
        Wk :class:`~flexride_ros.solver.comfort.RunningComfort` on that output, read with
        :meth:`comfort`; or None.
    capacity : ring rows; at 1 kHz the default 2**15 lets the child fall 32 s behind (its
        start, ~2 s, included) before :attr:`error` is set.
    period_s : how often the child looks for new rows (s).

    Attributes
    ----------
    sink_errors : ``{name: message}`` of the sinks that failed (at open or while running).
    on_sink_error : called as ``f(name, message, at_open)`` from a reader thread when a sink
        fails; ``at_open`` tells an open failure from a failure while running.
    error : set when the ring overflowed or the child died unexpectedly (nothing dropped
        silently). Either way every sink is reported failed through :attr:`on_sink_error`
        (``at_open`` False) and :meth:`put` stops writing, so the files hold a complete prefix
        of the run; :meth:`put` never raises.
    """

    def __init__(self, ny: int, n_inputs: int, *, record: Mapping[str, Any] | None = None,
                 rerun: Mapping[str, Any] | None = None, comfort: Mapping[str, Any] | None = None,
                 capacity: int = 1 << 15,
                 period_s: float = 0.05) -> None:
        self._cap, self._m, self._ny = int(capacity), int(n_inputs), int(ny)
        size = _layout(self._cap, self._m, self._ny)[3]
        self._fd = _shared_fd(size)
        try:
            self._mm = mmap.mmap(self._fd, size)
            self._start(record, rerun, comfort, period_s)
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
            self._hdr = self._t = self._u = self._y = self._hdr_f = None  # type: ignore[assignment]
            try:
                mm.close()
            except BufferError:
                pass
        os.close(self._fd)

    def _start(self, record: Mapping[str, Any] | None, rerun: Mapping[str, Any] | None,
               comfort: Mapping[str, Any] | None, period_s: float) -> None:
        self._hdr, self._t, self._u, self._y = _views(self._mm, self._cap, self._m, self._ny)
        self._hdr_f = self._hdr.view(np.float64)
        for a in (self._t, self._u, self._y):   # fault every page in now: a flat RSS from the
            a.fill(0)                           # start, no page faults on the stepping thread
        self.produced = 0
        self.error = ""
        self.sink_errors: dict[str, str] = {}
        self.on_sink_error: Callable[[str, str, bool], Any] | None = None
        self.closed_report: dict[str, Any] = {}
        self._last_comfort: tuple[float, float, float] | None = None
        self._stopped = False       # overflow or child death: put() writes no more
        self._closing = False
        self._sinks = [name for name, spec in (("record", record), ("rerun", rerun), ("comfort", comfort))
                       if spec]
        spec = {"fd": self._fd, "capacity": self._cap, "n_inputs": self._m, "ny": self._ny,
                "period_s": float(period_s), "record": dict(record) if record else None,
                "rerun": dict(rerun) if rerun else None, "comfort": dict(comfort) if comfort else None}
        r_fd, w_fd = os.pipe()
        self._reports = os.fdopen(r_fd, "rb")
        spec["report_fd"] = w_fd
        env = dict(os.environ)
        # the child imports this package from wherever the parent did (venv, colcon install)
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "flexride_ros.recording.output_process"],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, pass_fds=(self._fd, w_fd), env=env,
            close_fds=True, start_new_session=True)   # a terminal's Ctrl-C reaches the node only
        os.close(w_fd)
        assert self._proc.stdin is not None
        self._proc.stdin.write((json.dumps(spec) + "\n").encode())
        self._proc.stdin.flush()
        self._reader = threading.Thread(target=self._read_reports, name="flexride-output-reports", daemon=True)
        self._reader.start()

    # ---- stepping thread -----------------------------------------------------------------
    def put(self, t_ns: int, u: np.ndarray, y: np.ndarray) -> None:
        """Queue one step (stepping thread): ~1 us, no allocation, no system call."""
        if self._stopped:
            return
        n = self.produced
        if n - int(self._hdr[_CONSUMED]) >= self._cap:
            self._stop_all(f"output process fell {self._cap} steps behind; recording stopped at "
                           f"sim time {t_ns * 1e-9:.3f} s (the files end there)")
            return
        i = n % self._cap
        self._t[i] = t_ns
        self._u[i] = u
        self._y[i] = y
        self.produced = n + 1
        self._hdr[_PRODUCED] = n + 1      # published after the row (x86-TSO / aligned store)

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
        return int(self._hdr[_CONSUMED])

    @property
    def backlog(self) -> int:
        return self.produced - self.consumed

    @property
    def sinks(self) -> tuple[str, ...]:
        return tuple(s for s in self._sinks if s not in self.sink_errors)

    @property
    def child_cpu_s(self) -> float:
        """CPU time the child has used since it opened its sinks (s; the one-off imports,
        ~2 s, are not counted, as the node's own start-up is not), updated every poll."""
        return int(self._hdr[_CHILD_CPU_NS]) * 1e-9

    def comfort(self) -> tuple[float, float, float] | None:
        """``(a_w, MTVV, VDV)`` of the last drained step (a consistent snapshot), or None
        before the first one (or without ``comfort``)."""
        hdr, f = self._hdr, self._hdr_f
        if hdr is None or f is None or self._stopped:
            return self._last_comfort
        for _ in range(1000):           # seqlock: retry while the child is writing (odd seq)
            s0 = int(hdr[_COMFORT_SEQ])
            if s0 % 2:
                continue
            vals = (float(f[4]), float(f[5]), float(f[6]))
            if s0 == int(hdr[_COMFORT_SEQ]):
                if s0:
                    self._last_comfort = vals
                return self._last_comfort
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
            if kind in ("open_failed", "sink_failed"):
                self._sink_failed(str(ev.get("name")), str(ev.get("message")), kind == "open_failed")
            elif kind == "closed":
                self.closed_report = ev
        # the report pipe ended: the child exited. Before close() asked it to, that is a death.
        if not self._closing and not self.closed_report:
            rc = self._proc.wait()
            self._stop_all(f"output process died (exit code {rc}); recording stopped")

    def close(self, timeout_s: float = 60.0) -> None:
        """Let the child drain the ring and finish its files, wait for it (idempotent)."""
        self._closing = True
        if self._proc.stdin is not None and not self._proc.stdin.closed:
            try:
                self._proc.stdin.close()           # EOF: drain, finish, exit
            except OSError:
                pass
        try:
            rc = self._proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            rc = self._proc.wait()
            self.error = self.error or f"output process did not finish within {timeout_s:g} s (killed)"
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
            self.comfort()
            self._hdr_f = None          # type: ignore[assignment]
            cpu = self.child_cpu_s
            self._hdr = np.array([self.produced, self.consumed, int(cpu * 1e9)] + [0] * (_HEADER_WORDS - 3),
                                 dtype=np.int64)    # keep the figures after unmapping
            self._t = self._u = self._y = None      # type: ignore[assignment]
            self._mm.close()
            self._mm = None
            os.close(self._fd)


# ---------------------------------------------------------------------------------------
# Child side
# ---------------------------------------------------------------------------------------


def drain_rows(t: np.ndarray, u: np.ndarray, y: np.ndarray, start: int, end: int,
               sinks: dict[str, Callable[[int, list, np.ndarray], Any]],
               on_failed: Callable[[str, str], Any],
               progress: Callable[[int], Any] | None = None, every: int = 256) -> int:
    """Hand the ring rows ``start .. end-1`` (row ``n`` at index ``n % len(t)``), in order, to
    every sink as ``sinks[name](t_ns, u_list, y_row)``.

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


def fail_sink(sinks: dict[str, Any], name: str, message: str, on_failed: Callable[[str, str], Any]) -> None:
    """Remove sink ``name`` and report it once (``on_failed`` must not raise)."""
    if sinks.pop(name, None) is not None:
        on_failed(name, message)


def open_sinks(record: Mapping[str, Any] | None, rerun: Mapping[str, Any] | None,
               on_open_failed: Callable[[str, str], Any]) -> tuple[dict[str, Callable], dict[str, Callable]]:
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
            from .mcap_recorder import McapRecorder
            kw = dict(record)
            rec = McapRecorder(kw.pop("path"), **kw)
            if rec.actuator_topics:
                sinks["record"] = lambda t, u, y: rec.record_step(t, u[0], u[1], y, (u[2], u[3]))
            else:
                sinks["record"] = lambda t, u, y: rec.record_step(t, u[0], u[1], y)
            closers["record"] = rec.close
        except Exception as e:
            on_open_failed("record", str(e) or type(e).__name__)
    if rerun:
        try:
            from .rerun_stream import RerunStreamer
            kw = dict(rerun)
            rr = RerunStreamer(kw.pop("mode"), **kw)
            sinks["rerun"] = lambda t, u, y: rr.log(t * 1e-9, u[0], u[1], y)
            closers["rerun"] = rr.close
        except Exception as e:   # rerun raises assorted errors (ImportError, RuntimeError...)
            on_open_failed("rerun", str(e) or type(e).__name__)
    return sinks, closers


def child_main() -> int:
    """Entry point of the child (``python -m flexride_ros.recording.output_process``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        # the writing can wait (the ring holds seconds); the node's normal-priority threads
        # (DDS, whose mutexes the publishing stepping thread takes) should not wait for it
        os.nice(10)
    except OSError:
        pass
    spec = json.loads(sys.stdin.buffer.readline() or b"{}")
    for fd in (int(spec["fd"]), int(spec["report_fd"])):
        os.set_inheritable(fd, False)     # not into a rerun viewer this child may spawn
    out = os.fdopen(int(spec["report_fd"]), "w", buffering=1)
    lock = threading.Lock()

    def report(**ev: Any) -> None:
        with lock:
            try:
                out.write(json.dumps(ev) + "\n")
            except OSError:
                pass

    stop = threading.Event()

    def wait_eof() -> None:
        try:
            while sys.stdin.buffer.read(4096):
                pass
        except OSError:
            pass
        stop.set()

    threading.Thread(target=wait_eof, name="stdin-eof", daemon=True).start()
    cap, m, ny = int(spec["capacity"]), int(spec["n_inputs"]), int(spec["ny"])
    size = _layout(cap, m, ny)[3]
    mm = mmap.mmap(int(spec["fd"]), size)
    hdr, t, u, y = _views(mm, cap, m, ny)
    hdr_f = hdr.view(np.float64)
    _ = int(t.sum()) + float(u.sum()) + float(y.sum())   # map every page now (flat RSS)
    sinks, closers = open_sinks(spec.get("record"), spec.get("rerun"),
                                lambda name, msg: report(event="open_failed", name=name, message=msg))
    errors: dict[str, str] = {}

    def failed(name: str, msg: str) -> None:
        errors[name] = msg
        report(event="sink_failed", name=name, message=msg)

    rc = None
    if spec.get("comfort"):
        from ..solver.comfort import RunningComfort
        rc = RunningComfort(float(spec["comfort"]["fs_hz"]), "Wk")
        i_acc = int(spec["comfort"]["index"])
        sinks["comfort"] = lambda tn, ui, yi: rc.update(yi.item(i_acc))
    period = float(spec["period_s"])
    consumed = int(hdr[_CONSUMED])
    cpu0 = time.process_time_ns()       # report the running cost, not the start-up imports
    while True:
        stopping = stop.is_set()
        consumed = drain_rows(t, u, y, consumed, int(hdr[_PRODUCED]), sinks, failed,
                              progress=lambda n: hdr.__setitem__(_CONSUMED, n))
        if rc is not None and "comfort" in sinks and consumed:
            seq = int(hdr[_COMFORT_SEQ])
            hdr[_COMFORT_SEQ] = seq + 1                  # odd: being written
            hdr_f[4], hdr_f[5], hdr_f[6] = rc.a_w, rc.mtvv, rc.vdv
            hdr[_COMFORT_SEQ] = seq + 2
        hdr[_CHILD_CPU_NS] = time.process_time_ns() - cpu0
        if stopping:
            break
        stop.wait(period)
    for name, close in closers.items():
        try:
            close()
        except Exception as e:
            errors.setdefault(name, str(e) or type(e).__name__)
    hdr[_CHILD_CPU_NS] = time.process_time_ns() - cpu0
    report(event="closed", consumed=consumed, errors=errors)
    return 0


if __name__ == "__main__":
    sys.exit(child_main())
