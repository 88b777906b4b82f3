"""The signal ``flexride comfort --in FILE --column NAME`` evaluates, from any file it accepts.

Inputs (chosen by the path):

* ``.csv`` / ``.npz`` tables with a ``time`` column: read by
  :func:`flexride_ros.studies.read_uniform_signal` (unchanged rules and messages).
* ``.parquet`` tables (``flexride simulate --out x.parquet``), read with pyarrow: the same
  rules (a ``time`` column in s, uniform sampling, finite values, names case-insensitive).
* A recorded run of the sim node: a rosbag2 bag directory (``metadata.yaml``), a ``.mcap`` or
  a ``.db3`` file, read with ``rosbags`` (no ROS needed). The columns are the points of the
  ``body_acceleration`` topic (``std_msgs/Float64MultiArray``, ``[cg, seat_0, ..]``), named as
  the solver's outputs: ``accel_cg``, ``accel_seat_0``, ... (m/s^2). The topic is matched as
  ``/body_acceleration`` or ``/<namespace>/body_acceleration``. Time is each message's
  ``log_time``: the node stamps step ``k`` at its deadline ``t_0 + k / rate_hz``, so a complete
  recording is uniform to the nanosecond; a missing or repeated step is an error.
  :func:`recorded_comfort` reads the node's own running figure, the last ``comfort`` message.

Every failure is a :class:`flexride_ros.studies.support.StudyError` whose text is one line
naming the file (the CLI prints it and exits 2).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexride_ros.recording.bag_reader import is_bag
from flexride_ros.solver.comfort import comfort_metrics, weighting_names
from flexride_ros.studies.support import StudyError
from flexride_ros.studies.toolkit import read_uniform_signal, uniform_rate_hz

__all__ = [
    "read_signal",
    "comfort_of_input",
    "BAG_TOPIC",
    "COMFORT_TOPIC",
    "bag_columns",
    "RecordedComfort",
    "recorded_comfort",
]

#: the recorded topic whose points are the bag's comfort columns
BAG_TOPIC = "body_acceleration"
#: the node's running ISO 2631-1 meter of accel_cg: Float64MultiArray [a_w, mtvv, vdv]
COMFORT_TOPIC = "comfort"

# a uniform table: every step within this fraction of the mean step (as read_uniform_signal)
_REL_TOL = 1e-6
# recordings: log_time is integer ns, so a step of 1/rate_hz s is rounded by up to 0.5 ns
_STAMP_TOL_NS = 1.0


def _error(message: str):
    return StudyError(message)


def _is_bag(p: Path) -> bool:
    return is_bag(p)


def _uniform(
    path: Path, t: np.ndarray, y: np.ndarray, column: str, abs_tol_s: float = 0.0
) -> float:
    """Check ``t`` (s) is strictly increasing and uniform, ``y`` finite; return the rate in Hz."""
    return uniform_rate_hz(path, t, y, column, rel_tol=_REL_TOL, abs_tol_s=abs_tol_s)


def _read_parquet(p: Path, column: str) -> tuple[float, np.ndarray]:
    import pyarrow.parquet as pq

    try:
        names = pq.read_schema(p).names
    except Exception as exc:  # noqa: BLE001 - pyarrow raises assorted errors on damaged files
        raise _error(
            f"{p}: cannot read Parquet ({type(exc).__name__}: {' '.join(str(exc).split())})"
        ) from None
    lower = {n.lower(): n for n in names}
    if "time" not in lower:
        raise _error(f"{p}: no 'time' column (columns: {', '.join(names)})")
    if column.lower() not in lower:
        raise _error(f"{p}: no column {column!r} (columns: {', '.join(names)})")
    try:
        table = pq.read_table(p, columns=[lower["time"], lower[column.lower()]])
        t = np.asarray(table.column(0).to_numpy(), dtype=float)
        y = np.asarray(table.column(1).to_numpy(), dtype=float)
    except Exception as exc:  # noqa: BLE001
        raise _error(
            f"{p}: cannot read columns time, {column} ({type(exc).__name__}: "
            f"{' '.join(str(exc).split())})"
        ) from None
    return _uniform(p, t, y, column), y


def bag_columns(points: int) -> list[str]:
    """Column names of a ``body_acceleration`` message with ``points`` values: accel_cg,
    accel_seat_<i>."""
    return ["accel_cg"] + [f"accel_seat_{i}" for i in range(points - 1)]


def _pick_topic(p: Path, topics: dict[str, str], name: str = BAG_TOPIC) -> str:
    exact = "/" + name
    if exact in topics:
        return exact
    ends = [t for t in topics if t.endswith("/" + name)]
    if len(ends) == 1:
        return ends[0]
    have = ", ".join(sorted(topics)) or "none"
    why = "several topics" if ends else "no topic"
    raise _error(
        f"{p}: {why} named {exact} (or /<namespace>/{name}); topics in the recording: {have}"
    )


def _read_bag(p: Path, column: str) -> tuple[float, np.ndarray]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    stamps: list[int] = []
    rows: list[np.ndarray] = []
    try:
        with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            topic = _pick_topic(p, topics)
            if topics[topic] != "std_msgs/msg/Float64MultiArray":
                raise _error(
                    f"{p}: topic {topic} has type {topics[topic]}, "
                    "expected std_msgs/msg/Float64MultiArray"
                )
            conns = [c for c in reader.connections if c.topic == topic]
            for conn, t_ns, raw in reader.messages(connections=conns):
                stamps.append(int(t_ns))
                rows.append(np.asarray(reader.deserialize(raw, conn.msgtype).data, dtype=float))
    except Exception as exc:  # noqa: BLE001 - rosbags raises assorted errors on damaged input
        if isinstance(exc, StudyError):
            raise
        raise _error(
            f"{p}: cannot read the recording ({type(exc).__name__}: {' '.join(str(exc).split())})"
        ) from None
    if len(rows) < 2:
        raise _error(f"{p}: topic {topic} has {len(rows)} messages, need at least 2")
    sizes = {r.size for r in rows}
    if len(sizes) != 1:
        raise _error(
            f"{p}: topic {topic}: messages of different lengths "
            f"({', '.join(map(str, sorted(sizes)))})"
        )
    names = bag_columns(sizes.pop())
    if column.lower() not in names:
        raise _error(f"{p}: no column {column!r} (columns from {topic}: {', '.join(names)})")
    ns = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(ns, kind="stable")
    t = (ns[order] - ns[order[0]]) / 1e9
    y = np.stack(rows)[order, names.index(column.lower())]
    return _uniform(p, t, y, column, abs_tol_s=_STAMP_TOL_NS * 1e-9), y


@dataclass(frozen=True)
class RecordedComfort:
    """The last message of a recording's ``comfort`` topic: the node's running meter of
    ``accel_cg`` from its first step (a_w, MTVV in m/s^2, VDV in m/s^1.75), ``time_s`` its
    ``log_time`` from the first ``body_acceleration`` message (the value lags that stamp by the
    output process's latency, a few tens of ms), ``messages`` how many the topic holds."""

    a_w: float
    mtvv: float
    vdv: float
    time_s: float
    messages: int


def recorded_comfort(path: str | os.PathLike[str]) -> RecordedComfort | None:
    """The node's own ``comfort`` figure in a recording (see :class:`RecordedComfort`); None if
    the recording has no such topic or no message on it, or is not a recording."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if p.suffix.lower() in (".csv", ".npz", ".parquet") or not p.exists() or not _is_bag(p):
        return None
    try:
        with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            try:
                topic = _pick_topic(p, topics, COMFORT_TOPIC)
                accel = _pick_topic(p, topics, BAG_TOPIC)
            except Exception:  # noqa: BLE001 - no such topic: nothing to report
                return None
            if topics[topic] != "std_msgs/msg/Float64MultiArray":
                return None
            first, last, count = None, None, 0
            for conn, t_ns, raw in reader.messages(
                connections=[c for c in reader.connections if c.topic in (topic, accel)]
            ):
                if conn.topic == accel:
                    first = t_ns if first is None else min(first, t_ns)
                else:
                    count += 1
                    last = (t_ns, reader.deserialize(raw, conn.msgtype).data)
    except Exception:  # noqa: BLE001 - an unreadable recording is reported by read_signal
        return None
    if last is None or len(last[1]) < 3:
        return None
    t_ns, (a_w, mtvv, vdv) = last[0], last[1][:3]
    return RecordedComfort(
        float(a_w), float(mtvv), float(vdv), (t_ns - (first or t_ns)) / 1e9, count
    )


def read_signal(path: str | os.PathLike[str], column: str) -> tuple[float, np.ndarray]:
    """``(fs_hz, values)`` of ``column`` in ``path`` (see the module docstring for the inputs)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in (".csv", ".npz"):
        fs, _t, y = read_uniform_signal(p, column)
        return fs, y
    if not p.exists():
        raise _error(f"{p}: file not found")
    if suffix == ".parquet":
        return _read_parquet(p, column)
    if _is_bag(p):
        return _read_bag(p, column)
    raise _error(
        f"{p}: unsupported input (expected .csv, .npz, .parquet, or a recording: "
        "a rosbag2 bag directory, .mcap or .db3)"
    )


def comfort_of_input(
    path: str | os.PathLike[str],
    column: str,
    weighting: str = "Wk",
    *,
    discard_s: float = 0.0,
    integration_s: float = 1.0,
):
    """ISO 2631-1 metrics (:func:`flexride_ros.solver.comfort.comfort_metrics`) of ``column``
    in ``path``."""
    names = {n.lower(): n for n in weighting_names()}
    if weighting.lower() not in names:
        raise _error(
            f"--weighting must be one of {', '.join(weighting_names())}, got {weighting!r}"
        )
    fs, y = read_signal(path, column)
    try:
        return comfort_metrics(
            y, fs, names[weighting.lower()], discard_s=discard_s, integration_s=integration_s
        )
    except ValueError as exc:
        raise _error(f"{path}: {exc}") from None
