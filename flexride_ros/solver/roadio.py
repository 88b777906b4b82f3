"""Road and result files: ``.csv``, ``.npz`` and ROS 2 ``.mcap``.

Road files hold a time-domain road input ``(time, front, rear)``: time in s,
front and rear road elevations under the front and rear spring in m (up
positive). Result files (``flexride simulate --out``, ``flexride road --out``)
are plain named columns.

File formats
------------
CSV
    The first line that is not blank and not a comment is the header: comma
    separated column names (case-insensitive, surrounding blanks ignored).
    ``#`` starts a comment anywhere on a line. Road files need the columns
    ``time, front, rear`` in any order; further columns are allowed and ignored.
    Line numbers in error messages are 1-based physical lines of the file.
    UTF-8, a leading byte-order mark ignored. Cells are ASCII decimal numbers
    (``nan``/``inf`` parse, and road files refuse them as non-finite); ``1_0`` is
    non-numeric.
NPZ
    ``numpy.savez`` archive with 1-D float arrays ``time, front, rear``
    (road files) or any equal-length 1-D arrays (result tables).
MCAP
    ROS 2 MCAP (CDR) with ``std_msgs/msg/Float64`` messages on a front and a
    rear topic (default ``road/front`` and ``road/rear``; a leading ``/`` is
    ignored when matching, so ``/road/front`` matches too). Time is the message
    ``log_time`` (ns) relative to the first message on either topic. The two
    topics are merged onto the union of their time stamps by **linear
    interpolation** of each topic (held constant before its first and after its
    last message), so topics published at identical stamps are reproduced
    exactly.

All time axes must be strictly increasing (any spacing) and all values finite.
Every problem raises :class:`RoadFileError` with a one-line message naming the
file and the line/column, array index or topic.

This module is part of the pure solver package: it never imports ROS; ``mcap``
and ``mcap_ros2`` are imported lazily inside the MCAP reader.
"""

from __future__ import annotations

import io
import os
import stat
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Callable, ClassVar, Mapping

import numpy as np

from .checks import ValidationError, check_road_values
from .names import NamedColumns

__all__ = [
    "RoadFileError",
    "RoadTable",
    "read_road_file",
    "read_profile_csv",
    "resample",
    "write_table",
    "read_table",
]

ROAD_COLUMNS = ("time", "front", "rear")
FLOAT64_TYPE = "std_msgs/msg/Float64"


class RoadFileError(ValueError):
    """Bad road/result file; the message is one line naming the file and location."""

    def __init__(self, message: str) -> None:
        # One line, whatever the wrapped library said.
        super().__init__(" ".join(str(message).split()))


@dataclass(frozen=True)
class RoadTable(NamedColumns):
    """Time-domain road input.

    Attributes:
        time: (N,) s, strictly increasing, N >= 2.
        front: (N,) m, road elevation under the front spring.
        rear: (N,) m, road elevation under the rear spring.

    ``table["front"]`` / ``table.get(name)`` also give the columns by name (``ROAD_COLUMNS``).
    """

    time: np.ndarray
    front: np.ndarray
    rear: np.ndarray

    names: ClassVar[tuple[str, ...]] = ROAD_COLUMNS
    _name_kind = "road column"

    def _column(self, i: int) -> np.ndarray:
        return getattr(self, ROAD_COLUMNS[i])

    @property
    def u(self) -> np.ndarray:
        """(N, 2) array ``[front, rear]`` in m."""
        return np.column_stack([self.front, self.rear])


def _check_file(path: Path) -> None:
    """Raise RoadFileError unless ``path`` names an existing regular file.

    A directory gives a clear message instead of a library error, and a fifo or a
    device is refused instead of blocking the reader forever.
    """
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise RoadFileError(f"{path}: file not found") from None
    except OSError as exc:
        raise RoadFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:  # e.g. an embedded NUL byte
        raise RoadFileError(f"{os.fspath(path)!r}: invalid file path ({exc})") from None
    if stat.S_ISDIR(mode):
        raise RoadFileError(f"{path}: is a directory, not a file")
    if not stat.S_ISREG(mode):
        raise RoadFileError(f"{path}: not a regular file (fifo, socket or device)")


