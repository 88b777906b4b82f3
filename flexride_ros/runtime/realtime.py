"""Operating-system real-time settings for a stepping process (Linux; ROS-free).

Small functions in the spirit of ros2_control's ``realtime_tools``: each applies one setting
to the calling thread or process and returns ``None`` on success or a one-line reason on
failure, so the caller decides how to report it (the nodes log a warning and go on with
normal scheduling).  Why each setting is there: docs/measurements.md.
"""
from __future__ import annotations

import gc
import math
import os
import sys

#: GIL switch interval while stepping (s): a GIL holder yields within 0.5 ms (default 5 ms).
GIL_SWITCH_INTERVAL_S = 0.0005


def sched_fifo(priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` (1..99) for the calling thread (Linux: pid 0 = this thread)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        return None
    except (OSError, AttributeError) as e:
        return str(e)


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
    import ctypes
    import resource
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
