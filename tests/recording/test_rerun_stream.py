"""RerunStreamer: every step's scalars in real .rrd files, read back with rerun's own reader
(``rerun.chunk.RrdReader``) and checked with the rerun CLI; headless viewing on loopback only."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from rosutil import free_port

from flexride_ros.recording import RecordingError, RerunStreamer
from flexride_ros.recording.rerun_stream import series_entity

RERUN = Path(sys.executable).with_name("rerun")
STATIONS = np.linspace(0.0, 4.0, 9)
NAMES = [
    "bounce",
    "pitch",
    "bounce_velocity",
    "pitch_velocity",
    "eta_1",
    "eta_2",
    "deflection_mid",
] + [f"deflection_{i}" for i in range(len(STATIONS))]
try:
    import rerun  # noqa: F401

    HAVE_RERUN = True
except ImportError:  # the solver installs without it (requirements.txt)
    HAVE_RERUN = False
needs_rerun = pytest.mark.skipif(not HAVE_RERUN, reason="rerun-sdk not installed")
needs_cli = pytest.mark.skipif(not RERUN.exists(), reason="rerun CLI not installed")


def make(mode: str, **kw) -> RerunStreamer:
    kw.setdefault("output_names", NAMES)
    kw.setdefault("stations_m", STATIONS)
    kw.setdefault("length_m", 4.0)
    return RerunStreamer(mode, **kw).open()


def synthetic(
    n: int, dt_s: float = 1e-3, f_hz: float = 38.8
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t_ns, u, y)`` of ``n`` steps: a ``f_hz`` sine in deflection_mid and the stations."""
    t_ns = np.arange(n, dtype=np.int64) * int(round(dt_s * 1e9))
    t = t_ns * 1e-9
    y = np.zeros((n, len(NAMES)))
    y[:, 0] = 0.01 * np.sin(2 * t)
    y[:, 1] = 0.002 * np.cos(3 * t)
    y[:, 6] = 1e-3 * np.sin(2 * np.pi * f_hz * t)
    y[:, 7:] = y[:, 6:7] * np.sin(np.pi * STATIONS / 4.0)
    u = np.column_stack([0.005 * np.sin(t), 0.005 * np.sin(t - 0.3)])
    return t_ns, u, y


def read_rrd(path: Path) -> dict[str, dict[str, tuple[np.ndarray, list]]]:
    """``{entity: {component: (sim_time ns, values)}}`` of every temporal chunk, in time order,
    read with rerun's own reader."""
    from rerun.chunk import RrdReader

    acc: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for chunk in RrdReader(str(path)).stream():
        rb = chunk.to_record_batch()
        if "sim_time" not in rb.schema.names:
            continue
        t = rb.column("sim_time").cast("int64").to_numpy()
        for name in rb.schema.names:
            if name in ("sim_time", "rerun.controls.RowId"):
                continue
            acc[chunk.entity_path][name].extend(zip(t.tolist(), rb.column(name).to_pylist()))
    out: dict[str, dict[str, tuple[np.ndarray, list]]] = {}
    for e, comps in acc.items():
        out[e] = {}
        for c, rows in comps.items():
            rows.sort(key=lambda r: r[0])
            out[e][c] = (np.array([r[0] for r in rows], dtype=np.int64), [r[1] for r in rows])
    return out


def series(
    rrd: dict, r: RerunStreamer, name: str, entity: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(sim_time ns, values)`` of series ``name`` (an output, or an input / comfort name
    with its ``entity``): its column in the rows of the kind's entity."""
    entity = r.series[name] if entity is None else entity
    t, v = rrd["/" + entity]["Scalars:scalars"]
    labels = r.groups[entity]
    assert all(len(x) == len(labels) for x in v)
    return t, np.array([x[labels.index(name)] for x in v])


def static_names(path: Path) -> dict[str, list[str]]:
    """``{entity: SeriesLines names}`` logged statically."""
    from rerun.chunk import RrdReader

    out = {}
    for chunk in RrdReader(str(path)).stream():
        d = chunk.to_record_batch().to_pydict()
        if "SeriesLines:names" in d:
            out[chunk.entity_path] = d["SeriesLines:names"][0]
    return out


def peak_hz(x: np.ndarray, fs_hz: float, above_hz: float = 0.0, pad: int = 1 << 19) -> float:
    """Frequency of the largest Hann-windowed, zero-padded DFT bin (bin 1/pad/fs: 2 mHz
    at 1 kHz)."""
    X = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)), pad))
    f = np.fft.rfftfreq(pad, 1.0 / fs_hz)
    sel = f > above_hz
    return float(f[sel][np.argmax(X[sel])])


