"""Real-time OS settings (flexride_ros.runtime.realtime); no ROS.

Each function must apply its setting to the calling thread only, or return a reason.
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from flexride_ros.runtime import realtime as RT

linux = pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux scheduling API")


def _in_thread(fn):
    out = {}

    def run():
        out["result"] = fn()
    t = threading.Thread(target=run)
    t.start()
    t.join()
    return out["result"]


@linux
def test_pin_to_cpu_pins_the_calling_thread_only():
    cpus = RT.usable_cpus()
    before = os.sched_getaffinity(0)
    why, after = _in_thread(lambda: (RT.pin_to_cpu(cpus[-1]), os.sched_getaffinity(0)))
    assert why is None and after == {cpus[-1]}
    assert os.sched_getaffinity(0) == before           # the main thread untouched
    assert RT.pin_to_cpu(10_000) is not None           # no such CPU: a reason, no exception


@linux
def test_sched_fifo_applies_to_the_thread_or_gives_the_reason():
    def attempt():
        why = RT.sched_fifo(5)
        return why, os.sched_getscheduler(0)
    why, policy = _in_thread(attempt)
    if why is None:
        assert policy == os.SCHED_FIFO
    else:
        assert policy == os.SCHED_OTHER and why      # refused (no CAP_SYS_NICE): a reason
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_stepping_cpus():
    cpus = RT.usable_cpus()
    assert RT.stepping_cpus(1) == [None]
    two = RT.stepping_cpus(2)
    assert two == ([None] if len(cpus) < 2 else cpus[:2])
    assert len(RT.stepping_cpus(1000)) == (1 if len(cpus) < 2 else len(cpus))


def test_lock_memory_refuses_a_finite_memlock_limit_up_front():
    """With a finite RLIMIT_MEMLOCK (not root) it refuses without calling mlockall; as root it
    locks (VmLck > 0).  Run in a child process so that this one's memory stays as it is."""
    code = ("import resource, os\n"
            "resource.setrlimit(resource.RLIMIT_MEMLOCK, (65536, resource.getrlimit(resource.RLIMIT_MEMLOCK)[1]))\n"
            "from flexride_ros.runtime.realtime import lock_memory, status_kb\n"
            "why = lock_memory()\n"
            "print(os.geteuid() == 0, why, status_kb('VmLck'))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    root, *rest = res.stdout.split()
    if root == "False":
        assert "RLIMIT_MEMLOCK is 64 KiB, not unlimited" in res.stdout
        assert float(rest[-1]) == 0.0                   # nothing locked
    else:                                               # root may lock beyond the limit: it does
        assert rest[0] == "None" and float(rest[-1]) > 0.0, res.stdout


def test_status_kb_reads_proc_status():
    rss = RT.status_kb("VmRSS")
    assert rss > 1000 or (rss != rss and not os.path.exists("/proc/self/status"))
    assert RT.status_kb("NoSuchKey") != RT.status_kb("NoSuchKey")        # nan


def test_gil_switch_interval_and_gc_freeze():
    old = sys.getswitchinterval()
    try:
        RT.set_gil_switch_interval()
        assert sys.getswitchinterval() == pytest.approx(RT.GIL_SWITCH_INTERVAL_S)
    finally:
        sys.setswitchinterval(old)
    import gc
    RT.freeze_gc()
    try:
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
