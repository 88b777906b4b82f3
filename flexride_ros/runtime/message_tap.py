"""The sim node's published messages that are not one per step, handed to its recording.

``beam_marker`` (at ``marker.rate_hz``), ``comfort`` (at ``comfort.rate_hz``) and
``/diagnostics`` (every ``diagnostics.period``) are recorded as the serialized CDR bytes the
node published, with ``log_time`` = the stamp of the latest step at publication (ns on the
node's ROS clock; the header stamp of ``beam_marker`` and ``/diagnostics``). A
:class:`MessageTap` gives each publisher of a recorded key a ``send(key, t_ns, data)``
(:meth:`MessageTap.sender`; None when the key is not recorded, so nothing is serialized for
it) that puts the message into every output writer (the output child's channel or the
in-process worker's queue: bounded, never blocking, drops counted). No ROS import.
"""

from __future__ import annotations

from typing import Any, Callable

from ..recording.step_messages import MESSAGE_TOPICS

__all__ = ["MessageTap", "MESSAGE_TOPICS"]


class MessageTap:
    """``outputs``: the node's :class:`~flexride_ros.runtime.outputs.NodeOutputs` (its
    ``record`` spec says which keys are recorded; its ``writers``, set at start, carry them)."""

    def __init__(self, outputs: Any) -> None:
        self._out = outputs
        spec = outputs.record or {}
        #: the recorded keys among :data:`MESSAGE_TOPICS`
        self.topics: tuple[str, ...] = tuple(
            k for k in spec.get("topics") or () if k in MESSAGE_TOPICS
        )

    def attach(self, *publishers: Any) -> "MessageTap":
        """Set ``tap`` = :meth:`sender` of its ``key`` on each publisher given (objects with
        ``key`` and ``tap`` attributes, e.g. ``ros.step_publisher.RecordedPublisher``; None
        entries skipped); returns self."""
        for p in publishers:
            if p is not None:
                p.tap = self.sender(p.key)
        return self

    def sender(self, key: str) -> Callable[[str, int, bytes], None] | None:
        """``send(key, t_ns, data)`` for a recorded ``key`` (any thread, never blocks), or None."""
        if key not in self.topics:
            return None
        out = self._out

        def send(k: str, t_ns: int, data: bytes) -> None:
            for w in out.writers:
                put = getattr(w, "put_message", None)
                if put is not None:
                    put(k, t_ns, data)

        return send

    def drops(self) -> dict[str, int]:
        """``{key: messages dropped}`` so far (channel or queue full, message too large)."""
        got: dict[str, int] = {}
        for w in self._out.writers:
            for k, n in (getattr(w, "message_drops", None) or {}).items():
                got[k] = got.get(k, 0) + n
        return got

    @property
    def dropped(self) -> int:
        return sum(self.drops().values())
