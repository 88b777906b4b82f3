"""rosbag2 bag layout and metadata as Jazzy's ``ros2 bag record -s mcap`` writes them (no ROS).

A bag is a directory ``NAME/`` holding ``NAME_0.mcap`` and ``metadata.yaml``
(``rosbag2_bagfile_information``, :data:`METADATA_VERSION` = 9, the version Jazzy writes:
rosbag2_storage ``bag_metadata.hpp`` / ``yaml.hpp``). Inside the MCAP, as
rosbag2_storage_mcap writes it: a ``rosbag2`` metadata record ``{"serialized_metadata":
<the same YAML>}`` and per channel the metadata ``offered_qos_profiles`` (YAML list of QoS
profiles, version-9 spelling: policies as strings, durations as ``{sec, nsec}``) and
``topic_type_hash`` (``RIHS01_...``).

A bag without any message (closed before the first step, or steps recorded with only
message topics selected and none arriving) gets, like Jazzy's rosbag2, the values
``SequentialWriter::init_metadata`` sets and no write updates: ``starting_time`` (of the
bag and of its file) ``std::chrono::nanoseconds::max()`` = 9223372036854775807 ns,
``duration`` 0, ``message_count`` 0. rosbags' Reader opens such a bag (it reports
``start_time`` 2**63 - 1 and ``end_time`` 0 for an empty bag whatever the file says).

QoS profiles are dicts in that rosbag2 form; :func:`qos_profile` builds one from rclpy-like
fields (durations in ns). Type hashes come from the type description files the installed
message packages ship (``share/<pkg>/msg/<Type>.json``, ``type_hashes``), see
:func:`type_description_hash`.

A bag whose ``metadata.yaml`` is missing (its writer was killed before it finished) is
recovered with :func:`reindex` (``python -m flexride_ros.recording.rosbag2 reindex BAG``),
which rebuilds the file from the MCAP's records the way ``ros2 bag reindex`` does, and
first finishes a torn MCAP (complete records kept, the original renamed ``*.torn``).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml

from .ament_share import share_dirs
from .mcap_prefix import LimitedReader, complete_prefix_length

__all__ = [
    "METADATA_VERSION",
    "DEFAULT_QOS",
    "qos_profile",
    "qos_from_rclpy",
    "qos_yaml",
    "type_description_hash",
    "TopicStats",
    "bag_metadata",
    "opening_metadata",
    "write_metadata_yaml",
    "bag_file_name",
    "reindex",
]

METADATA_VERSION = 9
#: a rosbag2 infinite duration (RMW_DURATION_INFINITE), as the graph reports an unset one
_INFINITE = {"sec": 9223372036, "nsec": 854775807}
_HISTORY = {"system_default", "keep_last", "keep_all", "unknown"}
_RELIABILITY = {"system_default", "reliable", "best_effort", "unknown", "best_available"}
_DURABILITY = {"system_default", "transient_local", "volatile", "unknown", "best_available"}
_LIVELINESS = {"system_default", "automatic", "manual_by_topic", "unknown", "best_available"}
#: rosbag2's starting time before the first message (``std::chrono::nanoseconds::max()``)
_TIME_MAX_NS = 2 ** 63 - 1


class _Dumper(yaml.SafeDumper):
    """Plain YAML: no ``&id``/``*id`` aliases for repeated values (yaml-cpp writes none)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False)


