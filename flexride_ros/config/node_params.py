"""ROS-free schema of the ``flexride_sim`` / ``flexride_road`` / ``flexride_skyhook`` node
parameters.

The solver keys (``vehicle.*``, ``suspension.*``, ``model.*``, ``output.*``) are owned by
:mod:`flexride_ros.solver.params`; this module lists every *node* parameter beyond them:
name, type, default, unit, description, whether it is read-only (needs a restart), its
numeric range and its allowed string values.  The ROS node declares its parameters from
this table, the CLI's params loader accepts these keys in a shared YAML file
(:func:`node_parameter_names`), and the README parameter table is generated from it
(:func:`markdown_table`).

Nothing here imports ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from ..recording.step_messages import CLOCK_RECEIVED, known_topics

#: the longest string parameter value taken (characters)
MAX_STR_CHARS = 4096


def shown_name(name: str, limit: int = 80) -> str:
    """A parameter name as a message shows it: whole up to ``limit`` characters, else its
    start and its length (a hostile 100 kB name is not logged in full)."""
    return name if len(name) <= limit else f"{name[: limit - 20]}... ({len(name)} characters)"


class ConfigError(ValueError):
    """A node's parameters are invalid (the message names the parameter)."""


#: Road sources the sim node (and the road node) understand.
ROAD_SOURCES: tuple[str, ...] = ("topic", "iso8608", "bump", "sine", "csv", "mcap")
#: Rerun modes (``off`` disables streaming).
RERUN_MODES: tuple[str, ...] = ("off", "save", "spawn", "connect", "serve")
#: Topics the sim node can record (``record.topics``), as the node names them, in the
#: recording's channel order (:func:`~flexride_ros.recording.step_messages.known_topics`):
#: per step, then those published at their own rates (beam_marker, comfort, /diagnostics,
#: and the node's own messages on /rosout and /parameter_events).
RECORD_TOPICS: tuple[str, ...] = tuple(k for k in known_topics(True) if k != CLOCK_RECEIVED)
#: ISO 8608 road classes.
ISO8608_CLASSES: tuple[str, ...] = tuple("ABCDEFGH")
#: Stepping designs (``thread``: dedicated thread with absolute-deadline sleeps;
#: ``timer``: rclpy wall timer running ``timer.substeps`` steps per callback).
SCHEDULERS: tuple[str, ...] = ("thread", "timer")
#: rclpy executors for the sim node's subscriptions, services, parameters and timers
#: (``events``: rclpy.experimental.EventsExecutor, C++; ``single``: SingleThreadedExecutor).
EXECUTORS: tuple[str, ...] = ("events", "single")

#: Solver keys that may change while the node runs (re-discretized without a jump).
DYNAMIC_SOLVER_KEYS: frozenset[str] = frozenset(
    {
        "suspension.front.damping",
        "suspension.rear.damping",
        "model.structural_damping",
    }
)


