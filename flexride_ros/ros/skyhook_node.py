"""``flexride_skyhook``: a classic skyhook damping controller for the actuated sim node.

Closed loop (two processes, one DDS hop each way)::

    flexride_sim --body_velocity (JointState, stamped)--> flexride_skyhook
    flexride_sim <--actuator/command (JointState: effort, the same stamp)-- flexride_skyhook

The sim node (``actuators.enabled: true``) publishes ``body_velocity`` every step: names
``front, rear``, ``velocity`` = the absolute vertical velocity of the body at the suspension
attachment points (m/s, up positive), header stamp = the step's stamp.  For each such message
this node publishes, from the subscription callback itself (event-driven, no timer: the loop
delay is one DDS hop each way plus the sim's step quantisation), one ``actuator/command``::

    F_i = clip(-c_sky * v_i, -force_limit, +force_limit)      (N, positive pushes the body up)

as ``effort`` (names ``front, rear``) with the header stamp of the velocity it answers, so
the sim measures the loop delay.  A force that opposes the absolute body velocity is the
"damper to the sky" of Karnopp et al. (1974); the passive suspension dampers stay in place,
so the skyhook adds body damping without stiffening the wheel-to-body transmission at high
frequency.

The node takes the messages serialized and packs its answer into a precomputed CDR layout
(:mod:`flexride_ros.recording.cdr`): per message, one executor callback, one parse and one
publish, no message objects.

Parameters (``node_params("skyhook")``; all but ``realtime.priority`` dynamic, validated
before they are stored; a rejected change leaves the node's state unchanged and returns the
reason):

=========================  ======  =======  =================================================
name                       type    default  meaning
=========================  ======  =======  =================================================
``skyhook.coefficient``    double  2000.0   c_sky (N s/m), 0 .. 1e6
``skyhook.force_limit``    double  2000.0   saturation |F| (N), 0 .. 1e6 (0: no force)
``enabled``                bool    true     false: publishes 0 N (the actuators stay alive,
                                            i.e. the sim does not fall back to its timeout)
``realtime.priority``      int     50       SCHED_FIFO priority of every thread of the node
                                            (read only; 0 = normal scheduling; refused: one
                                            warning, normal scheduling with a short time slice)
=========================  ======  =======  =================================================

Bad input: a ``body_velocity`` message that is malformed, has fewer than two velocities or a
non-finite one is ignored (counted, warned with throttling); the last forces stay in force
on the sim side until its ``actuators.timeout``.  When the node stops (SIGINT/SIGTERM) it
publishes 0 N once, so the plant is not left with a stale force.

:func:`skyhook_force` is the ROS-free control law (tested with plain pytest).
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Sequence

from ..config import node_params

NODE_NAME = "flexride_skyhook"
_PARAMS = {p.name: p for p in node_params.node_params("skyhook")}


def skyhook_force(v: float, c: float, limit: float) -> float:
    """Skyhook force (N) for the absolute body velocity ``v`` (m/s, up positive).

    ``-c * v`` saturated to ``[-limit, +limit]``; positive pushes the body up.  A
    non-finite ``v`` gives 0 N (never forward NaN to an actuator).
    """
    if not math.isfinite(v):
        return 0.0
    f = -c * v
    if f > limit:
        return float(limit)
    if f < -limit:
        return -float(limit)
    return f + 0.0  # -0.0 -> 0.0


def check_parameter(name: str, value: Any) -> str | None:
    """Reason why ``value`` is not acceptable for parameter ``name`` (None: acceptable).

    The node's parameters are ``node_params("skyhook")``; any other name is not ours (e.g.
    ``use_sim_time``: rclpy's own checks apply).
    """
    p = _PARAMS.get(name)
    return None if p is None else p.check(value)


# ----------------------------------------------------------------------------------------
# The node
# ----------------------------------------------------------------------------------------

# The control law above imports without ROS (plain-pytest tests, offline simulation); the
# node needs rclpy and the message packages.
try:
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.exceptions import ParameterException
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ..recording.cdr import JointStateFields, JointStateReader
    from ..runtime import node_tasks
    from . import parameters
    from .node_main import make_executor, run_node
except ImportError as _e:  # pragma: no cover - exercised by a Python without ROS
    _ROS_IMPORT_ERROR: ImportError | None = _e
    Node = object  # type: ignore[assignment,misc]
else:
    _ROS_IMPORT_ERROR = None


class SkyhookNode(Node):
    """The ``flexride_skyhook`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = parameters.declare(
            self, parameters.node_decls("skyhook")
        )  # "-p skyhook.coefficient:=3000" (an int) accepted
        # values given at start-up (-p / params file) go through the same checks
        reasons = [r for r in (check_parameter(n, val) for n, val in values.items()) if r]
        if reasons:
            raise ValueError("; ".join(reasons))
        # the controller's latency is the loop's: every thread real time (DDS's included)
        self._scheduling = node_tasks.realtime_process(
            int(values["realtime.priority"]), node_tasks.FifoRequest(self.get_logger().warning)
        )
        self._c = float(values["skyhook.coefficient"])
        self._limit = float(values["skyhook.force_limit"])
        self._enabled = bool(values["enabled"])
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.received = 0
        self.rejected = 0
        self._cmd = JointStateFields(("front", "rear"), ("effort",))
        self._reader = JointStateReader("velocity")
        # Depth 1 everywhere: only the newest velocity / force matters (the sim holds the last
        # force).  The subscription is best effort (no retransmission of stale samples; it
        # matches reliable and best-effort publishers), the publisher reliable (it matches
        # the sim's best-effort subscription and reliable recorders alike).
        self._p_cmd = self.create_publisher(JointState, "actuator/command", 1)
        latest = QoSProfile(
            depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT
        )
        self.create_subscription(JointState, "body_velocity", self._on_velocity, latest, raw=True)
        self.get_logger().info(
            f"skyhook c = {self._c:g} N s/m, force limit {self._limit:g} N, "
            f"{'enabled' if self._enabled else 'disabled (0 N)'}"
        )

    # ---- parameters ----------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        reasons = [r for r in (check_parameter(p.name, p.value) for p in params) if r]
        if reasons:
            reason = "; ".join(reasons)
            self.get_logger().warning(f"rejected parameter change: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        for p in params:  # all accepted: apply together (atomic sets stay atomic)
            if p.name == "skyhook.coefficient":
                self._c = float(p.value)
            elif p.name == "skyhook.force_limit":
                self._limit = float(p.value)
            elif p.name == "enabled":
                self._enabled = bool(p.value)
        return SetParametersResult(successful=True, reason="")

    # ---- control -------------------------------------------------------------------------
    def _on_velocity(self, raw: bytes) -> None:
        try:
            sec, nanosec, _, d = self._reader.read(raw)
        except ValueError as e:
            why = f"malformed ({e})"
        else:
            why = (
                None
                if len(d) >= 2 and math.isfinite(d[0]) and math.isfinite(d[1])
                else f"{list(d)[:4]!r} (need 2 finite velocities)"
            )
        if why is not None:
            self.rejected += 1
            self.get_logger().warning(
                f"ignoring body_velocity {why}; {self.rejected} ignored so far",
                throttle_duration_sec=5.0,
            )
            return
        self.received += 1
        if self._enabled:
            c, lim = self._c, self._limit
            forces = (skyhook_force(d[0], c, lim), skyhook_force(d[1], c, lim))
        else:
            forces = (0.0, 0.0)
        self._p_cmd.publish(self._cmd.encode(sec, nanosec, forces))

    def destroy_node(self) -> None:
        """Destroy the node and give the process's threads back their scheduling."""
        super().destroy_node()
        for s in self._scheduling:
            s.restore()

    def publish_zero(self) -> None:
        """Publish 0 N on both actuators, unstamped (on shutdown)."""
        self._p_cmd.publish(self._cmd.encode(0, 0, (0.0, 0.0)))


def _finish(node: SkyhookNode) -> None:
    if node.context.ok():
        try:
            node.publish_zero()
            time.sleep(0.05)  # let DDS hand the last sample over
        except Exception:
            pass
    print(
        f"{NODE_NAME}: {node.received} body_velocity messages answered, {node.rejected} ignored",
        flush=True,
    )


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``skyhook`` (``ros2 run flexride_ros skyhook [--ros-args ...]``).

    SIGINT / SIGTERM: the node publishes 0 N on both actuators, then shuts down (exit 0).
    rclpy's own signal handlers would shut the context down first (no last publish), so
    this node runs with its own (``own_signals`` of :func:`~flexride_ros.ros.node_main.run_node`).
    Exit code 2: invalid start-up parameters (one line on stderr).
    """
    if _ROS_IMPORT_ERROR is not None:
        print(f"{NODE_NAME}: needs ROS 2 (rclpy): {_ROS_IMPORT_ERROR}", file=sys.stderr)
        return 2
    code, _ = run_node(
        SkyhookNode,
        name=NODE_NAME,
        args=args,
        invalid=(ValueError, ParameterException),
        make_executor=lambda n: make_executor(n, "events"),
        on_exit=_finish,
        own_signals=True,
    )
    return code


if __name__ == "__main__":
    sys.exit(main())
