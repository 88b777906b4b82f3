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

import contextvars
import inspect
import json
import os
import re
import signal
import sys
import tempfile
from typing import Any, Callable, Sequence

import rclpy
from rclpy._rclpy_pybind11 import RCLError, UnknownROSArgsError
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.time_source import TimeSource

from ..config import node_params
from ..runtime import realtime
from ..runtime.health import Throttle
from ..solver.params import ParamsError

try:
    from rclpy.experimental import EventsExecutor
except ImportError as _e:  # an rclpy without it: make_executor falls back to "single"
    EventsExecutor = None
    _NO_EVENTS_EXECUTOR = f" ({_e})"
else:
    _NO_EVENTS_EXECUTOR = ""


def with_message_info(callback: Callable[[Any, dict], Any]) -> Callable[..., Any]:
    """A subscription callback that gets ``(msg, info)`` under every rclpy executor.

    ``info`` is rclpy's message info dict (``received_timestamp``, ``source_timestamp``:
    CLOCK_REALTIME ns).  rclpy picks the two-argument form from the callback's signature;
    the SingleThreadedExecutor then calls ``callback(msg, info)``, while the EventsExecutor of
    the installed rclpy 7.1 passes the ``(msg, info)`` tuple as one argument (its C++
    ``HandleSubscriptionReady`` does not unpack it).  The wrapper accepts both.
    """

    def on_message(*args: Any) -> Any:
        msg, info = args if len(args) == 2 else args[0]
        return callback(msg, info)

    kind = inspect.Parameter.POSITIONAL_ONLY
    on_message.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
        [inspect.Parameter("msg", kind), inspect.Parameter("info", kind)]
    )
    return on_message


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _init(args: Sequence[str] | None, own_signals: bool) -> None:
    """``rclpy.init``; what rcl writes to stderr meanwhile is held back and written after a
    successful init, dropped after a failure (rcl logs "[ERROR] [rcl]: Failed to parse global
    arguments" before raising: the caller's one line says why).  With stderr closed or not
    writable, rcl writes where it would have."""
    kw = {}
    if own_signals:
        kw["signal_handler_options"] = SignalHandlerOptions.NO

    def init() -> None:
        rclpy.init(args=None if args is None else list(args), **kw)

    try:
        if sys.stderr is not None:
            sys.stderr.flush()
        held = tempfile.TemporaryFile()  # before the dup: nothing to undo if it fails
    except (OSError, ValueError):  # a broken stderr object, no writable temp dir
        return init()
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2 (closed)
        held.close()
        return init()
    with held:
        os.dup2(held.fileno(), 2)
        ok = False
        try:
            init()
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                held.seek(0)
                text = held.read()
                try:
                    if text:
                        os.write(2, text)
                except OSError:  # a closed pipe: nobody reads what rcl had to say
                    pass


def _rcl_reason(e: Exception) -> str:
    """The first line of an rcl error without its source locations (``, at /.../x.c:380``)."""
    line = str(e).splitlines()[0] if str(e) else type(e).__name__
    return re.sub(r",? at /\S+?\.(?:c|cc|cpp|cxx|h|hpp):\d+", "", line).strip()


def _ros_flag_positions(args: Sequence[str], flags: tuple[str, ...]) -> list[int]:
    """Indices in ``args`` of the ``flags`` inside ``--ros-args`` sections (a ``--`` ends one)."""
    out: list[int] = []
    inside = False
    for i, a in enumerate(args):
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a in flags:
            out.append(i)
    return out


def _ros_arg(args: Sequence[str], flags: tuple[str, ...]) -> list[str | None]:
    """The values following ``flags`` inside ``--ros-args`` sections of ``args`` (None: the
    flag is the last argument)."""
    return [args[i + 1] if i + 1 < len(args) else None for i in _ros_flag_positions(args, flags)]


