"""Benchmark of the viewer sinks of the output process (a command, not a test).

    .venv/bin/python -m bench.viewers [--seconds S] [--rounds N]

Feeds S seconds of a 1 kHz run of the paper vehicle (27 outputs, random road) to each sink
the way the output child does (rows of 50 steps, one 50 ms poll) and prints the CPU time
per step (``time.process_time``: the caller and the sinks' own threads) and what it wrote:

* ``rerun old``: :class:`RerunStreamer` of git commit ``BASELINE`` (before every step was
  logged: 5 scalars and the beam at 30 Hz), loaded with ``git show``;
* ``rerun every step``: the current streamer, rows one by one (``write``) and as arrays
  (``write_rows``), .rrd bytes per second of sim time;
* ``foxglove``: :class:`FoxgloveLive` with no client, and with one client (another process)
  subscribed to every channel, counting what it received.

Old and new alternate ``--rounds`` times in one run. At 1 kHz, ``x`` us/step is ``x / 10`` %
of one core.

    .venv/bin/python -m bench.viewers --serve-memory LIMIT [--seconds S]

prints the RSS growth of a ``serve`` streamer (no viewer) fed S s of the run, with rerun's
``server_memory_limit`` LIMIT (e.g. ``16MiB``, ``1GiB``).

    .venv/bin/python -m bench.viewers --compare RUN.mcap RUN.rrd

compares one node run's two files (``make run`` writes both): the mid-span deflection
samples (MCAP ``deflection`` at the station at L/2, .rrd series ``deflection_mid`` of
entity ``bending``), their
count and time steps, and the spectral peak above 5 Hz of each (and of 30 Hz point samples).
"""

from __future__ import annotations

import importlib.util
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from flexride_ros.cli.checks import OneLineParser
from flexride_ros.recording.foxglove_live import FoxgloveLive
from flexride_ros.recording.mcap_reader import read_messages
from flexride_ros.recording.rerun_stream import RerunStreamer

REPO = Path(__file__).resolve().parents[1]
BASELINE = "46ca013"  # rerun_stream.py before "every step" (30 Hz point samples)

_CLIENT = r"""
import asyncio, json, sys, time, websockets
async def main(url, seconds):
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        chans = []
        while True:
            m = json.loads(await ws.recv())
            if m["op"] == "advertise":
                chans = m["channels"]; break
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i + 1, "channelId": c["id"]} for i, c in enumerate(chans)]}))
        print("subscribed", len(chans), flush=True)
        n, end, per = 0, time.monotonic() + seconds, {}
        while time.monotonic() < end:
            try:
                m = await asyncio.wait_for(ws.recv(), max(0.01, end - time.monotonic()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(m, bytes) and m[0] == 1:
                n += 1
                sid = int.from_bytes(m[1:5], "little")
                per[sid] = per.get(sid, 0) + 1
        names = {i + 1: c["topic"] for i, c in enumerate(chans)}
        print("received", n, {names[k]: v for k, v in sorted(per.items())}, flush=True)
asyncio.run(main(sys.argv[1], float(sys.argv[2])))
"""


def run_data(seconds: float):
    from flexride_ros.config import load_preset
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model

    model = build_model(load_preset("paper"))
    dm = discretize(model.system, model.outputs, 1e-3)
    n = int(round(seconds * 1000))
    road = np.cumsum(np.random.default_rng(1).normal(0.0, 1e-4, n))
    u = np.column_stack([road, np.roll(road, 100)])
    return model, dm, np.arange(n, dtype=np.int64) * 1_000_000, u, simulate_batch(dm, u).outputs


def baseline_streamer():
    """The RerunStreamer class of commit BASELINE, or None without git."""
    try:
        src = subprocess.run(
            ["git", "show", f"{BASELINE}:flexride_ros/recording/rerun_stream.py"],
            cwd=REPO,
            capture_output=True,
            check=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "rerun_stream_baseline.py"
        f.write_text(src)
        # named inside the package so that its relative import (.mcap_recorder) resolves
        spec = importlib.util.spec_from_file_location(
            "flexride_ros.recording._rerun_stream_baseline", f
        )
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    return mod.RerunStreamer


def cpu_per_step(fn, n: int) -> float:
    c0 = time.process_time()
    fn()
    return (time.process_time() - c0) / n * 1e6


def peak_hz(x: np.ndarray, fs_hz: float, above_hz: float = 5.0, pad: int = 1 << 20) -> float:
    """Largest bin of the Hann-windowed, zero-padded DFT above ``above_hz``."""
    X = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)), pad))
    f = np.fft.rfftfreq(pad, 1.0 / fs_hz)
    sel = f > above_hz
    return float(f[sel][np.argmax(X[sel])])


