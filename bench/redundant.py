"""Measurement of an alternative stepping design: redundant stepping *processes*.

Not a product feature: it answers whether the GIL shared by the node's two stepping threads
(``realtime.wakers``) is what keeps the node from 99.9 % of steps on time here.  Two
processes, each pinned to a CPU at SCHED_FIFO, each with its own rclpy node publishing the
node's six per-step topics as pre-serialized CDR, share the model state in shared memory and
a claim lock; process ``i`` wakes ``i`` x ``backup_delay`` after each deadline and does every
due step that the other has not.  No GIL is shared, so a stall of one process's CPU never
blocks the other.  The step's work is the node's: the real :class:`Stepper` on the default
vehicle (state copied from and back to shared memory), six publishes, a synthetic road.
Nothing is recorded (the node's MCAP/rerun child adds ~6 % of a core); compare with
``python -m bench.node --no-record --no-rerun`` run alternately.

    python -m bench.redundant [--duration 60] [--rate 1000] [--priority 10]

The result (it did not beat the node): docs/measurements.md.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import struct
import sys
import time
from typing import Any, Sequence

import numpy as np

from bench.node import pin_child_process
from flexride_ros.cli.checks import OneLineParser
from flexride_ros.solver.params import params_from_mapping


def road_m(k: int, rate_hz: int) -> tuple[float, float]:
    """The synthetic road of step ``k`` (m): 1.5 Hz sines, the rear 1 rad behind."""
    w_t = 2 * np.pi * 1.5 * k / rate_hz
    return 0.01 * float(np.sin(w_t)), 0.01 * float(np.sin(w_t - 1.0))


def _stepper_process(
    index: int,
    cpu: int,
    origin: Any,
    ready: Any,
    n: int,
    rate_hz: int,
    priority: int,
    backup_delay_s: float,
    domain: int,
    x_sh: Any,
    k_sh: Any,
    lock: Any,
    late_sh: Any,
    who_sh: Any,
    cpu_sh: Any,
    stop: Any,
) -> None:
    """One of the redundant stepping processes (spawned by :func:`run_redundant`)."""
    pin_child_process(cpu, priority)
    sys.setswitchinterval(0.0005)
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from flexride_ros.ros import messages
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.stepper import Stepper

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node(f"flexride_redundant_{index}", context=context)
    p_bounce = node.create_publisher(Float64, "bounce", 10)
    p_pitch = node.create_publisher(Float64, "pitch", 10)
    p_defl = node.create_publisher(Float64MultiArray, "deflection", 10)
    p_acc = node.create_publisher(Float64MultiArray, "body_acceleration", 10)
    p_used = node.create_publisher(Float64MultiArray, "road/used", 10)
    p_state = node.create_publisher(JointState, "state", 10)
    model = build_model(params_from_mapping({}))
    dm = discretize(model.system, model.outputs, 1.0 / rate_hz)
    st = Stepper(dm)
    i_b, i_p = dm.index("bounce"), dm.index("pitch")
    names = [nm for nm in dm.output_names if nm.startswith("deflection")]
    sl_defl = [dm.index(nm) for nm in names]
    c_defl, c_acc, c_used = (
        messages.MultiArrayCdr("station", len(sl_defl)),
        messages.MultiArrayCdr("point", 3),
        messages.MultiArrayCdr("point", 4),
    )
    n_dof = st.state.shape[0] // 2
    c_state = messages.JointStateCdr([f"q{j}" for j in range(n_dof)])
    x = np.frombuffer(x_sh, dtype=np.float64)[: st._x.shape[0]]
    late = np.frombuffer(late_sh, dtype=np.int64)
    who = np.frombuffer(who_sh, dtype=np.int8)
    f64 = struct.Struct("<4sd").pack
    hdr = messages.CDR_HEADER
    period = 1_000_000_000 // rate_hz
    delay = int(round(index * backup_delay_s * 1e9))
    mono, sleep = time.monotonic_ns, time.sleep
    zeros3, zeros4 = np.zeros(3), np.zeros(4)
    gc.collect()
    gc.freeze()
    ready[index] = 1  # set up: wait for the common origin
    while origin.value == 0 and not stop.value:
        time.sleep(0.001)
    origin_ns = origin.value
    c0 = time.process_time()
    target = 1
    while not stop.value:
        k_next = max(k_sh.value + 1, target)
        if k_next > n:
            break
        wake = origin_ns + k_next * period + delay
        now = mono()
        if wake > now:
            sleep((wake - now) * 1e-9)
        if delay and k_sh.value >= k_next:  # done by the other process: the usual case
            target = k_next + 1
            continue
        if not lock.acquire(False):
            target = k_next + 1
            continue
        try:
            while True:
                k = k_sh.value + 1
                d = origin_ns + k * period
                if k > n or d > mono():
                    break
                np.copyto(st._x, x)  # the state lives in shared memory
                y = st.step(*road_m(k, rate_hz))
                np.copyto(x, st._x)
                p_bounce.publish(f64(hdr, y.item(i_b)))
                p_pitch.publish(f64(hdr, y.item(i_p)))
                p_defl.publish(c_defl.encode(y[sl_defl]))
                p_acc.publish(c_acc.encode(zeros3))
                p_used.publish(c_used.encode(zeros4))
                sec, nsec = divmod(k * period, 1_000_000_000)
                p_state.publish(c_state.encode(sec, nsec, st.state[:n_dof], st.state[n_dof:]))
                late[k - 1] = mono() - d
                who[k - 1] = index
                k_sh.value = k
        finally:
            lock.release()
        target = k_sh.value + 1
    cpu_sh[index] = time.process_time() - c0
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def run_redundant(
    duration_s: float,
    rate_hz: int = 1000,
    priority: int = 10,
    backup_delay_s: float = 0.0003,
    domain: int | None = None,
) -> dict[str, Any]:
    """Run the two redundant stepping processes for ``duration_s``; per-step lateness (ns),
    which process did each step, each process's CPU (s, stepping loop only) and the shared
    stepper state at the end (``x``, the leading entries; the rest is zero)."""
    ctx = mp.get_context("spawn")
    n = max(1, int(round(duration_s * rate_hz)))
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        raise RuntimeError("redundant stepping processes need at least 2 CPUs")
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0")) if domain is None else int(domain)
    x_sh, k_sh, lock = ctx.RawArray("d", 256), ctx.RawValue("q", 0), ctx.Lock()
    late_sh, who_sh = ctx.RawArray("q", n), ctx.RawArray("b", n)
    np.frombuffer(late_sh, dtype=np.int64)[:] = -1
    cpu_sh, stop = ctx.RawArray("d", 2), ctx.RawValue("b", 0)
    origin, ready = ctx.RawValue("q", 0), ctx.RawArray("b", 2)
    procs = [
        ctx.Process(
            target=_stepper_process,
            daemon=True,
            args=(
                i,
                cpus[i],
                origin,
                ready,
                n,
                rate_hz,
                priority,
                backup_delay_s,
                domain,
                x_sh,
                k_sh,
                lock,
                late_sh,
                who_sh,
                cpu_sh,
                stop,
            ),
        )
        for i in range(2)
    ]
    for p in procs:
        p.start()
    t_give_up = time.monotonic() + 120.0  # rclpy and the model load first (seconds)
    while not all(ready) and time.monotonic() < t_give_up and all(p.is_alive() for p in procs):
        time.sleep(0.005)
    origin.value = time.monotonic_ns() + 20_000_000  # the processes poll every 1 ms
    try:
        for p in procs:
            p.join(duration_s + 60.0)
    finally:
        stop.value = 1
        for p in procs:
            p.join(5.0)
            if p.is_alive():
                p.terminate()
    late = np.frombuffer(late_sh, dtype=np.int64).copy()
    return {
        "steps": int(k_sh.value),
        "n": n,
        "late_ns": late,
        "who": np.frombuffer(who_sh, dtype=np.int8).copy(),
        "cpu_s": list(cpu_sh),
        "x": np.frombuffer(x_sh, dtype=np.float64).copy(),
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = OneLineParser(prog="python -m bench.redundant", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="s of stepping, default 60")
    ap.add_argument("--rate", type=int, default=1000, help="step rate (Hz), default 1000")
    ap.add_argument("--priority", type=int, default=10, help="SCHED_FIFO priority (0 = normal)")
    ap.add_argument("--backup-delay", type=float, default=0.0003, help="s, default 0.0003")
    a = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    r = run_redundant(a.duration, a.rate, a.priority, a.backup_delay)
    late = r["late_ns"]
    done = late >= 0
    period = 1e9 / a.rate
    on = 100.0 * float(np.mean(late[done] <= period)) if done.any() else 0.0
    cpu = [100.0 * c / a.duration for c in r["cpu_s"]]
    print(
        f"redundant stepping processes: {r['steps']} of {r['n']} steps at {a.rate} Hz, "
        f"on time {on:.3f} %, "
        f"lateness p50 {np.median(late[done]) / 1e6:.3f} ms "
        f"p99 {np.percentile(late[done], 99) / 1e6:.3f} ms "
        f"max {late[done].max() / 1e6:.3f} ms; "
        f"steps by the backup process {int(np.sum(r['who'][done] == 1))}; "
        f"CPU {cpu[0]:.1f} + {cpu[1]:.1f} = {sum(cpu):.1f} % of one core (no recording)",
        flush=True,
    )
    return 0 if r["steps"] == r["n"] else 1


if __name__ == "__main__":
    sys.exit(main())