def check_param_args(args: Sequence[str] | None) -> None:
    """Refuse a parameter given twice with ``-p`` (rcl would keep one value silently: with
    ``-p duration:=1.0 -p duration:=abc`` the mistake went unseen). Raises ParamsError."""
    seen: dict[str, str] = {}
    for item in _ros_arg(list(args or ()), ("-p", "--param")):
        if item is None:
            raise ParamsError("-p: no NAME:=VALUE given")
        name, sep, value = item.partition(":=")
        name = name.split(":")[-1]  # node:name:=value applies to that node
        if not sep:
            raise ParamsError(f"-p {item!r}: expected NAME:=VALUE")
        if name in seen:
            raise ParamsError(
                f"-p {name}: given twice ({seen[name]!r}, then {value!r}); give it once"
            )
        seen[name] = value


#: the ``--params-file`` paths of the last :func:`run_node` (the node's input files: outputs
#: must not overwrite them, :func:`params_file_paths`)
_PARAMS_FILES: contextvars.ContextVar[tuple[str, ...]] = contextvars.ContextVar(
    "params_files", default=()
)


def params_file_paths() -> tuple[str, ...]:
    """The ``--params-file`` paths given to the node being made by :func:`run_node`."""
    return _PARAMS_FILES.get()


def check_params_files(args: Sequence[str] | None, node_name: str) -> list[tuple[str, dict]]:
    """Check every ``--params-file`` in ``args`` before rcl parses it (rcl's only report is
    ``RCLError: failed to initialize rcl: Couldn't parse params file``) with the same loader
    as the CLI (:func:`flexride_ros.config.params_file.load_params`: YAML errors with their
    line, duplicate keys, a ROS 2 params file without a section for this node, non-UTF-8, a
    directory or a missing file).  Raises ParamsError (one line naming the file).

    Returns ``(path, parameters)`` of every file: the parameters this node reads from it
    (a plain mapping, or its sections of a ROS 2 params file), as the CLI reads them.
    :func:`run_node` hands them to rcl as ROS 2 params files (:func:`ros_params_text`), so
    rcl never parses the user's YAML itself (it refuses plain mappings and mixed-type lists).
    """
    from ..config.params_file import load_params, read_params_file

    # the node's name and namespace after remaps, as rcl takes them: the first __node (or
    # __name) rule that is global or names this node, then the first __ns rule that is global
    # or names the node under its new name (``-r __node:=x -r x:__ns:=/car`` is /car/x)
    rules = []
    for remap in _ros_arg(list(args or ()), ("-r", "--remap")):
        rule, sep, value = (remap or "").partition(":=")
        prefix, _, target = rule.rpartition(":")
        if sep:
            rules.append((prefix, target, value))

    def first(targets: tuple[str, ...], node: str, default: str) -> str:
        return next((v for p, t, v in rules if t in targets and p in ("", node)), default)

    name = first(("__node", "__name"), node_name, node_name)
    ns = first(("__ns",), name, "/")
    if ns != "/" and (not ns.startswith("/") or ns.endswith("/") or "//" in ns):
        # rcl refuses these too, after the params files: say it before reading them for a
        # name that rcl would not give the node
        raise ParamsError(
            f"-r __ns:={ns}: a namespace is absolute, with no empty part and no "
            "trailing '/' (e.g. __ns:=/car)"
        )
    if ns != "/":  # the sections rcl applies to a node in a namespace (its full name)
        name = f"{ns}/{name}"
    plain: list[tuple[str, dict]] = []
    for path in _ros_arg(list(args or ()), ("--params-file",)):
        if path is None:
            raise ParamsError("--params-file: no file name given")
        load_params(path, allowed_extra=node_params.node_parameter_names(), node_name=name)
        section, _, _ = read_params_file(path, name)
        # every file goes to rcl as the section this node reads, re-emitted: a plain mapping
        # (rcl reads only ROS 2 params files) and a ROS one alike, so that rcl gets the values
        # the CLI reads (a list [1, 2.5] made rcl refuse the whole file)
        plain.append((path, dict(section)))
    return plain


