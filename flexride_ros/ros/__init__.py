"""ROS 2 (rclpy) shell of flexride_ros: the ``flexride_sim``, ``flexride_road`` and
``flexride_skyhook`` nodes.

This subpackage is the only place that imports rclpy and ROS message packages; the solver
(:mod:`flexride_ros.solver`), the node runtime (:mod:`flexride_ros.runtime`) and
:mod:`flexride_ros.config.node_params` stay ROS-free.  The nodes declare, wire and hold their
callbacks: parameters through :mod:`.parameters`, the main loop through :mod:`.node_main`.
Importing this package itself is cheap: the node modules are imported on use.
"""

__all__ = [
    "sim_node",
    "road_node",
    "skyhook_node",
    "messages",
    "parameters",
    "node_main",
    "step_publisher",
]
