"""Helpers for the ROS 2 integration tests: isolated DDS domains, node subprocesses, and an
in-process rclpy test client with its own context.

Every test gets its own ``ROS_DOMAIN_ID`` (in 100..200; each pytest-xdist worker draws from
its own slice, so concurrent workers never share one) and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` so that parallel runs on one machine do not see
each other.
"""

from __future__ import annotations

import itertools
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable


def have_rclpy() -> bool:
    try:
        import rclpy  # noqa: F401

        return True
    except Exception:
        return False


_DOMAIN_LO, _DOMAIN_N = 100, 101  # domains 100..200 (0..232 are valid for Fast DDS)


def _domain_slice() -> tuple[int, int]:
    """``(first, count)`` of the domains this test process may use.

    Under pytest-xdist (``PYTEST_XDIST_WORKER`` = ``gw<i>`` of ``PYTEST_XDIST_WORKER_COUNT``)
    each worker gets its own disjoint slice of 100..200, so two workers' tests never share a
    domain; a plain pytest run uses the whole range."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
    if not worker.startswith("gw") or count <= 1:
        return _DOMAIN_LO, _DOMAIN_N
    i = int(worker[2:]) % count
    size = _DOMAIN_N // count
    if size < 2:
        raise RuntimeError(f"{count} xdist workers: too many for {_DOMAIN_N} DDS domains")
    return _DOMAIN_LO + i * size, size


_DOMAIN_FIRST, _DOMAIN_COUNT = _domain_slice()
_DOMAIN_BASE = (os.getpid() * 7 + random.randrange(1000)) % _DOMAIN_COUNT
_DOMAIN_SEQ = itertools.count()


def domain_id() -> int:
    """A DDS domain in 100..200 (in this xdist worker's slice of it, see :func:`_domain_slice`),
    a new one at each call of this test process (the slice's size before one repeats: 101 in a
    plain run, 50 with two workers): a node that outlives its test (a module fixture) can never
    share a domain with the next test's nodes, as random draws sometimes did."""
    return _DOMAIN_FIRST + (_DOMAIN_BASE + next(_DOMAIN_SEQ)) % _DOMAIN_COUNT


def ros_env(domain: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a node subprocess on ``domain`` (localhost discovery only)."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra or {})
    return env


def ros_value(v: Any) -> str:
    """A ``-p name:=value`` value (the ROS CLI parses it as YAML)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    s = str(v)
    return "''" if s == "" else s


def ros_args(params: Mapping[str, Any]) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        out += ["-p", f"{k}:={ros_value(v)}"]
    return out


class NodeProcess:
    """A node started as ``python -m <module> --ros-args -p ...`` in its own process group."""

    def __init__(
        self,
        module: str,
        params: Mapping[str, Any],
        domain: int,
        cmd: list[str] | None = None,
        cwd: Path | str | None = None,
        preexec_fn: Callable[[], Any] | None = None,
    ) -> None:
        self.cmd = (cmd or [PYTHON, "-m", module]) + ros_args(params)
        self.proc = subprocess.Popen(
            self.cmd,
            cwd=str(cwd or REPO),
            env=ros_env(domain),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            preexec_fn=preexec_fn,
        )
        self.output = ""
        self._lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.append(line)

    def text(self) -> str:
        return "".join(self._lines)

    def wait_for_line(self, needle: str, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if needle in self.text():
                return True
            if self.proc.poll() is not None:
                time.sleep(0.2)
                return needle in self.text()
            time.sleep(0.05)
        return False

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Send ``sig`` (if still running) and wait; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait(timeout=5)
        self._reader.join(timeout=5)
        return rc

    def wait(self, timeout: float) -> int:
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)
            raise
        self._reader.join(timeout=5)
        return rc


class TestClient:
    """An rclpy node in the test process (own context, spun by a background thread).

    Records every ``state``, ``road/used``, ``bounce`` and ``pitch`` message of the sim node
    (reliable, deep history so that none is lost; not with ``sim_topics=False``) and can
    publish road inputs.
    """

    __test__ = False  # not a pytest class

    def __init__(
        self, domain: int, name: str = "flexride_test_client", sim_topics: bool = True
    ) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        deep = QoSProfile(
            depth=5000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
        )
        self.lock = threading.Lock()
        self.states: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        self.used: dict[int, tuple[float, float]] = {}
        self.bounce: list[float] = []
        self.pitch: list[float] = []
        self.state_names: tuple[str, ...] = ()
        if sim_topics:  # off: a client that keeps up under load with a few topics of its own
            self.node.create_subscription(JointState, "state", self._on_state, deep)
            self.node.create_subscription(JointState, "road/used", self._on_used, deep)
            self.node.create_subscription(
                Float64, "bounce", lambda m: self._append(self.bounce, m.data), deep
            )
            self.node.create_subscription(
                Float64, "pitch", lambda m: self._append(self.pitch, m.data), deep
            )
        self.pub_front = self.node.create_publisher(Float64, "road/front", 10)
        self.pub_rear = self.node.create_publisher(Float64, "road/rear", 10)
        self._road: Callable[[float], tuple[float, float]] | None = None
        self._road_t0 = 0.0
        self._timer = None
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spin = threading.Thread(target=self._spin_loop, daemon=True)
        self._spin.start()

    # -- subscriptions
    def _append(self, lst: list, v: float) -> None:
        with self.lock:
            lst.append(v)

    def _on_state(self, m) -> None:
        k = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        with self.lock:
            self.state_names = tuple(m.name)
            self.states[k] = (tuple(m.position), tuple(m.velocity))

    def _on_used(self, m) -> None:
        k = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        with self.lock:
            self.used[k] = (m.position[0], m.position[1])

    def _spin_loop(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass
        except Exception as e:  # surfaced by the tests' timeouts; print for the log
            if self.context.ok():
                print(f"TestClient spin stopped: {type(e).__name__}: {e}", file=sys.stderr)

    # -- generic subscriptions
    def watch(
        self,
        msg_type,
        topic: str,
        depth: int = 5000,
        reliable: bool = True,
        convert: Callable[[Any], Any] | None = None,
    ) -> list:
        """Append every message on ``topic`` (converted by ``convert``) to the returned list."""
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        qos = QoSProfile(
            depth=depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        )
        out: list = []
        conv = convert or (lambda m: m)
        self.node.create_subscription(msg_type, topic, lambda m: self._append(out, conv(m)), qos)
        return out

    def watch_diagnostics(self) -> list:
        """``[(level, message, {key: value})]`` of every /diagnostics message."""
        from diagnostic_msgs.msg import DiagnosticArray

        def conv(m):
            st = m.status[0]
            return (
                int.from_bytes(st.level, "little")
                if isinstance(st.level, bytes)
                else int(st.level),
                st.message,
                {kv.key: kv.value for kv in st.values},
            )

        return self.watch(DiagnosticArray, "/diagnostics", depth=100, convert=conv)

    # -- road publishing
    def drive(self, road: Callable[[float], tuple[float, float]], rate_hz: float = 100.0) -> None:
        """Publish ``road(t)`` (t = s since this call) on road/front, road/rear at ``rate_hz``."""
        from std_msgs.msg import Float64

        self._road, self._road_t0 = road, time.monotonic()
        mf, mr = Float64(), Float64()

        def tick() -> None:
            f, r = self._road(time.monotonic() - self._road_t0)
            mf.data, mr.data = float(f), float(r)
            self.pub_front.publish(mf)
            self.pub_rear.publish(mr)

        self._timer = self.node.create_timer(1.0 / rate_hz, tick)

    # -- waiting
    def wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if predicate():
                    return True
            time.sleep(0.02)
        return False

    def snapshot(self) -> tuple[dict, dict, list, list]:
        with self.lock:
            return dict(self.states), dict(self.used), list(self.bounce), list(self.pitch)

    # -- services and parameters (blocking, with timeouts)
    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        cli = self.node.create_client(srv_type, name)
        try:
            if not cli.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f"service {name} not available")
            fut = cli.call_async(request)
            end = time.monotonic() + timeout
            while not fut.done() and time.monotonic() < end:
                time.sleep(0.01)
            if not fut.done():
                raise TimeoutError(f"service {name} did not answer")
            return fut.result()
        finally:
            self.node.destroy_client(cli)

    def set_parameters(self, node_name: str, values: Mapping[str, Any], timeout: float = 10.0):
        """SetParameters on ``node_name``; returns the list of SetParametersResult."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return self.call(SetParameters, f"/{node_name}/set_parameters", req, timeout).results

    def set_parameters_atomically(
        self, node_name: str, values: Mapping[str, Any], timeout: float = 10.0
    ):
        """SetParametersAtomically on ``node_name``; returns one SetParametersResult."""
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.parameter import Parameter

        req = SetParametersAtomically.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return self.call(
            SetParametersAtomically, f"/{node_name}/set_parameters_atomically", req, timeout
        ).result

    def get_parameters(self, node_name: str, names: list[str], timeout: float = 10.0) -> list[Any]:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import Parameter

        req = GetParameters.Request()
        req.names = list(names)
        res = self.call(GetParameters, f"/{node_name}/get_parameters", req, timeout)
        out = []
        for name, pv in zip(names, res.values):
            from rcl_interfaces.msg import Parameter as PMsg

            out.append(Parameter.from_parameter_msg(PMsg(name=name, value=pv)).value)
        return out

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:
            pass
        try:
            self.node.destroy_node()
        except Exception:
            pass
        self.rclpy.try_shutdown(context=self.context)
        self._spin.join(timeout=2)


# ----------------------------------------------------------------------------------------
# Exact comparison with the solver's batch result
# ----------------------------------------------------------------------------------------


def contiguous_steps(
    states: Mapping[int, Any], used: Mapping[int, Any], dt_ns: int, k_from: int | None = None
) -> list[int]:
    """Longest run of consecutive step times (ns) present in both ``states`` and ``used``."""
    ks = sorted(k for k in states if k in used and (k_from is None or k >= k_from))
    best: list[int] = []
    run: list[int] = []
    for k in ks:
        if run and k != run[-1] + dt_ns:
            if len(run) > len(best):
                best = run
            run = []
        run.append(k)
    return run if len(run) > len(best) else best


def batch_from_state(dm, proj, states, used, steps: list[int], z0=None):
    """simulate_batch over ``used`` at ``steps`` starting from the published state at steps[0]."""
    from flexride_ros.solver.batch import simulate_batch

    u = np.array([used[k] for k in steps])
    if z0 is None:
        pos, vel = states[steps[0]]
        z0 = proj.state(pos, vel)
    return simulate_batch(dm, u, z0=z0)


def state_matrix(states, steps: list[int]) -> np.ndarray:
    """(N, 2) published [bounce, pitch] positions at ``steps``."""
    return np.array([states[k][0][:2] for k in steps])


def first_deviation(dm, proj, states, used, steps: list[int], tol: float) -> int | None:
    """Index into ``steps`` of the first published state that a batch continued from
    ``steps[0]`` with ``dm`` does not reproduce within ``tol`` (None: all reproduced)."""
    res = batch_from_state(dm, proj, states, used, steps)
    ib, ip = dm.index("bounce"), dm.index("pitch")
    pub = state_matrix(states, steps)
    err = np.max(np.abs(res.outputs[:, [ib, ip]] - pub), axis=1)
    bad = np.flatnonzero(err > tol)
    return int(bad[0]) if bad.size else None


def align_sequence(received: list[float], reference: np.ndarray, tol: float) -> tuple[int, float]:
    """Offset ``j`` such that ``received[i] == reference[j + i]`` over the overlap, and the max
    error there.  Tries every offset that makes the first overlapping value match."""
    rec = np.asarray(received, float)
    best = (-1, np.inf)
    for j in range(-len(rec) + 1, len(reference)):
        i0 = max(0, -j)
        i1 = min(len(rec), len(reference) - j)
        if i1 - i0 < max(10, len(reference) // 4):
            continue
        if abs(rec[i0] - reference[i0 + j]) > tol:
            continue
        err = float(np.max(np.abs(rec[i0:i1] - reference[i0 + j : i1 + j])))
        if err < best[1]:
            best = (j, err)
    return best


def unmatched_in_order(received: np.ndarray, reference: np.ndarray, tol: float) -> int | None:
    """Index of the first row of ``received`` that equals (within ``tol``, every column) no row
    of ``reference`` after the one the previous received row matched; None if every row
    does.  For a live subscriber that may lose messages (a reliable publisher's keep-last
    history overwritten under load): what arrived must be the reference's rows, in order."""
    rec, ref = (
        np.atleast_2d(np.asarray(received, float)),
        np.atleast_2d(np.asarray(reference, float)),
    )
    p = 0
    for i, row in enumerate(rec):
        while p < len(ref) and np.max(np.abs(ref[p] - row)) > tol:
            p += 1
        if p == len(ref):
            return i
        p += 1
    return None


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now (the kernel's pick: within its
    ephemeral range and free, unlike a port derived from the pid)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
