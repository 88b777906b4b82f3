"""The .rrd of `flexride run` (the `make run` job) holds every step, on the same times as its bag.

Issue 14: scalars used to be logged at 30 Hz point samples, which aliased the first bending
mode (about 38 Hz) to a false low frequency in the viewer. Here the node's own bag is read with
``rosbags`` (independent of our recorder) and the .rrd with rerun's own reader, and the
mid-span deflection must agree sample for sample, so its spectral peak is the same.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from rosutil import REPO, domain_id, have_rclpy, ros_env

pytestmark = [pytest.mark.ros, pytest.mark.skipif(not have_rclpy(), reason="needs rclpy")]


def _peak_hz(x: np.ndarray, fs_hz: float, above_hz: float = 5.0) -> float:
    """Largest bin of the Hann-windowed, zero-padded DFT above ``above_hz``."""
    pad = 1 << 18
    X = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)), pad))
    f = np.fft.rfftfreq(pad, 1.0 / fs_hz)
    sel = f > above_hz
    return float(f[sel][np.argmax(X[sel])])


def test_run_rrd_has_every_step_and_the_bags_spectrum(tmp_path):
    rosbags = pytest.importorskip("rosbags.highlevel")
    chunk_mod = pytest.importorskip("rerun.chunk")
    out = tmp_path / "runs"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "flexride_ros.cli",
            "run",
            "--duration",
            "3",
            "--out-dir",
            str(out),
        ],
        cwd=REPO,
        env=ros_env(domain_id()),
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    bags = [d for d in out.iterdir() if d.is_dir()]
    rrds = list(out.glob("*.rrd"))
    assert len(bags) == 1 and len(rrds) == 1, list(out.iterdir())

    # the bag, through rosbags
    t_bag, v_bag = [], []
    with rosbags.AnyReader([bags[0]]) as reader:
        stations = None
        conns = [c for c in reader.connections if c.topic == "/deflection"]
        assert conns, [c.topic for c in reader.connections]
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if stations is None:
                stations = len(msg.data)
            t_bag.append(t_ns)
            v_bag.append(np.asarray(msg.data))
    mcap = next(bags[0].glob("*.mcap"))
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    st = np.array(json.loads(meta["flexride.recording"]["station_positions_m"]))
    mid = int(np.argmin(abs(st - st[-1] / 2)))
    t_bag = np.array(t_bag) - t_bag[0]
    v_bag = np.array([v[mid] for v in v_bag])

    # the .rrd, through rerun's reader: the bending entity holds deflection_mid
    rows, labels = [], None
    batches = []
    for chunk in chunk_mod.RrdReader(str(rrds[0])).stream():
        if chunk.entity_path != "/bending":
            continue
        rb = chunk.to_record_batch()
        if "SeriesLines:names" in rb.schema.names and labels is None:
            labels = rb.column("SeriesLines:names").to_pylist()[0]
        if "sim_time" in rb.schema.names:
            batches.append(rb)
    assert labels and "deflection_mid" in labels, labels
    j = labels.index("deflection_mid")
    for rb in batches:
        t = rb.column("sim_time").cast("int64").to_numpy()
        rows += list(zip(t.tolist(), (v[j] for v in rb.column("Scalars:scalars").to_pylist())))
    rows.sort()
    t_rrd = np.array([t for t, _ in rows]) - rows[0][0]
    v_rrd = np.array([v for _, v in rows])

    assert len(t_bag) == 3001 and len(t_rrd) == len(t_bag)  # every step, step 0 included
    np.testing.assert_array_equal(t_rrd, t_bag)
    # st[mid] is x = L/2 for the default 11 stations, so the station value is deflection_mid
    assert st[mid] == pytest.approx(st[-1] / 2)
    # two output rows (deflection_mid and the station) of the same state: equal to rounding
    np.testing.assert_allclose(v_rrd, v_bag, rtol=0, atol=1e-9 * np.max(abs(v_bag)))
    fs = 1e9 / float(np.median(np.diff(t_bag)))
    f_bag, f_rrd = _peak_hz(v_bag, fs), _peak_hz(v_rrd, fs)
    assert f_rrd == pytest.approx(f_bag, rel=0.01)
    assert f_bag > 20.0  # the bending mode, not an alias (30 Hz point samples put it at ~7 Hz)