def compare(mcap_path: str, rrd_path: str) -> int:
    from mcap.reader import make_reader
    from rerun.chunk import RrdReader

    with open(mcap_path, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    st = np.array(json.loads(meta["flexride.recording"]["station_positions_m"]))
    mid = int(np.argmin(abs(st - st[-1] / 2)))
    mc = [
        (t, m.data[mid]) for _, t, m in read_messages(mcap_path, ["deflection", "/deflection"])
    ]  # the node records /deflection
    t_m, v_m = np.array([t for t, _ in mc]), np.array([v for _, v in mc])
    rows, chunks, labels = [], [], []
    for chunk in RrdReader(rrd_path).stream():
        rb = chunk.to_record_batch()
        if chunk.entity_path != "/bending":
            continue
        if "SeriesLines:names" in rb.schema.names:
            labels = rb.column("SeriesLines:names").to_pylist()[0]
        if "sim_time" in rb.schema.names:
            chunks.append(rb)
    j = labels.index("deflection_mid")
    for rb in chunks:
        t = rb.column("sim_time").cast("int64").to_numpy()
        rows += list(zip(t.tolist(), (v[j] for v in rb.column("Scalars:scalars").to_pylist())))
    rows.sort()
    t_r, v_r = np.array([t for t, _ in rows]), np.array([v for _, v in rows])
    t_m = t_m - t_m[0]  # the MCAP holds ROS-clock stamps, the .rrd the time since the first step
    t_r = t_r - t_r[0]
    fs = 1e9 / float(np.median(np.diff(t_m)))
    print(f"station {mid} at {st[mid]:.4f} m of L = {st[-1]:.4f} m; step rate {fs:.1f} Hz")
    print(
        f"MCAP samples {len(t_m)}, .rrd samples {len(t_r)}, "
        f"same times: {np.array_equal(t_m, t_r)}, "
        "max |difference| "
        f"{np.max(abs(v_m - v_r)) if np.array_equal(t_m, t_r) else float('nan'):.3g} m"
    )
    f_m, f_r = peak_hz(v_m, fs), peak_hz(v_r, fs)
    dec = int(round(fs / 30))
    print(
        f"peak above 5 Hz: MCAP {f_m:.3f} Hz, .rrd {f_r:.3f} Hz "
        f"({100 * (f_r - f_m) / f_m:+.3f} %); "
        f"30 Hz point samples of the same: {peak_hz(v_m[::dec], fs / dec):.3f} Hz"
    )
    return 0


def serve_memory(limit: str, seconds: float) -> int:
    import psutil

    model, dm, t_ns, u, y = run_data(seconds + 1.0)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = RerunStreamer(
        "serve",
        url=f"rerun+http://127.0.0.1:{port}/proxy",
        output_names=list(dm.output_names),
        stations_m=model.stations.tolist(),
        length_m=model.wheelbase,
        comfort_fs_hz=1000.0,
        server_memory_limit=limit,
    ).open()
    p = psutil.Process()
    r.write_rows(t_ns[:1000], u[:1000], y[:1000])
    r.flush()
    time.sleep(1.0)
    rss0 = p.memory_info().rss
    for i in range(1000, len(t_ns), 50):
        r.write_rows(t_ns[i : i + 50], u[i : i + 50], y[i : i + 50])
    r.flush()
    time.sleep(2.0)
    grow = p.memory_info().rss - rss0
    r.close()
    print(
        f"server_memory_limit {limit}: RSS growth {grow / 1e6:.1f} MB "
        f"over {seconds:g} s of sim time "
        f"({grow / seconds / 1e3:.0f} kB/s)"
    )
    return 0


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m bench.viewers", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--compare", nargs=2, metavar=("MCAP", "RRD"))
    ap.add_argument("--serve-memory", metavar="LIMIT")
    a = ap.parse_args(argv)
    if a.compare:
        return compare(*a.compare)
    if a.serve_memory:
        return serve_memory(a.serve_memory, a.seconds)
    model, dm, t_ns, u, y = run_data(a.seconds)
    Old = baseline_streamer()
    with tempfile.TemporaryDirectory() as tmp:
        return _bench(a, model, dm, t_ns, u, y, Old, tmp)