def ros_params_text(parameters: dict) -> str:
    """A ROS 2 params file (``/**: ros__parameters:``, nested) holding the plain mapping
    ``parameters`` (nested or dotted keys, as
    :func:`~flexride_ros.config.params_file.load_params` reads them): rcl then gives the node
    exactly the values the CLI reads."""
    nested: dict = {}

    def put(prefix: str, value: object) -> None:
        if isinstance(value, dict) and value:
            for k, v in value.items():
                put(f"{prefix}.{k}" if prefix else str(k), v)
            return
        if (
            isinstance(value, list)
            and any(isinstance(x, float) for x in value)
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
        ):
            value = [
                float(x) for x in value
            ]  # rcl refuses [1, 2.5]: "Sequence should be of same type"
        *parents, leaf = prefix.split(".")
        d = nested
        for p in parents:
            d = d.setdefault(p, {})
        d[leaf] = value

    put("", parameters)
    # JSON, which is YAML: every string double-quoted, so that rcl reads it as the string it is
    # (yaml.safe_dump quotes by YAML 1.1's rules and left 'n', '08', '1e5' plain: rcl then read
    # a bool and numbers)
    return json.dumps({"/**": {"ros__parameters": nested}}, indent=1) + "\n"


def _with_ros_params_files(
    args: Sequence[str], plain: list[tuple[str, dict]], tmp_dir: str
) -> list[str]:
    """``args`` with each plain-mapping ``--params-file`` replaced by a ROS 2 params file
    written into ``tmp_dir``."""
    out = list(args)
    files = dict(plain)
    for i in _ros_flag_positions(out, ("--params-file",)):
        if i + 1 < len(out) and out[i + 1] in files:
            path = os.path.join(tmp_dir, f"params_{i}.yaml")
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(ros_params_text(files[out[i + 1]]))
            out[i + 1] = path
    return out


class CallbackFailures:
    """Exceptions raised by a callback of the spinning executor (rclpy's own ``/clock``
    subscription raises on a negative time from any participant): each is counted and logged,
    at most one line every ``period_s``, and the node goes on."""

    def __init__(self, logger: Any, period_s: float = 2.0) -> None:
        self._logger = logger
        self._throttle = Throttle(period_s)
        self.count = 0

    def add(self, e: BaseException) -> None:
        self.count += 1
        if self._throttle.ready("callback"):
            text = f"{type(e).__name__}: {e}"
            self._logger.warning(
                f"a callback failed and its message was dropped ({text[:300]}); "
                f"{self.count} so far; the node goes on"
            )


def _start_ros(
    args: Sequence[str] | None, name: str, own_signals: bool, stream: Any
) -> int | None:
    """Check the parameter arguments and files, then initialize rclpy: None, or the exit code
    of a start that failed (its one line printed to ``stream``)."""
    try:
        check_param_args(args)
        plain = check_params_files(args, name)
        _PARAMS_FILES.set(tuple(p for p in _ros_arg(list(args or ()), ("--params-file",)) if p))
    except (ParamsError, ValueError) as e:
        print(f"{name}: invalid parameters: {e}", file=stream, flush=True)
        return 2
    try:
        if plain:  # rcl reads its params files in rcl_init, so the copies live only until then
            with tempfile.TemporaryDirectory(prefix="flexride_params_") as tmp:
                _init(_with_ros_params_files(list(args or ()), plain, tmp), own_signals)
        else:
            _init(args, own_signals)
    except UnknownROSArgsError as e:  # rcl's list of what it did not understand: one line
        print(
            f"{name}: invalid arguments: unknown ROS arguments {str(e).strip() or '?'} "
            "(after --ros-args: "
            "-p NAME:=VALUE, -r FROM:=TO, --params-file FILE, --log-level LEVEL, --enclave E)",
            file=stream,
            flush=True,
        )
        return 2
    except RCLError as e:  # what rcl refuses beyond the checks above (bad --ros-args): one line
        reason = _rcl_reason(e)
        # rcl's arguments, or its environment (log directory, security keystore, RMW)
        what = (
            "invalid arguments"
            if any(
                w in reason
                for w in ("argument", "parse", "remap", "log level", "Enclave", "params")
            )
            else "cannot start ROS"
        )
        print(f"{name}: {what}: {reason}", file=stream, flush=True)
        return 2
    except KeyboardInterrupt:  # Ctrl-C before the node exists
        print(f"{name}: interrupted during start-up", file=stream, flush=True)
        return 130
    return None


