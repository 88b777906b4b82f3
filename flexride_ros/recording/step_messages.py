"""The topics a recording can hold, and the CDR payloads of one simulation step (no ROS).

Topic keys and their ROS 2 types:

- :data:`TOPIC_TYPES`: the per-step channels recorded by default (road inputs, bounce,
  pitch, state, deflection);
- :data:`ACTUATOR_TOPICS`: the actuator forces, for models with actuator inputs;
- :data:`EXTRA_TOPICS`: more per-step channels (``body_acceleration``, ``road/used``,
  ``/clock``, ``body_velocity``);
- :data:`MESSAGE_TOPICS`: topics that are not one message per step (``beam_marker``,
  ``comfort``, ``/diagnostics``, ``/rosout``, ``/parameter_events``); their bytes come as
  published, not from here.

:class:`StepEncoder` turns one step (stamp, road inputs as used, the output vector ``y``,
the actuator forces) into the CDR payload of every selected per-step channel. The message
shapes never change during a recording, so it gathers ``y`` once per step and packs
precomputed layouts (:class:`~flexride_ros.recording.cdr.CdrLayouts`);
``tests/recording/test_mcap_recorder.py`` checks the payloads byte for byte against mcap_ros2.
"""

from __future__ import annotations

import math
import struct
from typing import Collection, Sequence

import numpy as np

from ..solver.names import state_joint_names
from .cdr import CDR_HEADER, CdrLayouts, JointStateFields

__all__ = [
    "TOPIC_TYPES",
    "ACTUATOR_TOPICS",
    "EXTRA_TOPICS",
    "MESSAGE_TOPICS",
    "CLOCK_RECEIVED",
    "known_topics",
    "StepEncoder",
]

#: topic key -> ROS 2 message type of the channels recorded by default
TOPIC_TYPES: dict[str, str] = {
    "road/front": "std_msgs/msg/Float64",
    "road/rear": "std_msgs/msg/Float64",
    "bounce": "std_msgs/msg/Float64",
    "pitch": "std_msgs/msg/Float64",
    "state": "sensor_msgs/msg/JointState",
    "deflection": "std_msgs/msg/Float64MultiArray",
}

#: channels of models with actuator inputs: the forces each step used (N, positive pushing
#: the body up)
ACTUATOR_TOPICS: dict[str, str] = {
    "actuator/front": "std_msgs/msg/Float64",
    "actuator/rear": "std_msgs/msg/Float64",
}

#: more per-step channels, recorded when selected (what the sim node also publishes each
#: step: body_acceleration = accel_cg, accel_seat_0.. (m/s^2, dim "point"); road/used =
#: JointState front, rear: position = road input (m), velocity = its backward difference
#: times ``rate_hz`` (m/s, 0 before the first step); /clock = the step stamp;
#: body_velocity = JointState front, rear: velocity = outputs body_velocity_front,
#: body_velocity_rear (m/s), position and effort empty)
EXTRA_TOPICS: dict[str, str] = {
    "body_acceleration": "std_msgs/msg/Float64MultiArray",
    "road/used": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
    "body_velocity": "sensor_msgs/msg/JointState",
}

#: channels of messages that are not one per step: written as the serialized CDR bytes the
#: node published, at the ``log_time`` it gives
MESSAGE_TOPICS: dict[str, str] = {
    "beam_marker": "visualization_msgs/msg/Marker",
    "comfort": "std_msgs/msg/Float64MultiArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/rosout": "rcl_interfaces/msg/Log",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
    # the /clock a node on sim time receives (use_sim_time), as received; recorded under
    # the name /clock (record.topics '/clock' selects it on such a node)
    "/clock (received)": "rosgraph_msgs/msg/Clock",
}

#: the key of the received /clock in :data:`MESSAGE_TOPICS`
CLOCK_RECEIVED = "/clock (received)"


def known_topics(actuator_topics: bool) -> dict[str, str]:
    """Every topic key a recording can select -> its type, in channel order."""
    known = dict(TOPIC_TYPES)
    if actuator_topics:
        known.update(ACTUATOR_TOPICS)
    known.update(EXTRA_TOPICS)
    known.update(MESSAGE_TOPICS)
    return known


