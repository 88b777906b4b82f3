"""Fixed-shape CDR layouts shared by the MCAP recorder and the node's publishers (no ROS).

The per-step messages never change shape, so everything but the numbers is constant:
counts, strings (joint names, labels) and alignment padding. :class:`CdrLayout` lays out
such a body once; encoding is then joining constant byte strings with the packed numbers.
CDR here is XCDR1 little endian as rmw_fastrtps writes it: a 4-byte encapsulation header,
then primitives aligned to their size relative to the body start.
"""

from __future__ import annotations

import struct
from typing import Sequence

CDR_HEADER = b"\x00\x01\x00\x00"  # CDR little endian, no options


class CdrLayout:
    """Constant segments around fixed-size variable fields of one message shape.

    Call the field methods in message order; :meth:`var` marks a variable field. Then
    :meth:`segments` gives the constant byte strings around the variable fields (the first
    one with the encapsulation header), or :meth:`build_struct` one :class:`struct.Struct`
    that packs constants and numbers in one C call.
    """

    def __init__(self) -> None:
        self._segments: list[bytes] = []
        self._formats: list[str] = []
        self._pending = bytearray()
        self._size = 0

    def _put(self, b: bytes) -> None:
        self._pending += b
        self._size += len(b)

    def align(self, n: int) -> None:
        self._put(b"\x00" * ((-self._size) % n))

    def u32(self, value: int) -> None:
        self.align(4)
        self._put(struct.pack("<I", value))

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.u32(len(data))
        self._put(data)

    def var(self, nbytes: int, align: int, fmt: str = "") -> None:
        """A variable field of ``nbytes`` (aligned to ``align``; struct format ``fmt``) goes
        here."""
        self.align(align)
        self._segments.append(bytes(self._pending))
        self._formats.append(fmt)
        self._pending = bytearray()
        self._size += nbytes

    def segments(self) -> list[bytes]:
        """Constant segments: ``len(vars) + 1`` byte strings, the header prepended to the first."""
        out = self._segments + [bytes(self._pending)]
        out[0] = CDR_HEADER + out[0]
        return out

    def build_struct(self) -> tuple[struct.Struct, list[bytes]]:
        """``(Struct, consts)`` for the body without the header: pack the non-empty constant
        segments (``consts``, in order) interleaved with the variable fields' values."""
        fmt, consts = ["<"], []
        for seg, var_fmt in zip(self._segments + [bytes(self._pending)], self._formats + [""]):
            if seg:
                fmt.append(f"{len(seg)}s")
                consts.append(seg)
            fmt.append(var_fmt)
        return struct.Struct("".join(fmt)), consts


# ---------------------------------------------------------------------------
# Precomputed CDR layouts
# ---------------------------------------------------------------------------


