"""Message conversions between the solver's arrays and ROS 2 messages.

Conventions (SI units, architecture.md):

* Times: sim time ``t_ns`` (int, ns since the start of the run) <-> ``builtin_interfaces/Time``.
* ``deflection`` (``std_msgs/Float64MultiArray``): bending deflection ``v(x)`` in m at the
  stations ``x`` (m from the front end, parameter ``output.stations``), up positive.
  ``layout.dim[0]``: label ``station``, size = stride = number of stations.
* ``body_acceleration`` (``std_msgs/Float64MultiArray``): absolute vertical acceleration
  ``w_tt`` (m/s^2, up positive, bending included) at ``[cg, seat_0, seat_1, ...]``;
  ``layout.dim[0]``: label ``point``, size = stride = 1 + number of seats.
* ``state`` (``sensor_msgs/JointState``): names ``bounce, pitch, eta_1..``; positions in
  m / rad / modal m, velocities in m/s, rad/s, modal m/s. Pitch is positive nose-down
  (REP 103 positive rotation about +y); no sign flip at the ROS boundary.
* ``road/used`` (``sensor_msgs/JointState``): names ``front, rear``; positions = the road
  elevations (m) the step actually used, velocities = the left derivative
  ``(u_k - u_{k-1}) / dt`` (m/s); stamped with the step's sim time.
* ``beam_marker`` (``visualization_msgs/Marker`` LINE_STRIP) in ``marker.frame_id``:
  marker x = ``L/2 - x`` (ROS x forward, so the front end x = 0 lies at +L/2, origin at the
  chord midpoint), z = rigid motion + ``exaggeration`` * bending deflection.

Only this module and the nodes import ROS message packages.
"""

from __future__ import annotations

import math
import struct
from typing import Iterable, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

from ..recording.cdr import CDR_HEADER, CdrLayout
from ..solver.names import state_joint_names

NS_PER_S = 1_000_000_000


def time_from_ns(t_ns: int, msg: Time | None = None) -> Time:
    """``builtin_interfaces/Time`` for ``t_ns`` (ns, >= 0); fills ``msg`` if given."""
    sec, nsec = divmod(int(t_ns), NS_PER_S)
    msg = Time() if msg is None else msg
    msg.sec = sec
    msg.nanosec = nsec
    return msg


def ns_from_time(stamp: Time) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


# ----------------------------------------------------------------------------------------
# Fixed-shape CDR encoders: publish pre-serialized bytes (rclpy ``Publisher.publish(bytes)``)
# ----------------------------------------------------------------------------------------
#
# The per-step messages never change shape, so everything but the numbers is constant.
# Encoding = joining constant byte strings with the packed numbers; ``publish(bytes)``
# then skips rclpy's Python -> C message conversion (the gain: docs/measurements.md).
# CDR (XCDR1, little endian, as rmw_fastrtps writes it): 4-byte encapsulation header, then
# primitives aligned to their size relative to the body start.  ``tests/ros/test_ros_node.py``
# checks the bytes against ``rclpy.serialization.serialize_message``.

_F64 = struct.Struct("<4sd")
_STAMP = struct.Struct("<iI")


_STAMP_BE = struct.Struct(">iI")


def clock_ns(raw: bytes) -> int:
    """Nanoseconds of a serialized ``rosgraph_msgs/Clock`` (CDR: encapsulation header, then
    ``int32 sec``, ``uint32 nanosec``, little or big endian as the header says)."""
    sec, nsec = (_STAMP if raw[1:2] == b"\x01" else _STAMP_BE).unpack_from(raw, 4)
    return sec * NS_PER_S + nsec


def float64_cdr(value: float) -> bytes:
    """Serialized ``std_msgs/Float64``."""
    return _F64.pack(CDR_HEADER, value)


class MultiArrayCdr:
    """Serialized 1-D ``std_msgs/Float64MultiArray`` of ``size`` values, one labelled dim."""

    def __init__(self, label: str, size: int) -> None:
        c = CdrLayout()
        c.u32(1)  # layout.dim: one MultiArrayDimension
        c.string(label)
        c.u32(size)  # size
        c.u32(size)  # stride
        c.u32(0)  # data_offset
        c.u32(size)  # data length
        c.var(8 * size, 8)
        self._prefix, self._suffix = c.segments()
        self.size = int(size)

    def encode(self, data: np.ndarray) -> bytes:
        """``data``: float64 array of length ``size``."""
        return self._prefix + data.tobytes()


