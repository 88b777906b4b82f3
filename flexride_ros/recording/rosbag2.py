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
which rebuilds the file from the records of the storage files (every ``<name>_<N>.mcap``
in the directory, whatever ``<name>``) the way ``ros2 bag reindex`` does, and first
finishes a torn MCAP in place (its complete records kept; the original bytes moved out of
the bag to ``NAME.torn/`` beside it, see :func:`torn_dir`).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml

from .ament_share import share_dirs
from .mcap_prefix import LimitedReader, complete_prefix_length
from .paths import NewOutput, create_partial, special_kind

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
    "storage_files",
    "torn_dir",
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
_TIME_MAX_NS = 2**63 - 1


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


def qos_profile(
    history: str = "keep_last",
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    deadline_ns: int = 0,
    lifespan_ns: int = 0,
    liveliness: str = "system_default",
    liveliness_lease_duration_ns: int = 0,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """One QoS profile in rosbag2's version-9 form. Policies by their rmw names
    (``keep_last``, ``reliable``, ``transient_local``...); durations in ns, 0 = unset
    (rclpy's default). Defaults: rclpy's ``QoSProfile(depth=10)``."""
    for name, value, allowed in (
        ("history", history, _HISTORY),
        ("reliability", reliability, _RELIABILITY),
        ("durability", durability, _DURABILITY),
        ("liveliness", liveliness, _LIVELINESS),
    ):
        if value not in allowed:
            raise ValueError(f"QoS {name} must be one of {sorted(allowed)}, got {value!r}")
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": _duration(deadline_ns),
        "lifespan": _duration(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": _duration(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


#: rclpy's default publisher profile (``QoSProfile(depth=10)``), used when none is given
DEFAULT_QOS = qos_profile()


def qos_from_rclpy(q: Any) -> dict[str, Any]:
    """The profile of an ``rclpy.qos.QoSProfile`` (e.g. ``publisher.qos_profile``), read by
    attribute only (no rclpy import here): policy enum names lowercased, durations in ns."""
    return qos_profile(
        history=q.history.name.lower(),
        depth=int(q.depth),
        reliability=q.reliability.name.lower(),
        durability=q.durability.name.lower(),
        deadline_ns=q.deadline.nanoseconds,
        lifespan_ns=q.lifespan.nanoseconds,
        liveliness=q.liveliness.name.lower(),
        liveliness_lease_duration_ns=q.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions),
    )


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

    def __init__(
        self, name: str, type_name: str, qos: Sequence[Mapping[str, Any]], type_hash: str
    ) -> None:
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


#: ``(path, message_count, first_ns, last_ns)`` of one storage file (times None: no message)
FileStats = tuple[str, int, int | None, int | None]


def _file_info(path: str, count: int, first_ns: int | None, last_ns: int | None) -> dict[str, Any]:
    start = _TIME_MAX_NS if first_ns is None else int(first_ns)
    duration = 0 if first_ns is None or last_ns is None else int(last_ns) - int(first_ns)
    return {
        "path": path,
        "starting_time": {"nanoseconds_since_epoch": start},
        "duration": {"nanoseconds": duration},
        "message_count": int(count),
    }


def bag_metadata(
    topics: Iterable[TopicStats],
    relative_file: str | Sequence[FileStats],
    *,
    custom_data: Mapping[str, str] | None = None,
    ros_distro: str | None = None,
    compression_format: str = "",
    compression_mode: str = "",
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a bag (version 9). ``relative_file``:
    the name of its one storage file (holding every message of ``topics``), or
    ``[(path, message_count, first_ns, last_ns)]`` of its storage files in order. Without
    any message the starting times are ``2**63 - 1`` ns and the durations 0, as rosbag2
    leaves them then (see the module docstring)."""
    topics = list(topics)
    firsts = [t.first_ns for t in topics if t.first_ns is not None]
    lasts = [t.last_ns for t in topics if t.last_ns is not None]
    start = min(firsts) if firsts else _TIME_MAX_NS  # as rosbag2 leaves it without a message
    duration = (max(lasts) - start) if lasts else 0
    count = sum(t.count for t in topics)
    if isinstance(relative_file, (str, os.PathLike)):
        file_list = [
            (
                os.fspath(relative_file),
                count,
                min(firsts) if firsts else None,
                max(lasts) if lasts else None,
            )
        ]
    else:
        file_list = list(relative_file)
    return {
        "rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": int(duration)},
            "starting_time": {"nanoseconds_since_epoch": int(start)},
            "message_count": int(count),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": t.qos,
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": int(t.count),
                }
                for t in topics
            ],
            "compression_format": compression_format,
            "compression_mode": compression_mode,
            "relative_file_paths": [f[0] for f in file_list],
            "files": [_file_info(*f) for f in file_list],
            "custom_data": dict(custom_data or {}),
            "ros_distro": ros_distro or os.environ.get("ROS_DISTRO") or "jazzy",
        }
    }


def opening_metadata(meta: Mapping[str, Any]) -> dict[str, Any]:
    """The ``rosbag2`` record rosbag2 writes when it opens a bag (Jazzy
    ``SequentialWriter::open`` -> ``init_metadata`` -> ``update_metadata``): the final
    record's storage, files, ``custom_data`` and ``ros_distro``, but no topics yet, no
    messages and the starting times at the largest time point."""
    out = dict(meta)
    start = {"nanoseconds_since_epoch": _TIME_MAX_NS}
    out.update(
        duration={"nanoseconds": 0},
        starting_time=start,
        message_count=0,
        topics_with_message_count=[],
    )
    out["files"] = [
        {
            "path": f["path"],
            "starting_time": start,
            "duration": {"nanoseconds": 0},
            "message_count": 0,
        }
        for f in meta.get("files", [])
    ]
    return out


def serialized_metadata(meta: Mapping[str, Any]) -> str:
    """The YAML text of ``metadata.yaml`` / of the MCAP ``rosbag2`` record. rosbag2 stores
    the inner mapping (``BagMetadata``) in the record and wraps it in the file."""
    return _dump(dict(meta))


def replaceable(path: Path) -> str | None:
    """Why ``path`` must not be replaced by a new file (a link, directory, FIFO, device), or
    None when it is absent or a regular file."""
    kind = special_kind(path)
    return None if kind is None else f"{path.name} is {kind}"


def write_metadata_yaml(bag_dir: str | os.PathLike[str], meta: Mapping[str, Any]) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically and durably: a new file of an unpredictable
    name, flushed to disk and renamed over it (:class:`~flexride_ros.recording.paths.NewOutput`
    with ``replace``: it is rewritten on purpose); ValueError if ``metadata.yaml`` is a link,
    a directory or anything but a regular file (never written through or replaced)."""
    path = Path(bag_dir) / "metadata.yaml"
    why = replaceable(path)
    if why is not None:
        raise ValueError(f"{why}; not replaced")
    with NewOutput(path, None, replace=True, text=True, fsync=True) as f:
        f.write(serialized_metadata(meta))
    return path


def _finished(path: Path) -> bool:
    """True if the MCAP has its summary and footer (its writer closed it)."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:  # noqa: BLE001 - mcap raises assorted errors on a torn file
        return False


#: a storage file of a bag as Jazzy's reindexer finds it (``Reindexer::get_bag_files``,
#: ``regex_bag_pattern_`` = ``.+_(\d+)\.([a-zA-Z0-9])+``), here with the mcap extension
_STORAGE_FILE = re.compile(r".+_(\d+)\.mcap")


def storage_files(bag_dir: str | os.PathLike[str]) -> list[Path]:
    """The storage files of a bag directory as ``ros2 bag reindex`` takes them: every file
    named ``<anything>_<N>.mcap`` (not only ``NAME_<N>.mcap``: a copied or renamed bag keeps
    its files' names), ordered by ``N`` (then by name)."""
    found = []
    for p in Path(bag_dir).iterdir():
        m = _STORAGE_FILE.fullmatch(p.name)
        if m and p.is_file():
            found.append((int(m.group(1)), p.name, p))
    return [p for _, _, p in sorted(found)]


def torn_dir(bag_dir: str | os.PathLike[str]) -> Path:
    """Where :func:`reindex` keeps the original bytes of the torn storage files it repairs:
    the directory ``NAME.torn`` beside the bag directory ``NAME`` (outside the bag, so that
    neither ``ros2 bag`` nor a second reindex takes them for storage files)."""
    d = Path(bag_dir).resolve()
    return d.with_name(d.name + ".torn")


def _keep_original(src: Path, keep: Path) -> Path:
    """Move ``src`` into ``keep`` under its own name, or ``name.1``, ``name.2``... if taken
    (a file kept there before is never written over)."""
    dst, i = keep / src.name, 0
    while os.path.lexists(dst):
        i += 1
        dst = keep / f"{src.name}.{i}"
    shutil.move(os.fspath(src), os.fspath(dst))  # a rename, or copy + unlink across devices
    return dst


class _Repair:
    """The finished copy of a torn storage file, being written (a hidden new file beside it,
    :func:`~flexride_ros.recording.paths.create_partial`)."""

    def __init__(self, src: Path, header: Any) -> None:
        import mcap.writer as mw

        self.src = src
        self.partial = create_partial(src)
        self.out = os.fdopen(self.partial.fd, "wb")
        self.ids: dict[tuple[str, int], int] = {}
        self.writer = mw.Writer(
            self.out,
            compression=mw.CompressionType.ZSTD if mw.zstandard else mw.CompressionType.LZ4,
            index_types=mw.IndexType.CHUNK | mw.IndexType.MESSAGE | mw.IndexType.METADATA,
        )
        self.writer.start(profile=header.profile, library=header.library)

    def finish(self, meta: Mapping[str, Any]) -> None:
        self.writer.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata(meta)})
        self.writer.finish()
        self.out.flush()
        os.fsync(self.out.fileno())
        self.out.close()

    def publish(self) -> None:
        """Put the finished copy in place of the torn file (moved away before)."""
        self.partial.publish(replace=True)

    def discard(self) -> None:
        self.out.close()
        self.partial.discard()


def _scan(
    src: Path, topics: dict[str, TopicStats], repairs: list[_Repair]
) -> tuple[FileStats, dict[str, Any]]:
    """Read the complete records of one storage file: topics merged into ``topics`` (by
    name, as the reindexer merges them), its :data:`FileStats` and its last ``rosbag2``
    record. A torn file also gets a :class:`_Repair` (appended to ``repairs``)."""
    from mcap.exceptions import EndOfFile, McapError
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    torn = not _finished(src)
    header = False
    schemas: dict[int, str] = {}
    channels: dict[int, TopicStats] = {}
    previous: dict[str, Any] = {}
    count, first, last = 0, None, None
    repair = None
    if src.stat().st_size < 8:  # shorter than the MCAP magic
        raise ValueError(
            f"{src.name}: not an MCAP file "
            f"({src.stat().st_size} bytes: shorter than the MCAP magic)"
        )
    with open(src, "rb") as f:
        records = StreamReader(
            LimitedReader(f, complete_prefix_length(f)),  # type: ignore[arg-type]
            record_size_limit=None,
        ).records
        while True:
            try:
                rec = next(records)
            except (StopIteration, EndOfFile):
                break
            except McapError as e:
                raise ValueError(f"{src.name}: not an MCAP file ({e})") from None
            if isinstance(rec, Header):
                header = True
                if torn and repair is None:
                    repair = _Repair(src, rec)
                    repairs.append(repair)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec.name
                if repair is not None and ("s", rec.id) not in repair.ids:
                    repair.ids[("s", rec.id)] = repair.writer.register_schema(
                        rec.name, rec.encoding, rec.data
                    )
            elif isinstance(rec, Channel) and rec.id not in channels:
                qos = yaml.safe_load(rec.metadata.get("offered_qos_profiles", "") or "[]") or []
                st = topics.get(rec.topic)
                if st is None:
                    st = topics[rec.topic] = TopicStats(
                        rec.topic,
                        schemas.get(rec.schema_id, ""),
                        qos,
                        rec.metadata.get("topic_type_hash", ""),
                    )
                elif qos:  # the reindexer keeps the latest non-empty profiles
                    st.qos = [_check_qos(q) for q in qos]
                channels[rec.id] = st
                if repair is not None:
                    repair.ids[("c", rec.id)] = repair.writer.register_channel(
                        rec.topic,
                        rec.message_encoding,
                        repair.ids.get(("s", rec.schema_id), 0),
                        dict(rec.metadata),
                    )
            elif isinstance(rec, Message):
                st = channels.get(rec.channel_id)
                if st is None:
                    raise ValueError(
                        f"{src.name}: a message on channel {rec.channel_id}, which has no "
                        "channel record before it"
                    )
                st.add(rec.log_time)
                count += 1
                first = rec.log_time if first is None else min(first, rec.log_time)
                last = rec.log_time if last is None else max(last, rec.log_time)
                if repair is not None:
                    repair.writer.add_message(
                        repair.ids[("c", rec.channel_id)],
                        rec.log_time,
                        rec.data,
                        rec.publish_time,
                        rec.sequence,
                    )
            elif isinstance(rec, Metadata):
                if rec.name == "rosbag2":
                    previous = yaml.safe_load(rec.metadata.get("serialized_metadata", "")) or {}
                elif repair is not None:
                    repair.writer.add_metadata(rec.name, dict(rec.metadata))
    if not header:
        raise ValueError(f"{src.name}: not an MCAP file (no complete header record)")
    return (src.name, count, first, last), previous


def reindex(bag_dir: str | os.PathLike[str]) -> Path:
    """Rebuild ``metadata.yaml`` of a bag from its storage files, as ``ros2 bag reindex``
    does; returns its path. The storage files are those :func:`storage_files` finds (every
    ``<anything>_<N>.mcap``, ordered by ``N``), listed in ``relative_file_paths`` and
    ``files`` under their own names.

    A torn storage file (its writer was killed: no summary, maybe a partial last record) is
    first rewritten as a finished file of the same name holding its complete records, so
    that every reader opens it; its original bytes are moved to :func:`torn_dir`
    (``NAME.torn/`` beside the bag directory ``NAME``, under the file's name, or
    ``name.1``, ``name.2``... when an earlier one is there: never written over). The bag
    directory is left with its storage files and ``metadata.yaml`` only, and a second
    reindex finds nothing torn and moves nothing.

    Topics (merged by name across files), QoS and type hashes come from the channel
    records, counts and times from the messages (the bag's duration spans its first to its
    last message, as the writer's metadata does; ``ros2 bag reindex`` adds up the files'
    durations), ``custom_data`` and ``ros_distro`` from the last ``rosbag2`` metadata record
    of the last file that has them. A bag without messages gets the writer's empty values
    (see the module docstring; ``ros2 bag reindex`` writes the MCAP statistics' 0 there).
    """
    d = Path(bag_dir)
    if not d.is_dir():
        raise ValueError("not a bag directory")
    # what would make it fail after it changed anything, or touch a bag of another storage
    why = replaceable(d / "metadata.yaml")
    if why is not None:
        raise ValueError(f"{why}; nothing changed")
    other = sorted(p.name for p in d.iterdir() if p.suffix in (".db3", ".sqlite3"))
    if other:
        raise ValueError(
            f"a sqlite3 bag ({', '.join(other[:3])}): reindex rebuilds MCAP bags only; "
            "nothing changed"
        )
    files = storage_files(d)
    if not files:
        unnumbered = sorted(p.name for p in d.glob("*.mcap"))
        raise ValueError(
            "no storage file <name>_<N>.mcap in it"
            + (f" ({', '.join(unnumbered)}: no _<N> index, not taken)" if unnumbered else "")
        )
    topics: dict[str, TopicStats] = {}
    per_file: list[FileStats] = []
    repairs: list[_Repair] = []
    custom: Mapping[str, str] = {}
    distro = None
    try:
        for src in files:
            info, previous = _scan(src, topics, repairs)
            per_file.append(info)
            custom = previous.get("custom_data") or custom
            distro = previous.get("ros_distro") or distro
        meta = bag_metadata(topics.values(), per_file, custom_data=custom, ros_distro=distro)
        for r in repairs:
            r.finish(meta["rosbag2_bagfile_information"])
        if repairs:
            keep = torn_dir(d)
            if os.path.lexists(keep) and not keep.is_dir():
                raise ValueError(
                    f"cannot keep the torn originals in {os.fspath(keep)!r}: not a directory"
                )
            keep.mkdir(exist_ok=True)
    except BaseException:
        for r in repairs:
            r.discard()
        raise
    for i, r in enumerate(repairs):
        try:
            _keep_original(r.src, keep)
            r.publish()
        except BaseException:
            for r2 in repairs[i:]:  # those not put in place yet: their copies removed
                r2.discard()
            raise
    return write_metadata_yaml(d, meta)


def _main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m flexride_ros.recording.rosbag2",
        description="Rebuild metadata.yaml of a bag from its MCAP storage files.",
    )
    ap.add_argument("command", choices=["reindex"])
    ap.add_argument("bag", help="bag directory holding its storage files <name>_<N>.mcap")
    a = ap.parse_args(argv)
    try:
        print(reindex(a.bag))
    except (OSError, ValueError) as e:
        print(f"error: bag {a.bag}: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(_main())
