"""Rerun streaming of the simulation (time series + animated deflected beam).

Entities (all on the ``sim_time`` timeline, a duration in s):

================  ==============  ============================================
entity            archetype       content
================  ==============  ============================================
bounce            Scalars         CG bounce (m)
pitch             Scalars         pitch (rad, REP 103, nose down positive)
deflection_mid    Scalars         bending deflection at L/2 (m)
road/front        Scalars         front road elevation (m)
road/rear         Scalars         rear road elevation (m)
beam/shape        LineStrips2D    the beam through the stations, see below
beam/road         Points2D        road elevation under the front and rear ends
beam/reference    LineStrips2D    undeformed beam (static)
================  ==============  ============================================

Beam drawing: point ``i`` is ``(x_i, -(rigid_scale * r(x_i) + exaggeration * v(x_i)))``
with ``r(x) = bounce + pitch * (x - L/2)`` the rigid line through the spring points and
``v`` the bending deflection (``v(0) = v(L) = 0``, model.md §2), so with both factors 1
it is the true ``w(x)``. The vertical axis is negated because rerun's 2D views draw y
down; up on screen is up on the vehicle. The front end (x = 0) is on the left.

A blueprint (time series views and a 2D view of the beam) is sent with the stream.
``rerun`` is imported lazily; mode ``off`` works without it.
"""
from __future__ import annotations

import math
import os
import re
import sys
from typing import Any, Sequence
from urllib.parse import urlparse

import numpy as np

from .mcap_recorder import RecordingError

__all__ = ["RERUN_MODES", "RerunStreamer", "DEFAULT_URL"]

RERUN_MODES = ("off", "save", "spawn", "connect", "serve")
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
SERVE_HOST = "127.0.0.1"  # serve mode never binds other interfaces
TIMELINE = "sim_time"


