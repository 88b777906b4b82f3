"""RerunStreamer: real .rrd files checked with the rerun CLI; serve on loopback only."""
from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from flexride_ros.recording import RecordingError, RerunStreamer

RERUN = Path(sys.executable).with_name("rerun")
STATIONS = np.linspace(0.0, 4.0, 9)
NAMES = (["bounce", "pitch", "bounce_velocity", "pitch_velocity", "eta_1", "eta_2", "deflection_mid"]
         + [f"deflection_{i}" for i in range(len(STATIONS))])
SERIES = ["bounce", "pitch", "deflection_mid", "road/front", "road/rear"]
try:
    import rerun  # noqa: F401
    HAVE_RERUN = True
except ImportError:          # the solver installs without it (requirements.txt)
    HAVE_RERUN = False
needs_rerun = pytest.mark.skipif(not HAVE_RERUN, reason="rerun-sdk not installed")


def make(mode: str, **kw) -> RerunStreamer:
    kw.setdefault("output_names", NAMES)
    kw.setdefault("stations_m", STATIONS)
    kw.setdefault("length_m", 4.0)
    return RerunStreamer(mode, **kw)


def run_steps(r: RerunStreamer, n: int, dt: float = 1e-3, t0: float = 0.0) -> int:
    y = np.zeros(len(NAMES))
    logged = 0
    for k in range(n):
        t = t0 + k * dt
        y[0] = 0.01 * np.sin(2 * t)
        y[1] = 0.002 * np.cos(3 * t)
        y[6] = 1e-3 * np.sin(20 * t)
        y[7:] = y[6] * np.sin(np.pi * STATIONS / 4.0)
        logged += r.log(t, 0.005 * np.sin(t), 0.005 * np.sin(t - 0.3), y)
    return logged


def rows_per_entity(rrd: Path) -> dict[str, dict[str, int]]:
    """``{entity: {component: rows}}`` from ``rerun rrd print -v``."""
    out = subprocess.run([str(RERUN), "rrd", "print", "-v", str(rrd)], capture_output=True,
                         text=True, timeout=60, check=True).stdout
    rows: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for m in re.finditer(r"with (\d+) rows .*? - (/\S+) - data columns: \[(.*)\]", out):
        for col in m.group(3).split():
            rows[m.group(2)][col.split("@", 1)[1]] += int(m.group(1))
    return rows


@pytest.mark.skipif(not RERUN.exists(), reason="rerun CLI not installed")
def test_save_verify_and_entities(tmp_path):
    path = tmp_path / "sub" / "run.rrd"
    r = make("save", path=str(path), rate_hz=100.0)
    n = run_steps(r, 3000)  # 3 s of sim time at 1 kHz
    r.close()
    r.close()  # idempotent
    assert n == r.logged
    assert abs(n - 100.0 * 3.0) <= 1  # throttled to rate_hz by sim time
    v = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert v.returncode == 0, v.stderr
    rows = rows_per_entity(path)
    for e in SERIES:
        assert rows["/" + e]["Scalars:scalars"] == n, e
    assert rows["/beam/shape"]["LineStrips2D:strips"] == n
    assert rows["/beam/road"]["Points2D:positions"] == n
    assert rows["/beam/reference"]["LineStrips2D:strips"] == 1  # static
    # the blueprint went with the stream
    assert rows["/time_panel"]["TimePanelBlueprint:timeline"] == 1
    assert sum("ViewBlueprint:class_identifier" in c for c in rows.values()) == 5
    # data are on the sim_time timeline
    vv = subprocess.run([str(RERUN), "rrd", "print", "-vv", str(path)], capture_output=True,
                        text=True, timeout=60).stdout
    assert "sim_time" in vv


@needs_rerun
def test_throttle_counts_and_reset(tmp_path):
    r = make("save", path=str(tmp_path / "t.rrd"), rate_hz=30.0)
    n = run_steps(r, 10_000)  # 10 s of sim time at 1 kHz
    assert abs(n - 300) <= 1
    # sim time going back (reset) restarts the throttle at once
    assert r.log(0.0, 0.0, 0.0, np.zeros(len(NAMES)))
    n2 = run_steps(r, 2_000, t0=0.0005)  # 2 s more
    assert abs(n2 - 60) <= 1
    r.close()