@dataclass(frozen=True)
class NodeParam:
    """One node parameter.

    ``kind`` is one of ``bool``, ``int``, ``float``, ``str``, ``float_array``, ``str_array``
    (``choices`` then lists the allowed elements).
    ``range`` is an inclusive ``(low, high)`` for numbers (``math.inf`` allowed);
    ``choices`` lists the allowed values of a string parameter (empty: any string);
    ``absolute_ok``: a ``str_array`` element may also be a fully qualified name (``/...``),
    checked by the node against what it has (``record.topics``: a topic as resolved).
    """

    name: str
    kind: str
    default: Any
    description: str
    unit: str = ""
    read_only: bool = False
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] = ()
    nodes: tuple[str, ...] = ("sim",)  # which nodes declare it: "sim", "road", "skyhook"
    absolute_ok: bool = False

    def check(self, value: Any) -> str | None:
        """Return a reason string if ``value`` is not acceptable, else ``None``."""
        if self.kind == "bool":
            if not isinstance(value, bool):
                return f"{self.name} must be a bool, got {value!r}"
            return None
        if self.kind in ("int", "float"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number, got {value!r}"
            if self.kind == "int" and not float(value).is_integer():
                return f"{self.name} must be an integer, got {value!r}"
            if not math.isfinite(float(value)):
                return f"{self.name} must be finite, got {value!r}"
            if self.range is not None:
                lo, hi = self.range
                if not lo <= float(value) <= hi:
                    return (
                        f"{self.name} = {value!r} is out of range "
                        f"[{_fmt(lo)}, {_fmt(hi)}]{' ' + self.unit if self.unit else ''}"
                    )
            return None
        if self.kind == "str":
            if not isinstance(value, str):
                return f"{self.name} must be a string, got {value!r}"
            if len(value) > MAX_STR_CHARS:  # a path (PATH_MAX), a URL, a frame id: all far shorter
                return f"{self.name} must be at most {MAX_STR_CHARS} characters, got {len(value)}"
            if self.choices and value not in self.choices:
                return f"{self.name} = {value!r} is not one of {', '.join(self.choices)}"
            return None
        if self.kind == "float_array":
            try:
                vals = [float(v) for v in value]
            except (TypeError, ValueError):
                return f"{self.name} must be a list of numbers, got {value!r}"
            if not all(math.isfinite(v) for v in vals):
                return f"{self.name} must hold finite numbers"
            return None
        if self.kind == "str_array":
            if isinstance(value, str) or not all(isinstance(v, str) for v in value):
                return f"{self.name} must be a list of strings, got {value!r}"
            bad = [
                v
                for v in value
                if self.choices
                and v not in self.choices
                and not (self.absolute_ok and v.startswith("/"))
            ]
            if bad:
                also = "; or a fully qualified name as resolved, /..." if self.absolute_ok else ""
                return (
                    f"{self.name}: unknown name {bad[0]!r} "
                    f"(valid: {', '.join(self.choices)}{also})"
                )
            return None
        return f"{self.name}: unknown kind {self.kind}"


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}"


INF = math.inf