class RerunStreamer:
    """Stream the simulation to rerun, throttled by sim time.

    Parameters
    ----------
    mode : ``off`` (nothing), ``save`` (write ``path`` .rrd), ``spawn`` (start a native
        viewer; needs a display), ``connect`` (gRPC client to ``url``), ``serve`` (host a gRPC
        server on 127.0.0.1, port from ``url``, default 9876).
    path : .rrd output file for ``save``.
    url : viewer / server URL (``connect``: where to send; ``serve``: its port is used).
    rate_hz : maximum logging rate in sim time (Hz); steps in between return at once.
    output_names : names of the entries of ``y`` passed to :meth:`log`.
    stations_m : deflection stations (m from the front end), matching ``deflection_i``.
    length_m : beam length L (m).
    exaggeration : scale of the bending deflection in the beam drawing (-).
    rigid_scale : scale of the rigid motion (bounce line) in the beam drawing (-).
    application_id : rerun application id.
    recording_id : rerun recording id (default: random).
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
        batch: int | None = None,
    ) -> None:
        if mode not in RERUN_MODES:
            raise ValueError(f"rerun.mode must be one of {', '.join(RERUN_MODES)}; got {mode!r}")
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rerun.rate_hz must be > 0, got {rate_hz!r}")
        if not length_m > 0:
            raise ValueError(f"length_m must be > 0, got {length_m!r}")
        self.mode = mode
        self.path = str(path)
        self.url = url or DEFAULT_URL
        self.rate_hz = float(rate_hz)
        self._period = 1.0 / self.rate_hz
        self._next_t = -math.inf
        self._last_t = -math.inf
        self.logged = 0  # number of logged samples
        self._closed = mode == "off"
        self._stream: Any = None
        self.server_uri: str | None = None

        names = list(output_names)
        index = {n: i for i, n in enumerate(names)}
        for req in ("bounce", "pitch"):
            if req not in index:
                raise ValueError(f"output_names lacks {req!r}")
        self.length_m = float(length_m)
        x = np.asarray(stations_m, dtype=float)
        S = len(x)
        self._ny = len(names)
        zero = self._ny  # slot holding 0.0 for missing outputs (rigid model)
        self._ybuf = np.zeros(self._ny + 1)
        self._gather = np.array(
            [index["bounce"], index["pitch"], index.get("deflection_mid", zero)]
            + [index.get(f"deflection_{i}", zero) for i in range(S)], dtype=np.intp)
        # screen y = -(rigid_scale * (b + p (x - L/2)) + exaggeration * v): one small matmul
        self._A = np.empty((S, 3 + S))
        self._A[:, 0] = -rigid_scale
        self._A[:, 1] = -rigid_scale * (x - self.length_m / 2)
        self._A[:, 2] = 0.0
        self._A[:, 3:] = -exaggeration * np.eye(S)
        self._rigid_scale = float(rigid_scale)
        # Samples are sent in columns (``send_columns``), ``batch`` at a time: 7 ``log`` calls
        # per sample cost ~460 us (~1.4 % of a core at 30 Hz, ~5.7 % with rerun's threads in
        # the output process); a column send of a batch costs about what one log does.
        # Default: 0.5 s of samples when saving, 0.1 s for a live viewer.
        if batch is None:
            batch = max(1, int(round(self.rate_hz * (0.5 if mode == "save" else 0.1))))
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch!r}")
        B = self.batch = int(batch)
        self._bt = np.zeros(B)
        self._bv = np.zeros((B, 3))            # bounce, pitch, deflection_mid
        self._bu = np.zeros((B, 2))            # road front, rear
        self._bshape = np.zeros((B, S, 2))
        self._bshape[:, :, 0] = x
        self._broad = np.zeros((B, 2, 2))
        self._broad[:, 1, 0] = self.length_m
        self._bn = 0

        if mode == "off":
            return
        if mode == "save" and not self.path:
            raise ValueError("rerun.mode 'save' needs rerun.path (the .rrd file)")
        try:
            import rerun as rr
        except ImportError as e:  # pragma: no cover - depends on the install
            raise RecordingError(f"rerun.mode {mode!r}: the 'rerun-sdk' package is not installed") from e
        self._rr = rr
        self._stream = rr.RecordingStream(application_id, recording_id=recording_id)
        blueprint = self.blueprint()
        try:
            self._open_sink(mode, blueprint)
        except RecordingError:
            self._stream = None
            self._closed = True
            raise
        self._closed = False
        self._log_static(x)

    # -- setup ---------------------------------------------------------------

    def blueprint(self) -> Any:
        """The rerun blueprint: four time series views beside the 2D beam view."""
        import rerun.blueprint as rrb

        L = self.length_m
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="/bounce", name="bounce (m)"),
                    rrb.TimeSeriesView(origin="/pitch", name="pitch (rad)"),
                    rrb.TimeSeriesView(origin="/deflection_mid", name="deflection_mid (m)"),
                    rrb.TimeSeriesView(origin="/road", name="road (m)"),
                ),
                rrb.Spatial2DView(
                    origin="/beam", name="beam (bending exaggerated)",
                    visual_bounds=rrb.VisualBounds2D(
                        x_range=[-0.1 * L, 1.1 * L], y_range=[-0.3 * L, 0.3 * L]),
                ),
                column_shares=[1, 1],
            ),
            rrb.TimePanel(timeline=TIMELINE),
            collapse_panels=True,
        )

    def _open_sink(self, mode: str, blueprint: Any) -> None:
        rr, s = self._rr, self._stream
        if mode == "save":
            try:
                d = os.path.dirname(os.path.abspath(self.path))
                os.makedirs(d, exist_ok=True)
                with open(self.path, "ab"):  # fail here, clearly, rather than in a rerun thread
                    pass
                s.save(self.path, default_blueprint=blueprint)
            except OSError as e:
                raise RecordingError(
                    f"rerun.mode 'save': cannot write rerun.path {self.path!r}: {e.strerror or e}") from e
            except Exception as e:
                raise RecordingError(f"rerun.mode 'save': cannot write rerun.path {self.path!r}: {e}") from e
        elif mode == "serve":
            port = self._port_from_url(self.url)
            try:
                sink = rr.GrpcServerSink(bind_ip=SERVE_HOST, port=port)
                s.set_sinks(sink, default_blueprint=blueprint)
            except Exception as e:
                raise RecordingError(
                    f"rerun.mode 'serve': cannot serve on {SERVE_HOST}:{port}: {e}") from e
            self.server_uri = f"rerun+http://{SERVE_HOST}:{port}/proxy"
        elif mode == "connect":
            try:
                s.connect_grpc(self.url, default_blueprint=blueprint)
            except Exception as e:
                raise RecordingError(f"rerun.mode 'connect': cannot connect to rerun.url {self.url!r}: {e}") from e
        elif mode == "spawn":
            # Without a display the viewer dies at once and the SDK only warns after ~10 s.
            if sys.platform.startswith("linux") and not (
                    os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                raise RecordingError(
                    "rerun.mode 'spawn' needs a display (DISPLAY / WAYLAND_DISPLAY unset); "
                    "use rerun.mode 'save' or 'serve' instead")
            port = self._port_from_url(self.url)
            try:
                s.spawn(port=port, default_blueprint=blueprint)
            except Exception as e:
                raise RecordingError(f"rerun.mode 'spawn': cannot start the rerun viewer: {e}") from e

    @staticmethod
    def _port_from_url(url: str) -> int:
        u = urlparse(re.sub(r"^rerun\+", "", url))
        try:
            port = u.port
        except ValueError as e:
            raise ValueError(f"rerun.url {url!r}: bad port") from e
        return 9876 if port is None else port

    def _log_static(self, x: np.ndarray) -> None:
        rr, s = self._rr, self._stream
        ref = np.column_stack([x, np.zeros_like(x)])
        s.log("beam/reference", rr.LineStrips2D([ref], colors=[[128, 128, 128]], radii=0.005), static=True)
        s.log("beam/shape", rr.LineStrips2D.from_fields(colors=[[255, 140, 0]], radii=0.02), static=True)
        s.log("beam/road", rr.Points2D.from_fields(colors=[[40, 120, 255]], radii=0.04,
                                                   labels=["front", "rear"]), static=True)
        for name in ("bounce", "pitch", "deflection_mid", "road/front", "road/rear"):
            s.log(name, rr.SeriesLines(names=[name]), static=True)

    # -- logging -------------------------------------------------------------

    def log(self, t_s: float, front: float, rear: float, y: np.ndarray) -> bool:
        """Log one step at sim time ``t_s`` (s) if due; road inputs in m. Returns True if logged.

        At most ``rate_hz`` samples per second of sim time. A sim time going backwards
        (reset) restarts the throttle. Samples are buffered and sent ``batch`` at a time
        (:meth:`flush` and :meth:`close` send the rest).
        """
        if t_s < self._next_t and t_s >= self._last_t:
            self._last_t = t_s
            return False
        if self._closed:
            return False
        # schedule on a fixed grid so the mean rate is exactly rate_hz, but never in the past
        nxt = self._next_t + self._period
        self._next_t = nxt if t_s < nxt < t_s + self._period else t_s + self._period
        self._last_t = t_s
        buf = self._ybuf
        buf[: self._ny] = y
        v = buf.take(self._gather)
        i = self._bn
        self._bt[i] = t_s
        self._bv[i] = v[:3]
        self._bu[i, 0] = front
        self._bu[i, 1] = rear
        self._bshape[i, :, 1] = self._A @ v
        self._broad[i, 0, 1] = -self._rigid_scale * front
        self._broad[i, 1, 1] = -self._rigid_scale * rear
        self._bn = i + 1
        if self._bn == self.batch:
            self._send_batch()
        self.logged += 1
        return True

    def _send_batch(self) -> None:
        """Send the buffered samples as columns on the ``sim_time`` timeline."""
        n, self._bn = self._bn, 0
        if n == 0 or self._stream is None:
            return
        rr, s = self._rr, self._stream
        idx = [rr.TimeColumn(TIMELINE, duration=self._bt[:n].copy())]
        for j, name in enumerate(("bounce", "pitch", "deflection_mid")):
            s.send_columns(name, indexes=idx, columns=rr.Scalars.columns(scalars=self._bv[:n, j].copy()))
        s.send_columns("road/front", indexes=idx, columns=rr.Scalars.columns(scalars=self._bu[:n, 0].copy()))
        s.send_columns("road/rear", indexes=idx, columns=rr.Scalars.columns(scalars=self._bu[:n, 1].copy()))
        s.send_columns("beam/shape", indexes=idx,
                       columns=rr.LineStrips2D.columns(strips=list(self._bshape[:n].copy())))
        s.send_columns("beam/road", indexes=idx,
                       columns=rr.Points2D.columns(positions=self._broad[:n].reshape(-1, 2).copy()).partition([2] * n))

    def flush(self) -> None:
        """Send the samples buffered so far (a live viewer then shows them)."""
        if not self._closed:
            self._send_batch()

    # -- lifecycle -----------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self, timeout_s: float = 5.0) -> None:
        """Flush pending data (at most ``timeout_s``) and disconnect; finishes a saved .rrd. Idempotent."""
        if self._closed:
            return
        try:
            self._send_batch()
        finally:
            self._closed = True
            s, self._stream = self._stream, None
            if s is not None:      # finish the .rrd even if the last batch failed
                try:
                    s.flush(timeout_sec=timeout_s)
                finally:
                    s.disconnect()

    def __enter__(self) -> "RerunStreamer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
