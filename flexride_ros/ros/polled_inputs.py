"""Subscriptions that the stepping thread reads itself, outside any executor.

An executor hands each message to a Python callback on its own thread: at 1-2 kHz that is
thousands of GIL hand-overs a second between the executor thread and the stepping thread,
and the step waits for the callback in progress.  :class:`PolledInputs` instead takes the
newest serialized message of each topic at the start of a step (``rcl_take``, a few
microseconds, no executor involved): ros2_control reads its command interfaces the same way,
once per update, from the control loop.

The subscriptions belong to a helper node that no executor spins (``_<node>_inputs``, hidden
from ``ros2 node list``, in the sim node's namespace, without parameters services or
/rosout).  Topic names are resolved by the sim node, so its remapping rules apply as to its
own subscriptions.  Each topic is best effort with a history of depth 1: only the newest
sample is kept, a stale command is never delivered late.
"""

from __future__ import annotations

from typing import Any, Sequence

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

#: the QoS of every polled subscription: the newest sample only
POLLED_QOS = QoSProfile(
    depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT
)


class PolledInputs:
    """Subscriptions of ``node``'s topics ``[(name, msg_type), ...]`` read by :meth:`take`.

    :attr:`subscriptions` lists them (for publisher counts); :meth:`destroy` removes the
    helper node.
    """

    def __init__(self, node: Node, topics: Sequence[tuple[str, Any]]) -> None:
        self._node = Node(
            f"_{node.get_name()}_inputs",
            namespace=node.get_namespace(),
            context=node.context,
            use_global_arguments=False,
            enable_rosout=False,
            start_parameter_services=False,
        )
        self.subscriptions = [
            self._node.create_subscription(
                msg_type, node.resolve_topic_name(name), _never_called, POLLED_QOS, raw=True
            )
            for name, msg_type in topics
        ]
        self._handles = [(s.handle, s.msg_type) for s in self.subscriptions]
        #: whether topic ``i`` had a publisher at the last :meth:`refresh_matched`
        self.live = [True] * len(self.subscriptions)

    def refresh_matched(self) -> None:
        """Note which topics have a publisher now; :meth:`take` skips the others (called every
        few steps: a publisher that matches in between waits at most until the next call)."""
        for i, sub in enumerate(self.subscriptions):
            self.live[i] = sub.get_publisher_count() > 0

    def take(self, i: int) -> bytes | None:
        """The newest serialized message of topic ``i`` not taken yet, or None (also when the
        topic had no publisher at the last :meth:`refresh_matched`)."""
        if not self.live[i]:
            return None
        handle, msg_type = self._handles[i]
        with handle:
            got = handle.take_message(msg_type, True)
        return None if got is None else got[0]

    def destroy(self) -> None:
        self._node.destroy_node()


def _never_called(msg: Any) -> None:  # pragma: no cover - no executor spins the helper node
    raise AssertionError("a polled subscription's callback ran")
