"""MCAP recorder for the simulation: CDR-encoded ROS 2 messages, one set per step.

Per step ``k`` stamped ``t_ns`` (ns; the node passes the step's deadline on its ROS clock)
the recorder writes, with ``log_time`` and ``publish_time`` equal to ``t_ns`` and
``sequence`` = ``k`` (by default, or the ``topics`` selected among these and
:data:`EXTRA_TOPICS`; names as in :data:`TOPIC_TYPES` or the fully qualified ``topic_names``
given):

=============  ==============================  =========================================
topic          type                            content
=============  ==============================  =========================================
road/front     std_msgs/msg/Float64            front road elevation as used (m)
road/rear      std_msgs/msg/Float64            rear road elevation as used (m)
bounce         std_msgs/msg/Float64            CG bounce (m)
pitch          std_msgs/msg/Float64            pitch (rad, REP 103, nose down positive)
state          sensor_msgs/msg/JointState      names bounce, pitch, eta_1..; position,
                                               velocity (m, rad, modal; /s). Velocities
                                               missing from the outputs are NaN.
deflection     std_msgs/msg/Float64MultiArray  bending deflection v at the stations (m),
                                               layout dim "station" (size S, stride S)
=============  ==============================  =========================================

With ``actuator_topics=True`` (models with actuator inputs) two more channels,
``actuator/front`` and ``actuator/rear`` (std_msgs/msg/Float64, N, positive pushing the body
up), hold the actuator forces each step used (``forces`` of :meth:`McapRecorder.record_step`).

Selected with ``topics``: the per-step :data:`EXTRA_TOPICS` (``body_acceleration``,
``road/used``, ``/clock``, ``body_velocity``) and the :data:`MESSAGE_TOPICS`
(``beam_marker``, ``comfort``, ``/diagnostics``, ``/rosout``, ``/parameter_events``: not
one per step; the caller hands their serialized bytes to :meth:`McapRecorder.record_message`).

The file uses profile ``ros2``, ``ros2msg`` schemas holding the complete concatenated
definition (as ``ros2 bag record`` writes them), lz4 (or zstd) compressed chunks with
message indexes, and a summary with chunk indexes written by :meth:`McapRecorder.close`;
the ``rosbag2`` metadata record (at open and at close, as rosbag2 writes it) and channel
metadata of :mod:`.rosbag2`; with ``bag=True``
a rosbag2 bag directory (``NAME/NAME_0.mcap`` + ``metadata.yaml``).
Every ``flush_interval_s`` of wall time the open chunk is closed and written to the OS,
so a killed process leaves a file that a stream reader reads up to the last flush
(see :func:`~flexride_ros.recording.mcap_reader.read_messages`).

The per-step payloads come from :class:`~flexride_ros.recording.step_messages.StepEncoder`
(precomputed fixed layouts; the topic tables live there too).
``mcap`` is imported lazily so that this module imports without it.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .cdr import CdrLayouts
from .mcap_prefix import complete_prefix_length
from .mcap_reader import read_messages
from .paths import NOFOLLOW
from .ros2msg import ros2msg_definition
from .step_messages import (
    ACTUATOR_TOPICS,
    EXTRA_TOPICS,
    MESSAGE_TOPICS,
    TOPIC_TYPES,
    StepEncoder,
    known_topics,
)

__all__ = [
    "RecordingError",
    "McapRecorder",
    "ros2msg_definition",
    "read_messages",
    "complete_prefix_length",
    "TOPIC_TYPES",
    "ACTUATOR_TOPICS",
    "EXTRA_TOPICS",
    "MESSAGE_TOPICS",
    "CdrLayouts",
]


class RecordingError(RuntimeError):
    """A recording (MCAP or rerun) cannot be written; the message names the path."""


# ---------------------------------------------------------------------------
# Recorder
# ---------------------------------------------------------------------------


def _as_str_dict(name: str, d: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata values are strings; anything else is stored as JSON."""
    out = {}
    for k, v in d.items():
        if isinstance(v, str):
            out[str(k)] = v
        else:
            if isinstance(v, np.ndarray):
                v = v.tolist()
            try:
                out[str(k)] = json.dumps(v)
            except TypeError as e:
                raise ValueError(
                    f"metadata {name!r} key {k!r}: value not JSON-serializable"
                ) from e
    return out


