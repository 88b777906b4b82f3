"""Recording and viewing: MCAP recorder and rerun streamer.

Neither module imports rclpy; ``mcap`` / ``mcap_ros2`` / ``rerun`` are imported lazily
inside the classes, so this package imports without them.  The names below resolve on first
use (PEP 562): the output child imports ``recording.output_process`` without the recorder's
and the viewer's modules.
"""
import importlib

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


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
