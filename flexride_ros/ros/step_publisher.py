"""The sim node's per-step topics, published as pre-serialized CDR (see messages.py).

:class:`StepPublisher` creates the publishers of ``bounce``, ``pitch``, ``deflection``,
``state``, ``body_acceleration``, ``road/used``, ``beam_marker``, ``body_velocity`` (actuated
models: :meth:`StepPublisher.publish_feedback`, every step) and ``/clock``
(``publish_clock``), and the fixed-shape encoders of their messages.
Header stamps and ``/clock`` are the step's stamp on the node's ROS clock (the same stamps
as the recording's ``log_time``).
:meth:`StepPublisher.publish` runs on the stepping thread and allocates only the bytes it
publishes.  Why pre-serialized: docs/measurements.md.

:class:`RecordedPublisher` wraps a publisher whose messages are not one per step
(``beam_marker``, ``comfort``, ``/diagnostics``): with a ``tap`` (the recording records
that topic) it publishes the serialized bytes and hands the same bytes to the recording.
"""

from __future__ import annotations

import struct
from typing import Any, Callable, Iterable, Mapping

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import Marker

from ..recording.cdr import JointStateFields
from . import messages

NS_PER_S = 1_000_000_000
_F64 = struct.Struct("<4sd")


class RecordedPublisher:
    """``pub`` (an rclpy publisher) whose messages the recording may hold under ``key``.

    ``tap``: ``send(key, t_ns, data)`` of :class:`~flexride_ros.runtime.message_tap.MessageTap`
    when ``key`` is recorded, else None. :meth:`publish` takes a message or its CDR bytes."""

    def __init__(self, pub: Any, key: str) -> None:
        self.pub, self.key = pub, key
        self.tap: Callable[[str, int, bytes], Any] | None = None

    def publish(self, msg: Any, t_ns: int) -> None:
        """Publish ``msg``; recorded with ``log_time`` ``t_ns`` (ns, the node's ROS clock)."""
        tap = self.tap
        if tap is None:
            self.pub.publish(msg)
            return
        data = msg if isinstance(msg, bytes) else serialize_message(msg)
        self.pub.publish(data)
        tap(self.key, t_ns, data)


