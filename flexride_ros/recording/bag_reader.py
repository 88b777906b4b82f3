"""Read a recorded run back for replay: road inputs and stored parameters (no ROS).

Opens, through ``rosbags`` (reads rosbag2 storages without ROS): a rosbag2 bag directory
(``metadata.yaml`` + ``.mcap`` or ``.db3``), a single ``.mcap`` file, or a single rosbag2
sqlite3 ``.db3`` file. Messages are deserialized with the Jazzy typestore.

The road inputs are the ``std_msgs/msg/Float64`` topics ``road/front`` and ``road/rear``
(matched as fully qualified names: ``/road/front`` or any ``/<namespace>/road/front`` if
exactly one topic ends so), under the names the recording's ``flexride.recording`` record
gives them; where they resolve to one topic (the node's inputs remapped onto one, named so by
the recording) and no name was given by hand, that topic is both wheels' road. Times are
``log_time`` from the first road message, in s.
The actuator forces the node used (``actuator/front``, ``actuator/rear``, Float64, N), when
the bag holds them, are read the same way, on the same time origin.

The parameters are the node parameters recorded as ``flexride.parameters``: from the bag's
``custom_data`` (``metadata.yaml`` or the MCAP ``rosbag2`` record), else from the MCAP
metadata record of that name; ``{}`` if the recording has none.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config.node_params import node_parameter_names
from ..solver.params import params_from_mapping, params_to_flat
from ..solver.roadio import RoadFileError, RoadTable, not_a_file_to_read

__all__ = ["RecordedRun", "read_bag", "is_bag", "recorded_ride_params", "differing_parameters"]

PARAMETERS_KEY = "flexride.parameters"


@dataclass(frozen=True)
class RecordedRun:
    """What :func:`read_bag` returns.

    Attributes:
        road: road inputs (time from 0 s, front / rear in m).
        parameters: ``{name: value}`` recorded by the node (``{}`` if none).
        topics: ``{fully qualified name: type}`` of every topic in the bag.
        start_ns: ``log_time`` of the first road message (ns on the recording's clock).
        forces: the actuator forces as used, a RoadTable (time from the road's origin, s;
            ``front``, ``rear`` in N), or None when the bag has no actuator topics.
    """

    road: RoadTable
    parameters: dict[str, Any] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)
    start_ns: int = 0
    forces: RoadTable | None = None


def is_bag(path: str | os.PathLike[str]) -> bool:
    """True for what :func:`read_bag` opens: a directory with ``metadata.yaml``, ``.mcap``,
    ``.db3``."""
    p = Path(path)
    return (p.is_dir() and (p / "metadata.yaml").is_file()) or p.suffix.lower() in (
        ".mcap",
        ".db3",
    )


def _pick(path: Path, topics: dict[str, str], key: str) -> str:
    key = key.strip().strip("/")
    exact = "/" + key
    if exact in topics:
        return exact
    ends = [t for t in topics if t.endswith("/" + key) or t == key]
    if len(ends) == 1:
        return ends[0]
    have = ", ".join(sorted(topics)) or "none"
    why = "several" if ends else "no"
    raise RoadFileError(
        f"{path}: {why} topic named {exact} (or /<namespace>/{key}); topics in the bag: {have}"
    )


#: the largest gap (s) between the first samples of the two road topics (or the two forces)
MAX_START_GAP_S = 10.0
#: the largest recorded rate_hz taken (Hz); the node's own limit is far below
MAX_RECORDED_RATE_HZ = 1e6


def _json_object(text: Any, where: str) -> dict[str, Any]:
    """``text`` (a recording's ``flexride.parameters``) as a JSON object, else RoadFileError
    naming ``where``: not text, not JSON, too deep, a number too long to read, not an object."""
    if not isinstance(text, (str, bytes)):
        raise RoadFileError(f"{where}: {PARAMETERS_KEY} is {type(text).__name__}, not JSON text")
    try:
        value = json.loads(text)
    except RecursionError:
        raise RoadFileError(f"{where}: {PARAMETERS_KEY} is nested too deeply to read") from None
    except ValueError as e:  # JSONDecodeError, or an integer beyond Python's digit limit
        raise RoadFileError(
            f"{where}: {PARAMETERS_KEY} is not valid JSON ({str(e)[:120]})"
        ) from None
    if not isinstance(value, dict):
        raise RoadFileError(
            f"{where}: {PARAMETERS_KEY} is a JSON {type(value).__name__}, not an object of "
            "parameter names and values"
        )
    return value


def _check_parameters(params: dict[str, Any], where: str) -> dict[str, Any]:
    """The recorded values a replay takes as they are (``rate_hz``: the replay's step rate);
    RoadFileError naming the record and key when one cannot be."""
    if "rate_hz" in params:
        r = params["rate_hz"]
        ok = (
            isinstance(r, (int, float))
            and not isinstance(r, bool)
            and 0 < float(r) <= MAX_RECORDED_RATE_HZ
        )
        if not ok:
            raise RoadFileError(
                f"{where}: {PARAMETERS_KEY} rate_hz = {str(r)[:40]!r} is not a step rate "
                f"(a number > 0 and <= {MAX_RECORDED_RATE_HZ:g} Hz)"
            )
    return params


def _parameters_from_custom(meta: Any, where: str) -> dict[str, Any] | None:
    custom = (meta or {}).get("custom_data") if isinstance(meta, dict) else None
    if isinstance(custom, dict) and PARAMETERS_KEY in custom:
        return _json_object(custom[PARAMETERS_KEY], where)
    return None


def _bag_info(meta_file: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a ``metadata.yaml`` ({} if it has none); RoadFileError
    naming the file when it is no rosbag2 metadata file."""
    import yaml

    try:
        info = (yaml.safe_load(meta_file.read_text()) or {}).get("rosbag2_bagfile_information", {})
    except (yaml.YAMLError, UnicodeDecodeError, AttributeError, RecursionError) as e:
        raise RoadFileError(
            f"{meta_file}: not a rosbag2 metadata file ({type(e).__name__})"
        ) from None
    return info if isinstance(info, dict) else {}


def storage_files(p: Path) -> list[Path]:
    """The storage files of bag ``p``: the file itself, or the ``relative_file_paths`` its
    ``metadata.yaml`` lists (not every ``*.mcap`` in the folder: a stray one is no part of
    it); RoadFileError for a listed name that leaves the folder or is missing."""
    if not p.is_dir():
        return [p]
    meta_file = p / "metadata.yaml"
    if not meta_file.is_file():
        return sorted(p.glob("*.mcap"))
    names = _bag_info(meta_file).get("relative_file_paths") or []
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise RoadFileError(f"{meta_file}: relative_file_paths is not a list of file names")
    files = []
    for n in names:
        f = p / n
        if os.path.isabs(n) or ".." in Path(n).parts:
            raise RoadFileError(f"{meta_file}: relative_file_paths names {n!r}, outside the bag")
        if not f.exists():
            raise RoadFileError(f"{meta_file}: relative_file_paths names {n!r}, which is missing")
        files.append(f)
    return files


def _mcap_parameters(path: Path) -> dict[str, Any]:
    """``flexride.parameters`` from an MCAP's rosbag2 record or its own metadata record."""
    import yaml
    from mcap.reader import make_reader

    found: dict[str, Any] = {}
    where = f"{path}: MCAP metadata record"
    with open(path, "rb") as f:
        for rec in make_reader(f).iter_metadata():
            if rec.name == "rosbag2":
                try:
                    meta = yaml.safe_load(rec.metadata.get("serialized_metadata", ""))
                except (yaml.YAMLError, RecursionError) as e:
                    raise RoadFileError(
                        f"{where} rosbag2: not YAML ({type(e).__name__})"
                    ) from None
                got = _parameters_from_custom(meta, f"{where} rosbag2 custom_data")
                if got is not None:
                    return got
            elif rec.name == PARAMETERS_KEY:
                found = {
                    k: _json_object(f'{{"v": {v}}}', f"{where} {PARAMETERS_KEY} {k}")["v"]
                    if v[:1] in "[{0123456789-tfn\""
                    else v
                    for k, v in rec.metadata.items()
                }
    return found


def _parameters(path: Path, storage_files: list[Path]) -> dict[str, Any]:
    meta_file = path / "metadata.yaml" if path.is_dir() else path.parent / "metadata.yaml"
    if meta_file.is_file():
        info = _bag_info(meta_file)
        listed = info.get("relative_file_paths", [])
        if path.is_dir() or (isinstance(listed, list) and path.name in listed):
            got = _parameters_from_custom(info, f"{meta_file}: custom_data")
            if got is not None:
                return _check_parameters(got, f"{meta_file}: custom_data")
    for f in storage_files:
        if f.suffix == ".mcap":
            got = _mcap_parameters(f)
            if got:
                return _check_parameters(got, f"{f}: MCAP metadata")
    return {}


def _readable(f: Path) -> None:
    """RoadFileError if reading ``f`` could block (a FIFO, socket or device)."""
    why = not_a_file_to_read(f)
    if why is not None:
        raise RoadFileError(f"{f}: {why}")


def read_bag(
    path: str | os.PathLike[str], front_topic: str = "road/front", rear_topic: str = "road/rear"
) -> RecordedRun:
    """Road inputs and parameters of a recorded run (see the module docstring).

    Raises :class:`~flexride_ros.solver.roadio.RoadFileError` (one line naming the file)
    for a missing, unreadable or unsuitable bag.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise RoadFileError(f"{p}: file not found")
    _readable(p / "metadata.yaml")  # before it is read for the storage files' names
    listed = storage_files(p)
    for f in listed:  # nothing that blocks a read
        _readable(f)
    # the names the node recorded its inputs under (namespace and remaps), unless given
    recorded = _recorded_topic_names(p)
    # both wheels' names left to the recording, which names an input after the topic it came in on
    from_recording = (front_topic, rear_topic) == ("road/front", "road/rear") and bool(
        {"road/front", "road/rear"} & set(recorded)
    )
    front_topic = (
        recorded.get("road/front", front_topic) if front_topic == "road/front" else front_topic
    )
    rear_topic = recorded.get("road/rear", rear_topic) if rear_topic == "road/rear" else rear_topic
    wanted = {
        "front": front_topic,
        "rear": rear_topic,
        "force_front": recorded.get("actuator/front", "actuator/front"),
        "force_rear": recorded.get("actuator/rear", "actuator/rear"),
    }
    stamps: dict[str, list[int]] = {w: [] for w in wanted}
    values: dict[str, list[float]] = {w: [] for w in wanted}
    try:
        with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            front_name, rear_name = _pick(p, topics, front_topic), _pick(p, topics, rear_topic)
            # one topic for both wheels only where the node had both inputs remapped onto it
            # (its recording names both after it); given by hand, it is a mistake
            one_topic = front_name == rear_name
            if one_topic and not from_recording:
                raise RoadFileError(f"{p}: front and rear topic are the same ({front_topic!r})")
            which = (
                {front_name: "front"} if one_topic else {front_name: "front", rear_name: "rear"}
            )
            forces = {_find(topics, wanted[w]): w for w in ("force_front", "force_rear")}
            if (
                None not in forces
                and len(forces) == 2
                and not set(forces) & set(which)
                and all(topics[t] == "std_msgs/msg/Float64" for t in forces)
            ):
                which.update(forces)
            conns = [c for c in reader.connections if c.topic in which]
            for c in conns:
                if c.msgtype != "std_msgs/msg/Float64":
                    raise RoadFileError(
                        f"{p}: topic {c.topic} has type {c.msgtype}, expected std_msgs/msg/Float64"
                    )
            for conn, t_ns, raw in reader.messages(connections=conns):
                w = which[conn.topic]
                stamps[w].append(int(t_ns))
                values[w].append(float(reader.deserialize(raw, conn.msgtype).data))
            files = (
                [Path(x) for x in getattr(reader.readers[0], "paths", [])]
                if reader.readers
                else []
            )
            if one_topic:  # the rear wheel used what the front one did (the one topic)
                stamps["rear"], values["rear"] = list(stamps["front"]), list(values["front"])
    except RoadFileError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags raises assorted errors on damaged input
        raise RoadFileError(f"{p}: cannot read bag ({type(exc).__name__}: {exc})") from None
    for w in ("front", "rear"):
        if len(stamps[w]) < 2:
            raise RoadFileError(f"{p}: topic {w} has {len(stamps[w])} messages, need at least 2")
    first = min(stamps["front"][0], stamps["rear"][0])
    road = _table(p, stamps, values, ("front", "rear"), first)
    force_table = None
    if all(len(stamps[w]) >= 2 for w in ("force_front", "force_rear")):
        force_table = _table(p, stamps, values, ("force_front", "force_rear"), first)
    storage = files or listed
    return RecordedRun(
        road=road,
        parameters=_parameters(p, storage),
        topics=topics,
        start_ns=first,
        forces=force_table,
    )


def _recorded_topic_names(p: Path) -> dict[str, str]:
    """``{key: fully qualified name}`` the node recorded (``topics`` of its MCAP metadata
    record ``flexride.recording``: e.g. ``road/front`` -> ``/x/rf`` after a remap); ``{}``
    for a bag without it (another recorder, .db3) or one that cannot be read here."""
    from mcap.reader import make_reader

    try:
        files = storage_files(p)
    except RoadFileError:
        return {}
    for f in files:
        if f.suffix.lower() != ".mcap":
            continue
        try:
            with open(f, "rb") as fh:
                for rec in make_reader(fh).iter_metadata():
                    if rec.name == "flexride.recording" and "topics" in rec.metadata:
                        names = json.loads(rec.metadata["topics"])
                        return (
                            {str(k): str(v) for k, v in names.items()}
                            if isinstance(names, dict)
                            else {}
                        )
        except Exception:  # noqa: BLE001 - a torn or foreign file: the reader below names what is wrong
            return {}
    return {}


def _find(topics: dict[str, str], key: str) -> str | None:
    """The topic :func:`_pick` would take for ``key``, or None if there is not exactly one."""
    try:
        return _pick(Path(), topics, key)
    except RoadFileError:
        return None


def _table(
    p: Path,
    stamps: dict[str, list[int]],
    values: dict[str, list[float]],
    pair: tuple[str, str],
    first: int,
) -> RoadTable:
    """Two series on the union of their times (s from ``first``), each linearly interpolated."""
    series = {}
    for w in pair:
        order = np.argsort(np.array(stamps[w], dtype=np.int64), kind="stable")
        t = (np.array(stamps[w], dtype=np.int64)[order] - first) / 1e9
        if np.any(np.diff(t) <= 0):
            raise RoadFileError(
                f"{p}: topic {w}: repeated log_time; time must be strictly increasing"
            )
        series[w] = (t, np.array(values[w], dtype=float)[order])
    (ta, _), (tb, _) = series[pair[0]], series[pair[1]]
    gap = abs(ta[0] - tb[0])
    if gap > MAX_START_GAP_S or ta[0] > tb[-1] or tb[0] > ta[-1]:
        late, early = (pair[1], pair[0]) if tb[0] > ta[0] else (pair[0], pair[1])
        raise RoadFileError(
            f"{p}: topic {late} starts {gap:.6g} s after {early} (they are two inputs of one "
            f"run: at most {MAX_START_GAP_S:g} s apart, and overlapping); the one would be "
            "held for the other's whole start"
        )
    time = np.union1d(ta, tb)
    return RoadTable(time, np.interp(time, *series[pair[0]]), np.interp(time, *series[pair[1]]))


def recorded_ride_params(run: RecordedRun, source: str = "<bag>") -> Any:
    """The :class:`~flexride_ros.solver.params.RideParams` of a recorded run: its solver keys
    (``vehicle.*``, ``suspension.*``, ``model.*``, ...; the node's own parameters ignored),
    validated as a params file would be; None if the bag has no parameters.
    Raises :class:`~flexride_ros.solver.params.ParamsError` naming ``source``."""
    from ..config.params_file import load_preset

    if not run.parameters:
        return None
    solver_keys = set(params_to_flat(load_preset("paper")))
    prefixes = {k.split(".", 1)[0] + "." for k in solver_keys}
    node_keys = set(
        node_parameter_names()
    )  # e.g. actuators.max_force: a node key under a solver prefix
    flat = {
        k: v
        for k, v in run.parameters.items()
        if any(k.startswith(p) for p in prefixes) and k not in node_keys
    }
    return params_from_mapping(flat, source=source)


def differing_parameters(recorded: Any, given: Any) -> dict[str, tuple[Any, Any]]:
    """``{key: (recorded value, given value)}`` of the solver keys where two RideParams differ."""
    a, b = params_to_flat(recorded), params_to_flat(given)
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}