def _select_topics(
    known: Mapping[str, str],
    names_given: Mapping[str, str],
    qos: Mapping[str, Any],
    topics: Sequence[str] | None,
) -> list[str]:
    """The keys to record, in the order of ``known`` (default: the per-step
    :data:`TOPIC_TYPES` / :data:`ACTUATOR_TOPICS`). Raises ValueError for an unknown key."""
    for key in list(names_given) + list(qos) + list(topics or []):
        if key not in known:
            raise ValueError(f"unknown recorded topic {key!r} (known: {', '.join(known)})")
    default = [k for k in known if k not in EXTRA_TOPICS and k not in MESSAGE_TOPICS]
    return [k for k in known if (k in default if topics is None else k in set(topics))]


def _topic_stats(
    known: Mapping[str, str],
    selected: Sequence[str],
    names_given: Mapping[str, str],
    qos: Mapping[str, Any],
    topic_prefix: str,
) -> dict[str, Any]:
    """``{key: rosbag2.TopicStats}`` of the selected topics: name, type, offered QoS, hash."""
    from . import rosbag2

    stats: dict[str, Any] = {}
    for key in selected:
        q = qos.get(key, rosbag2.DEFAULT_QOS)
        default_name = key if key.startswith("/") else topic_prefix + key
        stats[key] = rosbag2.TopicStats(
            names_given.get(key, default_name),
            known[key],
            [q] if isinstance(q, Mapping) else list(q),
            rosbag2.type_description_hash(known[key]),
        )
    return stats


def _pick_compression(mw: Any, compression: str) -> Any:
    """The mcap writer's compression type for ``compression`` (auto: zstd, else lz4, else none)."""
    ct = mw.CompressionType
    have = {"zstd": mw.zstandard is not None, "lz4": mw.lz4 is not None, "none": True}
    if compression == "auto":
        compression = next(c for c in ("zstd", "lz4", "none") if have[c])
    if compression not in have:
        raise ValueError(f"compression must be auto, zstd, lz4 or none, got {compression!r}")
    if not have[compression]:
        raise ValueError(f"compression {compression!r} is not available (package missing)")
    return {"zstd": ct.ZSTD, "lz4": ct.LZ4, "none": ct.NONE}[compression]


def _library_name(mw: Any) -> str:
    """The MCAP header's ``library``: the mcap writer, this package, mcap_ros2 if installed."""
    try:
        from mcap_ros2 import __version__ as ros2_ver
    except ImportError:  # mcap_ros2 is only needed for reading back
        ros2_ver = None
    library = f"{mw.LIBRARY_IDENTIFIER} flexride_ros"
    if ros2_ver:
        library += f" mcap-ros2-support/{ros2_ver}"
    return library


def _channel_metadata(st: Any) -> dict[str, str]:
    from .rosbag2 import qos_yaml

    return {"offered_qos_profiles": qos_yaml(st.qos), "topic_type_hash": st.type_hash}


def _register_channels(writer: Any, stats: Mapping[str, Any]) -> dict[str, int]:
    """Register one ``ros2msg`` schema per type and one ``cdr`` channel per topic:
    ``{key: channel id}``."""
    channels: dict[str, int] = {}
    schema_ids: dict[str, int] = {}
    for key, st in stats.items():
        if st.type not in schema_ids:
            schema_ids[st.type] = writer.register_schema(
                st.type, "ros2msg", ros2msg_definition(st.type).encode()
            )
        channels[key] = writer.register_channel(
            st.name, "cdr", schema_ids[st.type], _channel_metadata(st)
        )
    return channels


