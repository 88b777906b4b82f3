"""Rerun streaming of the simulation: every step's scalars, and an animated deflected beam.

Every scalar the model outputs, the inputs, and (optionally) the running comfort metrics
are logged for EVERY step, on the ``sim_time`` timeline (a duration, exact to the ns of
the step's ``t_ns``), in column batches (``send_columns``).  Point samples at a display
rate would alias: the first bending mode (~39 Hz) sampled at 30 Hz shows as a false
~9 Hz.  Only the beam drawing is throttled to ``rate_hz`` (a display rate).

Entities, one per kind (one time series view each in the blueprint); each scalar entity
holds several series, one scalar per series per row, in the order given, each named after
its output (``SeriesLines`` names); ``RerunStreamer.groups`` lists them for a run:

=====================  ===============================================  ==================
entity                 series (outputs / inputs)                        unit
=====================  ===============================================  ==================
displacement           bounce, pitch, wheel_front, wheel_rear           m, rad
velocity               ``*_velocity``, body_velocity_*, susp_velocity_*  m/s, rad/s
acceleration           bounce/pitch_acceleration, accel_cg, accel_seat_i  m/s^2, rad/s^2
suspension/deflection  susp_defl_front, susp_defl_rear                  m
suspension/force       susp_force_front, susp_force_rear                N
tyre/deflection        tyre_defl_front, _rear (with wheels)             m
tyre/load              tyre_load_front, _rear (with wheels)             N
bending                deflection_mid, eta_<i>                          m
bending/stations       deflection_<i> (v at station i)                  m
other                  any other output (nothing is left out)
road                   front, rear: inputs u[0], u[1] (road elevation)  m
actuator               front, rear: inputs u[2], u[3] (n_inputs = 4)    N
comfort                a_w, mtvv, vdv: running ISO 2631-1 Wk metrics    m/s^2, m/s^1.75
                       of accel_cg since the start (comfort_fs_hz > 0)
beam/shape             LineStrips2D at ``rate_hz``, see below
beam/road              Points2D: road under the front and rear ends
beam/reference         LineStrips2D: the undeformed beam (static)
=====================  ===============================================  ==================

One entity per kind rather than per series: a row's time and row id are then stored once
for all its series (the .rrd is about half the size, docs/measurements.md).

Beam drawing: point ``i`` is ``(x_i, -(rigid_scale * r(x_i) + exaggeration * v(x_i)))``
with ``r(x) = bounce + pitch * (x - L/2)`` the rigid line through the spring points and
``v`` the bending deflection (``v(0) = v(L) = 0``, model.md §2), so with both factors 1
it is the true ``w(x)``. The vertical axis is negated because rerun's 2D views draw y
down; up on screen is up on the vehicle. The front end (x = 0) is on the left.

A blueprint (:meth:`RerunStreamer.blueprint`) is sent with the stream: displacements,
accelerations, suspension (deflection | force) and bending on the left; the beam view
and tabs with road, comfort, tyres, velocities, actuators and stations on the right.
Series are drawn with min/max aggregation, so a zoomed-out plot shows the true envelope.

Headless use (no display; ``rerun file.rrd`` needs one and fails without):

* save: ``rerun.mode: save`` writes an .rrd; check it with ``rerun rrd verify FILE`` and
  ``rerun rrd print FILE`` (``-v`` lists the chunks); read it in Python with
  ``rerun.chunk.RrdReader(FILE)``; view it later in a browser with
  ``rerun --serve-web --bind 127.0.0.1 --web-viewer-port 9090 FILE`` and open
  ``http://127.0.0.1:9090`` (``--bind`` defaults to 0.0.0.0: give it).
* live: ``rerun --serve-web --bind 127.0.0.1 --port 9876 --web-viewer-port 9090`` hosts
  the web viewer and a gRPC proxy on loopback; run the node with ``rerun.mode: connect``
  (default ``rerun.url`` is that proxy).  Or ``rerun.mode: serve`` (the node's own gRPC
  server on 127.0.0.1) and ``rerun --serve-web --bind 127.0.0.1 --web-viewer-port 9090
  rerun+http://127.0.0.1:9876/proxy``.  Not ``rr.serve_web_viewer``: it binds 0.0.0.0.

``rerun`` is imported lazily; mode ``off`` works without it.
"""