NODE_PARAMS: tuple[NodeParam, ...] = (
    # --- stepping -------------------------------------------------------------------------
    NodeParam(
        "rate_hz",
        "int",
        1000,
        "Step rate; every step uses dt = 1 / rate_hz. Step k is due and stamped "
        "floor(k * 1e9 / rate_hz) ns after the first (exact for any rate, 60 Hz included; "
        "no drift). "
        "An integer, so that deadlines, stamps, the recorded rate and replays share one exact "
        "rate: -p rate_hz:=1000.0 is accepted as 1000, 1000.5 is refused.",
        "Hz",
        read_only=True,
        range=(1, 10000),
    ),
    NodeParam(
        "duration",
        "float",
        0.0,
        "Sim time after which the node stops and prints a summary; 0 runs until shutdown.",
        "s",
        read_only=True,
        range=(0.0, INF),
    ),
    NodeParam(
        "scheduler",
        "str",
        "thread",
        "Stepping design: 'thread' (dedicated thread, absolute-deadline sleeps, publishes "
        "from that thread) or 'timer' (rclpy wall timer running timer.substeps steps).",
        read_only=True,
        choices=SCHEDULERS,
    ),
    NodeParam(
        "executor",
        "str",
        "events",
        "rclpy executor serving subscriptions, services, parameters and timers: 'events' "
        "(rclpy.experimental.EventsExecutor: waits and dispatches in C++, so it holds the "
        "GIL far less often than the Python executor and delays the stepping threads less) "
        "or 'single' (SingleThreadedExecutor, "
        "pure Python). If 'events' is missing from the rclpy install, the node warns and "
        "uses 'single'.",
        read_only=True,
        choices=EXECUTORS,
    ),
    NodeParam(
        "timer.substeps",
        "int",
        10,
        "Steps per timer callback when scheduler = timer (timer period = substeps / rate_hz).",
        read_only=True,
        range=(1, 1000),
    ),
    NodeParam(
        "publish_decimation",
        "int",
        1,
        "Publish bounce/pitch/deflection/state/body_acceleration/road_used every N-th step "
        "(1 = every step). Recording always covers every step.",
        read_only=True,
        range=(1, 10000),
    ),
    NodeParam(
        "publish_clock",
        "bool",
        False,
        "Publish /clock (rosgraph_msgs/Clock) every published step, with that step's stamp (its "
        "deadline on the node's ROS clock, the stamp of its messages and bag records).",
        read_only=True,
    ),
    NodeParam(
        "realtime.priority",
        "int",
        50,
        "SCHED_FIFO priority (1..99; 0 = normal scheduling) of the node's real-time threads: "
        "the sim's stepping threads (its executor thread one below), every thread of the "
        "skyhook controller. Tried by default; it needs an rtprio limit or CAP_SYS_NICE: if "
        "refused the node warns once and runs with normal scheduling, each real-time thread "
        "asking for a short time slice.",
        read_only=True,
        range=(0, 99),
        nodes=("sim", "skyhook"),
    ),
    NodeParam(
        "realtime.wakers",
        "int",
        2,
        "Stepping threads (scheduler = thread), pinned to distinct CPUs; the first free one "
        "runs each due step, so a stall of one CPU does not delay the step. Capped at the "
        "CPUs available; 1 = a single unpinned thread.",
        read_only=True,
        range=(1, 64),
    ),
    NodeParam(
        "realtime.backup_delay",
        "float",
        0.0003,
        "How long after a step's deadline the i-th backup stepping thread wakes (x i) to do "
        "the step if it is still not done.",
        "s",
        read_only=True,
        range=(0.0, 0.1),
    ),
    NodeParam(
        "realtime.lock_memory",
        "bool",
        False,
        "mlockall(MCL_CURRENT | MCL_FUTURE) at start: no page of the node is paged out "
        "and faulted back in while stepping. Needs CAP_IPC_LOCK or a large enough "
        "RLIMIT_MEMLOCK; if refused the node warns and goes on.",
        read_only=True,
    ),
    NodeParam(
        "progress",
        "bool",
        False,
        "Print a one-line status (sim time, rate, lateness, overruns, CPU, bounce) to "
        "stderr every diagnostics.period (used by `make run`).",
        read_only=True,
    ),
    NodeParam(
        "diagnostics.period",
        "float",
        1.0,
        "Period of the /diagnostics report.",
        "s",
        read_only=True,
        range=(0.05, 3600.0),
    ),
    # --- road -----------------------------------------------------------------------------
    NodeParam(
        "road.source",
        "str",
        "iso8608",
        "Road input: 'topic' (subscribe road/front, road/rear), or a built-in source "
        "(iso8608, bump, sine, csv, mcap).",
        read_only=True,
        choices=ROAD_SOURCES,
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.speed",
        "float",
        20.0,
        "Forward speed. Built-in spatial roads (iso8608, bump, sine) are sampled at the "
        "distance travelled; the rear delay is wheelbase / speed. Dynamic.",
        "m/s",
        range=(0.1, 100.0),
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.rear_from_front",
        "bool",
        False,
        "Rear input = front input delayed by wheelbase / speed, ignoring the rear track "
        "(road/rear topic, the file's rear column or topic). Built-in spatial roads "
        "(iso8608, bump, sine) always drive the rear over the front's profile, "
        "wheelbase later.",
        read_only=True,
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.wheelbase",
        "float",
        0.0,
        "Wheelbase used for the rear delay by the road node (sim node: the model's "
        "wheelbase); 0 = vehicle.length.",
        "m",
        read_only=True,
        range=(0.0, 100.0),
        nodes=("road",),
    ),
    NodeParam(
        "road.iso8608.class",
        "str",
        "C",
        "ISO 8608 road class (A best .. H worst).",
        read_only=True,
        choices=ISO8608_CLASSES,
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.iso8608.seed",
        "int",
        1,
        "Random seed of the ISO 8608 road.",
        read_only=True,
        range=(0, 2**31 - 1),
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.iso8608.length",
        "float",
        2000.0,
        "Length of the generated ISO 8608 profile (repeats after that).",
        "m",
        read_only=True,
        range=(10.0, 2e5),
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.bump.height",
        "float",
        0.05,
        "Bump height (positive up).",
        "m",
        read_only=True,
        range=(-1.0, 1.0),
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.bump.length",
        "float",
        0.5,
        "Bump length along the road.",
        "m",
        read_only=True,
        range=(0.01, 100.0),
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.bump.start",
        "float",
        5.0,
        "Distance travelled by the front axle when the bump starts.",
        "m",
        read_only=True,
        range=(0.0, 1e6),
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.sine.amplitude",
        "float",
        0.01,
        "Sine road amplitude.",
        "m",
        read_only=True,
        range=(0.0, 1.0),
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.sine.wavelength",
        "float",
        5.0,
        "Sine road wavelength.",
        "m",
        read_only=True,
        range=(0.01, 1e4),
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.file",
        "str",
        "",
        "Road file for road.source = csv (.csv) or mcap (a rosbag2 bag directory, .mcap or .db3).",
        read_only=True,
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.mcap.front_topic",
        "str",
        "/road/front",
        "Front road topic read from the MCAP file.",
        read_only=True,
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.mcap.rear_topic",
        "str",
        "/road/rear",
        "Rear road topic read from the MCAP file.",
        read_only=True,
        nodes=("sim", "road"),
    ),
    NodeParam(
        "road.loop",
        "bool",
        False,
        "Road node: restart a file road at its end instead of stopping.",
        read_only=True,
        nodes=("road",),
    ),
    NodeParam(
        "road.rate_hz",
        "float",
        1000.0,
        "Road node publish rate.",
        "Hz",
        read_only=True,
        range=(1.0, 10000.0),
        nodes=("road",),
    ),
    NodeParam(
        "road.duration",
        "float",
        0.0,
        "Road node: stop after this time (0 = the file's length, or until shutdown).",
        "s",
        read_only=True,
        range=(0.0, INF),
        nodes=("road",),
    ),
    NodeParam(
        "road.max_abs",
        "float",
        1.0,
        "Road topic samples with |z| above this (or NaN/Inf) are rejected: the last good "
        "sample is held, the rejection counted, warned (throttled) and reported in "
        "/diagnostics. A road file (csv, mcap) with such a sample is refused at start. "
        "Dynamic.",
        "m",
        range=(1e-6, 1e3),
    ),
    NodeParam(
        "road.timeout",
        "float",
        1.0,
        "Road topic: warn (throttled) and report 'stale' in /diagnostics when no valid "
        "message arrived on road/front or road/rear for this long; the last sample is "
        "held (no decay). Dynamic.",
        "s",
        range=(0.01, 3600.0),
    ),
    # --- actuators (models with actuators.enabled: true) ----------------------------------
    NodeParam(
        "actuators.timeout",
        "float",
        0.1,
        "Actuator force inputs (actuator/front, actuator/rear) drop to zero when no "
        "valid message arrived for this long (counted, reported in /diagnostics). "
        "Dynamic.",
        "s",
        range=(0.001, 3600.0),
    ),
    NodeParam(
        "actuators.max_force",
        "float",
        1e6,
        "Actuator messages with |F| above this (or NaN/Inf) are rejected (last good value "
        "held, counted, warned). Dynamic.",
        "N",
        range=(1.0, 1e9),
    ),
    # --- comfort --------------------------------------------------------------------------
    NodeParam(
        "comfort.rate_hz",
        "float",
        2.0,
        "Publish rate of `comfort` (running ISO 2631-1 Wk a_w, MTVV, VDV of accel_cg, "
        "computed in the output process); 0 = off.",
        "Hz",
        read_only=True,
        range=(0.0, 100.0),
    ),
    # --- recording and viewing ------------------------------------------------------------
    NodeParam(
        "record.path",
        "str",
        "",
        "Recording of every step (inputs as used and outputs), stamped on the node's ROS "
        "clock: a rosbag2 bag directory (NAME/metadata.yaml + NAME/NAME_0.mcap, as "
        "`ros2 bag record -o NAME -s mcap`), or one .mcap file if the path ends in .mcap or "
        "names an existing file (replaced with replace = true; refused without it); "
        "'' is off.",
        read_only=True,
    ),
    NodeParam(
        "record.topics",
        "str_array",
        list(RECORD_TOPICS),
        "Topics recorded: names as the node uses them (before namespace and remaps), or "
        "as resolved (fully qualified, e.g. /car/bounce or a remap's target): "
        "per step, and beam_marker, comfort, /diagnostics, the node's /rosout and "
        "/parameter_events messages as published; the default "
        "records all of them that this node has (actuator/* and body_velocity with "
        "actuators, /clock with publish_clock or, with use_sim_time, the /clock received, comfort "
        "with comfort.rate_hz > 0), each resolved name once (road/rear remapped to road/front: "
        "the one /road/front topic); two names given that resolve to one are refused.",
        read_only=True,
        choices=RECORD_TOPICS,
        absolute_ok=True,
    ),
    NodeParam(
        "record.flush_interval",
        "float",
        0.5,
        "MCAP flush period.",
        "s",
        read_only=True,
        range=(0.01, 60.0),
    ),
    NodeParam(
        "rerun.mode",
        "str",
        "off",
        "Rerun streaming: off, save (.rrd), spawn, connect, serve (gRPC server on localhost).",
        read_only=True,
        choices=RERUN_MODES,
    ),
    NodeParam(
        "replace",
        "bool",
        False,
        "Replace an existing file at record.path (then one .mcap file) or rerun.path; without "
        "it an existing file is refused. A symbolic link, FIFO, device or directory is never "
        "written through or replaced.",
        read_only=True,
    ),
    NodeParam("rerun.path", "str", "", "Output .rrd for rerun.mode = save.", read_only=True),
    NodeParam(
        "rerun.url",
        "str",
        "rerun+http://127.0.0.1:9876/proxy",
        "Viewer URL for rerun.mode = connect.",
        read_only=True,
    ),
    NodeParam(
        "rerun.rate_hz",
        "float",
        30.0,
        "Rate of the beam drawing in rerun (every scalar is logged every step).",
        "Hz",
        read_only=True,
        range=(1.0, 1000.0),
    ),
    NodeParam(
        "foxglove.mode",
        "str",
        "off",
        "Foxglove live view: off, serve (the topics over the Foxglove WebSocket protocol).",
        read_only=True,
        choices=("off", "serve"),
    ),
    NodeParam(
        "foxglove.host", "str", "127.0.0.1", "Address the Foxglove server binds.", read_only=True
    ),
    NodeParam(
        "foxglove.port",
        "int",
        8765,
        "Port of the Foxglove server (0 = any free port).",
        read_only=True,
        range=(0, 65535),
    ),
    NodeParam(
        "marker.exaggeration",
        "float",
        100.0,
        "Scale of the bending deflection in beam_marker (rigid-body motion unscaled). Dynamic.",
        range=(0.0, 1e6),
    ),
    NodeParam("marker.frame_id", "str", "base_link", "frame_id of beam_marker. Dynamic."),
    NodeParam(
        "marker.points",
        "int",
        21,
        "Points of the beam_marker LINE_STRIP.",
        read_only=True,
        range=(2, 1000),
    ),
    NodeParam(
        "marker.rate_hz",
        "float",
        30.0,
        "beam_marker publish rate.",
        "Hz",
        read_only=True,
        range=(0.1, 1000.0),
    ),
    # ---- the skyhook controller node (flexride_skyhook); all dynamic
    NodeParam(
        "skyhook.coefficient",
        "float",
        2000.0,
        "Skyhook damping coefficient c_sky: F = -c_sky * v_body.",
        "N s/m",
        range=(0.0, 1.0e6),
        nodes=("skyhook",),
    ),
    NodeParam(
        "skyhook.force_limit",
        "float",
        2000.0,
        "Actuator force saturation: |F| <= force_limit.",
        "N",
        range=(0.0, 1.0e6),
        nodes=("skyhook",),
    ),
    NodeParam(
        "enabled",
        "bool",
        True,
        "false: publish 0 N (actuators stay alive at zero force).",
        nodes=("skyhook",),
    ),
)