def _rewrite_unchunked(
    f: Any, library: str, stats: Mapping[str, Any], metadata: Sequence[tuple[str, dict[str, str]]]
) -> Any:
    """A recording without messages (none at all: no step, or steps but no per-step
    channel selected and no message given): the mcap writer drops a chunk without
    messages, and the schema and channel records with it; write them again outside
    chunks, with the ``metadata`` records written so far, into ``f``. Returns the writer
    (not finished)."""
    import mcap.writer as mw

    f.seek(0)
    f.truncate()
    w = mw.Writer(f, use_chunking=False, index_types=mw.IndexType.METADATA)
    w.start(profile="ros2", library=library)
    _register_channels(w, stats)
    for name, rec in metadata:
        w.add_metadata(name, rec)
    return w


def _recording_metadata(rec: "McapRecorder") -> dict[str, Any]:
    """The ``flexride.recording`` metadata record of ``rec``: names, stations, time base."""
    return {
        "output_names": list(rec.output_names),
        "dof_names": list(rec.dof_names),
        "station_positions_m": list(rec.station_positions),
        "joint_names": list(rec.joint_names),
        "missing_velocities": list(rec.missing_velocities),
        "deflection_layout": "std_msgs/Float64MultiArray data[i] = v(station_positions_m[i]) (m)",
        "rate_hz": rec.rate_hz,
        "time": "log_time = publish_time = header stamp = the step's stamp on the node's "
        "clock (ns); sequence = step index k; sim time = k / rate_hz (s); message "
        "topics (not one per step): log_time = publish_time = the latest step's stamp "
        "when published, sequence = their count",
        # every key named (a key not recorded may name a recorded topic: an alias)
        "topics": {**rec._names_given, **{k: st.name for k, st in rec._stats.items()}},
    }


class _FsyncThread:
    """``os.fsync`` of ``file`` in a daemon thread, on :meth:`request`: fsync can block for
    tens of ms, the stepping thread must not."""

    def __init__(self, file: Any) -> None:
        self._file = file
        self._event = threading.Event()
        self._stopped = False
        self._thread = threading.Thread(target=self._main, name="mcap-fsync", daemon=True)
        self._thread.start()

    def request(self) -> None:
        self._event.set()

    def stop(self) -> None:
        self._stopped = True
        self._event.set()
        self._thread.join(timeout=5.0)

    def _main(self) -> None:
        while True:
            self._event.wait()
            self._event.clear()
            if self._stopped:
                return
            try:
                os.fsync(self._file.fileno())
            except (OSError, ValueError):
                return  # reported by the next write, if any


def _write_bag_record(rec: "McapRecorder", at_open: bool = False) -> None:
    """The MCAP ``rosbag2`` metadata record of ``rec``, written as Jazzy's rosbag2 writes it:
    once at open (``SequentialWriter::open`` -> ``update_metadata``: no topics yet, no
    messages, starting time the largest time point) and once at close (the final metadata),
    so two records named ``rosbag2`` (pymcap-cli doctor's METADATA_NAME_DUPLICATE warning
    holds for rosbag2's own files too; readers take the last one)."""
    from .rosbag2 import opening_metadata, serialized_metadata

    inner = rec.bag_metadata()["rosbag2_bagfile_information"]
    if at_open:
        inner = opening_metadata(inner)
    record = {"serialized_metadata": serialized_metadata(inner)}
    rec._writer.add_metadata("rosbag2", record)
    if at_open:
        rec._metadata_written.append(("rosbag2", record))  # kept by _rewrite_unchunked