from __future__ import annotations

import math
import os
import re
import sys
import threading
from typing import Any, Mapping, Sequence
from urllib.parse import urlparse

import numpy as np

from ..solver.comfort import RunningComfort
from .mcap_recorder import RecordingError
from .paths import NOFOLLOW

__all__ = [
    "RERUN_MODES",
    "RerunStreamer",
    "DEFAULT_URL",
    "series_entity",
    "port_from_url",
    "url_host",
]

RERUN_MODES = ("off", "save", "spawn", "connect", "serve")
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
SERVE_HOST = "127.0.0.1"  # serve mode never binds other interfaces
TIMELINE = "sim_time"
COMFORT_NAMES = ("a_w", "mtvv", "vdv")

_KINDS = (  # (regex on the output name, entity of its kind), first match wins
    (re.compile(r"susp_defl_\w+"), "suspension/deflection"),
    (re.compile(r"susp_force_\w+"), "suspension/force"),
    (re.compile(r"tyre_defl_\w+"), "tyre/deflection"),
    (re.compile(r"tyre_load_\w+"), "tyre/load"),
    (re.compile(r"deflection_\d+"), "bending/stations"),
    (re.compile(r"deflection_mid|eta_\d+"), "bending"),
    (re.compile(r".*_velocity(_\w+)?|body_velocity_\w+"), "velocity"),
    (re.compile(r"bounce_acceleration|pitch_acceleration|accel_\w+"), "acceleration"),
    (re.compile(r"bounce|pitch|wheel_\w+"), "displacement"),
)


def series_entity(name: str) -> str:
    """Entity path (kind) holding the series of model output ``name`` (table above)."""
    for rx, entity in _KINDS:
        if rx.fullmatch(name):
            return entity
    return "other"


