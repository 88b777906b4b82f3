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
    assert os.sched_getaffinity(0) == before  # the main thread untouched
    assert RT.pin_to_cpu(10_000) is not None  # no such CPU: a reason, no exception


@linux
def test_sched_fifo_applies_to_the_thread_or_gives_the_reason():
    def attempt():
        why = RT.sched_fifo(5)
        return why, os.sched_getscheduler(0)

    why, policy = _in_thread(attempt)
    if why is None:
        assert policy & ~getattr(os, "SCHED_RESET_ON_FORK", 0) == os.SCHED_FIFO
    else:
        assert policy == os.SCHED_OTHER and why  # refused (no CAP_SYS_NICE): a reason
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
    code = (
        "import resource, os\n"
        "resource.setrlimit(resource.RLIMIT_MEMLOCK, "
        "(65536, resource.getrlimit(resource.RLIMIT_MEMLOCK)[1]))\n"
        "from flexride_ros.runtime.realtime import lock_memory, status_kb\n"
        "why = lock_memory()\n"
        "print(os.geteuid() == 0, why, status_kb('VmLck'))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    root, *rest = res.stdout.split()
    if root == "False":
        assert "RLIMIT_MEMLOCK is 64 KiB, not unlimited" in res.stdout
        assert float(rest[-1]) == 0.0  # nothing locked
    else:  # root may lock beyond the limit: it does
        assert rest[0] == "None" and float(rest[-1]) > 0.0, res.stdout


def test_status_kb_reads_proc_status():
    rss = RT.status_kb("VmRSS")
    assert rss > 1000 or (rss != rss and not os.path.exists("/proc/self/status"))
    assert RT.status_kb("NoSuchKey") != RT.status_kb("NoSuchKey")  # nan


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


def test_fifo_request_warns_once_and_counts(monkeypatch):
    from flexride_ros.runtime import node_tasks as NT

    warned: list[str] = []
    answers = iter(["Operation not permitted", "Operation not permitted", None])
    monkeypatch.setattr(RT, "sched_fifo", lambda prio, tid=0: next(answers))
    req = NT.FifoRequest(warned.append)
    assert req.apply(49, "executor thread") is False
    assert req.apply(50, "stepping thread") is False
    assert req.apply(50, "stepping thread") is True
    assert req.refusals == 2 and len(warned) == 1
    assert "SCHED_FIFO 49 refused for the executor thread" in warned[0]
    assert (
        "rtprio" in warned[0]
        and "CAP_SYS_NICE" in warned[0]
        and "realtime.priority:=0" in warned[0]
    )


@linux
def test_fair_slice_is_per_thread_keeps_nice_and_is_undone_by_zero():
    if RT.thread_slice_ns() is None:
        pytest.skip("no sched_getattr here")

    def attempt():
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 3)
        before = RT.thread_slice_ns()
        why = RT.fair_slice(RT.SHORT_SLICE_NS)
        short = RT.thread_slice_ns()
        nice = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
        RT.fair_slice(0)
        return before, why, short, nice, RT.thread_slice_ns(), os.sched_getscheduler(0)

    main_before = RT.thread_slice_ns()
    before, why, short, nice, after, policy = _in_thread(attempt)
    if why is not None:
        pytest.skip(f"this kernel takes no slice request: {why}")
    assert short == RT.SHORT_SLICE_NS and nice == 3 and policy == os.SCHED_OTHER
    assert after == before != RT.SHORT_SLICE_NS
    assert RT.thread_slice_ns() == main_before  # the main thread untouched


@linux
def test_process_threads_lists_this_process_threads():
    ev = threading.Event()
    box = {}

    def hold():
        box["tid"] = threading.get_native_id()
        ev.wait(10)

    t = threading.Thread(target=hold)
    t.start()
    try:
        while "tid" not in box:
            pass
        tids = RT.process_threads()
        assert threading.get_native_id() in tids and box["tid"] in tids
    finally:
        ev.set()
        t.join()


def _thread_classes(pid: int) -> list[tuple[str, str]]:
    """``(scheduling class, rt priority)`` of each thread of ``pid`` (``ps -L``)."""
    out = subprocess.run(
        ["ps", "-L", "-o", "cls=,rtprio=", "-p", str(pid)], capture_output=True, text=True
    ).stdout
    return [tuple(ln.split()) for ln in out.splitlines() if ln.strip()]