def run_node(
    make_node: Callable[[], Any],
    *,
    name: str,
    args: Sequence[str] | None,
    invalid: tuple[type[BaseException], ...],
    make_executor: Callable[[Any], Executor] | None = None,
    on_exit: Callable[[Any], int | None] | None = None,
    own_signals: bool = False,
) -> tuple[int, Any]:
    """Run a node until it finishes or is shut down; returns ``(exit code, node or None)``.

    See the module docstring.  ``make_executor(node)`` defaults to a SingleThreadedExecutor
    on the node's context.  The one line of an invalid parameter or argument goes to stderr.
    """
    stream = sys.stderr
    code = _start_ros(args, name, own_signals, stream)
    if code is not None:
        return code, None
    if own_signals:
        old = {
            sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)
        }
    else:
        old = {}
    node = None
    executor: Executor | None = None
    code = 0
    scheduling = realtime.ThreadScheduling()  # the node may make this (executor) thread real time
    try:
        node = make_node()
        executor = (make_executor or (lambda n: SingleThreadedExecutor(context=n.context)))(node)
        executor.add_node(node)
        if hasattr(node, "start"):
            node.start()
        finished = getattr(node, "finished", None)
        failures = CallbackFailures(node.get_logger())
        while rclpy.ok() and not (finished is not None and finished.is_set()):
            try:
                executor.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as e:  # noqa: BLE001 - a callback raised on what arrived: refused, counted
                if not rclpy.ok():
                    break
                failures.add(e)
    except invalid as e:
        print(f"{name}: invalid parameters: {e}", file=stream, flush=True)
        code = 2
    except RCLError:
        if rclpy.ok():
            raise
        # the context shut down under the node being made (rclpy's SIGINT handler): a stop
        print(f"{name}: interrupted during start-up", file=stream, flush=True)
        code = 130
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is None:  # a stop before the node existed: not a run that ended
            print(f"{name}: interrupted during start-up", file=stream, flush=True)
            code = 130
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        if node is not None and on_exit is not None:
            code = on_exit(node) or code
        if executor is not None:
            try:
                executor.shutdown()  # before the node is destroyed: it holds the node's handles
            except Exception as e:  # noqa: BLE001 - the run's result is already out
                print(
                    f"{name}: executor shutdown: {type(e).__name__}: {e}", file=stream, flush=True
                )
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        scheduling.restore()
    return code, node


def make_executor(node: Any, kind: str) -> Executor:
    """The executor for ``node``: ``events`` (rclpy's EventsExecutor, falling back to
    ``single`` with a warning if this rclpy has none) or ``single`` (SingleThreadedExecutor)."""
    if kind == "events":
        if EventsExecutor is not None:
            return EventsExecutor(context=node.context)
        node.get_logger().warning(
            f"executor: 'events' is not available in this rclpy{_NO_EVENTS_EXECUTOR}; "
            "using 'single' (SingleThreadedExecutor)"
        )
    return SingleThreadedExecutor(context=node.context)


def guard_clock_subscription(
    node: Any,
    on_refused: Callable[[int, int, str], Any],
    why: Callable[[int, int], str | None] | None = None,
) -> bool:
    """Put a check in front of rclpy's own ``/clock`` subscription of ``node`` (use_sim_time):
    a time it cannot hold (negative seconds, sent by any participant), or one ``why(sec,
    nanosec)`` gives a reason for, is dropped and handed to ``on_refused(sec, nanosec,
    reason)`` instead of reaching the node's clock.  True if it was there."""
    for sub in node.subscriptions:
        cb = sub.callback
        if getattr(cb, "__func__", None) is TimeSource.clock_callback:

            def checked(msg: Any, cb: Callable[[Any], Any] = cb) -> None:
                sec, nanosec = msg.clock.sec, msg.clock.nanosec
                reason = (
                    "negative: no time"
                    if sec < 0
                    else why(sec, nanosec)
                    if why is not None
                    else None
                )
                if reason is not None:
                    on_refused(sec, nanosec, reason)
                    return
                cb(msg)

            sub.callback = checked
            return True
    return False