def _blueprint(groups: Mapping[str, Any], length_m: float) -> Any:
    """The rerun blueprint of a run with these series ``groups`` (entity -> names) and beam
    length: the ride at a glance (time series by kind, the beam view)."""
    import rerun.blueprint as rrb

    L = length_m

    def has(entity: str) -> bool:
        return entity in groups

    def ts(origin: str, name: str, contents: Any = "$origin/**") -> Any:
        return rrb.TimeSeriesView(origin="/" + origin, name=name, contents=contents)

    left = [
        ts("displacement", "displacements (m, pitch rad)"),
        ts("acceleration", "accelerations (m/s², pitch rad/s²)"),
        rrb.Horizontal(
            ts("suspension/deflection", "suspension deflection (m)"),
            ts("suspension/force", "suspension force (N)"),
        ),
        ts(
            "bending",
            "bending: mid-span deflection, modal coordinates (m)",
            contents=["+ $origin/**", "- $origin/stations/**"],
        ),
    ]
    tabs = [ts("road", "road (m)")]
    for origin, name in (
        ("comfort", "comfort Wk (a_w, MTVV m/s², VDV m/s^1.75)"),
        ("tyre/load", "tyre load (N)"),
        ("tyre/deflection", "tyre deflection (m)"),
        ("velocity", "velocities (m/s, rad/s)"),
        ("actuator", "actuator force (N)"),
        ("bending/stations", "deflection at the stations (m)"),
        ("other", "other"),
    ):
        if has(origin):
            tabs.append(ts(origin, name))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*left, row_shares=[1, 1, 1, 1]),
            rrb.Vertical(
                rrb.Spatial2DView(
                    origin="/beam",
                    name="beam (bending exaggerated)",
                    visual_bounds=rrb.VisualBounds2D(
                        x_range=[-0.1 * L, 1.1 * L], y_range=[-0.3 * L, 0.3 * L]
                    ),
                ),
                rrb.Tabs(*tabs),
                row_shares=[1, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=True,
    )


def url_host(url: str) -> str | None:
    """The host a rerun URL names (``rerun+http://HOST:PORT/proxy``), or None."""
    return urlparse(re.sub(r"^rerun\+", "", url)).hostname


def port_from_url(url: str) -> int:
    """The port of a rerun URL (default 9876); ValueError naming rerun.url if bad."""
    u = urlparse(re.sub(r"^rerun\+", "", url))
    try:
        port = u.port
    except ValueError as e:
        raise ValueError(f"rerun.url {url!r}: bad port") from e
    return 9876 if port is None else port


def _open_sink(
    rr: Any, s: Any, mode: str, blueprint: Any, path: str, url: str, server_memory_limit: str
) -> str | None:
    """Give recording stream ``s`` the sink of ``mode`` (save to ``path``, serve, connect to
    ``url``, spawn a viewer) with ``blueprint``; returns the URI served (``serve``) or None.
    Raises :class:`RecordingError` naming the parameter."""
    if mode == "save":
        try:
            d = os.path.dirname(os.path.abspath(path))
            os.makedirs(d, exist_ok=True)
            # fail here, clearly, rather than in a rerun thread; never through a link
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | NOFOLLOW, 0o666))
            s.save(path, default_blueprint=blueprint)
        except OSError as e:
            raise RecordingError(
                f"rerun.mode 'save': cannot write rerun.path {path!r}: {e.strerror or e}"
            ) from e
        except Exception as e:
            raise RecordingError(
                f"rerun.mode 'save': cannot write rerun.path {path!r}: {e}"
            ) from e
    elif mode == "serve":
        port = port_from_url(url)
        try:
            sink = rr.GrpcServerSink(
                bind_ip=SERVE_HOST, port=port, server_memory_limit=server_memory_limit
            )
            s.set_sinks(sink, default_blueprint=blueprint)
        except Exception as e:
            raise RecordingError(
                f"rerun.mode 'serve': cannot serve on {SERVE_HOST}:{port}: {e}"
            ) from e
        return f"rerun+http://{SERVE_HOST}:{port}/proxy"
    elif mode == "connect":
        try:
            s.connect_grpc(url, default_blueprint=blueprint)
        except Exception as e:
            raise RecordingError(
                f"rerun.mode 'connect': cannot connect to rerun.url {url!r}: {e}"
            ) from e
    elif mode == "spawn":
        # Without a display the viewer dies at once and the SDK only warns after ~10 s.
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            raise RecordingError(
                "rerun.mode 'spawn' needs a display (DISPLAY / WAYLAND_DISPLAY unset); "
                "use rerun.mode 'save' or 'serve' instead"
            )
        port = port_from_url(url)
        try:
            s.spawn(port=port, default_blueprint=blueprint)
        except Exception as e:
            raise RecordingError(f"rerun.mode 'spawn': cannot start the rerun viewer: {e}") from e
    return None


class ViewerTimeout(RecordingError):
    """The viewer did not take the stream's end in time.  The rerun SDK's sending thread then
    also blocks the interpreter's exit: a process that got this should leave with
    ``os._exit`` once its other files are finished."""


def _check_arguments(
    mode: str, rate_hz: float, length_m: float, batch: int, n_inputs: int, comfort_fs_hz: float
) -> None:
    """ValueError naming the first of :class:`RerunStreamer`'s arguments that is invalid."""
    if mode not in RERUN_MODES:
        raise ValueError(f"rerun.mode must be one of {', '.join(RERUN_MODES)}; got {mode!r}")
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"rerun.rate_hz must be > 0, got {rate_hz!r}")
    if not length_m > 0:
        raise ValueError(f"length_m must be > 0, got {length_m!r}")
    if int(batch) < 1:
        raise ValueError(f"batch must be >= 1, got {batch!r}")
    if int(n_inputs) not in (2, 4):
        raise ValueError(f"n_inputs must be 2 or 4, got {n_inputs!r}")
    if not (comfort_fs_hz >= 0 and math.isfinite(comfort_fs_hz)):
        raise ValueError(f"comfort_fs_hz must be >= 0, got {comfort_fs_hz!r}")


def _log_static(rr: Any, s: Any, x: np.ndarray, groups: Mapping[str, Sequence[str]]) -> None:
    """The static entities of stream ``s``: the beam's reference line, shape and road points
    styles, and the series names of each entity of ``groups``."""
    ref = np.column_stack([x, np.zeros_like(x)])
    s.log(
        "beam/reference",
        rr.LineStrips2D([ref], colors=[[128, 128, 128]], radii=0.005),
        static=True,
    )
    s.log(
        "beam/shape",
        rr.LineStrips2D.from_fields(colors=[[255, 140, 0]], radii=0.02),
        static=True,
    )
    s.log(
        "beam/road",
        rr.Points2D.from_fields(colors=[[40, 120, 255]], radii=0.04, labels=["front", "rear"]),
        static=True,
    )
    for entity, labels in groups.items():
        s.log(
            entity,
            rr.SeriesLines(names=list(labels), aggregation_policy="minmax"),
            static=True,
        )