# ---------------------------------------------------------------- CSV parsing


def _csv_float(cell: str) -> float:
    """One CSV number: ``float()`` syntax (decimal, exponent, nan/inf) without the two
    Python extensions no CSV writer means: digit-group underscores (``1_0`` would read
    as 10) and non-ASCII digits (``'\u0661\u0662'`` would read as 12)."""
    if "_" in cell or not cell.isascii():
        raise ValueError(cell)
    return float(cell)


def _parse_csv(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Parse a numeric CSV with a header.

    Returns:
        names: lower-cased column names in file order.
        data: (rows, columns) float array.
        lines: (rows,) 1-based physical line number of each data row.
    """
    _check_file(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a leading UTF-8 BOM is not the header
    except FileNotFoundError:
        raise RoadFileError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RoadFileError(f"{path}: cannot read ({exc})") from None
    names: list[str] | None = None
    header_line = 0
    rows: list[list[float]] = []
    lines: list[int] = []
    # read_text already turned \r\n and \r into \n; str.splitlines() would also split on
    # \v, \f, \x1c-\x1e, \x85, \u2028 ... and so miscount the physical lines.
    for lineno, raw in enumerate(text.split("\n"), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f.strip() for f in line.split(",")]
        if names is None:
            names = [f.lower() for f in fields]
            header_line = lineno
            for col, name in enumerate(names, start=1):
                if not name:
                    raise RoadFileError(
                        f"{path}: line {lineno}, column {col}: empty column name in header"
                    )
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise RoadFileError(
                    f"{path}: line {lineno}: duplicate column name(s) {', '.join(dup)} in header"
                )
            continue
        if len(fields) != len(names):
            raise RoadFileError(
                f"{path}: line {lineno}: expected {len(names)} fields "
                f"(header at line {header_line}), got {len(fields)}"
            )
        row = []
        for col, (name, cell) in enumerate(zip(names, fields), start=1):
            try:
                row.append(_csv_float(cell))
            except ValueError:
                raise RoadFileError(
                    f"{path}: line {lineno}, column {col} ({name}): non-numeric value {cell!r}"
                ) from None
        rows.append(row)
        lines.append(lineno)
    if names is None:
        raise RoadFileError(f"{path}: empty file (no header line)")
    data = np.array(rows, dtype=float).reshape(len(rows), len(names))
    return names, data, np.array(lines, dtype=int)


def _select_columns(
    path: Path, names: list[str], data: np.ndarray, wanted: tuple[str, ...]
) -> list[np.ndarray]:
    missing = [w for w in wanted if w not in names]
    if missing:
        raise RoadFileError(
            f"{path}: missing column(s) {', '.join(missing)} (header has: {', '.join(names)})"
        )
    return [data[:, names.index(w)] for w in wanted]


def _check_series(
    path: Path,
    axis: np.ndarray,
    columns: Mapping[str, np.ndarray],
    where: Callable[[int], str],
    axis_name: str = "time",
) -> None:
    """Check finiteness, length >= 2 and strictly increasing axis.

    ``where(i)`` formats the location of sample i (e.g. ``line 7``).
    """
    if axis.size == 0:
        raise RoadFileError(f"{path}: no data rows")
    if axis.size < 2:
        raise RoadFileError(f"{path}: need at least 2 samples, got {axis.size}")
    for name, values in {axis_name: axis, **columns}.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = int(bad[0])
            raise RoadFileError(
                f"{path}: {where(i)}, column {name}: non-finite value {float(values[i])!r}"
            )
    step = np.diff(axis)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise RoadFileError(
            f"{path}: {where(i)}: {axis_name} {float(axis[i])!r} is not greater than the "
            f"previous {axis_name} {float(axis[i - 1])!r} ({where(i - 1)}); "
            f"{axis_name} must be strictly increasing"
        )
    if not np.isfinite(axis[-1] - axis[0]):
        raise RoadFileError(
            f"{path}: {axis_name} spans {float(axis[0])!r} ({where(0)}) to {float(axis[-1])!r} "
            f"({where(axis.size - 1)}): the span overflows"
        )


def _line_locator(lines: np.ndarray):
    return lambda i: f"line {int(lines[i])}"


def _index_locator(i: int) -> str:
    return f"index {i}"


# ---------------------------------------------------------------- NPZ


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    _check_file(path)
    try:
        # Our own handle: np.load leaks the file it opened when the archive is not a zip.
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as archive:
            return {k: np.asarray(archive[k]) for k in archive.files}
    except FileNotFoundError:
        raise RoadFileError(f"{path}: file not found") from None
    except Exception as exc:  # zipfile / pickle / format errors: all mean "not a readable npz"
        raise RoadFileError(
            f"{path}: not a readable .npz archive ({type(exc).__name__}: {exc})"
        ) from None


def _npz_columns(
    path: Path, arrays: dict[str, np.ndarray], wanted: tuple[str, ...]
) -> list[np.ndarray]:
    missing = [w for w in wanted if w not in arrays]
    if missing:
        raise RoadFileError(
            f"{path}: missing array(s) {', '.join(missing)} "
            f"(archive has: {', '.join(sorted(arrays)) or 'nothing'})"
        )
    out = []
    n = None
    for w in wanted:
        a = arrays[w]
        if a.ndim != 1:
            raise RoadFileError(f"{path}: array {w} must be 1-D, has shape {a.shape}")
        if (
            a.dtype.kind not in "biuf"
        ):  # complex would silently lose its imaginary part; text, objects ...
            raise RoadFileError(f"{path}: array {w} is not real numeric (dtype {a.dtype})")
        a = a.astype(float)
        if n is not None and a.size != n:
            raise RoadFileError(f"{path}: array {w} has {a.size} elements, {wanted[0]} has {n}")
        n = a.size
        out.append(a)
    return out


# ---------------------------------------------------------------- MCAP


def _topic_key(topic: str) -> str:
    return topic.strip().lstrip("/")


def _check_stamps(
    path: Path, label: dict[str, str], stamps: dict[str, list[int]], topics_seen: set[str]
) -> None:
    """Refuse a wanted topic without messages or with log times not strictly increasing."""
    for which in ("front", "rear"):
        if not stamps[which]:
            have = ", ".join(sorted(topics_seen)) or "none"
            raise RoadFileError(
                f"{path}: topic {label[which]} ({which}) has no messages; "
                f"topics in the file: {have}"
            )
    for which in ("front", "rear"):
        ns = np.array(stamps[which], dtype=np.int64)
        bad = np.flatnonzero(np.diff(ns) <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            how = (
                "repeats the previous message's"
                if ns[i] == ns[i - 1]
                else f"is {(ns[i - 1] - ns[i]) / 1e9:.9g} s before the previous message's"
            )
            raise RoadFileError(
                f"{path}: topic {label[which]}, message {i} (in file order): "
                f"log_time {ns[i]} ns {how} "
                f"({ns[i - 1]} ns, message {i - 1}); log_time must be strictly increasing"
            )


def _read_mcap(path: Path, front_topic: str, rear_topic: str) -> RoadTable:
    """Read Float64 front/rear topics from a ROS 2 MCAP (see module docstring)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    wanted = {_topic_key(front_topic): "front", _topic_key(rear_topic): "rear"}
    if len(wanted) != 2:
        raise RoadFileError(f"{path}: front and rear topic are the same ({front_topic!r})")
    label = {"front": front_topic, "rear": rear_topic}
    stamps: dict[str, list[int]] = {"front": [], "rear": []}
    values: dict[str, list[float]] = {"front": [], "rear": []}
    topics_seen: set[str] = set()
    factory = DecoderFactory()  # caches one decoder per schema
    _check_file(path)
    try:
        if path.stat().st_size == 0:
            raise RoadFileError(f"{path}: empty file")
        with open(path, "rb") as stream:
            # CRC validation turns silent chunk corruption into an error.
            reader = make_reader(stream, validate_crcs=True)
            # Raw records in file order (a message out of log-time order is then named by its
            # own index, not by where sorting put it); only the wanted topics are decoded.
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                topics_seen.add(channel.topic)
                which = wanted.get(_topic_key(channel.topic))
                if which is None:
                    continue
                if (
                    schema is None
                    or schema.name != FLOAT64_TYPE
                    or channel.message_encoding != "cdr"
                ):
                    got = "no schema" if schema is None else f"schema {schema.name!r}"
                    raise RoadFileError(
                        f"{path}: topic {channel.topic}: {got} "
                        f"with encoding {channel.message_encoding!r}; "
                        f"expected {FLOAT64_TYPE} in cdr"
                    )
                decode = factory.decoder_for(channel.message_encoding, schema)
                if decode is None:
                    raise RoadFileError(
                        f"{path}: topic {channel.topic}: "
                        f"schema encoding {schema.encoding!r} is not ros2msg"
                    )
                stamps[which].append(int(message.log_time))
                values[which].append(float(decode(message.data).data))
    except RoadFileError:
        raise
    except FileNotFoundError:
        raise RoadFileError(f"{path}: file not found") from None
    except Exception as exc:  # noqa: BLE001
        # mcap raises a mix of its own, stdlib and decompressor errors on damaged input
        # (McapError, struct.error, OSError, zstd/lz4 errors ...): all mean a bad file.
        raise RoadFileError(
            f"{path}: corrupt or truncated MCAP ({type(exc).__name__}: {exc})"
        ) from None
    _check_stamps(path, label, stamps, topics_seen)
    first = min(stamps["front"][0], stamps["rear"][0])
    series = {}
    for which in ("front", "rear"):
        # Integer ns difference first: exact, then one rounding to float s.
        t = (np.array(stamps[which], dtype=np.int64) - first) / 1e9
        v = np.array(values[which], dtype=float)
        topic = label[which]
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            i = int(bad[0])
            raise RoadFileError(
                f"{path}: topic {topic}, message {i} (t = {t[i]:.9f} s): "
                f"non-finite value {float(v[i])!r}"
            )
        close = np.flatnonzero(np.diff(t) <= 0)
        if close.size:  # distinct ns, equal as float seconds: a span of more than ~100 days
            i = int(close[0]) + 1
            raise RoadFileError(
                f"{path}: topic {topic}, message {i}: log_time {stamps[which][i]} ns is not "
                f"after the previous one at float-second precision (t = {t[i]:.9g} s)"
            )
        series[which] = (t, v)
    time = np.union1d(series["front"][0], series["rear"][0])
    if time.size < 2:
        raise RoadFileError(f"{path}: need at least 2 distinct message times, got {time.size}")
    front = np.interp(time, *series["front"])
    rear = np.interp(time, *series["rear"])
    for which, merged in (("front", front), ("rear", rear)):
        bad = np.flatnonzero(~np.isfinite(merged))
        if bad.size:  # finite samples, but a slope beyond the float range
            raise RoadFileError(
                f"{path}: topic {label[which]}: "
                "interpolating onto the merged time axis overflows at "
                f"t = {time[bad[0]]:.9f} s (values too large for the time step)"
            )
    return RoadTable(time, front, rear)


# ---------------------------------------------------------------- public API


def not_a_file_to_read(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` cannot be read as an input file: a FIFO, socket or device (reading would
    wait for a writer, or never end); None for a regular file, a directory or a missing path
    (their own checks say what is wrong).  Links are followed: an input may be one."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):  # ValueError: a NUL in the path (its own check names it)
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    kind = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device"
    return f"is {kind}, not a regular file (reading it could wait for ever); give a file"


def read_road_file(
    path: str | os.PathLike[str],
    front_topic: str = "road/front",
    rear_topic: str = "road/rear",
    max_abs_m: float | None = None,
) -> RoadTable:
    """Read a road input file (``.csv``, ``.npz`` or ``.mcap``; see the module docstring).

    Args:
        path: file path; the format is chosen by the (case-insensitive) suffix.
        front_topic, rear_topic: MCAP topics (ignored for CSV/NPZ).
        max_abs_m: a height with ``|z|`` above this (m) is refused, naming its line or index
            (the node passes its ``road.max_abs``, ``flexride simulate`` the node's default
            :data:`~flexride_ros.solver.checks.ROAD_MAX_ABS_M`); None: no bound.

    Returns:
        RoadTable with time (s), front and rear (m). CSV/NPZ times are returned
        as written; MCAP times start at 0.

    Raises:
        RoadFileError: naming the file and the line/column, index or topic.
    """
    p = Path(path)
    why = not_a_file_to_read(p)
    if why is not None:
        raise RoadFileError(f"{p}: {why}")
    suffix = p.suffix.lower()
    where = _index_locator
    if suffix == ".csv":
        names, data, lines = _parse_csv(p)
        time, front, rear = _select_columns(p, names, data, ROAD_COLUMNS)
        where = _line_locator(lines)
        _check_series(p, time, {"front": front, "rear": rear}, where)
    elif suffix == ".npz":
        time, front, rear = _npz_columns(p, _load_npz(p), ROAD_COLUMNS)
        _check_series(p, time, {"front": front, "rear": rear}, _index_locator)
    elif suffix == ".mcap":
        table = _read_mcap(p, front_topic, rear_topic)
        time, front, rear = table.time, table.front, table.rear
    elif p.is_dir():
        why = (
            "holds no metadata.yaml; a bag whose recorder was killed gets it back with "
            f"'python -m flexride_ros.recording.rosbag2 reindex {p}'"
            if any(p.glob("*.mcap"))
            else "is a directory, not a road file or a rosbag2 bag (no metadata.yaml)"
        )
        raise RoadFileError(f"{p}: {why}")
    else:
        raise RoadFileError(
            f"{p}: unsupported road file type {p.suffix!r} (expected .csv, .npz, .mcap, "
            "a rosbag2 bag directory or a .db3)"
        )
    if max_abs_m is not None:
        try:  # the same bound as road topics (the node's road.max_abs)
            check_road_values(str(p), {"front": front, "rear": rear}, max_abs_m, where=where)
        except ValidationError as exc:
            raise RoadFileError(str(exc)) from None
    return RoadTable(time.copy(), front.copy(), rear.copy())


def read_profile_csv(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read a spatial road profile CSV with columns ``x, z`` (m, m).

    Same CSV rules as road files (header, ``#`` comments, other columns
    ignored); ``x`` strictly increasing, values finite, at least 2 rows.

    Returns:
        (x, z) float arrays in m.
    """
    p = Path(path)
    names, data, lines = _parse_csv(p)
    x, z = _select_columns(p, names, data, ("x", "z"))
    _check_series(p, x, {"z": z}, _line_locator(lines), axis_name="x")
    return x.copy(), z.copy()


def resample(table: RoadTable, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Linearly resample a road table onto the fixed step ``1 / rate_hz``.

    Args:
        table: the road input.
        rate_hz: sample rate (Hz), > 0.

    Returns:
        t: (N,) s, ``time[0] + k / rate_hz`` for k = 0 .. N-1, the last sample
           not after ``time[-1]`` (a 1e-9 relative slack absorbs rounding so a
           table already on the grid keeps its last sample).
        u: (N, 2) m, ``[front, rear]`` linearly interpolated at t.
    """
    rate = float(rate_hz)
    if not np.isfinite(rate) or rate <= 0:
        raise ValueError(f"resample: rate_hz must be a finite number > 0, got {rate_hz!r}")
    t0, t1 = float(table.time[0]), float(table.time[-1])
    span = (t1 - t0) * rate
    if not span < 2.0**53:  # inf/NaN, or more samples than any array could hold
        raise ValueError(f"resample: {t1 - t0:g} s at {rate:g} Hz is too many samples")
    n = int(np.floor(span * (1 + 1e-9) + 1e-9)) + 1
    t = t0 + np.arange(n) / rate
    u = np.column_stack(
        [np.interp(t, table.time, table.front), np.interp(t, table.time, table.rear)]
    )
    bad = np.flatnonzero(~np.all(np.isfinite(u), axis=1))
    if bad.size:  # finite samples, but a slope beyond the float range
        raise RoadFileError(
            f"road table: resampling at {rate:g} Hz overflows at t = {t[bad[0]]!r} s "
            "(values too large for the time step)"
        )
    return t, u


def write_table(
    path: str | os.PathLike[str], columns: Mapping[str, np.ndarray], file: BinaryIO | None = None
) -> None:
    """Write named equal-length 1-D columns to ``.csv`` or ``.npz``.

    ``path``'s suffix chooses the format; the bytes go to ``file`` (an open binary file)
    when given, else to ``path`` itself.

    CSV: one header line with the names, then rows of each value's shortest decimal form
    that reads back as the same float64 (Python's ``repr``: ``0.003``, not
    ``0.0030000000000000001``; every value round-trips exactly). NPZ: one array per name
    (``numpy.savez``).

    Raises:
        ValueError: bad names (empty, containing ``,`` or ``#`` or blanks at the
            ends, duplicates after lower-casing), ragged or non-1-D columns, or an
            unsupported suffix.
    """
    p = Path(path)
    if not columns:
        raise ValueError(f"write_table {p}: no columns given")
    arrays: dict[str, np.ndarray] = {}
    n = None
    for name, values in columns.items():
        if not name or name != name.strip() or any(c in name for c in ",#\n\r"):
            raise ValueError(f"write_table {p}: invalid column name {name!r}")
        a = np.asarray(values, dtype=float)
        if a.ndim != 1:
            raise ValueError(f"write_table {p}: column {name} must be 1-D, has shape {a.shape}")
        if n is not None and a.size != n:
            raise ValueError(f"write_table {p}: column {name} has {a.size} rows, expected {n}")
        n = a.size
        arrays[name] = a
    lowered = [k.lower() for k in arrays]
    if len(set(lowered)) != len(lowered):
        raise ValueError(
            f"write_table {p}: column names must be unique ignoring case: {list(arrays)}"
        )
    suffix = p.suffix.lower()
    if suffix == ".csv":
        data = np.column_stack(
            list(arrays.values())
        ).tolist()  # Python floats: repr is the shortest
        with open(p, "wb") if file is None else nullcontext(file) as raw:
            fh = io.TextIOWrapper(raw, encoding="utf-8", newline="\n", write_through=True)
            fh.write(",".join(arrays) + "\n")
            fh.writelines(",".join(map(repr, row)) + "\n" for row in data)
            fh.flush()
            fh.detach()
    elif suffix == ".npz":
        np.savez(p if file is None else file, **arrays)
    else:
        raise ValueError(
            f"write_table {p}: unsupported suffix {p.suffix!r} (expected .csv or .npz)"
        )


def read_table(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a table written by :func:`write_table` (or any numeric CSV / NPZ).

    Returns:
        Column name -> 1-D float array, in file order. CSV names are lower-cased.

    Raises:
        RoadFileError: unreadable file, non-numeric cell, ragged row or array.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".csv":
        names, data, _ = _parse_csv(p)
        return {name: data[:, i].copy() for i, name in enumerate(names)}
    if suffix == ".npz":
        arrays = _load_npz(p)
        return dict(zip(arrays, _npz_columns(p, arrays, tuple(arrays)))) if arrays else {}
    raise RoadFileError(f"{p}: unsupported table file type {p.suffix!r} (expected .csv or .npz)")