def _duration(ns: int) -> dict[str, int]:
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"QoS duration must be >= 0 ns, got {ns}")
    sec, nsec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def qos_profile(history: str = "keep_last", depth: int = 10, reliability: str = "reliable",
                durability: str = "volatile", deadline_ns: int = 0, lifespan_ns: int = 0,
                liveliness: str = "system_default", liveliness_lease_duration_ns: int = 0,
                avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One QoS profile in rosbag2's version-9 form. Policies by their rmw names
    (``keep_last``, ``reliable``, ``transient_local``...); durations in ns, 0 = unset
    (rclpy's default). Defaults: rclpy's ``QoSProfile(depth=10)``."""
    for name, value, allowed in (("history", history, _HISTORY), ("reliability", reliability, _RELIABILITY),
                                 ("durability", durability, _DURABILITY),
                                 ("liveliness", liveliness, _LIVELINESS)):
        if value not in allowed:
            raise ValueError(f"QoS {name} must be one of {sorted(allowed)}, got {value!r}")
    return {"history": history, "depth": int(depth), "reliability": reliability, "durability": durability,
            "deadline": _duration(deadline_ns), "lifespan": _duration(lifespan_ns),
            "liveliness": liveliness, "liveliness_lease_duration": _duration(liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions)}


#: rclpy's default publisher profile (``QoSProfile(depth=10)``), used when none is given
DEFAULT_QOS = qos_profile()


def qos_from_rclpy(q: Any) -> dict[str, Any]:
    """The profile of an ``rclpy.qos.QoSProfile`` (e.g. ``publisher.qos_profile``), read by
    attribute only (no rclpy import here): policy enum names lowercased, durations in ns."""
    return qos_profile(
        history=q.history.name.lower(), depth=int(q.depth), reliability=q.reliability.name.lower(),
        durability=q.durability.name.lower(), deadline_ns=q.deadline.nanoseconds,
        lifespan_ns=q.lifespan.nanoseconds, liveliness=q.liveliness.name.lower(),
        liveliness_lease_duration_ns=q.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions))


def _check_qos(q: Mapping[str, Any]) -> dict[str, Any]:
    """A profile in rosbag2 form (as :func:`qos_profile` returns, or its keyword arguments)."""
    if "deadline" in q:
        missing = set(DEFAULT_QOS) - set(q)
        if missing:
            raise ValueError(f"QoS profile lacks {sorted(missing)}")
        return {k: q[k] for k in DEFAULT_QOS}
    return qos_profile(**q)


def qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` channel metadata: a YAML list of profiles."""
    return _dump([_check_qos(p) for p in profiles])


_HASH_CACHE: dict[str, str] = {}


def type_description_hash(type_name: str) -> str:
    """``RIHS01_<sha256>`` of ``pkg/msg/Type`` from its installed type description file
    (``share/pkg/msg/Type.json``, generated by rosidl at build time); "" if none is found
    (rosbag2 also writes "" when the hash is unknown)."""
    if type_name in _HASH_CACHE:
        return _HASH_CACHE[type_name]
    parts = type_name.split("/")
    if len(parts) != 3:
        raise ValueError(f"not a ROS 2 type name pkg/msg/Type: {type_name!r}")
    pkg, kind, name = parts
    found = ""
    for share in share_dirs():
        f = share / pkg / kind / f"{name}.json"
        if f.is_file():
            for h in json.loads(f.read_text()).get("type_hashes", []):
                if h.get("type_name") == type_name:
                    found = str(h["hash_string"])
                    break
            if found:
                break
    _HASH_CACHE[type_name] = found
    return found


class TopicStats:
    """Message count and first / last ``log_time`` (ns) of one topic while recording."""

    __slots__ = ("name", "type", "qos", "type_hash", "count", "first_ns", "last_ns")

    def __init__(self, name: str, type_name: str, qos: Sequence[Mapping[str, Any]], type_hash: str) -> None:
        self.name, self.type, self.type_hash = name, type_name, type_hash
        self.qos = [_check_qos(q) for q in qos]
        self.count, self.first_ns, self.last_ns = 0, None, None

    def add(self, t_ns: int, n: int = 1) -> None:
        if self.first_ns is None or t_ns < self.first_ns:
            self.first_ns = t_ns
        if self.last_ns is None or t_ns > self.last_ns:
            self.last_ns = t_ns
        self.count += n


def bag_file_name(bag_dir: str | os.PathLike[str], index: int = 0) -> str:
    """``NAME_<index>.mcap``: the storage file name rosbag2 gives the bag ``NAME``."""
    return f"{Path(bag_dir).name}_{index}.mcap"


def bag_metadata(topics: Iterable[TopicStats], relative_file: str, *, custom_data: Mapping[str, str] | None = None,
                 ros_distro: str | None = None, compression_format: str = "",
                 compression_mode: str = "") -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a one-file bag (version 9). Without
    any message the starting times are ``2**63 - 1`` ns and the durations 0, as rosbag2
    leaves them then (see the module docstring)."""
    topics = list(topics)
    firsts = [t.first_ns for t in topics if t.first_ns is not None]
    lasts = [t.last_ns for t in topics if t.last_ns is not None]
    start = min(firsts) if firsts else _TIME_MAX_NS      # as rosbag2 leaves it without a message
    duration = (max(lasts) - start) if lasts else 0
    count = sum(t.count for t in topics)
    return {"rosbag2_bagfile_information": {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(count),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": "cdr",
                                "offered_qos_profiles": t.qos, "type_description_hash": t.type_hash},
             "message_count": int(t.count)} for t in topics],
        "compression_format": compression_format,
        "compression_mode": compression_mode,
        "relative_file_paths": [relative_file],
        "files": [{"path": relative_file, "starting_time": {"nanoseconds_since_epoch": int(start)},
                   "duration": {"nanoseconds": int(duration)}, "message_count": int(count)}],
        "custom_data": dict(custom_data or {}),
        "ros_distro": ros_distro or os.environ.get("ROS_DISTRO") or "jazzy",
    }}


def opening_metadata(meta: Mapping[str, Any]) -> dict[str, Any]:
    """The ``rosbag2`` record rosbag2 writes when it opens a bag (Jazzy
    ``SequentialWriter::open`` -> ``init_metadata`` -> ``update_metadata``): the final
    record's storage, files, ``custom_data`` and ``ros_distro``, but no topics yet, no
    messages and the starting times at the largest time point."""
    out = dict(meta)
    start = {"nanoseconds_since_epoch": _TIME_MAX_NS}
    out.update(duration={"nanoseconds": 0}, starting_time=start, message_count=0, topics_with_message_count=[])
    out["files"] = [{"path": f["path"], "starting_time": start, "duration": {"nanoseconds": 0}, "message_count": 0}
                    for f in meta.get("files", [])]
    return out


def serialized_metadata(meta: Mapping[str, Any]) -> str:
    """The YAML text of ``metadata.yaml`` / of the MCAP ``rosbag2`` record. rosbag2 stores
    the inner mapping (``BagMetadata``) in the record and wraps it in the file."""
    return _dump(dict(meta))


def write_metadata_yaml(bag_dir: str | os.PathLike[str], meta: Mapping[str, Any]) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (a temp file renamed over it)."""
    path = Path(bag_dir) / "metadata.yaml"
    tmp = path.with_name(".metadata.yaml.tmp")
    with open(tmp, "w") as f:
        f.write(serialized_metadata(meta))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def _finished(path: Path) -> bool:
    """True if the MCAP has its summary and footer (its writer closed it)."""
    from mcap.reader import make_reader
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:  # noqa: BLE001 - mcap raises assorted errors on a torn file
        return False


def reindex(bag_dir: str | os.PathLike[str]) -> Path:
    """Rebuild ``metadata.yaml`` of a bag from its ``NAME_<i>.mcap``, as ``ros2 bag reindex``
    does; returns its path. A torn MCAP (its writer was killed: no summary, maybe a partial
    last record) is first rewritten as a finished file holding its complete records (the
    original is kept as ``NAME_<i>.mcap.torn``), so that every reader opens it.

    Topics, QoS and type hashes come from the channel records, counts and times from the
    messages, ``custom_data`` and ``ros_distro`` from the last ``rosbag2`` metadata record.
    """
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    import mcap.writer as mw


    d = Path(bag_dir)
    if not d.is_dir():
        raise ValueError("not a bag directory")
    files = sorted(p for p in d.glob(f"{d.name}_*.mcap") if p.stem.rsplit("_", 1)[1].isdigit())
    if len(files) != 1:
        raise ValueError(f"expected one {d.name}_<N>.mcap in it, found {len(files)}")
    src = files[0]
    torn = not _finished(src)
    schemas: dict[int, str] = {}
    stats: dict[int, TopicStats] = {}
    previous: dict[str, Any] = {}
    tmp = src.with_name(src.name + ".tmp")
    out = open(tmp, "wb") if torn else None
    writer = None
    ids: dict[tuple[str, int], int] = {}
    try:
        with open(src, "rb") as f:
            records = StreamReader(LimitedReader(f, complete_prefix_length(f)),  # type: ignore[arg-type]
                                   record_size_limit=None).records
            while True:
                try:
                    rec = next(records)
                except (StopIteration, EndOfFile):
                    break
                if isinstance(rec, Header) and out is not None:
                    writer = mw.Writer(out, compression=mw.CompressionType.ZSTD if mw.zstandard
                                       else mw.CompressionType.LZ4,
                                       index_types=mw.IndexType.CHUNK | mw.IndexType.MESSAGE
                                       | mw.IndexType.METADATA)
                    writer.start(profile=rec.profile, library=rec.library)
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                    if writer is not None and ("s", rec.id) not in ids:
                        ids[("s", rec.id)] = writer.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel) and rec.id not in stats:
                    qos = yaml.safe_load(rec.metadata.get("offered_qos_profiles", "") or "[]") or []
                    stats[rec.id] = TopicStats(rec.topic, schemas.get(rec.schema_id, ""), qos,
                                               rec.metadata.get("topic_type_hash", ""))
                    if writer is not None:
                        ids[("c", rec.id)] = writer.register_channel(
                            rec.topic, rec.message_encoding, ids.get(("s", rec.schema_id), 0), dict(rec.metadata))
                elif isinstance(rec, Message):
                    stats[rec.channel_id].add(rec.log_time)
                    if writer is not None:
                        writer.add_message(ids[("c", rec.channel_id)], rec.log_time, rec.data,
                                           rec.publish_time, rec.sequence)
                elif isinstance(rec, Metadata):
                    if rec.name == "rosbag2":
                        previous = yaml.safe_load(rec.metadata.get("serialized_metadata", "")) or {}
                    elif writer is not None:
                        writer.add_metadata(rec.name, dict(rec.metadata))
        meta = bag_metadata(stats.values(), src.name, custom_data=previous.get("custom_data") or {},
                            ros_distro=previous.get("ros_distro"))
        if writer is not None and out is not None:
            writer.add_metadata("rosbag2", {"serialized_metadata":
                                            serialized_metadata(meta["rosbag2_bagfile_information"])})
            writer.finish()
            out.flush()
            os.fsync(out.fileno())
    finally:
        if out is not None:
            out.close()
    if torn:
        os.replace(src, src.with_name(src.name + ".torn"))
        os.replace(tmp, src)
    return write_metadata_yaml(d, meta)


def _main(argv: list[str] | None = None) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m flexride_ros.recording.rosbag2",
                                 description="Rebuild metadata.yaml of a bag from its MCAP file.")
    ap.add_argument("command", choices=["reindex"])
    ap.add_argument("bag", help="bag directory NAME holding NAME_0.mcap")
    a = ap.parse_args(argv)
    try:
        print(reindex(a.bag))
    except (OSError, ValueError) as e:
        print(f"error: bag {a.bag}: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(_main())