class RerunStreamer:
    """Stream every simulation step to rerun (scalars every step, beam at ``rate_hz``).

    Parameters
    ----------
    mode : ``off`` (nothing), ``save`` (write ``path`` .rrd), ``spawn`` (start a native
        viewer; needs a display), ``connect`` (gRPC client to ``url``), ``serve`` (host a gRPC
        server on 127.0.0.1, port from ``url``, default 9876).
    path : .rrd output file for ``save``.
    url : viewer / server URL (``connect``: where to send; ``serve``: its port is used).
    rate_hz : display rate of the beam drawing in sim time (Hz). Scalars are never throttled.
    output_names : names of the entries of ``y`` (architecture.md output table).
    stations_m : deflection stations (m from the front end), matching ``deflection_i``.
    length_m : beam length L (m).
    exaggeration : scale of the bending deflection in the beam drawing (-).
    rigid_scale : scale of the rigid motion (bounce line) in the beam drawing (-).
    application_id : rerun application id.
    recording_id : rerun recording id (default: random).
    batch : most steps buffered before a column send (>= 1).
    batch_s : most sim time (s) buffered before a column send (default 0.5 s when saving,
        0.1 s for a live viewer); :meth:`flush` and :meth:`close` send the rest.
    n_inputs : length of the input row ``u``: 2 (road front, rear) or 4 (+ actuator forces).
    comfort_fs_hz : step rate (Hz) of the run; > 0 (and an ``accel_cg`` output) also logs the
        running ISO 2631-1 Wk ``a_w``, ``MTVV``, ``VDV`` of accel_cg every step. 0 = off; also
        off when the meter is disabled at that rate (Wk needs >= 413 Hz: no false values).
    server_memory_limit : ``serve``: memory the gRPC server keeps for viewers that connect
        later (rerun size string); beyond it the OLDEST data is dropped from that buffer (a
        connected viewer has already received it). A 1 kHz run takes ~0.9 MB/s there, so the
        default keeps the last ~5 min (docs/measurements.md).

    The constructor stores and checks the arguments (ValueError naming the parameter);
    :meth:`open` opens the mode's sink (``with RerunStreamer(...) as r`` opens it).
    Feeding: :meth:`write` (one ``(t_ns, u, y)`` row, the output process's row interface),
    :meth:`write_rows` (arrays of rows), or :meth:`log` (``t_s, front, rear, y``). ``t_ns``
    should increase; a sim time going back (reset) restarts the beam's display throttle.
    """

    def __init__(
        self,
        mode: str,
        *,
        path: str = "",
        url: str = "",
        rate_hz: float = 30.0,
        output_names: Sequence[str],
        stations_m: Sequence[float],
        length_m: float,
        exaggeration: float = 50.0,
        rigid_scale: float = 1.0,
        application_id: str = "flexride",
        recording_id: str | None = None,
        batch: int = 1024,
        batch_s: float | None = None,
        n_inputs: int = 2,
        comfort_fs_hz: float = 0.0,
        server_memory_limit: str = "256MiB",
    ) -> None:
        _check_arguments(mode, rate_hz, length_m, batch, n_inputs, comfort_fs_hz)
        self.mode = mode
        self.path = str(path)
        self.url = url or DEFAULT_URL
        self.server_memory_limit = str(server_memory_limit)
        self.rate_hz = float(rate_hz)
        self._application_id = application_id
        self._recording_id = recording_id
        self._period_ns = 1e9 / self.rate_hz
        self._next_t = -math.inf  # next beam frame due (ns)
        self._last_t = -math.inf
        self.steps = 0  # steps written (every one is logged)
        self.logged = 0  # beam frames drawn
        self._opened = False
        self._closed = True  # until open() (mode off: always)
        self._stream: Any = None
        self.server_uri: str | None = None

        names = list(output_names)
        index = {n: i for i, n in enumerate(names)}
        for req in ("bounce", "pitch"):
            if req not in index:
                raise ValueError(f"output_names lacks {req!r}")
        self.output_names = tuple(names)
        self.length_m = float(length_m)
        self._x = np.asarray(stations_m, dtype=float)
        self._ny = len(names)
        self._m = int(n_inputs)
        #: output name -> entity of its kind
        self.series: dict[str, str] = {n: series_entity(n) for n in names}
        groups: dict[str, list[int]] = {}
        for j, n in enumerate(names):
            groups.setdefault(self.series[n], []).append(j)
        self._out_groups = [(e, np.array(ix, dtype=np.intp)) for e, ix in groups.items()]
        self._in_groups = [("road", np.array([0, 1], dtype=np.intp))] + (
            [("actuator", np.array([2, 3], dtype=np.intp))] if self._m == 4 else []
        )
        self._beam_layout(index, float(exaggeration), float(rigid_scale))

        self._comfort: Any = None
        if comfort_fs_hz > 0 and "accel_cg" in index:
            # None below ~413 Hz
            self._comfort = RunningComfort.if_meterable(float(comfort_fs_hz), "Wk")
            self._i_acc = index["accel_cg"]
        #: entity -> names of its series, in the order of the scalars of each row
        self.groups: dict[str, tuple[str, ...]] = {
            e: tuple(names[j] for j in ix) for e, ix in self._out_groups
        }
        self.groups["road"] = ("front", "rear")
        if self._m == 4:
            self.groups["actuator"] = ("front", "rear")
        if self._comfort is not None:
            self.groups["comfort"] = COMFORT_NAMES
        # column buffers (open()): ``batch`` steps, sent when full or ``batch_s`` of sim time old
        self.batch = int(batch)
        if batch_s is None:
            batch_s = 0.5 if mode == "save" else 0.1
        self._batch_ns = float(batch_s) * 1e9
        if mode == "save" and not self.path:
            raise ValueError("rerun.mode 'save' needs rerun.path (the .rrd file)")

    def _beam_layout(
        self, index: Mapping[str, int], exaggeration: float, rigid_scale: float
    ) -> None:
        """The beam drawing's screen y = ``A @ [bounce, pitch, v_0..v_{S-1}]``, gathered
        from the row ``y`` (a slot holding 0.0 for missing deflections: rigid model)."""
        x, ny = self._x, self._ny
        S = len(x)
        self._ybuf = np.zeros(ny + 1)
        self._gather = np.array(
            [index["bounce"], index["pitch"]]
            + [index.get(f"deflection_{i}", ny) for i in range(S)],
            dtype=np.intp,
        )
        self._A = np.empty((S, 2 + S))
        self._A[:, 0] = -rigid_scale
        self._A[:, 1] = -rigid_scale * (x - self.length_m / 2)
        self._A[:, 2:] = -exaggeration * np.eye(S)
        self._rigid_scale = rigid_scale

    def _allocate_buffers(self) -> None:
        """The column buffers of one batch: steps and beam frames (at most one per step)."""
        B, S = self.batch, len(self._x)
        self._bt = np.zeros(B, dtype=np.int64)
        self._bu = np.zeros((B, self._m))
        self._by = np.zeros((B, self._ny))
        self._bc = np.zeros((B, 3))
        self._bn = 0
        self._kt = np.zeros(B, dtype=np.int64)
        self._kshape = np.zeros((B, S, 2))
        self._kshape[:, :, 0] = self._x
        self._kroad = np.zeros((B, 2, 2))
        self._kroad[:, 1, 0] = self.length_m
        self._kn = 0

    def open(self) -> "RerunStreamer":
        """Open the sink of the mode (create the .rrd, start the server or viewer, connect),
        send the blueprint and the static entities. Mode ``off``: nothing. Returns the
        streamer.

        Raises :class:`RecordingError` naming the parameter (``rerun.path``, ``rerun.url``,
        ...) if the sink cannot be opened, or if ``rerun-sdk`` is not installed.
        """
        if self._opened:
            raise RecordingError(f"rerun.mode {self.mode!r}: the streamer was opened already")
        self._opened = True
        if self.mode == "off":
            return self
        try:
            import rerun as rr
        except ImportError as e:  # pragma: no cover - depends on the install
            raise RecordingError(
                f"rerun.mode {self.mode!r}: the 'rerun-sdk' package is not installed"
            ) from e
        self._allocate_buffers()
        self._rr = rr
        self._stream = rr.RecordingStream(self._application_id, recording_id=self._recording_id)
        try:
            self.server_uri = _open_sink(
                rr,
                self._stream,
                self.mode,
                self.blueprint(),
                self.path,
                self.url,
                self.server_memory_limit,
            )
        except RecordingError:
            self._stream = None
            raise
        self._closed = False
        _log_static(rr, self._stream, self._x, self.groups)
        return self

    def _not_open(self) -> bool:
        """What a write does while the streamer is not writing: nothing (False) when off or
        closed; RecordingError before :meth:`open`."""
        if not self._opened and self.mode != "off":
            raise RecordingError(
                f"rerun.mode {self.mode!r}: the streamer is not open (call open())"
            )
        return False

    # -- setup ---------------------------------------------------------------

    def blueprint(self) -> Any:
        """The rerun blueprint: the ride at a glance (time series by kind, the beam view)."""
        return _blueprint(self.groups, self.length_m)

    # -- logging -------------------------------------------------------------

    def log(self, t_s: float, front: float, rear: float, y: np.ndarray) -> bool:
        """One step at sim time ``t_s`` (s), road inputs in m (no actuator forces: 0).
        Returns True if a beam frame was drawn for it."""
        u = (front, rear) if self._m == 2 else (front, rear, 0.0, 0.0)
        return self.write(int(round(t_s * 1e9)), u, y)

    def write(self, t_ns: int, u: Sequence[float], y: np.ndarray) -> bool:
        """One step: sim time ``t_ns`` (ns), inputs ``u`` (``n_inputs``: m, m[, N, N]),
        outputs ``y`` (``output_names``). Every scalar is logged; returns True if a beam
        frame was drawn too (at most ``rate_hz`` per second of sim time)."""
        if self._closed:
            return self._not_open()
        i = self._bn
        self._bt[i] = t_ns
        self._bu[i] = u[: self._m]
        self._by[i] = y
        if self._comfort is not None:
            c = self._comfort
            c.update(float(self._by[i, self._i_acc]))
            self._bc[i] = (c.a_w, c.mtvv, c.vdv)
        self._bn = i + 1
        self.steps += 1
        drawn = self._beam_due(t_ns)
        if drawn:
            self._draw_beam(t_ns, self._bu[i], self._by[i])
        if self._bn == self.batch or t_ns - self._bt[0] >= self._batch_ns:
            self._send_batch()
        return drawn

    def write_rows(self, t_ns: np.ndarray, u: np.ndarray, y: np.ndarray) -> int:
        """Many steps: ``t_ns`` (N,) ns, ``u`` (N, n_inputs), ``y`` (N, ny). Returns the beam
        frames drawn. Same result as N calls of :meth:`write`."""
        if self._closed:
            return int(self._not_open())
        t_ns = np.asarray(t_ns, dtype=np.int64)
        u = np.asarray(u, dtype=float).reshape(len(t_ns), -1)
        y = np.asarray(y, dtype=float).reshape(len(t_ns), self._ny)
        drawn = 0
        k, N = 0, len(t_ns)
        while k < N and not self._closed:
            i = self._bn
            n = min(N - k, self.batch - i)
            # rows up to the one that makes the batch sim-time full (as write() does)
            limit = (self._bt[0] if i else t_ns[k]) + self._batch_ns
            n = min(n, int(np.searchsorted(t_ns[k : k + n], limit, side="left")) + 1)
            sl = slice(k, k + n)
            self._bt[i : i + n] = t_ns[sl]
            self._bu[i : i + n] = u[sl, : self._m]
            self._by[i : i + n] = y[sl]
            if self._comfort is not None:
                c, out = self._comfort, self._bc
                for j, a in enumerate(y[sl, self._i_acc].tolist()):
                    c.update(a)
                    out[i + j] = (c.a_w, c.mtvv, c.vdv)
            for j in range(n):
                tj = int(t_ns[k + j])
                if self._beam_due(tj):
                    self._draw_beam(tj, self._bu[i + j], self._by[i + j])
                    drawn += 1
            self._bn = i + n
            self.steps += n
            k += n
            if self._bn == self.batch or self._bt[self._bn - 1] - self._bt[0] >= self._batch_ns:
                self._send_batch()
        return drawn

    def _beam_due(self, t_ns: int) -> bool:
        if t_ns < self._next_t and t_ns >= self._last_t:
            self._last_t = t_ns
            return False
        # a fixed grid so the mean rate is exactly rate_hz, but never in the past
        nxt = self._next_t + self._period_ns
        self._next_t = nxt if t_ns < nxt < t_ns + self._period_ns else t_ns + self._period_ns
        self._last_t = t_ns
        return True

    def _draw_beam(self, t_ns: int, u: np.ndarray, y: np.ndarray) -> None:
        if self._kn == self.batch:  # more frames than steps per batch cannot happen; be safe
            self._send_batch()
        buf = self._ybuf
        buf[: self._ny] = y
        v = buf.take(self._gather)
        k = self._kn
        self._kt[k] = t_ns
        self._kshape[k, :, 1] = self._A @ v
        self._kroad[k, 0, 1] = -self._rigid_scale * u[0]
        self._kroad[k, 1, 1] = -self._rigid_scale * u[1]
        self._kn = k + 1
        self.logged += 1

    def _send_batch(self) -> None:
        """Send the buffered steps as columns on the ``sim_time`` timeline."""
        n, self._bn = self._bn, 0
        k, self._kn = self._kn, 0
        s = self._stream
        if s is None:
            return
        rr = self._rr
        if n:
            idx = [rr.TimeColumn(TIMELINE, duration=self._bt[:n].astype("timedelta64[ns]"))]
            sends = [(e, self._by[:n], ix) for e, ix in self._out_groups]
            sends += [(e, self._bu[:n], ix) for e, ix in self._in_groups]
            if self._comfort is not None:
                sends.append(("comfort", self._bc[:n], np.arange(3)))
            for entity, block, ix in sends:
                cols = block.take(ix, axis=1)  # (n, g), a copy
                s.send_columns(
                    entity,
                    indexes=idx,
                    columns=rr.Scalars.columns(scalars=cols.reshape(-1)).partition([len(ix)] * n),
                )
        if k:
            idx = [rr.TimeColumn(TIMELINE, duration=self._kt[:k].astype("timedelta64[ns]"))]
            s.send_columns(
                "beam/shape",
                indexes=idx,
                columns=rr.LineStrips2D.columns(strips=list(self._kshape[:k].copy())),
            )
            s.send_columns(
                "beam/road",
                indexes=idx,
                columns=rr.Points2D.columns(
                    positions=self._kroad[:k].reshape(-1, 2).copy()
                ).partition([2] * k),
            )

    def flush(self) -> None:
        """Send the steps buffered so far (a live viewer then shows them)."""
        if not self._closed:
            self._send_batch()

    # -- lifecycle -----------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self, timeout_s: float = 5.0) -> None:
        """Flush pending data (at most ``timeout_s``) and disconnect; finishes a saved .rrd.
        Idempotent.  A viewer that does not take the data (``connect`` to a listener that never
        answers) is given ``timeout_s``: then :class:`ViewerTimeout` is raised and the SDK's
        sending thread is left behind (it would hold the process's exit too: see
        :class:`ViewerTimeout`)."""
        if self._closed:
            return
        try:
            self._send_batch()
        finally:
            self._closed = True
            s, self._stream = self._stream, None
            if s is not None:  # finish the .rrd even if the last batch failed

                def finish() -> None:
                    try:
                        s.flush(timeout_sec=timeout_s)
                    finally:
                        s.disconnect()

                if self.mode == "save":
                    finish()
                else:
                    th = threading.Thread(target=finish, name="rerun-close", daemon=True)
                    th.start()
                    th.join(timeout_s + 1.0)
                    if th.is_alive():
                        raise ViewerTimeout(
                            f"rerun.mode {self.mode!r}: the viewer at {self.url!r} did not take "
                            f"the last data within {timeout_s:g} s; it may miss the end of the run"
                        )

    def __enter__(self) -> "RerunStreamer":
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()
