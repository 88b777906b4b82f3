"""Build small ROS 2 MCAP files in memory for the road-file tests (test_cli_errors, test_fuzz)."""

from __future__ import annotations

import io
from typing import Mapping, Sequence


def mcap_bytes(
    streams: Mapping[str, Sequence[tuple[int, object]]],
    schemas: Mapping[str, tuple[str, str]] | None = None,
    compression: str = "zstd",
    chunk_size: int = 1 << 20,
) -> bytes:
    """An MCAP (profile ros2) holding ``streams`` = ``{topic: [(log_time_ns, data), ...]}``.

    Each message is ``{"data": value}`` of the topic's schema ``schemas[topic] = (name,
    definition)``, default ``std_msgs/msg/Float64``; ``compression`` is ``zstd``, ``lz4`` or
    ``none``.
    """
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    buf = io.BytesIO()
    writer = Writer(
        buf, chunk_size=chunk_size, compression=getattr(CompressionType, compression.upper())
    )
    registered = {}
    for topic, msgs in streams.items():
        name, text = (schemas or {}).get(topic, ("std_msgs/msg/Float64", "float64 data"))
        if name not in registered:
            registered[name] = writer.register_msgdef(name, text)
        for log_time, value in msgs:
            writer.write_message(topic, registered[name], {"data": value}, log_time=log_time)
    writer.finish()
    return buf.getvalue()