class StepPublisher:
    """Per-step publishing of one sim node (``values``: its parameters; ``stepper``: its
    :class:`~flexride_ros.solver.stepper.Stepper`, read for the state only when needed)."""

    def __init__(
        self,
        node: Node,
        model: Any,
        dm: Any,
        values: Mapping[str, Any],
        *,
        rate_hz: int,
        actuated: bool,
        stepper: Any,
    ) -> None:
        v = values
        self._stepper = stepper
        names = dm.output_names
        idx = {n: i for i, n in enumerate(names)}
        self.rate_hz = int(rate_hz)
        self.i_bounce, self._i_pitch = idx["bounce"], idx["pitch"]
        S = len(model.stations)
        i0 = idx.get("deflection_0", 0)
        self._sl_defl = slice(i0, i0 + S)
        nseat = len(model.seats)
        ia = idx["accel_cg"]
        self._sl_acc = slice(ia, ia + 1 + nseat)
        self._proj = messages.StateProjection(names, model.outputs.Cq)
        # JointState straight from the outputs when the model has every velocity output
        vel_names = [f"{n}_velocity" for n in self._proj.names]
        self._i_pos = np.array([idx[n] for n in self._proj.names], dtype=np.intp)
        self._i_vel = (
            np.array([idx[n] for n in vel_names], dtype=np.intp)
            if all(n in idx for n in vel_names)
            else None
        )
        self._c_defl = messages.MultiArrayCdr("station", S)
        self._c_acc = messages.MultiArrayCdr("point", 1 + nseat)
        self._c_state = messages.JointStateCdr(self._proj.names)
        self._c_used = messages.JointStateCdr(("front", "rear"))
        nj = len(self._proj.names)
        self._v_pos, self._v_vel = np.zeros(nj), np.zeros(nj)
        self._v_upos, self._v_uvel = np.zeros(2), np.zeros(2)
        self._m_clock = Clock()
        npts = int(v["marker.points"])
        xs = np.linspace(0.0, model.wheelbase, npts)
        self._beam = messages.BeamShape(
            model.shape_matrix(xs), model.deflection_matrix(xs), xs, model.wheelbase
        )
        self.exaggeration = float(v["marker.exaggeration"])
        self._c_marker = messages.BeamMarkerCdr(self._beam.x_marker, str(v["marker.frame_id"]))
        self._nq = model.system.n_dof
        #: the road input of the last step (m), for the road/used velocity
        self.u_prev = (0.0, 0.0)
        q = 10
        self._p_bounce = node.create_publisher(Float64, "bounce", q)
        self._p_pitch = node.create_publisher(Float64, "pitch", q)
        self._p_defl = node.create_publisher(Float64MultiArray, "deflection", q)
        self._p_state = node.create_publisher(JointState, "state", q)
        self._p_acc = node.create_publisher(Float64MultiArray, "body_acceleration", q)
        self._p_used = node.create_publisher(JointState, "road/used", q)
        #: ``beam_marker`` (recorded as published when its ``tap`` is set)
        self.marker = RecordedPublisher(
            node.create_publisher(Marker, "beam_marker", q), "beam_marker"
        )
        self._p_clock = (
            node.create_publisher(
                Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            )
            if bool(v["publish_clock"])
            else None
        )
        #: the per-step publishers, and whether each had a subscription at the last
        #: :meth:`refresh_matched` (a message nobody has subscribed to is not published)
        self._step_pubs = (
            self._p_bounce,
            self._p_pitch,
            self._p_defl,
            self._p_acc,
            self._p_state,
            self._p_used,
        )
        self._live = [True] * len(self._step_pubs)
        self._bvel_live = True
        self._p_bvel = None
        if actuated:
            self._i_bvel = np.array(
                [idx["body_velocity_front"], idx["body_velocity_rear"]], dtype=np.intp
            )
            self._c_bvel = JointStateFields(("front", "rear"), ("velocity",))
            self._p_bvel = node.create_publisher(JointState, "body_velocity", q)

    def record_topics(
        self, node: Node, actuated: bool, others: Iterable[RecordedPublisher | None] = ()
    ) -> dict[str, tuple[str, Any]]:
        """``{key: (fully qualified name, offered QoS)}`` of the topics a recording may hold
        (keys of :data:`~flexride_ros.config.node_params.RECORD_TOPICS`): published ones (these and
        the node's ``others``, e.g. ``/diagnostics``) with their publisher's resolved name and
        the QoS the graph reports for it (:mod:`.graph_qos`, as ``ros2 bag record`` stores);
        the inputs (``road/*``, ``actuator/*``: received, not published here) resolved as the
        node's subscriptions resolve them, with rosbag2's default QoS (None)."""
        from .graph_qos import offered_qos

        out: dict[str, tuple[str, Any]] = {}
        for key in ("road/front", "road/rear"):
            out[key] = (node.resolve_topic_name(key), None)
        pubs = {
            "bounce": self._p_bounce,
            "pitch": self._p_pitch,
            "state": self._p_state,
            "deflection": self._p_defl,
            "body_acceleration": self._p_acc,
            "road/used": self._p_used,
        }
        if self._p_clock is not None:
            pubs["/clock"] = self._p_clock
        if self._p_bvel is not None:
            pubs["body_velocity"] = self._p_bvel
        for rp in (self.marker, *others):
            if rp is not None:
                pubs[rp.key] = rp.pub
        for key, pub in pubs.items():
            out[key] = (pub.topic_name, offered_qos(node, pub.topic_name, pub.qos_profile))
        if actuated:
            for key in ("actuator/front", "actuator/rear"):
                out[key] = (node.resolve_topic_name(key), None)
        return out

    def set_frame_id(self, frame_id: str) -> None:
        """New ``marker.frame_id`` (encoded here, off the stepping thread; it swaps a
        reference)."""
        self._c_marker = messages.BeamMarkerCdr(self._beam.x_marker, frame_id)

    def refresh_matched(self) -> None:
        """Note which per-step topics have a subscription now (the stepping thread calls this
        every few steps; a subscription that matches in between misses at most those steps,
        as DDS discovery itself is asynchronous)."""
        live = self._live
        for i, pub in enumerate(self._step_pubs):
            live[i] = pub.get_subscription_count() > 0
        if self._p_bvel is not None:
            self._bvel_live = self._p_bvel.get_subscription_count() > 0

    def publish(self, t_ns: int, front: float, rear: float, y: np.ndarray) -> None:
        """Publish the outputs ``y`` of the step stamped ``t_ns`` (ns on the node's ROS clock:
        the header stamps and ``/clock``; inputs front, rear in m) on the topics that have a
        subscription (:meth:`refresh_matched`)."""
        live = self._live
        hdr_f64 = _F64.pack
        if live[0]:
            self._p_bounce.publish(hdr_f64(messages.CDR_HEADER, y.item(self.i_bounce)))
        if live[1]:
            self._p_pitch.publish(hdr_f64(messages.CDR_HEADER, y.item(self._i_pitch)))
        if live[2]:
            self._p_defl.publish(self._c_defl.encode(y[self._sl_defl]))
        if live[3]:
            self._p_acc.publish(self._c_acc.encode(y[self._sl_acc]))
        sec, nsec = divmod(t_ns, NS_PER_S)
        if live[4]:
            pos, vel = self._v_pos, self._v_vel
            if self._i_vel is not None:
                y.take(self._i_pos, out=pos)
                y.take(self._i_vel, out=vel)
            else:
                self._proj.fill(self._stepper.state, pos, vel)
            self._p_state.publish(self._c_state.encode(sec, nsec, pos, vel))
        f0, r0 = self.u_prev
        if live[5]:
            up, uv = self._v_upos, self._v_uvel
            up[0] = front
            up[1] = rear
            uv[0] = (front - f0) * self.rate_hz
            uv[1] = (rear - r0) * self.rate_hz
            self._p_used.publish(self._c_used.encode(sec, nsec, up, uv))
        self.u_prev = (front, rear)
        if self._p_clock is not None:
            clk = self._m_clock.clock
            clk.sec = sec
            clk.nanosec = nsec
            self._p_clock.publish(self._m_clock)

    def publish_feedback(self, t_ns: int, y: np.ndarray) -> None:
        """``body_velocity`` of the step stamped ``t_ns`` (every step, whatever the
        ``publish_decimation``: a controller's input; actuated models only)."""
        if self._bvel_live:
            sec, nsec = divmod(t_ns, NS_PER_S)
            self._p_bvel.publish(self._c_bvel.encode(sec, nsec, y.take(self._i_bvel).tolist()))

    def publish_marker(self, t_ns: int) -> None:
        """``beam_marker`` of the model state (generalized coordinates first), stamped ``t_ns``."""
        q = self._stepper.state[: self._nq]
        self.marker.publish(
            self._c_marker.encode(t_ns, self._beam.heights(q, self.exaggeration)), t_ns
        )
