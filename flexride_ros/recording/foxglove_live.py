"""Live view for Foxglove: the node's topics served over the Foxglove WebSocket protocol.

A sink of the output process (same row interface as the MCAP recorder and the rerun
streamer: keyword arguments from a JSON config, :meth:`FoxgloveLive.open`,
:meth:`~FoxgloveLive.write` / :meth:`~FoxgloveLive.write_rows` with ``(t_ns, u, y)`` rows,
:meth:`~FoxgloveLive.close`),
built on Foxglove's own SDK (``foxglove-sdk``, a Rust server; imported lazily).  No ROS
install is needed: the messages are ROS 2 CDR with ``ros2msg`` schemas, made by the MCAP
recorder's code (:func:`~flexride_ros.recording.mcap_recorder.ros2msg_definition`,
:class:`~flexride_ros.recording.mcap_recorder.CdrLayouts`, :mod:`~flexride_ros.recording.cdr`),
so a Foxglove panel decodes them exactly as it decodes the recording.

Channels (``topic_prefix`` + name; default absolute names as the node's topics):

==================  ==============================  ==========================================
channel             type                            content (every step unless noted)
==================  ==============================  ==========================================
/road/front, /rear  std_msgs/msg/Float64            road elevation the step used (m), as MCAP
/bounce             std_msgs/msg/Float64            CG bounce (m)
/pitch              std_msgs/msg/Float64            pitch (rad, REP 103, nose down positive)
/state              sensor_msgs/msg/JointState      bounce, pitch, eta_1.. (, wheels): position,
                                                    velocity; velocities not output are NaN
/deflection         std_msgs/msg/Float64MultiArray  v at the stations (m), dim "station"
/body_acceleration  std_msgs/msg/Float64MultiArray  w_tt at [cg, seat_0..] (m/s^2), dim "point"
/road/used          sensor_msgs/msg/JointState      front, rear: elevation (m), left-difference
                                                    rate (m/s; 0 at the first step)
/actuator/front,    std_msgs/msg/Float64            actuator forces used (N), ``n_inputs`` = 4
/actuator/rear
/body_velocity      sensor_msgs/msg/JointState      front, rear: velocity = body_velocity_front,
                                                    _rear (m/s) (outputs of actuated models)
/comfort            std_msgs/msg/Float64MultiArray  running ISO 2631-1 Wk a_w, MTVV (m/s^2), VDV
                                                    (m/s^1.75) of accel_cg, dim "a_w,mtvv,vdv",
                                                    at ``comfort_rate_hz`` (``comfort_fs_hz`` > 0)
==================  ==============================  ==========================================

Not served: ``beam_marker`` (plot ``/deflection.data[:]`` against its index in a Plot
panel instead), ``/diagnostics``, ``/clock``.  Message ``log_time`` = sim time ``t_ns``
(the MCAP's convention), and the server advertises the ``time`` capability and broadcasts
the sim time once per :meth:`~FoxgloveLive.write_rows` call (every ``time_every`` rows of
:meth:`~FoxgloveLive.write`), so the app's clock follows the simulation.

Network: the server binds ``host`` (default 127.0.0.1, never a wider address unless asked)
and ``port`` (0 = an ephemeral port, read back from :attr:`~FoxgloveLive.port`).  The SDK
speaks subprotocol ``foxglove.sdk.v1`` (and ``.v1.1``); a client offering only the older
``foxglove.websocket.v1`` name is refused with HTTP 400 by this SDK version.

Slow clients (what the SDK does, not hidden): every client has a queue of
``message_backlog_size`` outgoing data messages; when it is full the SDK drops the OLDEST
data message for that client (other clients are unaffected) and logs a throttled warning;
if the control queue (same size) fills, the client is disconnected.  Nothing is throttled
here: every step is offered to every subscribed channel; a channel nobody subscribes to
costs one ``has_sinks`` check per step (no encoding).
"""