@pytest.mark.ros
@pytest.mark.parametrize(
    "module, params, ready, fifo",
    [
        (
            "flexride_ros.ros.sim_node",
            {"duration": 4.0, "actuators.enabled": True},
            "flexible model",
            {"50", "49"},
        ),
        ("flexride_ros.ros.skyhook_node", {}, "skyhook c =", {"50"}),
    ],
)
def test_nodes_try_sched_fifo_by_default_and_warn_once_when_refused(module, params, ready, fifo):
    """As root the default realtime.priority 50 is granted (the sim's stepping threads at 50,
    its executor at 49; every thread of the skyhook); without the right (no CAP_SYS_NICE,
    rtprio limit 0) the node says so once and runs with normal scheduling."""
    import shlex
    import shutil
    import signal
    import time

    from rosutil import NodeProcess, domain_id, have_rclpy, ros_args, ros_env

    if not have_rclpy():
        pytest.skip("rclpy not installed")
    if os.geteuid() != 0 or not (shutil.which("capsh") and shutil.which("prlimit")):
        pytest.skip("needs root, capsh and prlimit to run a node with and without the right")
    granted = NodeProcess(module, params, domain_id())
    try:
        assert granted.wait_for_line(ready, 60), granted.text()
        time.sleep(1.5)  # stepping (the sim starts its threads after the log line)
        classes = _thread_classes(granted.proc.pid)
    finally:
        rc = granted.stop()
    assert rc == 0, granted.text()
    assert {p for c, p in classes if c == "FF"} == fifo, classes
    assert "refused" not in granted.text()
    if module.endswith("skyhook_node"):
        assert all(c == "FF" for c, _ in classes), classes  # DDS threads included
    cmd = [
        "prlimit",
        "--rtprio=0",
        "capsh",
        "--drop=cap_sys_nice",
        "--",
        "-c",
        "exec " + shlex.join([sys.executable, "-m", module, *ros_args(params)]),
    ]
    proc = subprocess.Popen(
        cmd, env=ros_env(domain_id()), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        if module.endswith("skyhook_node"):  # it runs until stopped
            time.sleep(4.0)
            proc.send_signal(signal.SIGINT)
        text, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, text
    warnings = [ln for ln in text.splitlines() if "SCHED_FIFO" in ln]
    assert len(warnings) == 1 and "refused" in warnings[0] and "rtprio" in warnings[0], text


@linux
def test_fifo_is_not_inherited_and_thread_scheduling_restores_the_caller():
    """A FIFO thread's later threads and processes get normal scheduling (a node run in a
    test or a CLI process must not make what that process starts afterwards real time), and
    ThreadScheduling puts the caller's policy and slice back."""

    def attempt():
        saved = RT.ThreadScheduling()
        if RT.sched_fifo(5) is not None:
            return None
        child = _in_thread(lambda: os.sched_getscheduler(0))
        proc = subprocess.run(
            [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
            capture_output=True,
            text=True,
            timeout=60,
        ).stdout.strip()
        RT.fair_slice(RT.SHORT_SLICE_NS)
        saved.restore()
        return child, int(proc), os.sched_getscheduler(0), RT.thread_slice_ns() == saved.slice_ns

    got = _in_thread(attempt)
    if got is None:
        pytest.skip("SCHED_FIFO refused here")
    assert got == (os.SCHED_OTHER, os.SCHED_OTHER, os.SCHED_OTHER, True)


@pytest.mark.ros
def test_an_in_process_skyhook_node_gives_the_threads_their_scheduling_back():
    """The skyhook node makes every thread of its process real time; built inside a larger
    process (a test, a launcher) it gives each thread its scheduling back when destroyed."""
    from rosutil import domain_id, have_rclpy

    if not have_rclpy():
        pytest.skip("rclpy not installed")
    import rclpy
    from rclpy.context import Context

    from flexride_ros.ros.skyhook_node import SkyhookNode

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

    def sched(tid):
        return os.sched_getscheduler(tid), RT.thread_slice_ns(tid)

    def snapshot(tids):
        out = {}
        for tid in tids:
            try:
                out[tid] = sched(tid)
            except ProcessLookupError:  # a thread of an earlier test ended meanwhile
                pass
        return out

    before = snapshot(RT.process_threads())
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    try:
        node = SkyhookNode(context=ctx)
        during = sched(threading.get_native_id())
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    assert during != before[threading.get_native_id()]  # it did change this thread
    after = snapshot(set(RT.process_threads()) & set(before))
    assert after == {tid: before[tid] for tid in after}
