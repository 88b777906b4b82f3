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
        """A variable field of ``nbytes`` (aligned to ``align``; struct format ``fmt``) goes here."""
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

    def __init__(self, joint_names: Sequence[str], n_stations: int, frame_id: str = "",
                 label: str = "station") -> None:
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

    def joint_state(self, sec: int, nanosec: int, position: Sequence[float],
                    velocity: Sequence[float]) -> bytes:
        """sensor_msgs/msg/JointState with the fixed names; stamp (s, ns); m, rad, /s."""
        if not self.n_joints:
            return CDR_HEADER + self._js.pack(sec, nanosec, self._js_head)
        return CDR_HEADER + self._js.pack(
            sec, nanosec, self._js_head, *position, self._js_mid, *velocity, self._js_tail)

    def float64_multi_array(self, data: Sequence[float]) -> bytes:
        """std_msgs/msg/Float64MultiArray with the fixed one-dimension layout."""
        return CDR_HEADER + self._fma.pack(self._fma_head, *data)