from __future__ import annotations

import ipaddress
import logging
import math
import re
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..solver.comfort import RunningComfort
from ..solver.names import state_joint_names
from .cdr import CdrLayout, JointStateFields
from .mcap_recorder import CdrLayouts, RecordingError, ros2msg_definition

__all__ = [
    "FOXGLOVE_MODES",
    "FoxgloveLive",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "SUBPROTOCOL",
    "beyond_loopback",
    "foxglove_spec",
    "open_foxglove",
]

FOXGLOVE_MODES = ("off", "serve")
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
SUBPROTOCOL = "foxglove.sdk.v1"
#: the SDK's (Rust, forwarded to Python logging) logger of "outbox for client ... full"
SDK_LOSSY_LOGGER = "foxglove.websocket.connected_client.send_lossy"
log = logging.getLogger(__name__)
COMFORT_LABEL = "a_w,mtvv,vdv"

_F64 = "std_msgs/msg/Float64"
_JS = "sensor_msgs/msg/JointState"
_FMA = "std_msgs/msg/Float64MultiArray"


class _MultiArray:
    """Fixed-shape 1-D Float64MultiArray CDR (one labelled dim, as the node publishes it)."""

    def __init__(self, label: str, size: int) -> None:
        c = CdrLayout()
        c.u32(1)
        c.string(label)
        c.u32(size)
        c.u32(size)
        c.u32(0)
        c.u32(size)
        if size:
            c.var(8 * size, 8)
        seg = c.segments()
        self._head = seg[0]
        self.size = int(size)

    def encode(self, data: np.ndarray) -> bytes:
        return self._head + np.ascontiguousarray(data, dtype="<f8").tobytes()


class _SlowClientLog(logging.Handler):
    """Counts the SDK's "outbox full" reports and repeats them as a WARNING of this module."""

    def __init__(self, owner: "FoxgloveLive") -> None:
        super().__init__(logging.INFO)
        self._owner = owner

    def emit(self, record: logging.LogRecord) -> None:
        try:
            msg = record.getMessage()
        except Exception:  # pragma: no cover - a malformed record
            return
        if "full" in msg:
            self._owner.slow_client_reports += 1
            log.warning(
                "foxglove: %s; the SDK drops that client's oldest messages (queue of %d, "
                "foxglove message_backlog_size)",
                msg,
                self._owner.message_backlog_size,
            )


