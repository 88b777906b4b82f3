"""Benchmark of the recording paths (a command, not a test).

    .venv/bin/python -m bench.recording [--steps N] [--dir DIR] [--ring-rows N] [--ring-seconds S]

Prints:

* the node-to-child ring (:class:`~flexride_ros.recording.output_process.OutputProcess`)
  against the one of the commit before it (``BASELINE_TAG``, loaded with ``git show``), in the
  same run, alternating: rows/s through the ring with no sink (producer as fast as the ring
  lets it), and the stepping-side cost of one ``put`` called at 1 kHz (mean, p50, p99, max in
  us);

per simulated step (6 MCAP messages):

* ``McapRecorder.record_step`` (precomputed CDR layouts + ``mcap.writer.Writer``): mean
  and p99 / max latency (us), including the periodic chunk flushes;
* the plain library path, ``mcap_ros2.writer.Writer.write_message`` with message dicts
  (same topics and content), mean us/step;
* ``RerunStreamer.log`` in ``save`` mode at 30 Hz of sim time called at 1 kHz: mean us/step
  (CPU time, including rerun's own threads) and us per logged sample.

At 1 kHz, ``x`` us/step is ``x / 10`` % of one core.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from flexride_ros.cli.checks import OneLineParser
from flexride_ros.recording import output_process
from flexride_ros.recording.mcap_recorder import TOPIC_TYPES, McapRecorder, ros2msg_definition
from flexride_ros.recording.rerun_stream import RerunStreamer

REPO = Path(__file__).resolve().parents[1]
BASELINE_TAG = "baseline-s4"  # its name in the output
BASELINE_COMMIT = (
    "46ca01334a97c1e8134058b48024afd7208e1612"  # main before the portable ring (in every clone)
)


def _names(n_eta: int = 2, n_st: int = 11) -> list[str]:
    return (
        [
            "bounce",
            "pitch",
            "bounce_velocity",
            "pitch_velocity",
            "bounce_acceleration",
            "pitch_acceleration",
        ]
        + [f"eta_{i + 1}" for i in range(n_eta)]
        + [f"eta_{i + 1}_velocity" for i in range(n_eta)]
        + ["deflection_mid"]
        + [f"deflection_{i}" for i in range(n_st)]
        + ["accel_cg"]
    )


def bench_recorder(path: str, steps: int, y: np.ndarray, names: list[str], st: np.ndarray) -> dict:
    lat = np.empty(steps)
    rec = McapRecorder(
        path,
        output_names=names,
        dof_names=["y", "theta", "eta_1", "eta_2"],
        station_positions=st,
        metadata={"params": {"a": "1"}},
    ).open()
    c0 = time.process_time()
    w0 = time.perf_counter()
    pc = time.perf_counter
    for k in range(steps):
        t = pc()
        rec.record_step(k * 1_000_000, 0.01, 0.02, y)
        lat[k] = pc() - t
    wall = time.perf_counter() - w0
    rec.close()
    cpu = time.process_time() - c0
    return {
        "mean_us": wall / steps * 1e6,
        "cpu_us": cpu / steps * 1e6,
        "p99_us": float(np.percentile(lat, 99) * 1e6),
        "max_us": float(lat.max() * 1e6),
        "bytes_per_step": os.path.getsize(path) / steps,
    }


def bench_mcap_ros2(
    path: str, steps: int, y: np.ndarray, names: list[str], st: np.ndarray
) -> dict:
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    idx = {n: i for i, n in enumerate(names)}
    joints = ["bounce", "pitch", "eta_1", "eta_2"]
    vel = ["bounce_velocity", "pitch_velocity", "eta_1_velocity", "eta_2_velocity"]
    dnames = [f"deflection_{i}" for i in range(len(st))]
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=64 * 1024, compression=CompressionType.LZ4)
        schemas = {
            t: w.register_msgdef(t, ros2msg_definition(t)) for t in set(TOPIC_TYPES.values())
        }
        sch = {topic: schemas[t] for topic, t in TOPIC_TYPES.items()}
        w0 = time.perf_counter()
        for k in range(steps):
            t_ns = k * 1_000_000
            yl = y.tolist()
            for topic, val in (
                ("road/front", 0.01),
                ("road/rear", 0.02),
                ("bounce", yl[idx["bounce"]]),
                ("pitch", yl[idx["pitch"]]),
            ):
                w.write_message(topic, sch[topic], {"data": val}, t_ns, t_ns, k)
            sec, ns = divmod(t_ns, 1_000_000_000)
            w.write_message(
                "state",
                sch["state"],
                {
                    "header": {"stamp": {"sec": sec, "nanosec": ns}, "frame_id": ""},
                    "name": joints,
                    "position": [yl[idx[n]] for n in joints],
                    "velocity": [yl[idx[n]] for n in vel],
                    "effort": [],
                },
                t_ns,
                t_ns,
                k,
            )
            w.write_message(
                "deflection",
                sch["deflection"],
                {
                    "layout": {
                        "dim": [{"label": "station", "size": len(st), "stride": len(st)}],
                        "data_offset": 0,
                    },
                    "data": [yl[idx[n]] for n in dnames],
                },
                t_ns,
                t_ns,
                k,
            )
        wall = time.perf_counter() - w0
        w.finish()
    return {"mean_us": wall / steps * 1e6}


def bench_rerun(path: str, steps: int, y: np.ndarray, names: list[str], st: np.ndarray) -> dict:
    r = RerunStreamer(
        "save", path=path, output_names=names, stations_m=st, length_m=float(st[-1])
    ).open()
    c0 = time.process_time()
    for k in range(steps):
        r.log(k * 1e-3, 0.01, 0.02, y)
    r.close()
    cpu = time.process_time() - c0
    return {
        "cpu_us_per_step": cpu / steps * 1e6,
        "logged": r.logged,
        "cpu_us_per_sample": cpu / max(r.logged, 1) * 1e6,
    }


def baseline_ring_class(tmp: str) -> Any:
    """``OutputProcess`` of commit ``BASELINE_TAG`` (its ring relies on x86 store order), or
    None without git.

    Its child runs ``python -m flexride_ros.recording.output_process`` from the directory of
    the parent module's file, so the old module is written into a package tree under ``tmp``.
    """
    try:
        src = subprocess.run(
            ["git", "show", f"{BASELINE_COMMIT}:flexride_ros/recording/output_process.py"],
            cwd=REPO,
            capture_output=True,
            check=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    pkg = Path(tmp) / "baseline" / "flexride_ros" / "recording"
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg.parent / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "output_process.py").write_text(src)
    spec = importlib.util.spec_from_file_location(
        "flexride_baseline_output_process", pkg / "output_process.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]

    class Baseline(mod.OutputProcess):  # type: ignore[name-defined, misc]
        def __init__(self, *a: Any, **kw: Any) -> None:
            here = os.getcwd()  # `python -m` puts the cwd first on the child's sys.path
            os.chdir(pkg.parent.parent)
            try:
                super().__init__(*a, **kw)
            finally:
                os.chdir(here)

    return Baseline


def _started(cls: Any, ny: int, **kw: Any) -> Any:
    """An output process with no sink whose child is draining (its start-up excluded)."""
    out = cls(ny, 2, **kw)
    out.put(0, np.zeros(2), np.zeros(ny))
    t_end = time.monotonic() + 30.0
    while out.consumed < 1 and time.monotonic() < t_end:
        if hasattr(out, "_publish"):
            out._publish(out.produced)  # the one row: not waiting for its batch
        time.sleep(0.005)
    return out


def ring_throughput(cls: Any, rows: int, ny: int = 26) -> tuple[float, float]:
    """``(rows/s, puts/s)``: rows from the first ``put`` until the parent knows the child
    consumed them all (the new ring learns it from a report, at most ``_REPORT_PERIOD_S``
    late: a bias against it), and the producer's own rate; the producer waits when the ring
    is three quarters full. The child's exit is not timed: the baseline's child, loaded
    from a bare package tree, imports less than the real one and exits faster."""
    out = _started(cls, ny)
    cap = out._cap
    u, y = np.zeros(2), np.random.default_rng(0).standard_normal(ny)
    high = cap - cap // 4
    waited = 0.0
    t0 = time.perf_counter()
    for k in range(1, rows + 1):
        if out.produced - out.consumed >= high:
            w0 = time.perf_counter()
            while out.produced - out.consumed >= high:
                time.sleep(50e-6)
            waited += time.perf_counter() - w0
        out.put(k, u, y)
    t1 = time.perf_counter()
    if hasattr(out, "_publish"):
        out._publish(out.produced)  # the last partial batch (else: next put or close)
    while out.consumed < rows + 1 and not out.error:
        time.sleep(0.001)
    dt = time.perf_counter() - t0
    out.close()
    assert out.error == "" and out.consumed == rows + 1, (out.error, out.consumed)
    return rows / dt, rows / max(t1 - t0 - waited, 1e-9)


def put_cost_at_1khz(cls: Any, seconds: float, ny: int = 26) -> dict:
    """Wall time of each ``put`` called once per ms (sleep-paced), in us."""
    out = _started(cls, ny)
    n = int(seconds * 1000)
    lat = np.empty(n)
    u, y = np.zeros(2), np.random.default_rng(0).standard_normal(ny)
    pc, mono = time.perf_counter_ns, time.monotonic
    next_t = mono()
    for k in range(n):
        next_t += 1e-3
        d = next_t - mono()
        if d > 0:
            time.sleep(d)
        y[0] = k
        t = pc()
        out.put(k, u, y)
        lat[k] = pc() - t
    out.close()
    assert out.error == "" and out.consumed == n + 1, (out.error, out.consumed)
    lat *= 1e-3
    return {
        "mean_us": float(lat.mean()),
        "p50_us": float(np.median(lat)),
        "p99_us": float(np.percentile(lat, 99)),
        "max_us": float(lat.max()),
    }


def bench_ring(rows: int, seconds: float, rounds: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        old = baseline_ring_class(tmp)
        rings = [("new (doorbell)", output_process.OutputProcess)]
        if old is None:
            print(f"ring: commit {BASELINE_COMMIT} ({BASELINE_TAG}) not available, new ring only")
        else:
            rings.insert(0, (f"{BASELINE_TAG} (old)", old))
        thr: dict[str, list[tuple[float, float]]] = {name: [] for name, _ in rings}
        put: dict[str, list[dict]] = {name: [] for name, _ in rings}
        for _ in range(rounds):  # alternating: old, new, old, new ...
            for name, cls in rings:
                thr[name].append(ring_throughput(cls, rows))
                put[name].append(put_cost_at_1khz(cls, seconds))
        for name, _ in rings:
            p = put[name]
            print(
                f"ring {name:18s}: "
                + ", ".join(f"{r / 1e3:.0f}" for r, _ in thr[name])
                + " k rows/s (puts back-to-back "
                + ", ".join(f"{p / 1e3:.0f}" for _, p in thr[name])
                + " k/s); put at 1 kHz: mean "
                + "/".join(f"{d['mean_us']:.2f}" for d in p)
                + " us, p50 "
                + "/".join(f"{d['p50_us']:.2f}" for d in p)
                + " us, p99 "
                + "/".join(f"{d['p99_us']:.2f}" for d in p)
                + " us, max "
                + "/".join(f"{d['max_us']:.0f}" for d in p)
                + " us"
            )


def main(argv: list[str] | None = None) -> None:
    ap = OneLineParser(
        prog="python -m bench.recording",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--steps", type=int, default=20000, help="steps per run (1 ms of sim time each)"
    )
    ap.add_argument("--dir", default=None, help="output directory (default: a temporary one)")
    ap.add_argument("--ring-rows", type=int, default=200_000, help="rows per ring throughput run")
    ap.add_argument(
        "--ring-seconds", type=float, default=3.0, help="seconds of 1 kHz puts per ring"
    )
    ap.add_argument("--ring-rounds", type=int, default=2, help="alternating old/new rounds")
    ap.add_argument("--only", choices=["ring", "recorder"], default=None, help="run one part only")
    a = ap.parse_args(argv)
    if a.only != "recorder":
        bench_ring(a.ring_rows, a.ring_seconds, a.ring_rounds)
    if a.only == "ring":
        return
    names = _names()
    st = np.linspace(0.0, 5.0, 11)
    y = np.random.default_rng(0).standard_normal(len(names)) * 1e-3
    with tempfile.TemporaryDirectory() as tmp:
        d = a.dir or tmp
        os.makedirs(d, exist_ok=True)
        r = bench_recorder(os.path.join(d, "bench_recorder.mcap"), a.steps, y, names, st)
        print(
            f"McapRecorder.record_step : {r['mean_us']:7.1f} us/step mean "
            f"(CPU {r['cpu_us']:.1f}), "
            f"p99 {r['p99_us']:.1f} us, max {r['max_us']:.0f} us, "
            f"{r['bytes_per_step']:.0f} B/step "
            f"-> {r['cpu_us'] / 10:.2f} % of a core at 1 kHz"
        )
        m = bench_mcap_ros2(os.path.join(d, "bench_mcap_ros2.mcap"), a.steps, y, names, st)
        print(
            f"mcap_ros2 Writer path    : {m['mean_us']:7.1f} us/step mean "
            f"-> {m['mean_us'] / 10:.2f} % of a core at 1 kHz "
            f"(x{m['mean_us'] / r['mean_us']:.1f} the recorder)"
        )
        z = bench_rerun(os.path.join(d, "bench.rrd"), a.steps, y, names, st)
        print(
            f"RerunStreamer.log 30 Hz  : {z['cpu_us_per_step']:7.1f} us/step CPU "
            f"({z['logged']} samples, {z['cpu_us_per_sample']:.0f} us each) "
            f"-> {z['cpu_us_per_step'] / 10:.2f} % of a core at 1 kHz"
        )


if __name__ == "__main__":
    main()