def _bench(a, model, dm, t_ns, u, y, Old, tmp: str) -> int:
    n = len(t_ns)
    kw = dict(
        output_names=list(dm.output_names),
        stations_m=model.stations.tolist(),
        length_m=model.wheelbase,
    )
    rows = [(k, min(k + 50, n)) for k in range(0, n, 50)]
    print(f"{n} steps of {len(dm.output_names)} outputs; CPU us/step (1 kHz: /10 = % of a core)")
    for r in range(a.rounds):
        if Old is not None:
            p = os.path.join(tmp, f"old{r}.rrd")
            s = Old("save", path=p, **kw)
            us = cpu_per_step(
                lambda s=s: (
                    [s.log(t_ns[k] * 1e-9, u[k, 0], u[k, 1], y[k]) for k in range(n)],
                    s.close(),
                ),
                n,
            )
            print(
                f"round {r}: rerun old (30 Hz)      {us:6.1f} us/step  "
                f"{os.path.getsize(p) / a.seconds / 1e3:7.1f} kB/s sim"
            )
        p = os.path.join(tmp, f"new{r}.rrd")
        s = RerunStreamer("save", path=p, comfort_fs_hz=1000.0, **kw).open()
        us = cpu_per_step(
            lambda s=s: ([s.write(int(t_ns[k]), u[k], y[k]) for k in range(n)], s.close()), n
        )
        print(
            f"round {r}: rerun every step write {us:6.1f} us/step  "
            f"{os.path.getsize(p) / a.seconds / 1e3:7.1f} kB/s sim"
        )
        p = os.path.join(tmp, f"rows{r}.rrd")
        s = RerunStreamer("save", path=p, comfort_fs_hz=1000.0, **kw).open()
        us = cpu_per_step(
            lambda s=s: ([s.write_rows(t_ns[i:j], u[i:j], y[i:j]) for i, j in rows], s.close()), n
        )
        print(f"round {r}: rerun every step rows  {us:6.1f} us/step")
        f = FoxgloveLive(
            "serve",
            port=0,
            output_names=list(dm.output_names),
            station_positions=model.stations.tolist(),
            comfort_fs_hz=1000.0,
        ).open()
        us = cpu_per_step(
            lambda f=f: [f.write_rows(t_ns[i:j], u[i:j], y[i:j]) for i, j in rows], n
        )
        print(f"round {r}: foxglove, no client     {us:6.1f} us/step")
        f.close()
        f = FoxgloveLive(
            "serve",
            port=0,
            output_names=list(dm.output_names),
            station_positions=model.stations.tolist(),
            comfort_fs_hz=1000.0,
        ).open()
        c = subprocess.Popen(
            [sys.executable, "-c", _CLIENT, f.url, str(a.seconds + 5)],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert c.stdout is not None
        line = c.stdout.readline().strip()
        deadline = time.monotonic() + 10
        while not all(ch.has_sinks() for ch in f._ch.values()) and time.monotonic() < deadline:
            time.sleep(0.01)
        period = 0.05

        def paced(f=f, period=period):
            w0 = time.monotonic()
            for m, (i, j) in enumerate(rows):  # 50 rows every 50 ms of wall time, as the child
                f.write_rows(t_ns[i:j], u[i:j], y[i:j])
                time.sleep(max(0.0, w0 + (m + 1) * period - time.monotonic()))

        us = cpu_per_step(paced, n)
        time.sleep(1.0)  # let the client drain before the stop
        f.close()
        got = c.communicate(timeout=a.seconds + 30)[0].strip()
        sent = n * (len(f.topics) - 1) + int(a.seconds * 2)
        print(
            f"round {r}: foxglove, 1 client      {us:6.1f} us/step  "
            f"({line}; {got} of {sent} sent; "
            f"outbox-full reports {f.slow_client_reports})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