class FoxgloveLive:
    """Serve the simulation's topics live over the Foxglove WebSocket protocol.

    Parameters
    ----------
    mode : ``off`` (nothing) or ``serve``.
    host : address to bind (default 127.0.0.1).
    port : TCP port (default 8765; 0 = ephemeral, see :attr:`port`).
    output_names : names of the entries of ``y`` (architecture.md output table).
    station_positions : deflection stations (m from the front end), matching ``deflection_i``.
    n_inputs : length of ``u``: 2 (road front, rear) or 4 (+ actuator forces, N).
    topic_prefix : prepended to every channel name (default ``"/"``; e.g. ``"/ns/"``).
    frame_id : JointState header frame id.
    comfort_fs_hz : step rate (Hz); > 0 (and an ``accel_cg`` output) serves ``/comfort``,
        unless the meter is disabled at that rate (Wk needs >= 413 Hz).
    comfort_rate_hz : ``/comfort`` publish rate in sim time (Hz).
    message_backlog_size : per-client queue of outgoing messages (SDK), see the module doc.
    time_every : rows of :meth:`write` between two time broadcasts.
    name : server name shown by the app.

    The constructor stores and checks the arguments (``ValueError`` for bad ones);
    :meth:`open` starts the server, raising :class:`RecordingError` (naming
    ``foxglove.host`` / ``foxglove.port``) if it cannot be started.

    Attributes: :attr:`port` (bound port), :attr:`url`, :attr:`steps` (rows written),
    :attr:`slow_client_reports` (the SDK's "outbox full" reports seen; the SDK throttles
    them, so this counts episodes of loss, not messages; each is also logged as a WARNING).
    """

    def __init__(
        self,
        mode: str = "serve",
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        output_names: Sequence[str],
        station_positions: Sequence[float],
        n_inputs: int = 2,
        topic_prefix: str = "/",
        frame_id: str = "",
        comfort_fs_hz: float = 0.0,
        comfort_rate_hz: float = 2.0,
        message_backlog_size: int = 8192,
        time_every: int = 50,
        name: str = "flexride",
    ) -> None:
        if mode not in FOXGLOVE_MODES:
            raise ValueError(
                f"foxglove.mode must be one of {', '.join(FOXGLOVE_MODES)}; got {mode!r}"
            )
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ValueError(f"foxglove.port must be an integer 0..65535, got {port!r}")
        if not isinstance(host, str) or not host:
            raise ValueError(f"foxglove.host must be an address, got {host!r}")
        if int(n_inputs) not in (2, 4):
            raise ValueError(f"n_inputs must be 2 or 4, got {n_inputs!r}")
        if not (comfort_rate_hz > 0 and math.isfinite(comfort_rate_hz)):
            raise ValueError(f"comfort_rate_hz must be > 0, got {comfort_rate_hz!r}")
        self.mode = mode
        self.host = host
        self._port = int(port)
        self._name = name
        self.steps = 0
        self._opened = False
        self._closed = True  # until open() (mode off: always)
        self._server: Any = None
        self._ch: dict[str, Any] = {}
        self._m = int(n_inputs)
        self._time_every = max(1, int(time_every))
        self.message_backlog_size = int(message_backlog_size)
        self.slow_client_reports = 0
        self._log_handler: _SlowClientLog | None = None

        names = list(output_names)
        index = {n: i for i, n in enumerate(names)}
        for req in ("bounce", "pitch"):
            if req not in index:
                raise ValueError(f"output_names lacks {req!r}")
        self._ny = len(names)
        self._layout(names, index, len(station_positions), frame_id)
        self._prev_u: tuple[float, float] | None = None
        self._prev_t = 0
        self._comfort: Any = None
        self._comfort_period_ns = 1e9 / float(comfort_rate_hz)
        self._comfort_next = -math.inf
        if comfort_fs_hz > 0 and "accel_cg" in index:
            # None below ~413 Hz
            self._comfort = RunningComfort.if_meterable(float(comfort_fs_hz), "Wk")
            self._i_acc = index["accel_cg"]

        #: channel name (without prefix) -> ROS 2 type, in the order they are advertised
        self.topics: dict[str, str] = {
            "road/front": _F64,
            "road/rear": _F64,
            "bounce": _F64,
            "pitch": _F64,
            "state": _JS,
            "deflection": _FMA,
        }
        if self._acc is not None:
            self.topics["body_acceleration"] = _FMA
        self.topics["road/used"] = _JS
        if self._m == 4:
            self.topics.update({"actuator/front": _F64, "actuator/rear": _F64})
        if self._bvel is not None:
            self.topics["body_velocity"] = _JS
        if self._comfort is not None:
            self.topics["comfort"] = _FMA
        self.topic_prefix = topic_prefix
        self.port: int | None = None

    def _layout(
        self, names: Sequence[str], index: Mapping[str, int], S: int, frame_id: str
    ) -> None:
        """Where each message's values are in the row ``y`` (one gather, then slices) and
        the fixed CDR layouts of the messages."""
        ny = self._ny
        joints = state_joint_names(names)
        nan_slot, zero_slot = ny, ny + 1
        self._ybuf = np.zeros(ny + 2)
        self._ybuf[nan_slot] = math.nan
        nj = len(joints)
        acc = ["accel_cg"] + sorted(
            (n for n in names if re.fullmatch(r"accel_seat_\d+", n)), key=lambda n: int(n[11:])
        )
        acc = [n for n in acc if n in index]
        bvel = [n for n in ("body_velocity_front", "body_velocity_rear") if n in index]
        gather = (
            [index[j] for j in joints]
            + [index.get(f"{j}_velocity", nan_slot) for j in joints]
            + [index.get(f"deflection_{i}", zero_slot) for i in range(S)]
            + [index[n] for n in acc]
            + [index[n] for n in bvel]
        )
        self._gather = np.array(gather, dtype=np.intp)
        self._sl_pos = slice(0, nj)
        self._sl_vel = slice(nj, 2 * nj)
        self._sl_defl = slice(2 * nj, 2 * nj + S)
        self._sl_acc = slice(2 * nj + S, 2 * nj + S + len(acc))
        self._sl_bvel = slice(self._sl_acc.stop, self._sl_acc.stop + len(bvel))
        self._cdr = CdrLayouts(joints, S, frame_id)
        self._cdr_used = CdrLayouts(("front", "rear"), 0, frame_id)
        self._acc = _MultiArray("point", len(acc)) if acc else None
        self._bvel = JointStateFields(("front", "rear"), ("velocity",)) if len(bvel) == 2 else None
        self._comfort_arr = _MultiArray(COMFORT_LABEL, 3)

    def open(self) -> "FoxgloveLive":
        """Advertise the channels and start the server (mode ``off``: nothing). Returns the
        server; :attr:`port` is then the bound port.

        Raises :class:`RecordingError` naming ``foxglove.host`` / ``foxglove.port`` if the
        server cannot be started, or if ``foxglove-sdk`` is not installed.
        """
        if self._opened:
            raise RecordingError(f"foxglove.mode {self.mode!r}: the server was opened already")
        self._opened = True
        if self.mode == "off":
            return self
        try:
            import foxglove
            from foxglove.websocket import Capability
        except ImportError as e:  # pragma: no cover - depends on the install
            raise RecordingError(
                "foxglove.mode 'serve': the 'foxglove-sdk' package is not installed"
            ) from e
        self._ctx = foxglove.Context()
        schemas = {
            t: foxglove.Schema(name=t, encoding="ros2msg", data=ros2msg_definition(t).encode())
            for t in set(self.topics.values())
        }
        self._ch = {
            n: foxglove.Channel(
                self.topic_prefix + n, message_encoding="cdr", schema=schemas[t], context=self._ctx
            )
            for n, t in self.topics.items()
        }
        try:
            self._server = foxglove.start_server(
                name=self._name,
                host=self.host,
                port=self._port,
                context=self._ctx,
                capabilities=[Capability.Time],
                message_backlog_size=self.message_backlog_size,
            )
        except Exception as e:  # the SDK raises RuntimeError on bind errors
            for ch in self._ch.values():
                ch.close()
            raise RecordingError(
                f"foxglove.mode 'serve': cannot serve on foxglove.host {self.host!r} "
                f"foxglove.port {self._port}: {e}"
            ) from e
        self.port = int(self._server.port)
        self._closed = False
        sdk_log = logging.getLogger(SDK_LOSSY_LOGGER)
        if sdk_log.getEffectiveLevel() > logging.INFO:
            sdk_log.setLevel(logging.INFO)
        self._log_handler = _SlowClientLog(self)
        sdk_log.addHandler(self._log_handler)
        return self

    def _not_open(self) -> None:
        """A write while not serving: nothing when off or closed; RecordingError before
        :meth:`open`."""
        if not self._opened and self.mode != "off":
            raise RecordingError(
                f"foxglove.mode {self.mode!r}: the server is not open (call open())"
            )

    # -- writing -------------------------------------------------------------

    @property
    def url(self) -> str | None:
        """``ws://host:port`` of the server (None when off or closed)."""
        if self._server is None or self.port is None:
            return None
        h = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{h}:{self.port}"

    def write(self, t_ns: int, u: Sequence[float], y: np.ndarray) -> None:
        """One step: sim time ``t_ns`` (ns), inputs ``u`` (m, m[, N, N]), outputs ``y``.
        Encodes and sends only the channels some client subscribes to."""
        if self._closed:
            return self._not_open()
        t_ns = int(t_ns)
        ch = self._ch
        front, rear = float(u[0]), float(u[1])
        if self._comfort is not None:
            self._comfort.update(float(y[self._i_acc]))
        buf = self._ybuf
        buf[: self._ny] = y
        v = buf.take(self._gather)
        cdr = self._cdr
        f64 = cdr.float64
        if ch["road/front"].has_sinks():
            ch["road/front"].log(f64(front), log_time=t_ns)
        if ch["road/rear"].has_sinks():
            ch["road/rear"].log(f64(rear), log_time=t_ns)
        if ch["bounce"].has_sinks():
            ch["bounce"].log(f64(float(v[0])), log_time=t_ns)
        if ch["pitch"].has_sinks():
            ch["pitch"].log(f64(float(v[1])), log_time=t_ns)
        sec, nsec = divmod(t_ns, 1_000_000_000)
        if ch["state"].has_sinks():
            ch["state"].log(
                cdr.joint_state(sec, nsec, v[self._sl_pos].tolist(), v[self._sl_vel].tolist()),
                log_time=t_ns,
            )
        if ch["deflection"].has_sinks():
            ch["deflection"].log(cdr.float64_multi_array(v[self._sl_defl].tolist()), log_time=t_ns)
        if self._acc is not None and ch["body_acceleration"].has_sinks():
            ch["body_acceleration"].log(self._acc.encode(v[self._sl_acc]), log_time=t_ns)
        prev = self._prev_u
        went_back = prev is not None and t_ns < self._prev_t
        if prev is None or t_ns <= self._prev_t:
            rate = (0.0, 0.0)
        else:
            dt = (t_ns - self._prev_t) * 1e-9
            rate = ((front - prev[0]) / dt, (rear - prev[1]) / dt)
        self._prev_u, self._prev_t = (front, rear), t_ns
        if ch["road/used"].has_sinks():
            ch["road/used"].log(
                self._cdr_used.joint_state(sec, nsec, (front, rear), rate), log_time=t_ns
            )
        if self._m == 4:
            if ch["actuator/front"].has_sinks():
                ch["actuator/front"].log(f64(float(u[2])), log_time=t_ns)
            if ch["actuator/rear"].has_sinks():
                ch["actuator/rear"].log(f64(float(u[3])), log_time=t_ns)
        if self._bvel is not None and ch["body_velocity"].has_sinks():
            ch["body_velocity"].log(
                self._bvel.encode(sec, nsec, v[self._sl_bvel].tolist()), log_time=t_ns
            )
        if went_back:  # sim time went back (a replay): restart the throttle
            self._comfort_next = -math.inf
        if self._comfort is not None and t_ns >= self._comfort_next:
            nxt = self._comfort_next + self._comfort_period_ns
            self._comfort_next = (
                nxt
                if t_ns < nxt < t_ns + self._comfort_period_ns
                else t_ns + self._comfort_period_ns
            )
            if ch["comfort"].has_sinks():
                c = self._comfort
                ch["comfort"].log(
                    self._comfort_arr.encode(np.array([c.a_w, c.mtvv, c.vdv])), log_time=t_ns
                )
        self.steps += 1
        if self.steps % self._time_every == 0:
            self._server.broadcast_time(t_ns)

    def write_rows(self, t_ns: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        """Many steps: ``t_ns`` (N,), ``u`` (N, n_inputs), ``y`` (N, ny); then one time
        broadcast."""
        if self._closed:
            return self._not_open()
        t_ns = np.asarray(t_ns, dtype=np.int64)
        u = np.asarray(u, dtype=float).reshape(len(t_ns), -1)
        y = np.asarray(y, dtype=float).reshape(len(t_ns), self._ny)
        for k in range(len(t_ns)):
            self.write(int(t_ns[k]), u[k], y[k])
        if len(t_ns):
            self._server.broadcast_time(int(t_ns[-1]))

    # -- lifecycle -----------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Unadvertise the channels and stop the server (clients are disconnected). Idempotent."""
        if self._closed:
            return
        self._closed = True
        for ch in self._ch.values():
            ch.close()
        s, self._server = self._server, None
        if s is not None:
            s.stop()
        if self._log_handler is not None:
            logging.getLogger(SDK_LOSSY_LOGGER).removeHandler(self._log_handler)
            self._log_handler = None

    def __enter__(self) -> "FoxgloveLive":
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------
# Wiring helpers (node parameters -> JSON-able keyword arguments -> output-process sink)
# ---------------------------------------------------------------------------


def beyond_loopback(host: str) -> bool:
    """Whether binding ``host`` reaches beyond this machine: anything but ``localhost`` and a
    loopback address (``0.0.0.0`` / ``::`` bind every interface; a name may resolve anywhere)."""
    if host.strip().lower() == "localhost":
        return False
    try:
        return not ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return True


def foxglove_spec(
    values: Mapping[str, Any],
    output_names: Sequence[str],
    stations_m: Sequence[float],
    *,
    n_inputs: int,
    rate_hz: float,
) -> dict[str, Any] | None:
    """:class:`FoxgloveLive` keyword arguments (JSON-serializable) from the node parameters
    ``foxglove.mode`` (off | serve), ``foxglove.host``, ``foxglove.port`` and, if present,
    ``comfort.rate_hz`` (0 = no ``/comfort``); None when the mode is ``off``.

    ``rate_hz`` is the node's step rate (Hz). Raises ``ValueError`` naming the parameter.
    """
    mode = values.get("foxglove.mode", "off")
    if mode not in FOXGLOVE_MODES:
        raise ValueError(f"foxglove.mode must be one of {', '.join(FOXGLOVE_MODES)}; got {mode!r}")
    if mode == "off":
        return None
    host = values.get("foxglove.host", DEFAULT_HOST)
    port = values.get("foxglove.port", DEFAULT_PORT)
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"foxglove.port must be an integer 0..65535, got {port!r}")
    if not isinstance(host, str) or not host:
        raise ValueError(f"foxglove.host must be an address, got {host!r}")
    comfort_hz = float(values.get("comfort.rate_hz", 0.0) or 0.0)
    return dict(
        mode=mode,
        host=host,
        port=int(port),
        output_names=list(output_names),
        station_positions=[float(x) for x in stations_m],
        n_inputs=int(n_inputs),
        comfort_fs_hz=float(rate_hz) if comfort_hz > 0 else 0.0,
        comfort_rate_hz=comfort_hz if comfort_hz > 0 else 2.0,
    )


def open_foxglove(
    spec: Mapping[str, Any] | None,
    sinks: dict[str, Callable],
    closers: dict[str, Callable],
    on_open_failed: Callable[[str, str], Any],
) -> FoxgloveLive | None:
    """Open sink ``foxglove`` from :func:`foxglove_spec` keyword arguments into the output
    process's ``sinks`` (``f(t_ns, u_list, y_row)``) and ``closers``; an open failure is
    reported as ``on_open_failed("foxglove", message)``. Returns the sink (None if not opened)."""
    if not spec:
        return None
    try:
        kw = dict(spec)
        live = FoxgloveLive(kw.pop("mode", "serve"), **kw).open()
    except Exception as e:  # the SDK raises assorted errors
        on_open_failed("foxglove", str(e) or type(e).__name__)
        return None
    sinks["foxglove"] = live.write
    closers["foxglove"] = live.close
    return live
