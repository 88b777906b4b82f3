"""A bounded, non-blocking channel of published messages from the node to its output child.

The per-step topics reach the output child as ring rows (:mod:`.output_process`); the
messages that are not one per step (``beam_marker``, ``comfort``, ``/diagnostics``) go
through this channel as they were published: one datagram ``(topic index: uint16,
log_time: int64 ns, serialized CDR bytes)`` per message on a local socket pair
(``AF_UNIX``, ``SOCK_SEQPACKET`` on Linux, else ``SOCK_DGRAM``).

* Boundaries and order are the kernel's: a datagram arrives whole or not at all, in order.
  Every hand-over crosses the kernel, so it is correct on weakly ordered CPUs, like the ring.
* Bounded: the queue is the socket's buffer (``SO_SNDBUF``, capped by the kernel's
  ``net.core.wmem_max``; a few hundred kB, seconds of marker and diagnostics messages).
* Never blocks: :meth:`MessageChannel.send` gives up on a full queue (or a message larger
  than the buffer, or a dead reader) and counts the drop per topic
  (:attr:`~MessageChannel.dropped`).
* End: a reader told to stop (end of file on the child's stdin, which follows every send
  of the parent) reads until the queue is empty (:meth:`MessageReader.read`).

No ROS import.
"""

from __future__ import annotations

import os
import socket
import struct
from typing import Any, Callable, Sequence

__all__ = ["MessageChannel", "MessageReader"]

#: datagram header: topic index, log_time (ns)
HEADER = struct.Struct("<Hq")
#: requested socket buffer (bytes); the kernel caps it at net.core.wmem_max (x2)
SNDBUF_BYTES = 4 << 20
#: the reader's buffer (bytes): larger than any datagram the kernel lets through
_RECV_BYTES = 8 << 20


def _socket_type() -> int:
    return (
        getattr(socket, "SOCK_SEQPACKET", socket.SOCK_DGRAM)
        if os.name == "posix"
        else socket.SOCK_DGRAM
    )


class MessageChannel:
    """The sending side (the node). ``topics``: the keys the channel carries (their index is
    the datagram's topic index). :attr:`receiver_fd` goes to the reading process
    (``pass_fds``); :meth:`close_receiver` then closes this process's copy."""

    def __init__(self, topics: Sequence[str]) -> None:
        self.topics = tuple(topics)
        if len(self.topics) > 0xFFFF:
            raise ValueError("too many message topics")
        self._index = {k: i for i, k in enumerate(self.topics)}
        try:
            self._tx, self._rx = socket.socketpair(socket.AF_UNIX, _socket_type())
        except OSError:  # pragma: no cover - a kernel without SEQPACKET for AF_UNIX
            self._tx, self._rx = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._tx.setblocking(False)
        try:
            self._tx.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SNDBUF_BYTES)
        except OSError:  # pragma: no cover
            pass
        #: messages dropped per topic index (queue full, too large or no reader)
        self.dropped = [0] * len(self.topics)
        self.sent = [0] * len(self.topics)

    @property
    def receiver_fd(self) -> int:
        return self._rx.fileno()

    @property
    def buffer_bytes(self) -> int:
        """The queue's bound as the kernel set it (bytes)."""
        return int(self._tx.getsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF))

    def close_receiver(self) -> None:
        """Close this process's copy of the reading end (after the reader got its own)."""
        self._rx.close()

    def send(self, key: str, t_ns: int, data: bytes) -> bool:
        """Queue one message of topic ``key`` with ``log_time`` ``t_ns`` (ns); False (and a
        drop counted for ``key``) if it cannot be queued now. Never blocks; ValueError for a
        key the channel does not carry. One thread per topic (the counters are per topic)."""
        i = self._index.get(key)
        if i is None:
            raise ValueError(
                f"message topic {key!r} is not carried "
                f"(carried: {', '.join(self.topics) or 'none'})"
            )
        try:
            self._tx.sendmsg((HEADER.pack(i, int(t_ns)), data))
        except OSError:  # EAGAIN (full), EMSGSIZE (too large), EPIPE / ECONNREFUSED (no reader)
            self.dropped[i] += 1
            return False
        self.sent[i] += 1
        return True

    def drops(self) -> dict[str, int]:
        """``{key: messages dropped}`` of the topics that dropped any."""
        return {k: n for k, n in zip(self.topics, self.dropped) if n}

    def close(self) -> None:
        for s in (self._tx, self._rx):
            try:
                s.close()
            except OSError:
                pass


class MessageReader:
    """The reading side (the output child): ``fd`` the inherited receiver, ``topics`` the
    same keys in the same order as the sender's :class:`MessageChannel`."""

    def __init__(self, fd: int, topics: Sequence[str]) -> None:
        self.topics = tuple(topics)
        self._sock = socket.socket(fileno=int(fd))
        self._sock.setblocking(False)
        self._buf = bytearray(_RECV_BYTES)
        self._view = memoryview(self._buf)
        self.received = [0] * len(self.topics)
        self.truncated = 0

    def read(self, handle: Callable[[str, int, bytes], Any]) -> int:
        """Hand every queued message to ``handle(key, log_time_ns, data)`` in order, until the
        queue is empty; returns how many. ``handle`` must not raise."""
        n = 0
        hs = HEADER.size
        while True:
            try:
                nbytes, _, flags, _ = self._sock.recvmsg_into((self._buf,))
            except (BlockingIOError, InterruptedError):
                return n
            except OSError:
                return n
            if nbytes == 0 and not flags:
                return n  # SOCK_SEQPACKET: the sender closed its end and all was read
            if flags & getattr(socket, "MSG_TRUNC", 0) or nbytes < hs:
                self.truncated += 1
                continue
            i, t_ns = HEADER.unpack_from(self._buf, 0)
            if i >= len(self.topics):
                self.truncated += 1
                continue
            self.received[i] += 1
            handle(self.topics[i], t_ns, bytes(self._view[hs:nbytes]))
            n += 1

    def close(self) -> None:
        self._view.release()
        self._sock.close()