class JointStateCdr:
    """Serialized ``sensor_msgs/JointState`` with fixed names, position and velocity, no effort."""

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        n = len(names)
        c = CdrLayout()
        c.var(8, 4)  # header.stamp (int32 sec, uint32 nanosec)
        c.string(frame_id)
        c.u32(n)
        for name in names:
            c.string(name)
        c.u32(n)
        c.var(8 * n, 8)  # position
        c.u32(n)
        c.var(8 * n, 8)  # velocity
        c.u32(0)  # effort: empty
        self._c0, self._c1, self._c2, self._c3 = c.segments()
        self.n = n

    def encode(self, sec: int, nanosec: int, position: np.ndarray, velocity: np.ndarray) -> bytes:
        return b"".join(
            (
                self._c0,
                _STAMP.pack(sec, nanosec),
                self._c1,
                position.tobytes(),
                self._c2,
                velocity.tobytes(),
                self._c3,
            )
        )


class StateProjection:
    """Maps the physical state ``z = [q, q']`` to the ``state`` JointState entries.

    Positions are the outputs ``bounce, pitch, eta_1.. (, wheel_front, wheel_rear)`` (rows
    of ``Cq``) and velocities the same rows applied to ``q'``; so ``positions = P q`` and
    ``velocities = P q'`` with ``P`` square and invertible for both the flexible and the
    rigid model.  :meth:`state` inverts it (used by the tests to restart a batch run from a
    published state).
    """

    def __init__(self, output_names: Sequence[str], Cq: np.ndarray) -> None:
        names = list(output_names)
        self.names: tuple[str, ...] = state_joint_names(names)
        idx = [names.index(n) for n in self.names]
        self.P = np.array(Cq, dtype=float)[idx]
        n = self.P.shape[1]
        if self.P.shape != (n, n):
            raise ValueError(f"state projection is {self.P.shape}, expected square ({n} DOF)")
        self.J = np.zeros((2 * n, 2 * n))
        self.J[:n, :n] = self.P
        self.J[n:, n:] = self.P

    def positions_velocities(self, z: np.ndarray) -> tuple[list[float], list[float]]:
        """``(positions, velocities)`` lists of the JointState for physical state ``z``."""
        pv = self.J @ z
        n = self.P.shape[0]
        return pv[:n].tolist(), pv[n:].tolist()

    def fill(self, z: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> None:
        """Write positions and velocities for physical state ``z`` into ``pos``, ``vel``."""
        n = self.P.shape[0]
        np.dot(self.P, z[:n], out=pos)
        np.dot(self.P, z[n:], out=vel)

    def state(self, positions: Sequence[float], velocities: Sequence[float]) -> np.ndarray:
        """Physical state ``z = [q, q']`` from JointState positions and velocities."""
        pv = np.concatenate([np.asarray(positions, float), np.asarray(velocities, float)])
        return np.linalg.solve(self.J, pv)


class BeamShape:
    """Points of the deflected beam for ``beam_marker`` (precomputed matrices).

    ``w(x) = S(x) q`` absolute, ``v(x) = D(x) q`` bending; the marker shows
    ``z = (S - D) q + exaggeration * D q``.
    """

    def __init__(
        self, shape: np.ndarray, deflection: np.ndarray, x_m: np.ndarray, length_m: float
    ) -> None:
        self.rigid = np.asarray(shape, float) - np.asarray(deflection, float)
        self.bend = np.asarray(deflection, float)
        self.x_marker = (length_m / 2.0 - np.asarray(x_m, float)).tolist()

    def heights(self, q: np.ndarray, exaggeration: float) -> np.ndarray:
        """Marker heights z (m) for generalized coordinates ``q``."""
        return self.rigid @ q + exaggeration * (self.bend @ q)


def beam_marker_message(n_points: int, ns: str = "flexride_beam") -> Marker:
    """A LINE_STRIP marker with ``n_points`` points, 2 cm wide, blue."""
    m = Marker()
    m.ns = ns
    m.id = 0
    m.type = Marker.LINE_STRIP
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = 0.02
    m.color = ColorRGBA(r=0.1, g=0.4, b=0.9, a=1.0)
    m.points = [Point() for _ in range(int(n_points))]
    return m


def fill_beam_marker(
    m: Marker, x: Sequence[float], z: Sequence[float], frame_id: str, t_ns: int
) -> Marker:
    """Fill points, frame and stamp of a marker made by :func:`beam_marker_message`."""
    m.header.frame_id = frame_id
    time_from_ns(t_ns, m.header.stamp)
    for p, xi, zi in zip(m.points, x, z):
        p.x = xi
        p.z = zi
    return m


class BeamMarkerCdr:
    """``beam_marker`` as pre-serialized CDR: stamp and point heights patched into a template.

    Building the 20-odd ``geometry_msgs/Point`` objects and converting them in ``publish``
    made a late step every ``marker.rate_hz`` period (docs/measurements.md). Here a template
    made by :func:`beam_marker_message` is serialized once by rclpy (so the layout is
    rclpy's own); :meth:`encode` writes the stamp (the first 8 bytes after the CDR header:
    ``int32 sec, uint32 nanosec``) and the z of every point (``points``: contiguous
    ``float64 x, y, z`` records, located in the template by unique sentinel values) and
    returns bytes for ``Publisher.publish``. The frame id is fixed per encoder (a change of
    ``marker.frame_id`` makes a new one).
    """

    def __init__(self, x: Sequence[float], frame_id: str, ns: str = "flexride_beam") -> None:
        from rclpy.serialization import serialize_message

        x = [float(v) for v in x]
        n = len(x)
        m = beam_marker_message(n, ns)
        sentinel_z = [-1.2345678901234567e-301 * (i + 1) for i in range(n)]
        fill_beam_marker(m, x, sentinel_z, frame_id, 0x5A5A5A5A * NS_PER_S + 0x1234567)
        raw = bytearray(serialize_message(m))
        rec = np.array([[xi, 0.0, zi] for xi, zi in zip(x, sentinel_z)], dtype="<f8").tobytes()
        off = raw.find(rec)
        if (
            off < 0
            or raw.find(rec, off + 1) >= 0
            or raw[4:12] != struct.pack("<iI", 0x5A5A5A5A, 0x1234567)
        ):
            raise RuntimeError(
                "beam marker CDR template: layout not recognized"
            )  # pragma: no cover
        self.frame_id = frame_id
        self._buf = raw
        self._pts = np.frombuffer(raw, dtype="<f8", count=3 * n, offset=off).reshape(n, 3)
        self._pts[:, 2] = 0.0

    def encode(self, t_ns: int, z: np.ndarray) -> bytes:
        """CDR bytes of the marker at sim time ``t_ns`` (ns) with point heights ``z`` (m)."""
        sec, nsec = divmod(t_ns, NS_PER_S)
        struct.pack_into("<iI", self._buf, 4, sec, nsec)
        self._pts[:, 2] = z
        return bytes(self._buf)


def diagnostic_array(
    t_ns: int,
    name: str,
    hardware_id: str,
    level: bytes,
    message: str,
    values: Mapping[str, object],
) -> DiagnosticArray:
    """A ``DiagnosticArray`` with one status (``level``: ``DiagnosticStatus.OK/WARN/ERROR``).

    Values are formatted with ``str`` (floats ``%.6g``).
    """
    arr = DiagnosticArray()
    time_from_ns(t_ns, arr.header.stamp)
    st = DiagnosticStatus()
    st.level = level
    st.name = name
    st.hardware_id = hardware_id
    st.message = message
    st.values = [KeyValue(key=k, value=_fmt(v)) for k, v in values.items()]
    arr.status = [st]
    return arr


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def diagnostic_values(msg: DiagnosticArray) -> dict[str, str]:
    """``{key: value}`` of the first status of a DiagnosticArray (for tests / tools)."""
    return {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}


def float_list(values: Iterable[float]) -> list[float]:
    """Plain Python floats (ROS array fields want float, not numpy scalars)."""
    return [float(v) for v in values]


__all__ = [
    "NS_PER_S",
    "CDR_HEADER",
    "float64_cdr",
    "MultiArrayCdr",
    "JointStateCdr",
    "time_from_ns",
    "ns_from_time",
    "clock_ns",
    "StateProjection",
    "BeamShape",
    "beam_marker_message",
    "fill_beam_marker",
    "BeamMarkerCdr",
    "diagnostic_array",
    "diagnostic_values",
    "float_list",
]
