"""Recording and viewing: MCAP recorder and rerun streamer.

Neither module imports rclpy; ``mcap`` / ``mcap_ros2`` / ``rerun`` are imported lazily
inside the classes, so this package imports without them.  The names below resolve on first
use (PEP 562): the output child imports ``recording.output_process`` without the recorder's
and the viewer's modules.
"""

from ..solver.lazy_names import lazy_names

_EXPORTS = {
    "McapRecorder": "mcap_recorder",
    "RecordingError": "mcap_recorder",
    "read_messages": "mcap_reader",
    "ros2msg_definition": "mcap_recorder",
    "RerunStreamer": "rerun_stream",
    "RERUN_MODES": "rerun_stream",
}

__all__ = [
    "McapRecorder",
    "RecordingError",
    "read_messages",
    "ros2msg_definition",
    "RerunStreamer",
    "RERUN_MODES",
]


__getattr__, __dir__ = lazy_names(__name__, globals(), _EXPORTS)
