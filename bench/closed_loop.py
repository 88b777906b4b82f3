"""Closed-loop benchmark: the sim node alone, then with a controller in the loop, in pairs.

For each machine load (``idle``; ``busy``: one extra process spinning on a CPU beside the
graph) and each scheduling (``default``: the node's ``realtime.priority`` default;
``normal``: ``realtime.priority:=0``) it runs, one after the other, in fresh DDS domains:

- the sim alone (``actuators.enabled``, built-in ISO 8608 road, no controller);
- the sim with the controller (default: the project's skyhook node; ``--controller FILE``:
  any script started as ``python FILE --ros-args ...``, e.g. ``examples/skyhook_controller.py``).

``normal`` gives both nodes ``realtime.priority:=0`` (a user without the right to SCHED_FIFO
has it for neither).

Each sim records ``body_velocity`` and the forces each step used; the loop delay is matched
in that bag (each force is the skyhook law applied to the velocity of step ``k - d``: the
smallest such ``d``) and printed beside the figure the node reports.  Printed per pair: the
misses (steps late by more than one period), on-time share, the sim's CPU (% of one core,
its output process included), the controller's CPU, the loop delay, and the checks::

    misses with the controller <= max(1.5 x alone, alone + 20)
    sim CPU with the controller <= 30 % of one core; the skyhook's <= 12 %
    loop delay matched in the bag: median 1 step, p99 <= 3 (idle); the node's figure agrees

    python -m bench.closed_loop [--duration 12] [--rate 1000] [--loads idle,busy]
                                [--scheduling default,normal] [--controller FILE] [--strict]
"""

from __future__ import annotations

import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Sequence

import numpy as np

from bench.options import positive_float, positive_int
from flexride_ros.cli.checks import OneLineParser
from flexride_ros.recording.cdr import read_joint_state
from flexride_ros.recording.mcap_reader import read_messages

C_SKY = 2000.0  # N s/m (the skyhook node's default)
F_MAX = 2000.0  # N
MISS_RATIO, MISS_ALLOWANCE = 1.5, 20
GOAL_SIM_CPU_PCT, GOAL_CONTROLLER_CPU_PCT = 30.0, 12.0
GOAL_DELAY_P50, GOAL_DELAY_P99 = 1, 3
RECORDED = ["body_velocity", "actuator/front", "actuator/rear"]

_SUMMARY = re.compile(
    r"flexride_sim: (?P<steps>\d+) steps .*?overruns (?P<misses>\d+) in "
    r".*?\((?P<on_time>[\d.]+) % on time\); "
    r"CPU (?P<cpu>[\d.]+) % of one core.*?(?:loop delay (?P<delay>[^;]+); )?files written"
)


