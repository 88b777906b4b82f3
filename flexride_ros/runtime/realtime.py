"""Operating-system real-time settings for a stepping process (Linux; ROS-free).

Small functions in the spirit of ros2_control's ``realtime_tools``: each applies one setting
to the calling thread or process and returns ``None`` on success or a one-line reason on
failure, so the caller decides how to report it (the nodes log a warning and go on with
normal scheduling).  Why each setting is there: docs/measurements.md.
"""

from __future__ import annotations

import ctypes
import gc
import math
import os
import resource
import sys
import threading

#: GIL switch interval while stepping (s): a GIL holder yields within 0.5 ms (default 5 ms).
GIL_SWITCH_INTERVAL_S = 0.0005


def sched_fifo(priority: int, tid: int = 0) -> str | None:
    """SCHED_FIFO at ``priority`` (1..99) for thread ``tid`` (0: the calling thread), with
    SCHED_RESET_ON_FORK: threads and processes it starts later get normal scheduling."""
    try:
        os.sched_setscheduler(
            tid,
            os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0),
            os.sched_param(int(priority)),
        )
        return None
    except (OSError, AttributeError) as e:
        return str(e)


class ThreadScheduling:
    """Thread ``tid``'s scheduling policy, priority and time slice when made (0: the calling
    thread); :meth:`restore` puts them back, from any thread of the process (a node run
    in-process leaves its caller's threads as it found them)."""

    def __init__(self, tid: int = 0) -> None:
        self.tid = int(tid) or threading.get_native_id()
        try:
            self.policy = os.sched_getscheduler(self.tid)
            self.param = os.sched_getparam(self.tid)
        except (OSError, AttributeError):
            self.policy = self.param = None
        self.slice_ns = thread_slice_ns(self.tid)

    def restore(self) -> None:
        tid = self.tid
        try:
            if self.policy is not None and (
                os.sched_getscheduler(tid) != self.policy or os.sched_getparam(tid) != self.param
            ):
                os.sched_setscheduler(tid, self.policy, self.param)
            if self.slice_ns is not None and thread_slice_ns(tid) != self.slice_ns:
                fair_slice(0, tid=tid)
        except (OSError, AttributeError):
            pass  # the thread has ended, or the setting cannot be undone: nothing to restore


def process_threads() -> list[int]:
    """The kernel ids of this process's threads (``/proc/self/task``; [0] where not readable)."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]


def pin_to_cpu(cpu: int) -> str | None:
    """Restrict the calling thread to CPU ``cpu``."""
    try:
        os.sched_setaffinity(0, {int(cpu)})
        return None
    except (OSError, AttributeError) as e:
        return str(e)


def usable_cpus() -> list[int]:
    """The CPUs this process may run on, ascending."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (OSError, AttributeError):
        return list(range(os.cpu_count() or 1))


def stepping_cpus(n: int) -> list[int | None]:
    """One CPU per stepping thread: ``n`` of :func:`usable_cpus`, or ``[None]`` (not pinned).

    A single thread is not pinned; several get distinct CPUs, so that a stall of one virtual
    CPU does not stall the others.  Capped at the number of usable CPUs.
    """
    cpus = usable_cpus()
    if n <= 1 or len(cpus) <= 1:
        return [None]
    return cpus[: min(int(n), len(cpus))]


def set_gil_switch_interval(interval_s: float = GIL_SWITCH_INTERVAL_S) -> None:
    """Shorter GIL hand-off for the whole interpreter (``sys.setswitchinterval``)."""
    sys.setswitchinterval(interval_s)


def freeze_gc() -> None:
    """Collect once, then move every object allocated so far out of the collector's reach.

    A full collection scans every object of the process (numpy, scipy, rerun, DDS bindings)
    while holding the GIL; after ``gc.freeze()`` only what is allocated later is scanned.
    """
    gc.collect()
    gc.freeze()


