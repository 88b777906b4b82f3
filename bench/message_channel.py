"""Benchmark of the message path to the output child (a command, not a test).

    .venv/bin/python -m bench.message_channel [--seconds S] [--marker-points N]

Starts one output child recording a bag (per-step topics + beam_marker + /diagnostics) and,
in the same run, paced at 1 kHz like the stepping thread, measures the caller's cost of:

* ``OutputProcess.put`` of one step's row (baseline: what every step already pays);
* the node's ``beam_marker`` encoded and published with rclpy (baseline: what a marker step
  already pays; skipped without rclpy), every 33rd step (marker.rate_hz 30);
* ``OutputProcess.put_message`` of those marker bytes right after, and of a 2 kB
  ``/diagnostics`` every 1000th step;

mean / p50 / p99 / max in us, the marker send against both baselines (means), the
kernel's bound on the channel (bytes) and the messages dropped (expected 0) and written.
Each call comes after up to 33 ms of other work, so it runs with cold caches, as in the
node (a back-to-back loop of sends measures ~1 us each instead).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from flexride_ros.cli.checks import OneLineParser
from flexride_ros.recording.output_process import OutputProcess


def _figures(ns: list[int]) -> str:
    a = np.asarray(ns, dtype=float) * 1e-3
    return (
        f"mean {a.mean():7.2f} us  p50 {np.percentile(a, 50):7.2f}  "
        f"p99 {np.percentile(a, 99):7.2f}  "
        f"max {a.max():8.2f}  (n = {a.size})"
    )


def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(prog="python -m bench.message_channel", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--seconds", type=float, default=5.0, help="paced run length (s of 1 kHz steps)"
    )
    ap.add_argument(
        "--marker-points",
        type=int,
        default=21,
        help="beam_marker LINE_STRIP points (marker.points)",
    )
    a = ap.parse_args(argv)
    names = (
        [
            "bounce",
            "pitch",
            "bounce_velocity",
            "pitch_velocity",
            "bounce_acceleration",
            "pitch_acceleration",
            "eta_1",
            "eta_2",
            "deflection_mid",
        ]
        + [f"deflection_{i}" for i in range(11)]
        + ["accel_cg"]
    )
    pub = enc = None
    try:
        import rclpy
        from visualization_msgs.msg import Marker

        from flexride_ros.ros.messages import BeamMarkerCdr

        rclpy.init()
        node = rclpy.create_node("bench_message_channel")
        pub = node.create_publisher(Marker, "beam_marker", 10)
        enc = BeamMarkerCdr(list(np.linspace(-2.5, 2.5, a.marker_points)), "base_link")
        marker = len(enc.encode(0, np.zeros(a.marker_points)))
    except ImportError:
        marker = 250 + 24 * a.marker_points + 40  # about the size of the node's Marker CDR
    diag = bytes(2048)
    with tempfile.TemporaryDirectory() as d:
        rec = {
            "path": str(Path(d) / "bench"),
            "output_names": names,
            "dof_names": ["y", "theta", "eta_1", "eta_2"],
            "station_positions": np.linspace(0.0, 5.0, 11).tolist(),
            "bag": True,
            "rate_hz": 1000.0,
            "topics": [
                "road/front",
                "road/rear",
                "bounce",
                "pitch",
                "state",
                "deflection",
                "beam_marker",
                "/diagnostics",
            ],
        }
        out = OutputProcess(len(names), 2, record=rec)
        time.sleep(2.5)  # the child's imports
        u, y = np.zeros(2), np.zeros(len(names))
        t_put, t_marker, t_diag, t_pub = [], [], [], []
        n = int(a.seconds * 1000)
        due = time.monotonic_ns()
        clock = time.perf_counter_ns
        for k in range(n):
            due += 1_000_000
            while time.monotonic_ns() < due:
                pass
            y[0] = k
            t0 = clock()
            out.put(k * 1_000_000, u, y)
            t1 = clock()
            t_put.append(t1 - t0)
            if k % 33 == 0:
                if pub is not None:
                    t0 = clock()
                    data = enc.encode(k * 1_000_000, np.zeros(a.marker_points))
                    pub.publish(data)
                    t_pub.append(clock() - t0)
                else:
                    data = k.to_bytes(8, "little") * (marker // 8)
                t0 = clock()
                out.put_message("beam_marker", k * 1_000_000, data)
                t_marker.append(clock() - t0)
            if k % 1000 == 0:
                t0 = clock()
                out.put_message("/diagnostics", k * 1_000_000, diag)
                t_diag.append(clock() - t0)
        bound = out._msgs.buffer_bytes if out._msgs is not None else 0  # noqa: SLF001 - a figure
        out.close()
        print(f"row put (baseline)        : {_figures(t_put)}")
        if t_pub:
            print(f"marker rclpy publish (baseline): {_figures(t_pub)}")
        print(f"beam_marker put_message   : {_figures(t_marker)}  ({marker} B)")
        print(f"/diagnostics put_message  : {_figures(t_diag)}  ({len(diag)} B)")
        print(f"marker send / row put     : {np.mean(t_marker) / np.mean(t_put):.2f} (means)")
        if t_pub:
            print(
                f"marker send / marker publish: {np.mean(t_marker) / np.mean(t_pub):.2f} (means)"
            )
        print(f"channel bound             : {bound} B (SO_SNDBUF as set by the kernel)")
        print(
            f"dropped {out.messages_dropped}, written {out.closed_report.get('messages')}, "
            f"errors {out.error or out.sink_errors or 'none'}"
        )
    if pub is not None:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