class CdrLayouts:
    """Fixed-shape CDR encoders for the recorded messages.

    Parameters
    ----------
    joint_names : JointState names (position and velocity have this length; effort is empty).
    n_stations : number S of deflection stations (the Float64MultiArray length).
    frame_id : JointState header frame id.
    label : the Float64MultiArray's one dimension label.

    Each encoder returns the complete serialized message (4-byte encapsulation header
    followed by the body), ready to be MCAP Message data.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        n_stations: int,
        frame_id: str = "",
        label: str = "station",
    ) -> None:
        self.n_joints = n = len(joint_names)
        self.n_stations = S = int(n_stations)
        self._float64 = struct.Struct("<4sd")

        # sensor_msgs/JointState: header{stamp{sec, nanosec}, frame_id}, name[], position[],
        # velocity[], effort[]
        t = CdrLayout()
        t.var(8, 4, "iI")
        t.string(frame_id)
        t.u32(n)
        for name in joint_names:
            t.string(name)
        t.u32(n)
        if n:
            t.var(8 * n, 8, f"{n}d")
        t.u32(n)
        if n:
            t.var(8 * n, 8, f"{n}d")
        t.u32(0)  # effort: empty
        self._js, consts = t.build_struct()
        if n:
            self._js_head, self._js_mid, self._js_tail = consts
        else:  # degenerate, kept for completeness
            self._js_head = consts[0]

        # std_msgs/Float64MultiArray: layout{dim[1] = {"station", S, S}, data_offset = 0}, data[S]
        t = CdrLayout()
        t.u32(1)
        t.string(label)
        t.u32(S)
        t.u32(S)
        t.u32(0)
        t.u32(S)
        if S:
            t.var(8 * S, 8, f"{S}d")
        self._fma, consts = t.build_struct()
        (self._fma_head,) = consts

    def float64(self, value: float) -> bytes:
        """std_msgs/msg/Float64 (``data`` = value)."""
        return self._float64.pack(CDR_HEADER, value)

    def joint_state(
        self, sec: int, nanosec: int, position: Sequence[float], velocity: Sequence[float]
    ) -> bytes:
        """sensor_msgs/msg/JointState with the fixed names; stamp (s, ns); m, rad, /s."""
        if not self.n_joints:
            return CDR_HEADER + self._js.pack(sec, nanosec, self._js_head)
        return CDR_HEADER + self._js.pack(
            sec, nanosec, self._js_head, *position, self._js_mid, *velocity, self._js_tail
        )

    def float64_multi_array(self, data: Sequence[float]) -> bytes:
        """std_msgs/msg/Float64MultiArray with the fixed one-dimension layout."""
        return CDR_HEADER + self._fma.pack(self._fma_head, *data)


class JointStateFields:
    """Serialized ``sensor_msgs/JointState`` with fixed names and a chosen set of arrays.

    ``fields``: which of ``position``, ``velocity``, ``effort`` carry ``len(names)`` values
    (the others are empty).  :meth:`encode` takes the stamp (s, ns) and the values of the
    chosen fields in message order, and returns the message with its encapsulation header.
    """

    FIELDS = ("position", "velocity", "effort")

    def __init__(self, names: Sequence[str], fields: Sequence[str], frame_id: str = "") -> None:
        unknown = [f for f in fields if f not in self.FIELDS]
        if unknown:
            raise ValueError(f"JointState has no field {unknown[0]!r}")
        n = len(names)
        t = CdrLayout()
        t.var(8, 4)
        t.string(frame_id)
        t.u32(n)
        for name in names:
            t.string(name)
        chosen = [f for f in self.FIELDS if f in fields] if n else []
        for f in self.FIELDS:
            t.u32(n if f in chosen else 0)
            if f in chosen:
                t.var(8 * n, 8)
        self._segments = t.segments()
        self._values = struct.Struct(f"<{n}d")
        self.names = tuple(names)
        self.fields = tuple(chosen)

    def encode(self, sec: int, nanosec: int, *values: Sequence[float]) -> bytes:
        """The message stamped ``sec``, ``nanosec`` with ``values`` = one sequence per chosen
        field (in ``position, velocity, effort`` order)."""
        if len(values) != len(self.fields):
            raise ValueError(f"{len(values)} value arrays for the fields {self.fields}")
        seg = self._segments
        parts = [seg[0], _STAMP.pack(sec, nanosec), seg[1]]
        pack = self._values.pack
        for i, vals in enumerate(values):
            parts.append(pack(*vals))
            parts.append(seg[i + 2])
        return b"".join(parts)


class JointStateView:
    """The fields of one serialized ``sensor_msgs/JointState`` (see :func:`read_joint_state`)."""

    __slots__ = (
        "sec",
        "nanosec",
        "frame_id",
        "names",
        "position",
        "velocity",
        "effort",
        "offsets",
    )

    def __init__(
        self,
        sec: int,
        nanosec: int,
        frame_id: str,
        names: tuple[str, ...],
        position: tuple[float, ...],
        velocity: tuple[float, ...],
        effort: tuple[float, ...],
        offsets: tuple[int, int, int] = (0, 0, 0),
    ) -> None:
        self.sec, self.nanosec, self.frame_id, self.names = sec, nanosec, frame_id, names
        self.position, self.velocity, self.effort = position, velocity, effort
        #: byte offsets in the serialized message (header included) of the first position,
        #: velocity and effort value (0 where the array is empty)
        self.offsets = offsets

    @property
    def stamp_ns(self) -> int:
        """The header stamp in ns."""
        return self.sec * 1_000_000_000 + self.nanosec


_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
#: the most names or values a JointState read here may hold (a hostile count is refused
#: before anything is allocated)
MAX_JOINTS = 64


def read_joint_state(data: bytes) -> JointStateView:
    """Parse a serialized ``sensor_msgs/JointState`` (CDR little endian, as rmw_fastrtps
    writes it).  ValueError naming what is wrong for a truncated, big-endian or oversized
    message (more than :data:`MAX_JOINTS` names or values)."""
    mv = memoryview(data)
    if len(mv) < 12 or bytes(mv[:2]) != CDR_HEADER[:2]:
        raise ValueError("not a little-endian CDR message")
    body = mv[4:]
    end = len(body)

    def u32(off: int) -> tuple[int, int]:
        off += (-off) % 4
        if off + 4 > end:
            raise ValueError("truncated")
        return _U32.unpack_from(body, off)[0], off + 4

    def string(off: int) -> tuple[str, int]:
        n, off = u32(off)
        if n == 0 or off + n > end:
            raise ValueError("bad string")
        return bytes(body[off : off + n - 1]).decode("utf-8", "replace"), off + n

    sec, nanosec = _STAMP.unpack_from(body, 0)
    frame_id, off = string(8)
    n, off = u32(off)
    if n > MAX_JOINTS:
        raise ValueError(f"{n} names (at most {MAX_JOINTS})")
    names = []
    for _ in range(n):
        s, off = string(off)
        names.append(s)
    arrays, offsets = [], []
    for _ in range(3):
        m, off = u32(off)
        if m > MAX_JOINTS:
            raise ValueError(f"{m} values (at most {MAX_JOINTS})")
        if m:
            off += (-off) % 8
            if off + 8 * m > end:
                raise ValueError("truncated")
            arrays.append(struct.unpack_from(f"<{m}d", body, off))
            offsets.append(4 + off)
            off += 8 * m
        else:
            arrays.append(())
            offsets.append(0)
    return JointStateView(sec, nanosec, frame_id, tuple(names), *arrays, offsets=tuple(offsets))


class JointStateReader:
    """Reads one array (``position``, ``velocity`` or ``effort``) of a stream of serialized
    JointStates: a message of the same shape as the previous one (same length, and the same
    bytes outside the stamp and that array) is read with two unpacks; any other is parsed
    whole (:func:`read_joint_state`).  :meth:`read` returns ``(sec, nanosec, names, values)``
    or raises ValueError for a malformed message."""

    def __init__(self, field: str) -> None:
        self._field = JointStateFields.FIELDS.index(field)
        self._shape: tuple[int, int, int, bytes, bytes, tuple[str, ...], struct.Struct] | None = (
            None
        )

    def read(self, raw: bytes) -> tuple[int, int, tuple[str, ...], tuple[float, ...]]:
        s = self._shape
        if s is not None and len(raw) == s[0]:
            off, end = s[1], s[2]
            if raw[12:off] == s[3] and raw[end:] == s[4]:
                sec, nanosec = _STAMP.unpack_from(raw, 4)
                return sec, nanosec, s[5], s[6].unpack_from(raw, off)
        js = read_joint_state(raw)
        values = (js.position, js.velocity, js.effort)[self._field]
        off = js.offsets[self._field]
        if values:
            end = off + 8 * len(values)
            self._shape = (
                len(raw),
                off,
                end,
                bytes(raw[12:off]),
                bytes(raw[end:]),
                js.names,
                struct.Struct(f"<{len(values)}d"),
            )
        return js.sec, js.nanosec, js.names, values
