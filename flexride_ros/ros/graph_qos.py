"""The QoS a node's own publishers offer, as the ROS graph reports it.

``ros2 bag record`` stores, per topic, the ``offered_qos_profiles`` it reads from the graph
(``get_publishers_info_by_topic``), not the profile the publisher asked for: the rmw's
resolved values (Fast DDS: infinite deadline, lifespan and lease instead of rmw's 0 "default",
liveliness ``automatic`` instead of ``system_default``) and history ``unknown``, depth 0,
which the graph does not carry. The node's recording stores the same.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node

from ..recording.rosbag2 import qos_from_rclpy

__all__ = ["offered_qos"]


def offered_qos(node: Node, topic: str, requested: Any) -> dict[str, Any]:
    """The profile (rosbag2 form) the graph reports for ``node``'s publisher of ``topic``
    (fully qualified); ``requested`` (an rclpy ``QoSProfile``) when the graph does not list it."""
    qos = requested
    try:
        for info in node.get_publishers_info_by_topic(topic):
            if info.node_name == node.get_name() and info.node_namespace == node.get_namespace():
                qos = info.qos_profile
                break
    except Exception:  # noqa: BLE001 - a graph query that fails: what the publisher asked for
        pass
    return qos_from_rclpy(qos)