def test_mode_validation_and_off():
    with pytest.raises(ValueError, match="rerun.mode"):
        make("bogus")
    with pytest.raises(ValueError, match="rerun.path"):
        make("save")
    r = make("off")
    assert not r.log(0.0, 0.0, 0.0, np.zeros(len(NAMES)))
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


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> list[str]:
    psutil = pytest.importorskip("psutil")
    return [c.laddr.ip for c in psutil.Process().net_connections("tcp")
            if c.status == psutil.CONN_LISTEN and c.laddr.port == port]


@needs_rerun
def test_serve_binds_loopback_only_and_connect(tmp_path):
    port = _free_port()
    server = make("serve", url=f"rerun+http://127.0.0.1:{port}/proxy")
    try:
        deadline = time.monotonic() + 5.0
        while not _listening(port) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _listening(port) == ["127.0.0.1"]  # never 0.0.0.0 / ::
        assert server.server_uri == f"rerun+http://127.0.0.1:{port}/proxy"
        run_steps(server, 200)
        # a second streamer can connect to it as a client
        client = make("connect", url=server.server_uri, application_id="flexride_client")
        run_steps(client, 200)
        t = time.monotonic()
        client.close(timeout_s=5.0)
        assert time.monotonic() - t < 5.0
    finally:
        server.close()
    deadline = time.monotonic() + 5.0
    while _listening(port) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _listening(port) == []  # close shut the server down


def test_package_imports_without_mcap_rerun_rclpy():
    code = (
        "import sys\n"
        "for m in ('mcap', 'mcap_ros2', 'rerun', 'rclpy'): sys.modules[m] = None\n"
        "import flexride_ros.recording as rec\n"
        "r = rec.RerunStreamer('off', output_names=['bounce', 'pitch'], stations_m=[0.0, 1.0], length_m=1.0)\n"
        "assert not r.log(0.0, 0.0, 0.0, [0.0, 0.0]); r.close()\n"
        "try:\n"
        "    rec.McapRecorder('/tmp/x.mcap', output_names=['bounce', 'pitch'], dof_names=[], station_positions=[])\n"
        "except rec.RecordingError as e:\n"
        "    assert 'mcap' in str(e)\n"
        "else:\n"
        "    raise SystemExit('expected RecordingError')\n"
    )
    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr


def scalar_rows(rrd: Path, entity: str) -> list[tuple[float, float]]:
    """``(sim_time s, value)`` of every Scalars row of ``entity``, from ``rerun rrd print -vvv``."""
    out = subprocess.run([str(RERUN), "rrd", "print", "-vvv", str(rrd)], capture_output=True,
                         text=True, timeout=60, check=True).stdout
    rows = []
    for chunk in re.split(r"\nChunk\(", out):
        if f" - {entity} - " not in chunk.split("\n", 1)[0]:
            continue
        for m in re.finditer(r"row_\S+\s+┆ (P\S+)\s+┆ \[([^\]]*)\]", chunk):
            d = re.fullmatch(r"P(?:0D)?(?:T(?:(\d+)H)?(?:(\d+)M)?(?:([\d.]+)S)?)?", m.group(1))
            assert d, m.group(1)
            h, mi, sec = (float(g) if g else 0.0 for g in d.groups())
            rows.append((3600 * h + 60 * mi + sec, float(m.group(2))))
    return sorted(rows)


@pytest.mark.skipif(not RERUN.exists(), reason="rerun CLI not installed")
@pytest.mark.parametrize("batch", [1, 7])
def test_batched_columns_hold_every_sample_exactly(tmp_path, batch):
    """Samples sent in column batches: read back, every logged time and value is there
    (including the partial batch that close() sends)."""
    path = tmp_path / "b.rrd"
    r = make("save", path=str(path), rate_hz=50.0, batch=batch)
    sent = {"/bounce": [], "/road/front": []}
    y = np.zeros(len(NAMES))
    for k in range(1003):
        t = k * 1e-3
        y[0] = 0.01 * np.sin(7 * t) + 1e-4 * k
        if r.log(t, -0.002 * k, 0.0, y):
            sent["/bounce"].append((round(t, 9), float(y[0])))
            sent["/road/front"].append((round(t, 9), -0.002 * k))
    r.close()
    assert len(sent["/bounce"]) % 7 != 0                 # a partial last batch
    for entity, want in sent.items():
        got = [(round(t, 9), v) for t, v in scalar_rows(path, entity)]
        assert got == want, entity
