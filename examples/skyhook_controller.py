"""A controller for flexride_sim written as any rclpy user would: skyhook damping.

Run it beside ``ros2 run flexride_ros sim --ros-args -p actuators.enabled:=true``:
``python examples/skyhook_controller.py [--ros-args -p skyhook.coefficient:=2000.0]``.
"""

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState


class Skyhook(Node):
    def __init__(self):
        super().__init__("skyhook_controller")
        self.c = self.declare_parameter("skyhook.coefficient", 2000.0).value  # N s/m
        self.limit = self.declare_parameter("skyhook.force_limit", 2000.0).value  # N
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.pub = self.create_publisher(JointState, "actuator/command", 1)
        self.create_subscription(JointState, "body_velocity", self.on_velocity, latest)

    def on_velocity(self, msg):
        cmd = JointState(name=["front", "rear"])
        cmd.header.stamp = msg.header.stamp  # the state this command answers
        cmd.effort = [max(-self.limit, min(self.limit, -self.c * v)) for v in msg.velocity]
        self.pub.publish(cmd)


def main():
    rclpy.init()
    try:
        rclpy.spin(Skyhook())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
