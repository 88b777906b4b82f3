"""The complete part of an MCAP file whose writer may have been killed (no summary, maybe a
torn last record): :func:`complete_prefix_length` and a :class:`LimitedReader` over it, for
``mcap.stream_reader.StreamReader``. Nothing here imports mcap or ROS.
"""

from __future__ import annotations

import os
import struct
from typing import Any

__all__ = ["LimitedReader", "complete_prefix_length"]


class LimitedReader:
    """A read-only view of the first ``limit`` bytes of a binary file."""

    def __init__(self, f: Any, limit: int) -> None:
        self._f, self._left = f, limit

    def read(self, n: int = -1) -> bytes:
        if n < 0 or n > self._left:
            n = self._left
        data = self._f.read(n)
        self._left -= len(data)
        return data


def complete_prefix_length(f: Any) -> int:
    """Bytes of an MCAP file that hold whole top-level records (all of a finished file).

    A killed writer can leave a torn record at the end; this walks the record headers
    (opcode u8, length u64) and stops before the first record that does not fit.
    """
    f.seek(0, os.SEEK_END)
    size = f.tell()
    pos = 8  # magic
    f.seek(pos)
    while True:
        hdr = f.read(9)
        if len(hdr) < 9:
            break
        op, length = struct.unpack("<BQ", hdr)
        end = pos + 9 + length
        if end > size:
            break
        pos = end
        if op == 0x02:  # footer: the closing magic follows
            pos = min(size, pos + 8)
            break
        f.seek(pos)
    f.seek(0)
    return min(pos, size)
