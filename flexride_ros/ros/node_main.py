"""The one main loop of the project's nodes: rclpy init, executor spin, signals, shutdown.

:func:`run_node` does, in the spirit of ros2/demos ``demo_nodes_py``: ``rclpy.init``; make
the node (an error of ``invalid`` types is printed as ``<name>: invalid parameters: ...``,
exit code 2); make its executor; ``node.start()`` if the node has one; spin in 0.1 s
slices until shutdown (SIGINT / SIGTERM) or ``node.finished`` (if it has one) is set; then
``on_exit(node)`` (the node's last word: stop, finish files, print a summary; it returns
the exit code), executor shutdown, ``destroy_node`` and ``rclpy.try_shutdown``.

With ``own_signals`` rclpy installs no signal handlers; SIGINT / SIGTERM raise
KeyboardInterrupt in the spin loop instead, so that ``on_exit`` still runs with the
context alive (the skyhook node publishes a last 0 N with it).
"""
from __future__ import annotations

import signal
import sys
from typing import Any, Callable, Sequence

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def run_node(make_node: Callable[[], Any], *, name: str, args: Sequence[str] | None,
             invalid: tuple[type[BaseException], ...], stream: Any = None,
             make_executor: Callable[[Any], Executor] | None = None,
             on_exit: Callable[[Any], int | None] | None = None, own_signals: bool = False) -> tuple[int, Any]:
    """Run a node until it finishes or is shut down; returns ``(exit code, node or None)``.

    See the module docstring.  ``make_executor(node)`` defaults to a SingleThreadedExecutor
    on the node's context.  ``stream``: where the invalid-parameters line goes (stderr).
    """
    stream = sys.stderr if stream is None else stream
    if own_signals:
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=None if args is None else list(args), signal_handler_options=SignalHandlerOptions.NO)
        old = {sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    else:
        rclpy.init(args=None if args is None else list(args))
        old = {}
    node = None
    executor: Executor | None = None
    code = 0
    try:
        node = make_node()
        executor = (make_executor or (lambda n: SingleThreadedExecutor(context=n.context)))(node)
        executor.add_node(node)
        if hasattr(node, "start"):
            node.start()
        finished = getattr(node, "finished", None)
        while rclpy.ok() and not (finished is not None and finished.is_set()):
            executor.spin_once(timeout_sec=0.1)
    except invalid as e:
        print(f"{name}: invalid parameters: {e}", file=stream, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        if node is not None and on_exit is not None:
            code = on_exit(node) or code
        if executor is not None:
            try:
                executor.shutdown()         # before the node is destroyed: it holds the node's handles
            except Exception as e:          # noqa: BLE001 - the run's result is already out
                print(f"{name}: executor shutdown: {type(e).__name__}: {e}", file=stream, flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code, node