_BY_NAME: dict[str, NodeParam] = {p.name: p for p in NODE_PARAMS}


def node_parameter_names(node: str | None = None) -> tuple[str, ...]:
    """Names of the node parameters (beyond the solver keys).

    ``node`` = ``"sim"``, ``"road"`` or ``"skyhook"`` restricts to the parameters that node
    declares; ``None`` gives all of them (what the CLI's params loader should accept).
    """
    return tuple(p.name for p in NODE_PARAMS if node is None or node in p.nodes)


def node_params(node: str | None = None) -> tuple[NodeParam, ...]:
    """The :class:`NodeParam` entries of ``node`` (``None``: all)."""
    return tuple(p for p in NODE_PARAMS if node is None or node in p.nodes)


def get(name: str) -> NodeParam:
    """The entry of one parameter (``KeyError`` if unknown)."""
    return _BY_NAME[name]


def defaults(node: str | None = None) -> dict[str, Any]:
    """``{name: default}`` of the node parameters."""
    return {p.name: p.default for p in node_params(node)}


def validate(values: Mapping[str, Any]) -> list[str]:
    """Reasons why the node parameter values in ``values`` are rejected (empty: all fine).

    Unknown keys are ignored (the solver validates its own keys).  Cross-parameter
    checks (e.g. ``road.file`` needed for csv/mcap, ``rerun.path`` for save) are included
    when the keys involved are present.
    """
    reasons = []
    for name, value in values.items():
        p = _BY_NAME.get(name)
        if p is not None:
            r = p.check(value)
            if r:
                reasons.append(r)
    src = values.get("road.source")
    if src in ("csv", "mcap") and "road.file" in values and not values["road.file"]:
        reasons.append(f"road.source = {src} needs road.file")
    if values.get("rerun.mode") == "save" and "rerun.path" in values and not values["rerun.path"]:
        reasons.append("rerun.mode = save needs rerun.path")
    return reasons