def verify(path: Path) -> None:
    v = subprocess.run(
        [str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert v.returncode == 0, v.stderr


@needs_rerun
@needs_cli
def test_every_step_logged_and_the_spectrum_is_true(tmp_path):
    """A 38.8 Hz sine at 1 kHz (the paper vehicle's first bending mode): every step's sample
    is in the .rrd, exactly, and its spectrum peaks at 38.8 Hz (30 Hz point samples would put
    the peak at |38.8 - 30| = 8.8 Hz)."""
    path = tmp_path / "sine.rrd"
    t_ns, u, y = synthetic(5000)
    r = make("save", path=str(path), rate_hz=30.0)
    frames = sum(r.write(int(t), u[k], y[k]) for k, t in enumerate(t_ns))
    r.close()
    r.close()  # idempotent
    assert r.steps == len(t_ns)
    assert abs(frames - 30 * 5) <= 1 and frames == r.logged  # the beam at its display rate
    verify(path)
    rrd = read_rrd(path)
    tt, v = series(rrd, r, "deflection_mid")
    np.testing.assert_array_equal(tt, t_ns)  # every step, exact times
    np.testing.assert_array_equal(v, y[:, 6])  # and exact values
    assert abs(peak_hz(v, 1000.0) - 38.8) <= 0.01 * 38.8
    for j, name in enumerate(NAMES):  # every output, every step
        tt, v = series(rrd, r, name)
        np.testing.assert_array_equal(tt, t_ns, err_msg=name)
        np.testing.assert_array_equal(v, y[:, j], err_msg=name)
    for j, side in enumerate(("front", "rear")):
        tt, v = series(rrd, r, side, "road")
        np.testing.assert_array_equal(tt, t_ns)
        np.testing.assert_array_equal(v, u[:, j])
    bt, shapes = rrd["/beam/shape"]["LineStrips2D:strips"]
    assert len(bt) == frames and set(bt.tolist()) <= set(t_ns.tolist())
    # the drawing: screen y = -(bounce + pitch (x - L/2) + 50 v) at the stations
    k = int(np.searchsorted(t_ns, bt[10]))
    want = -(y[k, 0] + y[k, 1] * (STATIONS - 2.0) + 50.0 * y[k, 7:])
    np.testing.assert_allclose(
        np.array(shapes[10][0])[:, 1], want, rtol=1e-6, atol=1e-9
    )  # float32


@needs_rerun
@pytest.mark.parametrize("batch,batch_s", [(1, None), (7, None), (1024, 0.0137)])
def test_write_rows_equals_write_and_partial_batches(tmp_path, batch, batch_s):
    """Rows fed one by one or as arrays (split unevenly) give the same .rrd content, the
    partial last batch included."""
    t_ns, u, y = synthetic(1003)
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    ra = make("save", path=str(a), rate_hz=50.0, batch=batch, batch_s=batch_s)
    for k in range(len(t_ns)):
        ra.write(int(t_ns[k]), u[k], y[k])
    ra.close()
    rb = make("save", path=str(b), rate_hz=50.0, batch=batch, batch_s=batch_s)
    drawn = 0
    for lo, hi in ((0, 1), (1, 250), (250, 251), (251, 1003)):
        drawn += rb.write_rows(t_ns[lo:hi], u[lo:hi], y[lo:hi])
    rb.close()
    assert drawn == rb.logged == ra.logged
    da, db = read_rrd(a), read_rrd(b)
    assert da.keys() == db.keys()
    for e in da:
        for c in da[e]:
            np.testing.assert_array_equal(da[e][c][0], db[e][c][0], err_msg=f"{e} {c}")
            assert da[e][c][1] == db[e][c][1], (e, c)
    tt, v = series(da, ra, "bounce")
    np.testing.assert_array_equal(tt, t_ns)


def _full_model(tmp_path):
    """Paper vehicle with wheels, two seats and actuators: every kind of output."""
    from flexride_ros.config import load_preset
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping, params_to_flat

    flat = params_to_flat(load_preset("paper"))
    for c in ("front", "rear"):
        flat.update(
            {
                f"wheels.{c}.mass": 40.0,
                f"wheels.{c}.tyre_stiffness": 2.0e5,
                f"wheels.{c}.tyre_damping": 100.0,
            }
        )
    flat.update({"output.seats": [1.0, 3.0], "actuators.enabled": True})
    model = build_model(params_from_mapping(flat))
    return model, discretize(model.system, model.outputs, 1e-3)


@needs_rerun
def test_all_kinds_and_comfort_every_step(tmp_path):
    """Wheels, seats, actuators: accelerations, suspension, tyres, velocities and actuator
    forces are all there for every step; comfort equals the batch ISO 2631-1 meter."""
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.comfort import comfort_metrics

    model, dm = _full_model(tmp_path)
    N = 3000
    rng = np.random.default_rng(7)
    road = np.cumsum(rng.normal(0.0, 2e-4, N))
    u = np.column_stack([road, np.roll(road, 120), 50 * np.sin(np.arange(N) * 0.01), np.zeros(N)])
    y = simulate_batch(dm, u).outputs
    t_ns = np.arange(N, dtype=np.int64) * 1_000_000
    path = tmp_path / "full.rrd"
    r = RerunStreamer(
        "save",
        path=str(path),
        output_names=dm.output_names,
        stations_m=model.stations.tolist(),
        length_m=model.wheelbase,
        n_inputs=4,
        comfort_fs_hz=1000.0,
    ).open()
    r.write_rows(t_ns, u, y)
    r.close()
    rrd = read_rrd(path)
    kinds = {e.split("/")[0] for e in r.groups}
    assert {"displacement", "velocity", "acceleration", "suspension", "tyre", "bending"} <= kinds
    assert "other" not in kinds
    for name, kind in (
        ("accel_cg", "acceleration"),
        ("accel_seat_1", "acceleration"),
        ("pitch_acceleration", "acceleration"),
        ("susp_force_rear", "suspension/force"),
        ("susp_defl_front", "suspension/deflection"),
        ("tyre_load_front", "tyre/load"),
        ("wheel_rear", "displacement"),
        ("body_velocity_front", "velocity"),
    ):
        assert name in r.groups[kind]
    names = static_names(path)  # the legend: output names
    for entity, labels in r.groups.items():
        assert names["/" + entity] == list(labels), entity
    for j, name in enumerate(dm.output_names):
        tt, v = series(rrd, r, name)
        np.testing.assert_array_equal(tt, t_ns, err_msg=name)
        np.testing.assert_array_equal(v, y[:, j], err_msg=name)
    for j, e in enumerate(("road/front", "road/rear", "actuator/front", "actuator/rear")):
        entity, side = e.split("/")
        np.testing.assert_array_equal(series(rrd, r, side, entity)[1], u[:, j], err_msg=e)
    ref = comfort_metrics(y[:, dm.output_names.index("accel_cg")], 1000.0, "Wk")
    for name, want in (("a_w", ref.a_w), ("mtvv", ref.mtvv), ("vdv", ref.vdv)):
        tt, v = series(rrd, r, name, "comfort")
        np.testing.assert_array_equal(tt, t_ns)
        assert v[-1] == pytest.approx(want, rel=1e-9), name
    assert np.all(np.diff(series(rrd, r, "mtvv", "comfort")[1]) >= 0)  # a running maximum


@needs_rerun
def test_rrd_and_mcap_of_one_run_agree(tmp_path):
    """The same run (paper vehicle, random road, 1 kHz) into MCAP and .rrd: mid-span
    deflection has every step in both, equal values, and the same spectral peak (<< 1 %)."""
    pytest.importorskip("mcap")
    from flexride_ros.config import load_preset
    from flexride_ros.recording import McapRecorder, read_messages
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model

    model = build_model(load_preset("paper"))
    dm = discretize(model.system, model.outputs, 1e-3)
    N = 8000
    road = np.cumsum(np.random.default_rng(1).normal(0.0, 1e-4, N))
    u = np.column_stack([road, np.roll(road, 100)])
    y = simulate_batch(dm, u).outputs
    mid = int(np.argmin(abs(model.stations - model.wheelbase / 2)))
    assert model.stations[mid] == pytest.approx(model.wheelbase / 2)
    rec = McapRecorder(
        tmp_path / "run.mcap",
        output_names=dm.output_names,
        dof_names=list(model.system.dof_names),
        station_positions=model.stations.tolist(),
    ).open()
    rr_ = RerunStreamer(
        "save",
        path=str(tmp_path / "run.rrd"),
        output_names=dm.output_names,
        stations_m=model.stations.tolist(),
        length_m=model.wheelbase,
    ).open()
    for k in range(N):
        t = k * 1_000_000
        rec.record_step(t, u[k, 0], u[k, 1], y[k])
        rr_.write(t, u[k], y[k])
    rec.close()
    rr_.close()
    mc = [(t, m.data[mid]) for _, t, m in read_messages(tmp_path / "run.mcap", ["deflection"])]
    t_mcap = np.array([t for t, _ in mc])
    v_mcap = np.array([v for _, v in mc])
    t_rrd, v_rrd = series(read_rrd(tmp_path / "run.rrd"), rr_, "deflection_mid")
    np.testing.assert_array_equal(t_rrd, t_mcap)
    assert len(t_rrd) == N
    np.testing.assert_allclose(v_rrd, v_mcap, rtol=0, atol=1e-15)
    f_mcap, f_rrd = peak_hz(v_mcap, 1000.0, above_hz=5.0), peak_hz(v_rrd, 1000.0, above_hz=5.0)
    assert abs(f_rrd - f_mcap) <= 0.01 * f_mcap
    f_bend = 243.89 / (2 * np.pi)  # first bending mode, 38.8 Hz
    assert 30.0 < f_mcap < 50.0, (f_mcap, f_bend)  # the bending peak, not an alias
    # what 30 Hz point samples showed: a false peak far from it
    assert abs(peak_hz(v_mcap[::33], 1000.0 / 33, above_hz=5.0) - f_mcap) > 10.0


def blueprint_views(path: Path) -> dict[str, str]:
    """``{space origin: view class}`` of the blueprint stored in the .rrd."""
    from rerun.chunk import RrdReader

    rd = RrdReader(str(path))
    (bp,) = rd.blueprints()
    views = {}
    for chunk in rd.stream(store=bp):
        d = chunk.to_record_batch().to_pydict()
        if "ViewBlueprint:space_origin" in d:
            views[d["ViewBlueprint:space_origin"][0][0]] = d["ViewBlueprint:class_identifier"][0][
                0
            ]
    return views


@needs_rerun
def test_blueprint_groups_by_kind(tmp_path):
    r = make("save", path=str(tmp_path / "bp.rrd"))
    r.close()
    views = blueprint_views(tmp_path / "bp.rrd")
    for o in (
        "/displacement",
        "/acceleration",
        "/suspension/deflection",
        "/suspension/force",
        "/bending",
        "/road",
        "/velocity",
        "/bending/stations",
    ):
        assert views.get(o) == "TimeSeries", o
    assert views["/beam"] == "2D"
    assert "/comfort" not in views and "/tyre/load" not in views  # nothing to show: no tab
    model, dm = _full_model(tmp_path)
    r = RerunStreamer(
        "save",
        path=str(tmp_path / "full.rrd"),
        output_names=dm.output_names,
        stations_m=model.stations.tolist(),
        length_m=model.wheelbase,
        n_inputs=4,
        comfort_fs_hz=1000.0,
    ).open()
    r.close()
    views = blueprint_views(tmp_path / "full.rrd")
    for o in ("/comfort", "/tyre/load", "/tyre/deflection", "/actuator"):
        assert views.get(o) == "TimeSeries", o


def test_series_entity_map():
    for name, kind in (
        ("bounce", "displacement"),
        ("wheel_front", "displacement"),
        ("wheel_front_velocity", "velocity"),
        ("eta_2", "bending"),
        ("eta_2_velocity", "velocity"),
        ("deflection_mid", "bending"),
        ("deflection_10", "bending/stations"),
        ("accel_seat_3", "acceleration"),
        ("bounce_acceleration", "acceleration"),
        ("susp_force_rear", "suspension/force"),
        ("tyre_load_front", "tyre/load"),
        ("susp_velocity_rear", "velocity"),
        ("something_new", "other"),
    ):
        assert series_entity(name) == kind, name


def test_mode_validation_and_off():
    with pytest.raises(ValueError, match="rerun.mode"):
        make("bogus")
    with pytest.raises(ValueError, match="rerun.path"):
        make("save")
    with pytest.raises(ValueError, match="n_inputs"):
        make("off", n_inputs=3)
    with_acc = NAMES + ["accel_cg"]
    assert "comfort" in make("off", output_names=with_acc, comfort_fs_hz=1000.0).groups
    assert (
        "comfort" not in make("off", output_names=with_acc, comfort_fs_hz=200.0).groups
    )  # Wk disabled
    assert "comfort" not in make("off", output_names=with_acc).groups
    r = make("off")
    assert not r.log(0.0, 0.0, 0.0, np.zeros(len(NAMES)))
    assert r.write_rows(*synthetic(10)) == 0
    r.close()
    r.close()


@needs_rerun
def test_save_unwritable_path(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    bad = blocker / "x.rrd"
    with pytest.raises(RecordingError, match=re.escape(str(bad))):
        make("save", path=str(bad))


@needs_rerun
def test_spawn_without_display_is_clear(monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("display check is Linux only")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    t = time.monotonic()
    with pytest.raises(RecordingError, match="rerun.mode 'spawn'.*display"):
        make("spawn")
    assert time.monotonic() - t < 2.0


def _listening(port: int, proc=None) -> list[str]:
    psutil = pytest.importorskip("psutil")
    p = psutil.Process() if proc is None else proc
    return [
        c.laddr.ip
        for c in p.net_connections("tcp")
        if c.status == psutil.CONN_LISTEN and (port is None or c.laddr.port == port)
    ]


def _wait(pred, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return pred()


@needs_rerun
def test_serve_binds_loopback_only_and_connect(tmp_path):
    port = free_port()
    server = make("serve", url=f"rerun+http://127.0.0.1:{port}/proxy")
    try:
        _wait(lambda: _listening(port), 5.0)
        assert _listening(port) == ["127.0.0.1"]  # never 0.0.0.0 / ::
        assert server.server_uri == f"rerun+http://127.0.0.1:{port}/proxy"
        server.write_rows(*synthetic(200))
        # a second streamer can connect to it as a client
        client = make("connect", url=server.server_uri, application_id="flexride_client")
        client.write_rows(*synthetic(200))
        t = time.monotonic()
        client.close(timeout_s=5.0)
        assert time.monotonic() - t < 5.0
    finally:
        server.close()
    _wait(lambda: not _listening(port), 5.0)
    assert _listening(port) == []  # close shut the server down


@needs_rerun
@needs_cli
def test_headless_web_viewer_on_loopback(tmp_path):
    """The documented headless ways: ``rerun --serve-web --bind 127.0.0.1`` serves the web
    viewer of a saved .rrd, or a live proxy that a ``connect`` streamer sends to, or a viewer
    of a ``serve`` streamer's URL; the viewer page answers on 127.0.0.1 and nothing listens
    elsewhere."""
    psutil = pytest.importorskip("psutil")
    path = tmp_path / "web.rrd"
    r = make("save", path=str(path))
    r.write_rows(*synthetic(500))
    r.close()
    served = make("serve", url=f"rerun+http://127.0.0.1:{free_port()}/proxy")
    served.write_rows(*synthetic(300))
    served.flush()
    for args in ([str(path)], [], [served.server_uri]):  # a saved file; a live proxy; a served URL
        web, grpc = free_port(), free_port()
        p = subprocess.Popen(
            [
                str(RERUN),
                "--serve-web",
                "--bind",
                "127.0.0.1",
                "--web-viewer-port",
                str(web),
                "--port",
                str(grpc),
                *args,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )  # the viewer forks a server: end the group
        try:
            proc = psutil.Process(p.pid)

            def addrs(proc=proc) -> list[str]:
                out = []
                for q in [proc, *proc.children(recursive=True)]:
                    try:
                        out += [f"{ip}" for ip in _listening(None, q)]
                    except psutil.Error:
                        pass
                return out

            assert _wait(
                lambda args=args: (
                    len(addrs()) >= (1 if args and args[0].startswith("rerun+") else 2)
                )
            ), addrs()
            with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as resp:
                assert resp.status == 200 and b"<html" in resp.read(4096).lower()
            assert set(addrs()) == {"127.0.0.1"}, addrs()
            if not args:  # live: a node-like streamer connects
                c = make("connect", url=f"rerun+http://127.0.0.1:{grpc}/proxy")
                c.write_rows(*synthetic(300))
                c.close(timeout_s=5.0)
        finally:
            os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    served.close()


def test_package_imports_without_mcap_rerun_rclpy():
    code = (
        "import sys\n"
        "for m in ('mcap', 'mcap_ros2', 'rerun', 'rclpy', 'foxglove'): sys.modules[m] = None\n"
        "import flexride_ros.recording as rec\n"
        "r = rec.RerunStreamer('off', output_names=['bounce', 'pitch'], "
        "stations_m=[0.0, 1.0], length_m=1.0)\n"
        "assert not r.log(0.0, 0.0, 0.0, [0.0, 0.0]); r.close()\n"
        "try:\n"
        "    rec.McapRecorder('/tmp/x.mcap', output_names=['bounce', 'pitch'], dof_names=[],\n"
        "                     station_positions=[]).open()\n"
        "except rec.RecordingError as e:\n"
        "    assert 'mcap' in str(e)\n"
        "else:\n"
        "    raise SystemExit('expected RecordingError')\n"
    )
    root = Path(__file__).resolve().parents[2]
    p = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 0, p.stderr
