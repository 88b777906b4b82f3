"""The node's own ``/rosout`` and ``/parameter_events`` messages, echoed into its recording.

rcl publishes a node's log lines on ``/rosout`` and rclpy its parameter changes on
``/parameter_events``; neither passes through the node's code, so :class:`OwnTopics`
subscribes to them (serialized, ``raw``), keeps the messages of this node (``Log.name`` =
its logger name or a child logger of it, read from the CDR without decoding the rest;
``ParameterEvent.node`` = its fully qualified name) and hands their bytes, as received, to
the recording with ``log_time`` = the latest step's stamp.

``/parameter_events`` is subscribed from before the node declares its parameters, so their
events are caught too (not rclpy's own ``use_sim_time``, declared in the Node constructor
before any subscription can exist); the graph's parameter events are rare. ``/rosout``
carries every node's log lines, so it is subscribed only when recorded, transient-local
(its publisher's durability: start-up lines logged before are delivered as well).
Messages received before stepping starts (or while the node waits for ``/clock``) are not
recorded: the recording starts with the first step.
"""

from __future__ import annotations

import struct
from typing import Any, Callable

from rcl_interfaces.msg import Log, ParameterEvent
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_parameter_events
from rclpy.serialization import deserialize_message

#: rcl's ``rcl_qos_profile_rosout_default`` (logging_rosout.h): the publisher's QoS
ROSOUT_QOS = QoSProfile(
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    lifespan=Duration(seconds=10),
)


class OwnTopics:
    """Create before the node declares its parameters; :meth:`attach` once the recording is
    known."""

    KEYS = ("/rosout", "/parameter_events")

    def __init__(self, node: Node) -> None:
        self._node = node
        self._send: dict[str, Callable[[str, int, bytes], Any]] = {}
        self._stamp_ns: Callable[[], int] = lambda: 0
        self._logger = node.get_logger().name.encode()
        self._fq = node.get_fully_qualified_name()
        node.create_subscription(
            ParameterEvent,
            "/parameter_events",
            lambda raw: self._on(
                "/parameter_events",
                raw,
                lambda b: deserialize_message(b, ParameterEvent).node == self._fq,
            ),
            qos_profile_parameter_events,
            raw=True,
        )

    def record_topics(self) -> dict[str, tuple[str, Any]]:
        """``{key: (name, offered QoS)}``: the QoS the graph reports for this node's publisher
        (as rosbag2 takes it), else rcl's / rclpy's defaults."""
        from .graph_qos import offered_qos

        return {
            key: (key, offered_qos(self._node, key, default))
            for key, default in (
                ("/rosout", ROSOUT_QOS),
                ("/parameter_events", qos_profile_parameter_events),
            )
        }

    def attach(
        self,
        sender: Callable[[str], Callable[[str, int, bytes], Any] | None],
        stamp_ns: Callable[[], int],
    ) -> None:
        """``sender(key)``: :meth:`~flexride_ros.runtime.message_tap.MessageTap.sender`;
        ``stamp_ns()``: the latest step's stamp (ns, the node's ROS clock)."""
        self._stamp_ns = stamp_ns
        self._send = {k: s for k in self.KEYS if (s := sender(k)) is not None}
        if "/rosout" in self._send:
            self._node.create_subscription(
                Log,
                "/rosout",
                lambda raw: self._on("/rosout", raw, self._my_log),
                ROSOUT_QOS,
                raw=True,
            )

    def _my_log(self, raw: bytes) -> bool:
        """A Log of this node's logger (or a child of it): ``name`` read from the CDR
        (encapsulation 4, stamp 8, level 1 + 3 padding, then uint32 length incl. NUL)."""
        if raw[1:2] != b"\x01" or len(raw) < 20:  # not little-endian CDR: decode it
            name = deserialize_message(raw, Log).name.encode()
        else:
            (n,) = struct.unpack_from("<I", raw, 16)
            name = raw[20 : 20 + n - 1]
        return name == self._logger or name.startswith(self._logger + b".")

    def _on(self, key: str, raw: bytes, mine: Callable[[bytes], bool]) -> None:
        send = self._send.get(key)
        t_ns = self._stamp_ns()
        if send is not None and t_ns and mine(raw):
            send(key, t_ns, raw)
