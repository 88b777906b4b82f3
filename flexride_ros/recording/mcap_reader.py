"""Reading an MCAP recording back in file order, also one whose writer was killed (no ROS).

:func:`read_messages` reads sequentially with :class:`mcap.stream_reader.StreamReader` over
the complete prefix of the file (:mod:`.mcap_prefix`), so a file without a summary or with a
torn last record is read up to its last whole record. ``mcap`` and ``mcap_ros2`` are
imported when called.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Iterator, Sequence

from .mcap_prefix import LimitedReader, complete_prefix_length

__all__ = ["read_messages"]


def read_messages(
    path: str | os.PathLike[str],
    topics: Sequence[str] | None = None,
    *,
    decode: bool = True,
) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, log_time_ns, message)`` in file order, decoded with mcap_ros2.

    ``topics``: the channel topics to yield (default all). It stops at the end of the last
    complete record. With ``decode=False`` the message is the raw CDR bytes.
    """
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    decoder_for: Callable[[str, Any], Any] | None = None
    if decode:
        from mcap_ros2.decoder import DecoderFactory

        decoder_for = DecoderFactory().decoder_for
    want = None if topics is None else set(topics)
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    decoders: dict[int, Any] = {}
    with open(path, "rb") as f:
        limited = LimitedReader(f, complete_prefix_length(f))
        records = StreamReader(limited, record_size_limit=None).records  # type: ignore[arg-type]
        while True:
            try:
                rec = next(records)
            except (StopIteration, EndOfFile):
                return
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                ch = channels[rec.channel_id]
                if want is not None and ch.topic not in want:
                    continue
                if decoder_for is None:
                    yield ch.topic, rec.log_time, rec.data
                    continue
                dec = decoders.get(ch.id)
                if dec is None:
                    dec = decoder_for(ch.message_encoding, schemas.get(ch.schema_id))
                    decoders[ch.id] = dec
                yield ch.topic, rec.log_time, dec(rec.data)