def markdown_table(node: str | None = "sim", extra: Iterable[tuple[str, Any, str]] = ()) -> str:
    """A Markdown table of the node parameters (for the README)."""
    rows = [
        "| parameter | type | default | unit | dynamic | description |",
        "|---|---|---|---|---|---|",
    ]
    for p in node_params(node):
        desc = p.description
        if p.choices:
            desc += (
                (" Each one of: " if p.kind.endswith("_array") else " One of: ")
                + ", ".join(f"`{c}`" for c in p.choices)
                + (", or the fully qualified name one resolves to" if p.absolute_ok else "")
                + "."
            )
        if p.range is not None:
            desc += f" Range [{_fmt(p.range[0])}, {_fmt(p.range[1])}]."
        default = f"`{p.default!r}`" if p.kind == "str" else f"`{p.default}`"
        rows.append(
            f"| `{p.name}` | {p.kind} | {default} | {p.unit} | "
            f"{'no' if p.read_only else 'yes'} | {_cell(desc)} |"
        )
    for name, default, desc in extra:
        rows.append(f"| `{name}` | | `{default}` | | | {desc} |")
    return "\n".join(rows)


def solver_markdown_table() -> str:
    """A Markdown table of the solver keys (``SOLVER_KEYS``) as docs/parameters.md shows them:
    defaults of the ``paper`` preset, ``dynamic in the node`` from :data:`DYNAMIC_SOLVER_KEYS`."""
    from ..solver.params import SOLVER_KEYS

    rows = [
        "| parameter | type | default | unit | dynamic in the node | description |",
        "|---|---|---|---|---|---|",
    ]
    for k in SOLVER_KEYS:
        d = k.default
        default = (
            str(d).lower()
            if isinstance(d, bool)
            else f"{d:g}"
            if isinstance(d, float)
            else repr(d)
            if isinstance(d, str)
            else str(d)
        )
        desc = k.doc + (
            " One of: " + ", ".join(f"`{c}`" for c in k.choices) + "." if k.choices else ""
        )
        rows.append(
            f"| `{k.name}` | {k.kind} | `{default}` | {k.unit} | "
            f"{'yes' if k.name in DYNAMIC_SOLVER_KEYS else 'no'} | {_cell(desc)} |"
        )
    return "\n".join(rows)


def _cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell (``|`` escaped)."""
    return text.replace("|", "\\|")


__all__ = [
    "NodeParam",
    "NODE_PARAMS",
    "ROAD_SOURCES",
    "RERUN_MODES",
    "ISO8608_CLASSES",
    "SCHEDULERS",
    "EXECUTORS",
    "DYNAMIC_SOLVER_KEYS",
    "node_parameter_names",
    "node_params",
    "get",
    "defaults",
    "validate",
    "markdown_table",
    "solver_markdown_table",
]