class StepEncoder:
    """The CDR payloads of the selected per-step channels of one step.

    Parameters
    ----------
    output_names : names of the model outputs, in the order of ``y`` given to
        :meth:`encode`; must hold ``bounce`` and ``pitch`` and, when stations are given,
        ``deflection_0..``; the selected extra channels need theirs (``accel_cg``,
        ``body_velocity_front``/``_rear``).
    station_positions : deflection stations (m from the front end).
    selected : the per-step keys to encode (of :data:`TOPIC_TYPES`, :data:`ACTUATOR_TOPICS`,
        :data:`EXTRA_TOPICS`; others are ignored).
    frame_id : header frame id of the JointState messages.
    rate_hz : the step rate (needed for ``road/used``, whose velocity is a difference).

    Attributes ``joint_names`` (the JointState names: bounce, pitch, eta_1..) and
    ``missing_velocities`` (velocities not among the outputs, encoded as NaN).
    Raises ValueError naming what is missing.
    """

    def __init__(
        self,
        output_names: Sequence[str],
        station_positions: Sequence[float],
        selected: Collection[str],
        *,
        frame_id: str = "",
        rate_hz: float | None = None,
    ) -> None:
        names = list(output_names)
        index = {n: i for i, n in enumerate(names)}
        for req in ("bounce", "pitch"):
            if req not in index:
                raise ValueError(f"output_names lacks {req!r}")
        self.joint_names: tuple[str, ...] = state_joint_names(names)
        self.station_positions = tuple(float(x) for x in station_positions)
        S = len(self.station_positions)
        defl = [f"deflection_{i}" for i in range(S)]
        missing = [d for d in defl if d not in index]
        if missing and any(n.startswith("deflection_") and n != "deflection_mid" for n in names):
            raise ValueError(f"output_names lacks {missing[0]!r} for {S} stations")
        sel = set(selected)
        self.keys = tuple(k for k in (*TOPIC_TYPES, *ACTUATOR_TOPICS, *EXTRA_TOPICS) if k in sel)
        self._want = frozenset(self.keys).__contains__

        # One gather of y per step: [bounce, pitch, positions..., velocities..., deflections...]
        # Missing entries (rigid model deflections, eta velocities) read a constant slot.
        vel_names = [f"{j}_velocity" for j in self.joint_names]
        self.missing_velocities = tuple(v for v in vel_names if v not in index)
        ny = len(names)
        nan_slot, zero_slot = ny, ny + 1
        self._ybuf = np.empty(ny + 2)
        self._ybuf[nan_slot] = math.nan
        self._ybuf[zero_slot] = 0.0
        pos_idx = [index[n] for n in self.joint_names]
        vel_idx = [index.get(v, nan_slot) for v in vel_names]
        defl_idx = [index.get(d, zero_slot) for d in defl]
        self._gather = np.array(pos_idx + vel_idx + defl_idx, dtype=np.intp)
        nj = len(self.joint_names)
        self._sl_pos = slice(0, nj)
        self._sl_vel = slice(nj, 2 * nj)
        self._sl_defl = slice(2 * nj, 2 * nj + S)
        self._ny = ny
        self._cdr = CdrLayouts(self.joint_names, S, frame_id)
        self._clock = struct.Struct("<4siI")

        if "road/used" in sel and not rate_hz:
            raise ValueError("recording road/used needs rate_hz (its velocity is a difference)")
        self._rate_hz = float(rate_hz or 0.0)
        self._u_prev = (0.0, 0.0)
        if "body_velocity" in sel:
            lack = [n for n in ("body_velocity_front", "body_velocity_rear") if n not in index]
            if lack:
                raise ValueError(f"recording body_velocity needs the {lack[0]} output")
            self._i_bvel = np.array(
                [index["body_velocity_front"], index["body_velocity_rear"]], dtype=np.intp
            )
            self._cdr_bvel = JointStateFields(("front", "rear"), ("velocity",))
        if "body_acceleration" in sel:
            if "accel_cg" not in index:
                raise ValueError("recording body_acceleration needs the accel_cg output")
            ia = index["accel_cg"]
            n_pt = 1
            while (
                f"accel_seat_{n_pt - 1}" in index and index[f"accel_seat_{n_pt - 1}"] == ia + n_pt
            ):
                n_pt += 1
            self._sl_acc = slice(ia, ia + n_pt)
            self._cdr_acc = CdrLayouts((), n_pt, label="point")
        if "road/used" in sel:
            self._cdr_used = CdrLayouts(("front", "rear"), 0, frame_id)

    def encode(
        self,
        t_ns: int,
        front: float,
        rear: float,
        y: np.ndarray,
        forces: Sequence[float] | None = None,
    ) -> list[tuple[str, bytes]]:
        """``[(key, payload)]`` of step stamped ``t_ns`` (ns), in :attr:`keys` order: road
        inputs as used (m), outputs ``y``, ``forces`` = (front, rear) actuator forces (N,
        0 if not given). Steps must be encoded in order (``road/used`` differences them)."""
        want = self._want
        buf = self._ybuf
        buf[: self._ny] = y
        v = buf.take(self._gather).tolist()
        cdr = self._cdr
        f64 = cdr.float64
        sec, nsec = divmod(t_ns, 1_000_000_000)
        out: list[tuple[str, bytes]] = []
        add = out.append
        if want("road/front"):
            add(("road/front", f64(front)))
        if want("road/rear"):
            add(("road/rear", f64(rear)))
        if want("bounce"):
            add(("bounce", f64(v[0])))
        if want("pitch"):
            add(("pitch", f64(v[1])))
        if want("state"):
            add(("state", cdr.joint_state(sec, nsec, v[self._sl_pos], v[self._sl_vel])))
        if want("deflection"):
            add(("deflection", cdr.float64_multi_array(v[self._sl_defl])))
        if want("actuator/front") or want("actuator/rear"):
            ff, fr = (0.0, 0.0) if forces is None else forces
            if want("actuator/front"):
                add(("actuator/front", f64(float(ff))))
            if want("actuator/rear"):
                add(("actuator/rear", f64(float(fr))))
        if want("body_acceleration"):
            add(("body_acceleration", self._cdr_acc.float64_multi_array(y[self._sl_acc].tolist())))
        if want("road/used"):
            f0, r0 = self._u_prev
            rate = self._rate_hz
            add(
                (
                    "road/used",
                    self._cdr_used.joint_state(
                        sec, nsec, (front, rear), ((front - f0) * rate, (rear - r0) * rate)
                    ),
                )
            )
            self._u_prev = (front, rear)
        if want("/clock"):
            add(("/clock", self._clock.pack(CDR_HEADER, sec, nsec)))
        if want("body_velocity"):
            add(("body_velocity", self._cdr_bvel.encode(sec, nsec, y.take(self._i_bvel).tolist())))
        return out
