"""Recording and viewing: MCAP recorder and rerun streamer.

Neither module imports rclpy; ``mcap`` / ``mcap_ros2`` / ``rerun`` are imported lazily
inside the classes, so this package imports without them.
"""
from .mcap_reader import read_messages
from .mcap_recorder import McapRecorder, RecordingError, ros2msg_definition
from .rerun_stream import RERUN_MODES, RerunStreamer

__all__ = [
    "McapRecorder",
    "RecordingError",
    "read_messages",
    "ros2msg_definition",
    "RerunStreamer",
    "RERUN_MODES",
]
