"""Benchmark of the ``flexride_sim`` node: real-time stepping with recording and rerun on.

Default: 60 s at 1 kHz on the built-in ISO 8608 road, MCAP recording of every step and a
rerun ``.rrd`` being saved, all publishers active (no subscribers).  Reports the achieved
rate, the lateness p50/p99/max (deadline to the end of the step's work), the missed steps
(lateness above one period) and the CPU of the whole process in % of one core, and checks
the goals: >= 99.9 % of the steps on time and <= 25 % of one core.

    make bench-node                     # = python -m bench.node
    python -m bench.node [--duration 60] [--rate 1000] [--scheduler thread|timer]
                         [--priority 10] [--no-record] [--no-rerun] [--out DIR] [--keep]
                         [--baseline 10] [--wakers 2] [--executor events|single]

``--baseline`` first runs an empty absolute-deadline sleep loop at the same rate and
priority: the timing floor of the machine itself (OS and hypervisor), printed beside the
node's figures so that the two are compared in the same run.

``--floor-during`` runs the same loops as ``--floor`` *beside* the node (on their own
deadlines, not synchronized with the node's) and prints their figures over the node's
stepping window.  They perturb the node, in its favour (docs/measurements.md), so the goal
figures come from runs without them.

``--floor S`` measures only the machine: an empty sleep loop in one process per CPU, each
pinned, all on the same deadlines; it prints the on-time share of each and of the earliest
of them, the case for the two stepping threads (``realtime.wakers``).

Every loop here is :class:`flexride_ros.runtime.loop.DeadlineLoop`, the node's own.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from typing import Any, Sequence

import numpy as np

from bench.options import positive_float, positive_int
from flexride_ros.cli.checks import OneLineParser
from flexride_ros.runtime.loop import DeadlineLoop
from flexride_ros.runtime.realtime import pin_to_cpu, sched_fifo

GOAL_ON_TIME_PCT = 99.9
GOAL_CPU_PCT = 25.0


class _Lateness:
    """Lateness (ns) of each step of a :class:`DeadlineLoop`, written in order into ``out``."""

    def __init__(self, out: Any) -> None:
        self.out = out
        self.n = 0

    def add(self, late_ns: int) -> None:
        self.out[self.n] = late_ns
        self.n += 1


class _Flag:
    """``is_set()`` of a shared ``multiprocessing`` value (the loops' stop flag)."""

    def __init__(self, value: Any) -> None:
        self.value = value

    def is_set(self) -> bool:
        return bool(self.value.value)


def sleep_loop_baseline(rate_hz: float, duration_s: float, priority: int = 0) -> dict[str, float]:
    """The machine's own timing floor: an empty loop on absolute-deadline sleeps.

    Same rate, deadline rule (:class:`DeadlineLoop`) and priority as the node's stepping
    thread, but no work, no GIL contention and no ROS. Its misses (lateness above one
    period) come from the OS and the hypervisor alone, so no Python design can do better on
    this machine.
    """
    result: dict[str, float] = {}

    def loop() -> None:
        if priority > 0 and sched_fifo(priority) is not None:
            result["priority_refused"] = 1.0
        period = int(round(1e9 / rate_hz))
        n = max(1, int(duration_s * rate_hz))
        late = _Lateness(np.zeros(n, dtype=np.int64))
        DeadlineLoop(period, time.monotonic_ns(), lambda k: None, timing=late, n_end=n).run_waker()
        x = np.sort(late.out[: late.n])
        m = x.shape[0]
        result.update(
            steps=float(m),
            p50_ms=x[m // 2] / 1e6,
            p99_ms=x[min(m - 1, int(0.99 * m))] / 1e6,
            max_ms=x[-1] / 1e6,
            on_time_pct=100.0 * float(np.mean(x <= period)),
        )

    t = threading.Thread(target=loop, name="baseline")
    t.start()
    t.join()
    return result


def pin_child_process(cpu: int, priority: int) -> None:
    """Set up a measurement child process: SIGINT ignored (its parent ends it), SCHED_FIFO at
    ``priority`` if > 0 (silently normal if refused), pinned to ``cpu``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if priority > 0:
        sched_fifo(priority)
    pin_to_cpu(cpu)


def _floor_loop(
    index: int,
    cpu: int,
    n: int,
    period_ns: int,
    priority: int,
    out: Any,
    ready: Any,
    origin: Any,
    stop: Any,
) -> None:
    """One pinned empty sleep loop (a child process of :class:`CpuFloor`): reports ready,
    waits for the common origin, then writes its lateness per deadline into ``out`` until
    ``n`` deadlines or ``stop``."""
    pin_child_process(cpu, priority)
    ready[index] = 1
    while origin.value == 0 and not stop.value:
        time.sleep(0.001)
    # deadline k of the floor (k = 0..n-1) is step k + 1 of the loop
    DeadlineLoop(
        period_ns,
        origin.value - period_ns,
        lambda k: None,
        timing=_Lateness(np.frombuffer(out, dtype=np.int64)),
        n_end=n,
        stop=_Flag(stop),
    ).run_waker()


class CpuFloor:
    """Empty absolute-deadline sleep loops in separate processes, one pinned to each CPU.

    What redundant stepping on distinct CPUs without a shared GIL could reach at best: a
    deadline is met by the set of loops if the earliest of them is on time. The constructor
    returns once every loop is running on the common deadlines; run something (or nothing),
    :meth:`stop` (or :meth:`join`), then read :meth:`stats` over any window of monotonic
    time. The loops' deadlines are not synchronized with anything else.
    """

    def __init__(
        self, rate_hz: float, max_s: float, priority: int = 10, ready_timeout_s: float = 30.0
    ) -> None:
        self.cpus = sorted(os.sched_getaffinity(0))
        self.period_ns = int(round(1e9 / rate_hz))
        n = max(1, int(max_s * rate_hz))
        ctx = mp.get_context("spawn")
        self._bufs = [ctx.RawArray("q", n) for _ in self.cpus]
        for b in self._bufs:
            np.frombuffer(b, dtype=np.int64)[:] = -1  # -1: deadline not reached
        self._stop = ctx.RawValue("b", 0)
        self._origin = ctx.RawValue("q", 0)
        ready = ctx.RawArray("b", len(self.cpus))
        self._procs = [
            ctx.Process(
                target=_floor_loop,
                daemon=True,
                args=(i, c, n, self.period_ns, priority, b, ready, self._origin, self._stop),
            )
            for i, (c, b) in enumerate(zip(self.cpus, self._bufs))
        ]
        for p in self._procs:
            p.start()
        # the common origin is set once every child runs (a spawned child imports numpy
        # first, ~0.3-2 s here): no deadline passes before the loops are there
        t_end = time.monotonic() + ready_timeout_s
        while not all(ready):
            if time.monotonic() > t_end or not all(p.is_alive() for p in self._procs):
                self.stop()
                raise RuntimeError(
                    f"the machine-floor loops did not start within {ready_timeout_s:g} s"
                )
            time.sleep(0.005)
        self.origin_ns = time.monotonic_ns() + 20_000_000  # the children poll every 1 ms
        self._origin.value = self.origin_ns

    def join(self, timeout_s: float | None = None) -> None:
        """Wait for the loops to end (all their deadlines run, or stopped); a loop still
        running after ``timeout_s`` is terminated."""
        for p in self._procs:
            p.join(timeout_s)
            if p.is_alive():
                p.terminate()
                p.join(1.0)

    def stop(self) -> None:
        """End the loops now (each stops at its next deadline)."""
        self._stop.value = 1
        self.join(5.0)

    def lateness_ns(self) -> Any:
        """``(n_cpus, n)`` int64 array: lateness of each loop at each deadline (ns; -1: not
        reached)."""
        return np.array([np.frombuffer(b, dtype=np.int64) for b in self._bufs])

    def stats(self, t0_ns: int | None = None, t1_ns: int | None = None) -> dict[str, Any]:
        """:func:`floor_stats` of the loops over the deadlines in [t0_ns, t1_ns]."""
        return floor_stats(
            self.lateness_ns(), self.origin_ns, self.period_ns, self.cpus, t0_ns, t1_ns
        )


def floor_stats(
    late: Any,
    origin_ns: int,
    period_ns: int,
    cpus: Sequence[int],
    t0_ns: int | None = None,
    t1_ns: int | None = None,
) -> dict[str, Any]:
    """On-time share (lateness <= one period) and maximum lateness of each loop and of the
    earliest of them, over the deadlines ``origin_ns + k period_ns`` in [t0_ns, t1_ns] that
    every loop reached (``late``: ``(loops, deadlines)`` ns, -1 = not reached)."""
    late = np.asarray(late)
    d = origin_ns + period_ns * np.arange(late.shape[1])
    keep = np.all(late >= 0, axis=0)
    if t0_ns is not None:
        keep &= d >= t0_ns
    if t1_ns is not None:
        keep &= d <= t1_ns
    late = late[:, keep]
    if late.shape[1] == 0:
        raise ValueError("no deadline of the floor loops lies in the window")
    first = late.min(axis=0)
    return {
        "cpus": list(cpus),
        "steps": int(late.shape[1]),
        "on_time_pct": [100.0 * float(np.mean(x <= period_ns)) for x in late],
        "max_ms": [float(x.max()) / 1e6 for x in late],
        "earliest_on_time_pct": 100.0 * float(np.mean(first <= period_ns)),
        "earliest_max_ms": float(first.max()) / 1e6,
    }


def cpu_floor(rate_hz: float, duration_s: float, priority: int = 10) -> dict[str, Any]:
    """:class:`CpuFloor` alone for ``duration_s``: the misses of each loop and of the earliest
    of them (what redundant stepping threads on distinct CPUs could reach without a shared GIL)."""
    f = CpuFloor(rate_hz, duration_s, priority)
    f.join(duration_s + 30.0)
    return f.stats()


def main(argv: Sequence[str] | None = None) -> int:
    ap = OneLineParser(prog="python -m bench.node", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--duration", type=positive_float, default=60.0, help="sim time to run (s), default 60"
    )
    ap.add_argument("--rate", type=positive_int, default=1000, help="step rate (Hz), default 1000")
    ap.add_argument("--scheduler", choices=("thread", "timer"), default="thread")
    ap.add_argument(
        "--substeps", type=positive_int, default=10, help="steps per timer callback (timer)"
    )
    ap.add_argument(
        "--priority",
        type=int,
        default=10,
        help="SCHED_FIFO priority of the stepping thread (0 = normal), default 10",
    )
    ap.add_argument(
        "--wakers",
        type=int,
        default=2,
        help="stepping threads pinned to distinct CPUs (realtime.wakers), default 2",
    )
    ap.add_argument(
        "--executor",
        choices=("events", "single"),
        default="events",
        help="rclpy executor of the node (executor parameter), default events",
    )
    ap.add_argument(
        "--no-lock-memory",
        action="store_true",
        help="do not mlockall the node's memory (realtime.lock_memory false)",
    )
    ap.add_argument(
        "--decimation",
        type=positive_int,
        default=1,
        help="publish the output topics every N-th step (1 = every step)",
    )
    ap.add_argument("--no-record", action="store_true", help="no MCAP recording")
    ap.add_argument("--no-rerun", action="store_true", help="no rerun .rrd")
    ap.add_argument(
        "--out", default="", help="directory for bench.mcap / bench.rrd (default: temp)"
    )
    ap.add_argument("--keep", action="store_true", help="keep the files written to a temp dir")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a goal is missed")
    ap.add_argument(
        "--baseline",
        type=float,
        default=10.0,
        help="s of an empty absolute-deadline sleep loop first, the machine's timing floor "
        "(0 = skip), default 10",
    )
    ap.add_argument(
        "--floor-during",
        action="store_true",
        help="also run the machine-floor loops (one pinned empty sleep loop per CPU) "
        "beside the node and print their figures over its stepping window; they "
        "perturb the node (see the module docstring)",
    )
    ap.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="extra node parameter, as ros2 run's -p (repeatable), e.g. model.flexible_modes:=2",
    )
    ap.add_argument(
        "--floor",
        type=float,
        default=0.0,
        metavar="S",
        help="only measure the machine: S s of empty sleep loops, one process pinned to "
        "each CPU, on the same deadlines (each alone and the earliest of them)",
    )
    a = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    bad = [kv for kv in a.param if ":=" not in kv]
    if bad:
        print(f"bench-node: -p {bad[0]!r}: expected NAME:=VALUE", file=sys.stderr)
        return 2
    if a.floor > 0:
        f = cpu_floor(a.rate, a.floor, a.priority)
        for c, on, mx in zip(f["cpus"], f["on_time_pct"], f["max_ms"]):
            print(
                f"  CPU {c}: empty sleep loop {f['steps']} deadlines at {a.rate} Hz, "
                f"on time {on:.3f} %, "
                f"max lateness {mx:.3f} ms"
            )
        print(
            f"  earliest of the {len(f['cpus'])} loops: "
            f"on time {f['earliest_on_time_pct']:.3f} %, "
            f"max lateness {f['earliest_max_ms']:.3f} ms"
        )
        return 0

    from flexride_ros.ros.sim_node import run

    try:
        out = a.out or tempfile.mkdtemp(prefix="flexride-bench-")
        os.makedirs(out, exist_ok=True)
        if not os.access(out, os.W_OK | os.X_OK):
            raise PermissionError(f"cannot write in {out!r}")
    except OSError as e:  # an existing file, no permission, a read-only file system
        print(
            f"bench-node: --out {a.out or '(temp)'}: not a directory this can write to "
            f"({e.strerror or e})",
            file=sys.stderr,
        )
        return 2
    overrides = {
        "duration": float(a.duration),
        "rate_hz": int(a.rate),
        "scheduler": a.scheduler,
        "timer.substeps": int(a.substeps),
        "realtime.priority": int(a.priority),
        "realtime.wakers": int(a.wakers),
        "realtime.lock_memory": not a.no_lock_memory,
        "executor": a.executor,
        "publish_decimation": int(a.decimation),
    }
    if not a.no_record:
        overrides["record.path"] = os.path.join(out, "bench.mcap")
    if not a.no_rerun:
        overrides.update({"rerun.mode": "save", "rerun.path": os.path.join(out, "bench.rrd")})
    print(
        f"bench-node: {a.duration:g} s at {a.rate} Hz, scheduler {a.scheduler}, "
        f"priority {a.priority}, {a.wakers} waker(s), executor {a.executor}, "
        f"memory {'pageable' if a.no_lock_memory else 'locked'}, "
        f"record {'off' if a.no_record else 'on'}, rerun "
        f"{'off' if a.no_rerun else 'save'}",
        flush=True,
    )
    base = sleep_loop_baseline(a.rate, a.baseline, a.priority) if a.baseline > 0 else None
    during = None
    if a.floor_during:
        during = CpuFloor(a.rate, a.duration + 120.0, a.priority)
    try:
        ros_args = ["--ros-args", *[x for kv in a.param for x in ("-p", kv)]] if a.param else []
        code, s = run(["bench-node", *ros_args], overrides=overrides, progress=not a.quiet)
    finally:
        if during is not None:
            during.stop()
    if s is None:
        return code or 1
    on_time = s.on_time_pct
    ok_time, ok_cpu = on_time >= GOAL_ON_TIME_PCT, s.cpu_pct <= GOAL_CPU_PCT
    print(
        "\n".join(
            [
                "bench-node results",
                f"  steps            {s.steps} in {s.wall_time_s:.2f} s wall",
                f"  achieved rate    {s.achieved_rate_hz:.2f} Hz (nominal {s.rate_hz:g})",
                f"  lateness         p50 {s.late_p50_ms:.3f} ms  p99 {s.late_p99_ms:.3f} ms  "
                f"max {s.late_max_ms:.3f} ms",
                f"  missed steps     {s.overruns} ({100 - on_time:.3f} %) "
                f"in {s.overrun_episodes} episodes "
                f"(longest {s.longest_overrun_steps} steps), on time {on_time:.3f} %  "
                f"[goal >= {GOAL_ON_TIME_PCT} %: {'PASS' if ok_time else 'FAIL'}]",
                f"  CPU              {s.cpu_pct:.1f} % of one core "
                f"(stepping threads {s.step_thread_cpu_pct:.1f} %, MCAP/rerun process "
                f"{s.output_process_cpu_pct:.1f} %)  "
                f"[goal <= {GOAL_CPU_PCT:g} %: {'PASS' if ok_cpu else 'FAIL'}]",
                f"  files            {', '.join(s.files) or 'none'}",
            ]
        ),
        flush=True,
    )
    if base:
        print(
            f"  baseline         empty sleep loop, {a.baseline:g} s at {a.rate} Hz, same priority"
            f"{' (refused)' if base.get('priority_refused') else ''}: "
            f"on time {base['on_time_pct']:.3f} %, "
            f"lateness p50 {base['p50_ms']:.3f} ms p99 {base['p99_ms']:.3f} ms "
            f"max {base['max_ms']:.3f} ms; "
            f"node misses / floor misses = "
            + (
                f"{(100 - on_time) / (100 - base['on_time_pct']):.2f}"
                if base["on_time_pct"] < 100
                else "n/a (the floor missed none)"
            ),
            flush=True,
        )
    if during is not None:
        try:
            # the node's stepping window (RunSummary: monotonic start and end of the stepping)
            f = during.stats(int(s.monotonic_start_s * 1e9), int(s.monotonic_end_s * 1e9))
        except ValueError as e:
            print(f"  machine floor    not measured: {e}", flush=True)
        else:
            on = " / ".join(f"{x:.3f}" for x in f["on_time_pct"])
            miss = 100.0 - f["earliest_on_time_pct"]
            print(
                f"  machine floor    during the run: empty sleep loops pinned to CPUs "
                f"{', '.join(map(str, f['cpus']))}, same priority, their own deadlines, "
                f"{f['steps']} deadlines: on time {on} %; the earliest of them "
                f"{f['earliest_on_time_pct']:.3f} % (max lateness {f['earliest_max_ms']:.3f} ms), "
                "the best a design stepping redundantly on every CPU could do here; "
                "node misses / redundant floor misses = "
                + (f"{(100 - on_time) / miss:.1f}" if miss > 0 else "n/a (the floor missed none)"),
                flush=True,
            )
    if not a.out and not a.keep:
        shutil.rmtree(out, ignore_errors=True)
    if code:
        return code
    return 1 if a.strict and not (ok_time and ok_cpu) else 0


if __name__ == "__main__":
    sys.exit(main())
