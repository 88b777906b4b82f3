"""ROS-free runtime of the nodes: the sim node's step cycle and reports, road feed, deadline
loop, step timing, real-time OS settings, input health, outputs and parameter validation.

Nothing in this package imports rclpy or a ROS message package (a test checks it): each
module is importable and unit-tested in a Python without ROS.
"""