def status_kb(key: str) -> float:
    """A ``/proc/self/status`` figure in kB (``VmRSS``, ``VmLck``...; nan if unavailable)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return float(line.split()[1])
    except OSError:
        pass
    return math.nan


def lock_memory() -> str | None:
    """``mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT)`` (without ONFAULT on old kernels).

    Refused up front unless ``RLIMIT_MEMLOCK`` is unlimited or the process is root: with
    MCL_FUTURE every later allocation counts against the limit and would fail mid-run
    beyond it.  Returns None when the memory is locked, else the reason it is not.
    """
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    if soft != resource.RLIM_INFINITY and os.geteuid() != 0:
        return f"RLIMIT_MEMLOCK is {soft // 1024} KiB, not unlimited"
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        # MCL_ONFAULT (4, Linux >= 4.4): lock the pages in use and those touched later,
        # without faulting in every reserved stack and arena (~1 GB with it off)
        if libc.mlockall(1 | 2 | 4) == 0 or libc.mlockall(1 | 2) == 0:
            return None
        return f"mlockall refused ({os.strerror(ctypes.get_errno())})"
    except (OSError, AttributeError) as e:
        return f"mlockall refused ({e})"


#: the time slice a latency-sensitive thread asks for under normal scheduling (ns)
SHORT_SLICE_NS = 100_000
#: sched_setattr / sched_getattr system call numbers by machine (Linux)
_SCHED_ATTR_SYSCALLS = {
    "x86_64": (314, 315),
    "aarch64": (274, 275),
    "armv7l": (380, 381),
    "i686": (351, 352),
    "ppc64le": (355, 356),
    "riscv64": (274, 275),
    "s390x": (345, 346),
}


def _sched_attr_type():
    class SchedAttr(ctypes.Structure):
        _fields_ = [
            ("size", ctypes.c_uint32),
            ("sched_policy", ctypes.c_uint32),
            ("sched_flags", ctypes.c_uint64),
            ("sched_nice", ctypes.c_int32),
            ("sched_priority", ctypes.c_uint32),
            ("sched_runtime", ctypes.c_uint64),
            ("sched_deadline", ctypes.c_uint64),
            ("sched_period", ctypes.c_uint64),
            ("sched_util_min", ctypes.c_uint32),
            ("sched_util_max", ctypes.c_uint32),
        ]

    return SchedAttr


def fair_slice(slice_ns: int = SHORT_SLICE_NS, tid: int = 0) -> str | None:
    """Ask for a ``slice_ns`` time slice under normal scheduling (SCHED_OTHER) for thread
    ``tid`` (0: the calling thread), its nice value kept; 0 restores the default.  Threads and
    processes started from it later inherit the request.

    Linux >= 6.12 (EEVDF) honours it, and needs no privilege: a thread with a shorter slice
    gets an earlier virtual deadline, so it is picked, and preempts a CPU-bound thread, sooner
    when it wakes.  Returns None when set, else the reason (an older kernel: EINVAL ignored as
    "not supported").
    """
    numbers = _SCHED_ATTR_SYSCALLS.get(os.uname().machine)
    if numbers is None:
        return f"sched_setattr: unknown system call number on {os.uname().machine}"
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        attr_t = _sched_attr_type()
        attr = attr_t(
            size=ctypes.sizeof(attr_t),
            sched_policy=0,
            sched_nice=os.getpriority(os.PRIO_PROCESS, tid or threading.get_native_id()),
            sched_runtime=int(slice_ns),
        )
        if libc.syscall(numbers[0], int(tid), ctypes.byref(attr), 0) == 0:
            return None
        return f"sched_setattr refused ({os.strerror(ctypes.get_errno())})"
    except (OSError, AttributeError) as e:
        return f"sched_setattr refused ({e})"


def thread_slice_ns(tid: int = 0) -> int | None:
    """Thread ``tid``'s time slice (ns; the kernel's default if none was asked for), or None
    where sched_getattr is not available."""
    numbers = _SCHED_ATTR_SYSCALLS.get(os.uname().machine)
    if numbers is None:
        return None
    libc = ctypes.CDLL(None, use_errno=True)
    attr_t = _sched_attr_type()
    attr = attr_t()
    if libc.syscall(numbers[1], int(tid), ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0:
        return None
    return int(attr.sched_runtime)