class McapRecorder:
    """Record every simulation step to an MCAP file (ROS 2 CDR, profile ``ros2``).

    The constructor stores and checks its arguments; :meth:`open` creates the file and writes
    the header, schemas, channels and metadata (``with McapRecorder(...) as rec`` opens it);
    :meth:`close` finishes it.

    Parameters
    ----------
    path : output ``.mcap`` file (created or truncated; parent directories are created).
    output_names : names of the model outputs, in the order of ``y`` passed to
        :meth:`record_step` (architecture.md output table).
    dof_names : generalized coordinate names (stored in the metadata).
    station_positions : deflection stations, m from the front end; their number must match
        the ``deflection_i`` outputs.
    metadata : ``{name: {key: value}}`` MCAP metadata records written at open (non-string
        values are stored as JSON, e.g. the parameters and model matrices).
    flush_interval_s : wall-time period (s) at which the open chunk is closed and handed
        to the OS (bounds the data lost if the process is killed). ``0`` disables.
    chunk_size : chunk size target (bytes of uncompressed records). The mcap writer keeps
        one chunk index in memory per chunk until the file is closed (it goes into the
        summary), so the chunk rate sets the memory growth of a long recording (figures in
        docs/measurements.md). Chunks are closed in the node's output process,
        never on the stepping thread.
    compression : ``"lz4"``, ``"zstd"``, ``"none"`` or ``"auto"`` (zstd, else lz4, else none).
    fsync : also ``os.fsync`` after each periodic flush (in a background thread so the
        caller never waits on the disk). A kill alone does not need it; a power loss does.
    frame_id : JointState header frame id.
    topic_prefix : prepended to every topic name not given in ``topic_names`` (e.g.
        ``"/"``); default relative names as in :data:`TOPIC_TYPES`.
    actuator_topics : also write :data:`ACTUATOR_TOPICS` (the ``forces`` of each step).
    bag : ``path`` names a rosbag2 bag directory ``NAME``: the recorder writes
        ``NAME/NAME_0.mcap`` and, when it closes, ``NAME/metadata.yaml``
        (:mod:`~flexride_ros.recording.rosbag2`). Without it ``path`` is one ``.mcap`` file
        that carries the same records inside (for Foxglove drag-and-drop).
    topic_names : ``{key: name}`` for keys of :data:`TOPIC_TYPES` / :data:`ACTUATOR_TOPICS`:
        the fully qualified name the node's publisher resolved (namespace, remaps), stored
        as is; a key not recorded may be named too (it resolves to a recorded topic's name,
        e.g. ``road/rear`` remapped to ``road/front``): it is listed in the
        ``flexride.recording`` ``topics`` for replays.
    qos : ``{key: profile or [profiles]}``: the publisher's offered QoS in
        :func:`~flexride_ros.recording.rosbag2.qos_profile` form (or its keyword
        arguments); default :data:`~flexride_ros.recording.rosbag2.DEFAULT_QOS`.
    topics : keys to record (default all); the others get no channel.
    rate_hz : step rate, stored in ``flexride.recording`` (sim time of step ``k`` =
        ``k / rate_hz``, ``k`` = the message ``sequence``).
    ros_distro : written to the bag metadata (default ``$ROS_DISTRO``, else ``jazzy``).

    Time: ``log_time``, ``publish_time`` and the JointState header stamp of each step are
    the ``t_ns`` given to :meth:`record_step` (the node passes the step's deadline on its
    ROS clock); the message ``sequence`` is the step index ``k`` since the start.
    The metadata ``flexride.parameters`` (if given) also goes into the bag's
    ``custom_data`` (JSON), so a bag converted to another storage keeps it.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        output_names: Sequence[str],
        dof_names: Sequence[str],
        station_positions: Sequence[float],
        metadata: Mapping[str, Mapping[str, Any]] | None = None,
        flush_interval_s: float = 0.5,
        chunk_size: int = 1024 * 1024,
        compression: str = "auto",
        fsync: bool = True,
        frame_id: str = "",
        topic_prefix: str = "",
        actuator_topics: bool = False,
        bag: bool = False,
        topic_names: Mapping[str, str] | None = None,
        qos: Mapping[str, Any] | None = None,
        topics: Sequence[str] | None = None,
        rate_hz: float | None = None,
        ros_distro: str | None = None,
    ) -> None:
        from .rosbag2 import bag_file_name

        self.bag_dir = str(path) if bag else None
        self.path = (
            os.path.join(self.bag_dir, bag_file_name(self.bag_dir)) if self.bag_dir else str(path)
        )
        self.output_names = list(output_names)
        self.dof_names = list(dof_names)
        self.rate_hz = rate_hz
        self.actuator_topics = bool(actuator_topics)
        self._metadata = dict(metadata or {})
        self._chunk_size = int(chunk_size)
        self._compression = compression
        self._ros_distro = ros_distro
        self._flush_interval = float(flush_interval_s)
        self._do_fsync = bool(fsync)
        self._closed = False
        self._failed = False
        self._file: Any = None
        self._writer: Any = None
        self._fsync: _FsyncThread | None = None
        self._channels: dict[str, int] = {}
        #: keys of the channels written by :meth:`record_message` -> [channel id, next sequence]
        self._msg_ch: dict[str, list[int]] = {}
        self._metadata_written: list[tuple[str, dict[str, str]]] = []
        self.steps = 0
        self.first_t_ns: int | None = None  # stamps of the first / last recorded step (ns)
        self.last_t_ns: int | None = None
        self.last_flush_t_ns: int | None = None  # stamp of the last message handed to the OS

        known = known_topics(self.actuator_topics)
        self._names_given = dict(topic_names or {})
        selected = _select_topics(known, self._names_given, qos or {}, topics)
        self._encoder = StepEncoder(
            self.output_names, station_positions, selected, frame_id=frame_id, rate_hz=rate_hz
        )
        self.joint_names = self._encoder.joint_names
        self.station_positions = self._encoder.station_positions
        self.missing_velocities = self._encoder.missing_velocities
        self._stats = _topic_stats(known, selected, self._names_given, qos or {}, topic_prefix)
        self._parameters = dict(self._metadata.get("flexride.parameters", {}))

    def open(self) -> "McapRecorder":
        """Create the file and write the header, schemas, channels and metadata records;
        start the fsync thread. Returns the recorder.

        Raises :class:`RecordingError` naming the path if the file cannot be created or
        written (or ``mcap`` is not installed), ValueError for an unavailable compression.
        """
        if self._writer is not None or self._closed:
            raise RecordingError(f"MCAP recording {self.path!r} was opened already")
        try:
            import mcap.writer as mw
        except ImportError as e:  # pragma: no cover - depends on the install
            raise RecordingError(
                f"cannot record {self.path!r}: the 'mcap' package is not installed"
            ) from e
        comp = _pick_compression(mw, self._compression)
        self._open_file()
        try:
            self._start_writer(mw, comp)
        except OSError as e:
            raise self._write_failed(e) from e
        self._msg_ch = {k: [self._channels[k], 0] for k in MESSAGE_TOPICS if k in self._channels}
        self._next_flush = time.monotonic() + self._flush_interval
        if self._do_fsync:
            self._fsync = _FsyncThread(self._file)
        return self

    def _open_file(self) -> None:
        try:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            if self.bag_dir is not None:  # a stale one would describe another recording
                Path(self.bag_dir, "metadata.yaml").unlink(missing_ok=True)
            # unbuffered-ish: the writer batches whole records itself
            # never through a link: the node has created the file itself (paths.claim_new_file)
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | NOFOLLOW, 0o666)
            self._file = open(fd, "wb", buffering=256 * 1024)
        except OSError as e:
            raise RecordingError(
                f"cannot open MCAP recording {self.path!r}: {e.strerror or e}"
            ) from e

    def _start_writer(self, mw: Any, comp: Any) -> None:
        """Header, schemas, channels, the opening ``rosbag2`` record and the metadata."""
        # no attachments: an empty attachment index group would get a SummaryOffset
        # pointing at nothing (what rosbag2's C++ writer never writes)
        index_types = mw.IndexType.CHUNK | mw.IndexType.MESSAGE | mw.IndexType.METADATA
        self._library = _library_name(mw)
        self._writer = mw.Writer(
            self._file, chunk_size=self._chunk_size, compression=comp, index_types=index_types
        )
        self._writer.start(profile="ros2", library=self._library)
        self._channels = _register_channels(self._writer, self._stats)
        _write_bag_record(self, at_open=True)
        self.add_metadata("flexride.recording", _recording_metadata(self))
        for name, d in self._metadata.items():
            self.add_metadata(name, d)
        self._writer.flush()

    # -- writing -------------------------------------------------------------

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Write an MCAP metadata record (values not ``str`` are stored as JSON)."""
        self._check_open()
        try:
            rec = _as_str_dict(name, data)
            self._writer.add_metadata(name, rec)
            self._metadata_written.append((name, rec))
        except OSError as e:
            raise self._write_failed(e) from e

    def record_step(
        self,
        t_ns: int,
        front: float,
        rear: float,
        y: np.ndarray,
        forces: Sequence[float] | None = None,
    ) -> None:
        """Record one step: road inputs as used (m) and outputs ``y``, stamped ``t_ns`` (ns).

        ``forces`` = ``(front, rear)`` actuator forces (N) as used, written when the recorder
        was opened with ``actuator_topics=True`` (0 if not given).

        ``t_ns`` should increase from call to call. Raises :class:`RecordingError` on an
        I/O error (the recorder is then unusable; :meth:`close` still releases the file).
        """
        if self._closed or self._writer is None:
            self._check_open()
        payloads = self._encoder.encode(t_ns, front, rear, y, forces)
        ch = self._channels
        seq = self.steps
        add = self._writer.add_message
        try:
            for key, data in payloads:
                add(ch[key], t_ns, data, t_ns, seq)
            self.steps = seq + 1
            if self.first_t_ns is None:
                self.first_t_ns = t_ns
            self.last_t_ns = t_ns
            if self._flush_interval > 0 and time.monotonic() >= self._next_flush:
                self._periodic_flush(t_ns)
        except OSError as e:
            raise self._write_failed(e) from e

    @property
    def message_topics(self) -> tuple[str, ...]:
        """The keys of :data:`MESSAGE_TOPICS` this recorder writes (:meth:`record_message`)."""
        return tuple(k for k in MESSAGE_TOPICS if k in self._stats)

    @property
    def messages_written(self) -> int:
        """Messages written so far: one per step on each per-step channel, plus those given
        to :meth:`record_message`."""
        per_step = len(self._channels) - len(self._msg_ch)
        return self.steps * per_step + sum(n for _, n in self._msg_ch.values())

    def record_message(self, key: str, t_ns: int, data: bytes) -> None:
        """Write one message of ``key`` (a selected key of :data:`MESSAGE_TOPICS`): ``data`` is
        its serialized CDR exactly as published, ``t_ns`` its ``log_time`` = ``publish_time``
        (ns on the node's ROS clock); ``sequence`` counts that channel's messages.

        Raises ValueError for a key that has no channel here, :class:`RecordingError` on an
        I/O error (as :meth:`record_step`)."""
        if self._closed or self._writer is None:
            self._check_open()
        ch = self._msg_ch.get(key)
        if ch is None:
            raise ValueError(
                f"no recorded channel {key!r} (recording: {', '.join(self._msg_ch) or 'none'})"
            )
        try:
            self._writer.add_message(ch[0], t_ns, data, t_ns, ch[1])
            ch[1] += 1
            self._stats[key].add(t_ns)
            if self._flush_interval > 0 and time.monotonic() >= self._next_flush:
                self._periodic_flush(self.last_t_ns if self.last_t_ns is not None else t_ns)
        except OSError as e:
            raise self._write_failed(e) from e

    def _periodic_flush(self, t_ns: int) -> None:
        self._writer.flush()  # closes the chunk and writes it to the OS
        self.last_flush_t_ns = t_ns
        self._next_flush = time.monotonic() + self._flush_interval
        if self._fsync is not None:
            self._fsync.request()

    def flush(self) -> None:
        """Close the current chunk and hand everything written so far to the OS now."""
        self._check_open()
        try:
            self._writer.flush()
            self._file.flush()
        except OSError as e:
            raise self._write_failed(e) from e

    # -- lifecycle -----------------------------------------------------------

    def _check_open(self) -> None:
        if self._failed:
            raise RecordingError(f"MCAP recording {self.path!r} failed earlier and is closed")
        if self._closed:
            raise RecordingError(f"MCAP recording {self.path!r} is closed")
        if self._writer is None:
            raise RecordingError(f"MCAP recording {self.path!r} is not open (call open())")

    def _stop_fsync_thread(self) -> None:
        t, self._fsync = self._fsync, None
        if t is not None:
            self._closed = True
            t.stop()

    def _write_failed(self, e: OSError) -> RecordingError:
        """Release the file after a write error; the error to raise."""
        self._fail()
        return RecordingError(f"cannot write MCAP recording {self.path!r}: {e.strerror or e}")

    def _fail(self) -> None:
        """Release the file after an I/O error without trying to finish it."""
        self._failed = True
        self._stop_fsync_thread()
        self._closed = True
        f, self._file = self._file, None
        if f is not None:
            try:
                f.close()
            except OSError:
                pass

    @property
    def closed(self) -> bool:
        return self._closed

    def bag_metadata(self) -> dict[str, Any]:
        """``{"rosbag2_bagfile_information": ...}`` of what was written so far (a per-step
        topic has one message per step, at the step's stamp; a :data:`MESSAGE_TOPICS` one
        those given to :meth:`record_message`)."""
        from . import rosbag2

        for key, st in self._stats.items():
            if key not in MESSAGE_TOPICS:
                st.count, st.first_ns, st.last_ns = self.steps, self.first_t_ns, self.last_t_ns
        custom = (
            {"flexride.parameters": json.dumps(self._parameters, sort_keys=True)}
            if self._parameters
            else {}
        )
        return rosbag2.bag_metadata(
            self._stats.values(),
            os.path.basename(self.path),
            custom_data=custom,
            ros_distro=self._ros_distro,
        )

    def close(self) -> None:
        """Finish the file (last chunk, summary, chunk and metadata indexes, footer). Idempotent.

        Raises :class:`RecordingError` if the finish fails (e.g. disk full); a recorder that
        already failed, or was never opened, closes silently.
        """
        if self._closed:
            return
        if self._writer is None:  # never opened, or its file could not be created
            self._closed = True
            return
        self._stop_fsync_thread()
        self._closed = True
        f, self._file = self._file, None
        try:
            if self.messages_written == 0:
                self._writer = _rewrite_unchunked(
                    f, self._library, self._stats, self._metadata_written
                )
            _write_bag_record(self)
            self._writer.finish()
            f.flush()
            os.fsync(f.fileno())
        except OSError as e:
            self._failed = True
            raise RecordingError(
                f"cannot finish MCAP recording {self.path!r}: {e.strerror or e}"
            ) from e
        finally:
            try:
                f.close()
            except OSError:
                pass
        if self.bag_dir is not None:
            from .rosbag2 import write_metadata_yaml

            try:
                write_metadata_yaml(self.bag_dir, self.bag_metadata())
            except OSError as e:
                self._failed = True
                raise RecordingError(
                    f"cannot write {os.path.join(self.bag_dir, 'metadata.yaml')!r}: "
                    f"{e.strerror or e}"
                ) from e

    def __enter__(self) -> "McapRecorder":
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # best effort: a forgotten recorder still finishes its file
        try:
            if not self._closed and self._writer is not None:
                self.close()
        except Exception:
            pass
