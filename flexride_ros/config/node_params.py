"""ROS-free table of the ``flexride_sim`` / ``flexride_road`` / ``flexride_skyhook`` node
parameters, and the rules between them.

The solver keys (``vehicle.*``, ``suspension.*``, ``model.*``, ``output.*``) are owned by
:mod:`flexride_ros.solver.params`; this module lists every *node* parameter beyond them, each a
:class:`~flexride_ros.solver.schema.Param` (the one spec type: name, kind, default, unit,
description, read-only (needs a restart), numeric range, allowed values; ``scope``: the nodes
that declare it).  The ROS nodes declare their parameters from :func:`declared`, the CLI's
params loader accepts these keys in a shared YAML file (:func:`node_parameter_names`),
:func:`validate` holds every rule of the node parameters, and the tables of
docs/parameters.md are generated from here (:func:`markdown_table`,
:func:`solver_markdown_table`).

Nothing here imports ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from functools import partial
from typing import Any

from ..recording.paths import check_distinct
from ..recording.step_messages import CLOCK_RECEIVED, known_topics
from ..solver.params import SOLVER_KEYS
from ..solver.schema import MAX_STR_CHARS, Param, bound_text

__all__ = [
    "ConfigError",
    "MAX_STR_CHARS",
    "NODE_PARAMS",
    "ROAD_SOURCES",
    "RERUN_MODES",
    "RECORD_TOPICS",
    "ISO8608_CLASSES",
    "SCHEDULERS",
    "EXECUTORS",
    "DYNAMIC_SOLVER_KEYS",
    "MAX_DURATION_S",
    "declared",
    "node_parameter_names",
    "node_params",
    "get",
    "defaults",
    "validate",
    "distinct_paths",
    "markdown_table",
    "solver_markdown_table",
    "shown_name",
]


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
#: longest ``duration`` (s): ``k * dt_ns`` stays far inside int64 ns at 10 kHz (1e18 ns)
MAX_DURATION_S = 1e9

#: Solver keys that may change while the node runs (re-discretized without a jump).
DYNAMIC_SOLVER_KEYS: frozenset[str] = frozenset(
    {"suspension.front.damping", "suspension.rear.damping", "model.structural_damping"}
)

#: the nodes that declare a parameter (``Param.scope``)
SIM, ROAD, SKYHOOK = ("sim",), ("road",), ("skyhook",)
SIM_ROAD, SIM_SKYHOOK = ("sim", "road"), ("sim", "skyhook")


def _spec(
    kind: str,
    name: str,
    default: Any,
    lo: float | None = None,
    hi: float | None = None,
    unit: str = "",
    *,
    choices: tuple[str, ...] = (),
    dynamic: bool = False,
    scope: tuple[str, ...] = SIM,
    absolute_ok: bool = False,
) -> Callable[[str], Param]:
    """``_int(name, default, lo, hi, unit, ...)(description)``: one node parameter, read-only
    unless ``dynamic``, declared by the sim node unless ``scope`` says otherwise.  The
    description comes in a call of its own so that each entry of the table reads as its spec
    on one line, then its text."""
    return lambda doc: Param(
        name,
        kind,
        default,
        unit,
        doc,
        minimum=lo,
        maximum=hi,
        choices=choices,
        read_only=not dynamic,
        scope=scope,
        absolute_ok=absolute_ok,
    )


_bool, _int, _float = partial(_spec, "bool"), partial(_spec, "int"), partial(_spec, "float")
_str, _strs = partial(_spec, "str"), partial(_spec, "strs")

NODE_PARAMS: tuple[Param, ...] = (
    # --- stepping -------------------------------------------------------------------------
    _int("rate_hz", 1000, 1, 10000, "Hz")(
        "Step rate; every step uses dt = 1 / rate_hz. Step k is due and stamped floor(k * 1e9 / "
        "rate_hz) ns after the first (exact for any rate, 60 Hz included; no drift). An "
        "integer, so that deadlines, stamps, the recorded rate and replays share one exact "
        "rate: -p rate_hz:=1000.0 is accepted as 1000, 1000.5 is refused."
    ),
    _float("duration", 0.0, 0.0, MAX_DURATION_S, "s")(
        "Sim time after which the node stops and prints a summary; 0 runs until shutdown."
    ),
    _str("scheduler", "thread", choices=SCHEDULERS)(
        "Stepping design: 'thread' (dedicated thread, absolute-deadline sleeps, publishes from "
        "that thread) or 'timer' (rclpy wall timer running timer.substeps steps)."
    ),
    _str("executor", "events", choices=EXECUTORS)(
        "rclpy executor serving subscriptions, services, parameters and timers: 'events' "
        "(rclpy.experimental.EventsExecutor: waits and dispatches in C++, so it holds the GIL "
        "far less often than the Python executor and delays the stepping threads less) or "
        "'single' (SingleThreadedExecutor, pure Python). If 'events' is missing from the rclpy "
        "install, the node warns and uses 'single'."
    ),
    _int("timer.substeps", 10, 1, 1000)(
        "Steps per timer callback when scheduler = timer (timer period = substeps / rate_hz)."
    ),
    _int("publish_decimation", 1, 1, 10000)(
        "Publish bounce/pitch/deflection/state/body_acceleration/road_used every N-th step (1 = "
        "every step). Recording always covers every step."
    ),
    _bool("publish_clock", False)(
        "Publish /clock (rosgraph_msgs/Clock) every published step, with that step's stamp (its "
        "deadline on the node's ROS clock, the stamp of its messages and bag records)."
    ),
    _int("realtime.priority", 50, 0, 99, scope=SIM_SKYHOOK)(
        "SCHED_FIFO priority (1..99; 0 = normal scheduling) of the node's real-time threads: "
        "the sim's stepping threads (its executor thread one below), every thread of the "
        "skyhook controller. Tried by default; it needs an rtprio limit or CAP_SYS_NICE: if "
        "refused the node warns once and runs with normal scheduling, each real-time thread "
        "asking for a short time slice."
    ),
    _int("realtime.wakers", 2, 1, 64)(
        "Stepping threads (scheduler = thread), pinned to distinct CPUs; the first free one "
        "runs each due step, so a stall of one CPU does not delay the step. Capped at the CPUs "
        "available; 1 = a single unpinned thread."
    ),
    _float("realtime.backup_delay", 0.0003, 0.0, 0.1, "s")(
        "How long after a step's deadline the i-th backup stepping thread wakes (x i) to do the "
        "step if it is still not done."
    ),
    _bool("realtime.lock_memory", False)(
        "mlockall(MCL_CURRENT | MCL_FUTURE) at start: no page of the node is paged out and "
        "faulted back in while stepping. Needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK; "
        "if refused the node warns and goes on."
    ),
    _bool("progress", False)(
        "Print a one-line status (sim time, rate, lateness, overruns, CPU, bounce) to stderr "
        "every diagnostics.period (used by `make run`)."
    ),
    _float("diagnostics.period", 1.0, 0.05, 3600.0, "s")("Period of the /diagnostics report."),
    # --- road -----------------------------------------------------------------------------
    _str("road.source", "iso8608", choices=ROAD_SOURCES, scope=SIM_ROAD)(
        "Road input: 'topic' (subscribe road/front, road/rear), or a built-in source (iso8608, "
        "bump, sine, csv, mcap)."
    ),
    _float("road.speed", 20.0, 0.1, 100.0, "m/s", dynamic=True, scope=SIM_ROAD)(
        "Forward speed. Built-in spatial roads (iso8608, bump, sine) are sampled at the "
        "distance travelled; the rear delay is wheelbase / speed. Dynamic."
    ),
    _bool("road.rear_from_front", False, scope=SIM_ROAD)(
        "Rear input = front input delayed by wheelbase / speed, ignoring the rear track "
        "(road/rear topic, the file's rear column or topic). Built-in spatial roads (iso8608, "
        "bump, sine) always drive the rear over the front's profile, wheelbase later."
    ),
    _float("road.wheelbase", 0.0, 0.0, 100.0, "m", scope=ROAD)(
        "Wheelbase used for the rear delay by the road node (sim node: the model's wheelbase); "
        "0 = vehicle.length."
    ),
    _str("road.iso8608.class", "C", choices=ISO8608_CLASSES, scope=SIM_ROAD)(
        "ISO 8608 road class (A best .. H worst)."
    ),
    _int("road.iso8608.seed", 1, 0, 2**31 - 1, scope=SIM_ROAD)(
        "Random seed of the ISO 8608 road."
    ),
    _float("road.iso8608.length", 0.0, 0.0, 200000.0, "m", scope=SIM_ROAD)(
        "0: the ISO 8608 road has no end and never repeats; a length: a periodic road that "
        "repeats after it (at most 2e5 m: it is held in memory)."
    ),
    _float("road.bump.height", 0.05, -1.0, 1.0, "m", scope=SIM_ROAD)("Bump height (positive up)."),
    _float("road.bump.length", 0.5, 0.01, 100.0, "m", scope=SIM_ROAD)(
        "Bump length along the road."
    ),
    _float("road.bump.start", 5.0, 0.0, 1000000.0, "m", scope=SIM_ROAD)(
        "Distance travelled by the front axle when the bump starts."
    ),
    _float("road.sine.amplitude", 0.01, 0.0, 1.0, "m", scope=SIM_ROAD)("Sine road amplitude."),
    _float("road.sine.wavelength", 5.0, 0.01, 10000.0, "m", scope=SIM_ROAD)(
        "Sine road wavelength."
    ),
    _str("road.file", "", scope=SIM_ROAD)(
        "Road file for road.source = csv (.csv) or mcap (a rosbag2 bag directory, .mcap or .db3)."
    ),
    _str("road.mcap.front_topic", "/road/front", scope=SIM_ROAD)(
        "Front road topic read from the MCAP file."
    ),
    _str("road.mcap.rear_topic", "/road/rear", scope=SIM_ROAD)(
        "Rear road topic read from the MCAP file."
    ),
    _bool("road.loop", False, scope=ROAD)(
        "Road node: restart a file road at its end instead of stopping."
    ),
    _float("road.rate_hz", 1000.0, 1.0, 10000.0, "Hz", scope=ROAD)("Road node publish rate."),
    _float("road.duration", 0.0, 0.0, None, "s", scope=ROAD)(
        "Road node: stop after this time (0 = the file's length, or until shutdown)."
    ),
    _float("road.max_abs", 1.0, 1e-06, 1000.0, "m", dynamic=True)(
        "Road topic samples with |z| above this (or NaN/Inf) are rejected: the last good sample "
        "is held, the rejection counted, warned (throttled) and reported in /diagnostics. A "
        "road file (csv, mcap) with such a sample is refused at start. Dynamic."
    ),
    _float("road.timeout", 1.0, 0.01, 3600.0, "s", dynamic=True)(
        "Road topic: warn (throttled) and report 'stale' in /diagnostics when no valid message "
        "arrived on road/front or road/rear for this long; the last sample is held (no decay). "
        "Dynamic."
    ),
    # --- actuators (models with actuators.enabled: true) ----------------------------------
    _float("actuators.timeout", 0.1, 0.001, 3600.0, "s", dynamic=True)(
        "Actuator force inputs (actuator/front, actuator/rear) drop to zero when no valid "
        "message arrived for this long (counted, reported in /diagnostics). Dynamic."
    ),
    _float("actuators.max_force", 1000000.0, 1.0, 1000000000.0, "N", dynamic=True)(
        "Actuator messages with |F| above this (or NaN/Inf) are rejected (last good value held, "
        "counted, warned). Dynamic."
    ),
    # --- comfort --------------------------------------------------------------------------
    _float("comfort.rate_hz", 2.0, 0.0, 100.0, "Hz")(
        "Publish rate of `comfort` (running ISO 2631-1 Wk a_w, MTVV, VDV of accel_cg, computed "
        "in the output process); 0 = off."
    ),
    # --- recording and viewing ------------------------------------------------------------
    _str("record.path", "")(
        "Recording of every step (inputs as used and outputs), stamped on the node's ROS clock: "
        "a rosbag2 bag directory (NAME/metadata.yaml + NAME/NAME_0.mcap, as `ros2 bag record -o "
        "NAME -s mcap`), or one .mcap file if the path ends in .mcap or names an existing file "
        "(replaced with replace = true; refused without it); '' is off."
    ),
    _strs("record.topics", list(RECORD_TOPICS), choices=RECORD_TOPICS, absolute_ok=True)(
        "Topics recorded: names as the node uses them (before namespace and remaps), or as "
        "resolved (fully qualified, e.g. /car/bounce or a remap's target): per step, and "
        "beam_marker, comfort, /diagnostics, the node's /rosout and /parameter_events messages "
        "as published; the default records all of them that this node has (actuator/* and "
        "body_velocity with actuators, /clock with publish_clock or, with use_sim_time, the "
        "/clock received, comfort with comfort.rate_hz > 0), each resolved name once (road/rear "
        "remapped to road/front: the one /road/front topic); two names given that resolve to "
        "one are refused."
    ),
    _float("record.flush_interval", 0.5, 0.01, 60.0, "s")("MCAP flush period."),
    _str("rerun.mode", "off", choices=RERUN_MODES)(
        "Rerun streaming: off, save (.rrd), spawn, connect, serve (gRPC server on localhost)."
    ),
    _bool("replace", False)(
        "Replace an existing file at record.path (then one .mcap file) or rerun.path; without "
        "it an existing file is refused. A symbolic link, FIFO, device or directory is never "
        "written through or replaced."
    ),
    _str("rerun.path", "")("Output .rrd for rerun.mode = save."),
    _str("rerun.url", "rerun+http://127.0.0.1:9876/proxy")("Viewer URL for rerun.mode = connect."),
    _float("rerun.rate_hz", 30.0, 1.0, 1000.0, "Hz")(
        "Rate of the beam drawing in rerun (every scalar is logged every step)."
    ),
    _str("foxglove.mode", "off", choices=("off", "serve"))(
        "Foxglove live view: off, serve (the topics over the Foxglove WebSocket protocol)."
    ),
    _str("foxglove.host", "127.0.0.1")("Address the Foxglove server binds."),
    _int("foxglove.port", 8765, 0, 65535)("Port of the Foxglove server (0 = any free port)."),
    _float("marker.exaggeration", 100.0, 0.0, 1000000.0, dynamic=True)(
        "Scale of the bending deflection in beam_marker (rigid-body motion unscaled). Dynamic."
    ),
    _str("marker.frame_id", "base_link", dynamic=True)("frame_id of beam_marker. Dynamic."),
    _int("marker.points", 21, 2, 1000)("Points of the beam_marker LINE_STRIP."),
    _float("marker.rate_hz", 30.0, 0.1, 1000.0, "Hz")("beam_marker publish rate."),
    # --- the skyhook controller (flexride_skyhook; all dynamic) ---------------------------
    _float("skyhook.coefficient", 2000.0, 0.0, 1000000.0, "N s/m", dynamic=True, scope=SKYHOOK)(
        "Skyhook damping coefficient c_sky: F = -c_sky * v_body."
    ),
    _float("skyhook.force_limit", 2000.0, 0.0, 1000000.0, "N", dynamic=True, scope=SKYHOOK)(
        "Actuator force saturation: |F| <= force_limit."
    ),
    _bool("enabled", True, dynamic=True, scope=SKYHOOK)(
        "false: publish 0 N (actuators stay alive at zero force)."
    ),
)

_BY_NAME: dict[str, Param] = {p.name: p for p in NODE_PARAMS}


def node_params(node: str | None = None) -> tuple[Param, ...]:
    """The node parameters of ``node`` (``"sim"``, ``"road"``, ``"skyhook"``; ``None``: all),
    without the solver keys."""
    return tuple(p for p in NODE_PARAMS if node is None or node in p.scope)


def node_parameter_names(node: str | None = None) -> tuple[str, ...]:
    """Names of the node parameters of ``node`` (``None``: all of them, what the CLI's params
    loader should accept beside the solver keys)."""
    return tuple(p.name for p in node_params(node))


def declared(node: str) -> tuple[Param, ...]:
    """Every parameter ``node`` declares: for ``"sim"`` the solver keys first (read-only but
    :data:`DYNAMIC_SOLVER_KEYS`), then its node parameters."""
    own = node_params(node)
    if node != "sim":
        return own
    return (
        tuple(replace(k, read_only=k.name not in DYNAMIC_SOLVER_KEYS) for k in SOLVER_KEYS) + own
    )


def get(name: str) -> Param:
    """The entry of one node parameter (``KeyError`` if unknown)."""
    return _BY_NAME[name]


def defaults(node: str | None = None) -> dict[str, Any]:
    """``{name: default}`` of the node parameters."""
    return {p.name: p.default for p in node_params(node)}


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def validate(values: Mapping[str, Any], input_files: Sequence[str] = ()) -> list[str]:
    """Reasons why the node parameter values in ``values`` are rejected (empty: all fine).

    Each node parameter is checked by its :class:`~flexride_ros.solver.schema.Param`, then
    every rule between node parameters (this is their one place; a rule applies when its
    keys are present): ``road.file`` for a file road, ``rerun.path`` for ``rerun.mode =
    save``, a ``duration`` of at least one step at ``rate_hz``, a ``marker.frame_id`` that is
    a frame name; then, if all that holds, outputs that clobber no input and no other output
    (:func:`distinct_paths`; ``input_files``: the node's ``--params-file`` paths).  Other keys
    are ignored (the solver validates its own keys).
    """
    reasons = [r for n, v in values.items() if n in _BY_NAME and (r := _BY_NAME[n].check(v))]
    src = values.get("road.source")
    if src in ("csv", "mcap") and "road.file" in values and not values["road.file"]:
        reasons.append(f"road.source = {src} needs road.file")
    if values.get("rerun.mode") == "save" and "rerun.path" in values and not values["rerun.path"]:
        reasons.append("rerun.mode = save needs rerun.path")
    dur, rate = values.get("duration", 0.0), values.get("rate_hz", 1000)
    if _is_number(dur) and _is_number(rate) and rate > 0 and 0 < dur < 1.0:
        if round(dur * rate) < 1:
            reasons.append(
                f"duration = {dur!r} s is shorter than one step (1 / rate_hz = {1.0 / rate:g} "
                "s): give at least one step, or 0 to run until shutdown"
            )
    fid = values.get("marker.frame_id", "x")
    if isinstance(fid, str) and (not fid or fid.startswith("/") or any(c.isspace() for c in fid)):
        reasons.append(
            f"marker.frame_id = {fid!r} must be a non-empty frame name without "
            "a leading '/' or spaces"
        )
    if not reasons:
        why = distinct_paths(values, input_files)
        if why:
            reasons.append(why)
    return reasons


def distinct_paths(values: Mapping[str, Any], input_files: Sequence[str] = ()) -> str | None:
    """Why the node's output files would clobber its inputs or each other (``record.path``,
    ``rerun.path`` with ``rerun.mode = save``; inputs ``road.file`` with a file road and the
    ``input_files``, its params files), also through symlinks and hard links
    (:func:`flexride_ros.recording.paths.check_distinct`); None if they do not."""
    inputs = (
        {"road.file": values.get("road.file", "")}
        if values.get("road.source") in ("csv", "mcap")
        else {}
    )
    for i, path in enumerate(input_files):
        inputs["--params-file" + (f" ({i + 1})" if len(input_files) > 1 else "")] = path
    outputs = {"record.path": values.get("record.path", "")}
    if values.get("rerun.mode") == "save":
        outputs["rerun.path"] = values.get("rerun.path", "")
    try:
        check_distinct(inputs, outputs)
    except ValueError as e:
        return str(e)
    return None


def _range_text(p: Param) -> str:
    """`` Range [lo, hi].`` of a number parameter ('' without bounds)."""
    if p.minimum is None and p.maximum is None:
        return ""
    lo = "-inf" if p.minimum is None else bound_text(p.minimum)
    hi = "inf" if p.maximum is None else bound_text(p.maximum)
    return f" Range {'(' if p.exclusive_min else '['}{lo}, {hi}]."


def markdown_table(node: str | None = "sim", extra: Iterable[tuple[str, Any, str]] = ()) -> str:
    """A Markdown table of the node parameters (for docs/parameters.md)."""
    rows = [
        "| parameter | type | default | unit | dynamic | description |",
        "|---|---|---|---|---|---|",
    ]
    for p in node_params(node):
        desc = p.doc
        if p.choices:
            desc += (
                (" Each one of: " if p.kind == "strs" else " One of: ")
                + ", ".join(f"`{c}`" for c in p.choices)
                + (", or the fully qualified name one resolves to" if p.absolute_ok else "")
                + "."
            )
        desc += _range_text(p)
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