def ros_env(domain: int) -> dict[str, str]:
    """This process's environment with its own DDS domain, discovery on this host only."""
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1"
    )
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def process_cpu_s(pid: int) -> float:
    """CPU time (user + system, s) of process ``pid`` so far (its threads, not its children)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def matched_delays(
    forces: np.ndarray,
    velocity: np.ndarray,
    c: float = C_SKY,
    limit: float = F_MAX,
    max_delay: int = 300,
) -> np.ndarray:
    """Loop delay of each step with a nonzero, unsaturated force: the smallest ``d >= 0``
    with ``forces[k] == skyhook(velocity[k - d])`` (to 1e-9 N), -1 where none is found.
    Saturated forces are left out (they match any saturated step)."""
    from flexride_ros.ros.skyhook_node import skyhook_force

    law = np.array([skyhook_force(float(v), c, limit) for v in velocity])
    d_of = np.full(forces.shape[0], -1)
    sel = (forces != 0.0) & (np.abs(forces) < limit)
    todo = np.flatnonzero(sel)
    for d in range(max_delay + 1):
        if todo.size == 0:
            break
        k = todo[todo >= d]
        hit = k[np.abs(forces[k] - law[k - d]) <= 1e-9 * max(1.0, limit)]
        d_of[hit] = d
        todo = todo[d_of[todo] < 0]
    return d_of[sel]


def bag_delays(path: str) -> np.ndarray:
    """:func:`matched_delays` of both wheels from a sim recording (``body_velocity`` and the
    forces each step used, aligned on the log time)."""
    vel: dict[int, tuple[float, float]] = {}
    force: dict[str, dict[int, float]] = {"/actuator/front": {}, "/actuator/rear": {}}
    for topic, t_ns, raw in read_messages(path, ["/" + t for t in RECORDED], decode=False):
        if topic == "/body_velocity":
            vel[t_ns] = read_joint_state(raw).velocity[:2]
        else:
            force[topic][t_ns] = float(np.frombuffer(raw, dtype="<f8", count=1, offset=4)[0])
    ts = sorted(set(vel) & set(force["/actuator/front"]) & set(force["/actuator/rear"]))
    v = np.array([vel[t] for t in ts])
    out = [
        matched_delays(np.array([force[k][t] for t in ts]), v[:, j])
        for j, k in enumerate(("/actuator/front", "/actuator/rear"))
    ]
    return np.concatenate(out) if out else np.zeros(0, dtype=int)


class Busy:
    """One process spinning on the CPU (``--loads busy``), started before a pair, ended after."""

    def __enter__(self) -> "Busy":
        self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        return self

    def __exit__(self, *exc: Any) -> None:
        self.proc.kill()
        self.proc.wait()


def run_once(
    *,
    duration_s: float,
    rate_hz: int,
    priority: int | None,
    controller: list[str] | None,
    out_dir: str,
    name: str,
    extra: Sequence[str] = (),
) -> dict[str, Any]:
    """One sim run (with ``controller``'s command line started first, or alone); its figures."""
    domain = random.randint(150, 232)
    env = ros_env(domain)
    bag = os.path.join(out_dir, f"{name}.mcap")
    params = {
        "actuators.enabled": "true",
        "duration": f"{duration_s:g}",
        "rate_hz": str(rate_hz),
        "road.source": "iso8608",
        "road.speed": "20.0",
        "record.path": bag,
        "record.topics": "[" + ", ".join(RECORDED) + "]",
    }
    if priority is not None:
        params["realtime.priority"] = str(priority)
    ctl = None
    try:
        if controller is not None:
            prio_args = ["-p", f"realtime.priority:={priority}"] if priority is not None else []
            ctl = subprocess.Popen(
                [
                    *controller,
                    "--ros-args",
                    "-p",
                    f"skyhook.coefficient:={C_SKY}",
                    "-p",
                    f"skyhook.force_limit:={F_MAX}",
                    *prio_args,
                ],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            time.sleep(1.0)  # its subscription exists before the sim steps
            if ctl.poll() is not None:
                raise RuntimeError(f"the controller exited: {ctl.stdout.read()[-2000:]}")
        args = [x for k, v in params.items() for x in ("-p", f"{k}:={v}")] + [
            x for kv in extra for x in ("-p", kv)
        ]
        sim = subprocess.Popen(
            [sys.executable, "-m", "flexride_ros.ros.sim_node", "--ros-args", *args],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        c0, t0 = (process_cpu_s(ctl.pid), time.monotonic()) if ctl else (0.0, time.monotonic())
        text, _ = sim.communicate(timeout=duration_s + 120)
        ctl_cpu = (
            (100.0 * (process_cpu_s(ctl.pid) - c0) / (time.monotonic() - t0)) if ctl else math.nan
        )
    finally:
        if ctl is not None and ctl.poll() is None:
            ctl.send_signal(signal.SIGINT)
            try:
                ctl.wait(10)
            except subprocess.TimeoutExpired:
                ctl.kill()
    m = _SUMMARY.search(text)
    if sim.returncode != 0 or m is None:
        raise RuntimeError(f"{name}: the sim exited {sim.returncode}: {text[-2000:]}")
    res = {
        "misses": int(m["misses"]),
        "on_time_pct": float(m["on_time"]),
        "cpu_pct": float(m["cpu"]),
        "controller_cpu_pct": ctl_cpu,
        "node_delay": (m["delay"] or "").strip(),
        "fifo_refused": "refused" in text,
    }
    if controller is not None:
        d = bag_delays(bag)
        ok = d[d >= 0]
        res.update(
            bag_p50=int(np.median(ok)) if ok.size else None,
            bag_p99=int(np.percentile(ok, 99, method="inverted_cdf")) if ok.size else None,
            bag_max=int(ok.max()) if ok.size else None,
            bag_unmatched=int(np.sum(d < 0)),
            bag_n=int(d.size),
        )
    return res


def node_delay_figures(text: str) -> tuple[int, int] | None:
    """``(p50, p99)`` of the node's ``loop delay p50 A, p99 B, ...`` text, or None."""
    m = re.match(r"p50 (\d+), p99 (\d+)", text)
    return (int(m[1]), int(m[2])) if m else None


def main(argv: Sequence[str] | None = None) -> int:
    ap = OneLineParser(prog="python -m bench.closed_loop", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--duration",
        type=positive_float,
        default=12.0,
        help="sim time of each run (s), default 12",
    )
    ap.add_argument("--rate", type=positive_int, default=1000, help="step rate (Hz), default 1000")
    ap.add_argument(
        "--loads", default="idle,busy", help="comma-separated of idle, busy; default both"
    )
    ap.add_argument(
        "--scheduling",
        default="default,normal",
        help="comma-separated of default (the node's realtime.priority default), "
        "normal (realtime.priority:=0); default both",
    )
    ap.add_argument(
        "--controller",
        default="",
        help="a controller script run as 'python FILE --ros-args ...' (default: the skyhook node)",
    )
    ap.add_argument(
        "--out", default="", help="directory for the recordings (default: a temp dir, removed)"
    )
    ap.add_argument("--strict", action="store_true", help="exit 1 when a check fails")
    ap.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="extra sim node parameter, as ros2 run's -p (repeatable), e.g. realtime.wakers:=1",
    )
    a = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    loads = [x for x in a.loads.split(",") if x]
    scheds = [x for x in a.scheduling.split(",") if x]
    bad = [x for x in loads if x not in ("idle", "busy")] + [
        x for x in scheds if x not in ("default", "normal")
    ]
    if bad or not loads or not scheds:
        print(
            f"bench-closed-loop: --loads / --scheduling: {bad[0] if bad else 'empty'!r} "
            "is not one of "
            "idle, busy / default, normal",
            file=sys.stderr,
        )
        return 2
    bad = [kv for kv in a.param if ":=" not in kv]
    if bad:
        print(f"bench-closed-loop: -p {bad[0]!r}: expected NAME:=VALUE", file=sys.stderr)
        return 2
    if a.controller and not os.path.isfile(a.controller):
        print(f"bench-closed-loop: --controller {a.controller!r}: no such file", file=sys.stderr)
        return 2
    controller = (
        [sys.executable, a.controller]
        if a.controller
        else [sys.executable, "-m", "flexride_ros.ros.skyhook_node"]
    )
    out = a.out or tempfile.mkdtemp(prefix="flexride-closed-loop-")
    os.makedirs(out, exist_ok=True)
    failed = 0
    print(
        f"bench-closed-loop: {a.duration:g} s at {a.rate} Hz per run, controller "
        f"{a.controller or 'flexride_skyhook'}, {os.cpu_count()} CPUs",
        flush=True,
    )
    try:
        for load in loads:
            for sched in scheds:
                prio = None if sched == "default" else 0
                tag = f"{load}-{sched}"
                with Busy() if load == "busy" else _Nothing():
                    alone = run_once(
                        duration_s=a.duration,
                        rate_hz=a.rate,
                        priority=prio,
                        controller=None,
                        out_dir=out,
                        name=f"{tag}-alone",
                        extra=a.param,
                    )
                    loop = run_once(
                        duration_s=a.duration,
                        rate_hz=a.rate,
                        priority=prio,
                        controller=controller,
                        out_dir=out,
                        name=f"{tag}-loop",
                        extra=a.param,
                    )
                failed += report(tag, alone, loop, a.rate, a.duration, check_delay=load == "idle")
    finally:
        if not a.out:
            shutil.rmtree(out, ignore_errors=True)
    print(
        f"bench-closed-loop: {'all checks passed' if not failed else f'{failed} checks failed'}",
        flush=True,
    )
    return 1 if a.strict and failed else 0


class _Nothing:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: Any) -> None:
        return None


def report(
    tag: str,
    alone: dict[str, Any],
    loop: dict[str, Any],
    rate_hz: int,
    duration_s: float,
    check_delay: bool,
) -> int:
    """Print one pair and its checks; the number of checks failed."""
    allowed = max(MISS_RATIO * alone["misses"], alone["misses"] + MISS_ALLOWANCE)
    node = node_delay_figures(loop["node_delay"])
    checks = [
        (f"misses {loop['misses']} <= {allowed:g}", loop["misses"] <= allowed),
        (
            f"sim CPU {loop['cpu_pct']:.1f} % <= {GOAL_SIM_CPU_PCT:g} %",
            loop["cpu_pct"] <= GOAL_SIM_CPU_PCT,
        ),
        (
            f"controller CPU {loop['controller_cpu_pct']:.1f} % <= {GOAL_CONTROLLER_CPU_PCT:g} %",
            loop["controller_cpu_pct"] <= GOAL_CONTROLLER_CPU_PCT,
        ),
    ]
    if loop["bag_p50"] is not None:
        agree = (
            node is not None and node[0] == loop["bag_p50"] and abs(node[1] - loop["bag_p99"]) <= 1
        )
        checks.append(
            (
                f"node's delay (p50, p99) {node} = bag's ({loop['bag_p50']}, {loop['bag_p99']}) "
                "(p99 to 1 step)",
                agree,
            )
        )
        if check_delay:
            checks.append(
                (
                    f"bag delay p50 {loop['bag_p50']} = {GOAL_DELAY_P50}, p99 {loop['bag_p99']} "
                    f"<= {GOAL_DELAY_P99}",
                    loop["bag_p50"] == GOAL_DELAY_P50 and loop["bag_p99"] <= GOAL_DELAY_P99,
                )
            )
    else:
        checks.append(("loop delay matched in the bag (no force matched)", False))
    steps = int(round(duration_s * rate_hz))
    print(
        f"\n[{tag}]{'  (SCHED_FIFO refused: normal scheduling)' if loop['fifo_refused'] else ''}\n"
        f"  sim alone        misses {alone['misses']:5d} of {steps} "
        f"({alone['on_time_pct']:.3f} % on time), "
        f"CPU {alone['cpu_pct']:.1f} %\n"
        f"  sim + controller misses {loop['misses']:5d} of {steps} "
        f"({loop['on_time_pct']:.3f} % on time), "
        f"CPU {loop['cpu_pct']:.1f} %; controller CPU {loop['controller_cpu_pct']:.1f} %\n"
        f"  loop delay       node: {loop['node_delay'] or 'none reported'}; "
        f"bag: p50 {loop['bag_p50']}, "
        f"p99 {loop['bag_p99']}, max {loop['bag_max']} steps ({loop['bag_n']} forces, "
        f"{loop['bag_unmatched']} unmatched)",
        flush=True,
    )
    for text, ok in checks:
        print(f"  [{'PASS' if ok else 'FAIL'}] {text}", flush=True)
    return sum(not ok for _, ok in checks)


if __name__ == "__main__":
    sys.exit(main())
