"""Benchmark of the streaming ``flexride simulate`` (issue 15, "long runs in bounded memory").

``python -m bench.simulate`` runs, each as a separate process measured with ``os.wait4``
(wall time and peak RSS of that child only):

* ``flexride simulate`` over 1 h at 1 kHz of an ISO 8608 class C road at 20 m/s (generated chunk
  by chunk, ``--road-kind iso8608``), 4 outputs (bounce, pitch, accel_cg, susp_defl_front), to
  ``.parquet`` and to ``.csv``;
* the same job by ``scipy.signal.lsim`` (FOH, the shifted continuous state space, everything in
  memory) and by a plain ``scipy.signal.lfilter`` floor (one transfer function per output and
  input, from the same exact FOH discretization), both writing the same Parquet file; their
  outputs are compared with flexride's (the floor computes the same thing);
* ``flexride simulate`` over 10 h (peak RSS; ``--no-10h`` skips it).

Then, in this process, CSV writer throughput: the streaming writer (9 digits, pyarrow) against
``numpy.savetxt(fmt="%.17g")`` (the former writer) on the same rows.

Ratios are of whole-process CPU times (user + system, from ``wait4``; the machine is shared, so
wall times include other processes' load; both are printed) measured in the same run.
``--hours H`` changes the 1 h job (e.g. 0.1 for a smoke run).
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from flexride_ros.cli.checks import OneLineParser
from flexride_ros.recording.table_stream import open_table_writer
from flexride_ros.solver import build_model, discretize, make_road_source
from flexride_ros.solver.discrete import TRIANGLE_TAPS
from flexride_ros.solver.streaming import road_steps

OUTPUTS = ("bounce", "pitch", "accel_cg", "susp_defl_front")
ROAD = dict(road_class="C", speed=20.0, seed=1)
RATE = 1000.0


def _job_model():
    from flexride_ros.config import load_preset

    model = build_model(load_preset("paper"))
    dm = discretize(model, 1.0 / RATE)
    return model, dm, make_road_source("iso8608", wheelbase=model.wheelbase, **ROAD), road_steps


def _write_parquet(path: str, t: np.ndarray, y: np.ndarray) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {"time": t} | {n: np.ascontiguousarray(y[:, i]) for i, n in enumerate(OUTPUTS)}
    pq.write_table(pa.table(cols), path, use_dictionary=False)  # the options of flexride's writer


def child(kind: str, duration_s: float, out: str) -> None:
    """A baseline job: road, simulation of the 4 outputs, Parquet file."""
    import scipy.signal

    model, dm, src, road_steps = _job_model()
    n = road_steps(src, dm.dt, duration_s)
    t = np.arange(n) * dm.dt
    U = np.column_stack(src.sample(t))
    rows = [dm.index(o) for o in OUTPUTS]
    # the same outputs as flexride simulate: sample parts, plus for step-mean accelerations
    # (model.acceleration_output: mean) the velocities p = Pz z~ + Pu u, differenced below, and
    # for triangle ones (the default) the displacements Ch h = Ch (Hz z~ + Hu u), filtered below
    mean = [(j, dm.mean_rows.index(r)) for j, r in enumerate(rows) if r in dm.mean_rows]
    tri = [(j, dm.triangle_rows.index(r)) for j, r in enumerate(rows) if r in dm.triangle_rows]
    Cz = np.vstack(
        [dm.Sz[rows]]
        + [dm.Pz[i][None] for _, i in mean]
        + [(dm.Ch[i] @ dm.Hz)[None] for _, i in tri]
    )
    Ds = np.vstack(
        [dm.Su[rows]]
        + [dm.Pu[i][None] for _, i in mean]
        + [(dm.Ch[i] @ dm.Hu)[None] for _, i in tri]
    )
    Dd = np.vstack([dm.Sdu[rows] / dm.dt] + [np.zeros((1, dm.n_inputs)) for _ in mean + tri])
    z0 = dm.static_state(U[0])
    zt0 = z0 - dm.B1 @ U[0]
    du = np.zeros_like(U)
    du[1:] = U[1:] - U[:-1]  # left difference times dt: the FOH road velocity at the samples
    if kind == "lsim":
        _, y, _ = scipy.signal.lsim((dm.A, dm.B, Cz, Ds), U, t, X0=zt0, interp=True)
        y = y + du @ Dd.T
    elif kind == "lfilter":
        # xi_k = z~_k - G1 u_k: xi_{k+1} = Phi xi_k + (G0 + Phi G1) u_k,
        # y_k = Cz xi_k + (Cz G1 + Ds + Dd/dt) u_k - (Dd/dt) u_{k-1}
        Bd = dm.G0 + dm.Phi @ dm.G1
        Dk = Cz @ dm.G1 + Ds
        y = U @ Dk.T + du @ Dd.T  # feed-through incl. the left difference
        for j in range(U.shape[1]):
            num, den = scipy.signal.ss2tf(
                dm.Phi, Bd, Cz, np.zeros((Cz.shape[0], U.shape[1])), input=j
            )
            zi0 = scipy.signal.lfilter_zi(1.0, den)
            for i in range(Cz.shape[0]):
                # start at the static state for u[0]: steady state of this TF for a constant input
                zi = (
                    scipy.signal.lfilter_zi(num[i], den) * U[0, j] if np.any(num[i]) else zi0 * 0.0
                )
                y[:, i] += scipy.signal.lfilter(num[i], den, U[:, j], zi=zi)[0]
    else:
        raise SystemExit(f"unknown child {kind}")
    for k, (j, _) in enumerate(mean):
        p = y[:, len(rows) + k]
        y[1:, j] += np.diff(p) / dm.dt
        y[0, j] = (
            dm.Cz[rows[j]] @ zt0 + dm.Ds[rows[j]] @ U[0]
        )  # t_0: instantaneous, zero road velocity

    for k, (j, _) in enumerate(tri):
        h = y[:, len(rows) + len(mean) + k]
        hp = np.concatenate([np.full(3, h[0]), h])  # at rest before t_0 (static start)
        y[1:, j] += (
            sum(w * hp[4 - i : len(h) + 3 - i] for i, w in enumerate(TRIANGLE_TAPS)) / dm.dt**2
        )
        y[0, j] = dm.Cz[rows[j]] @ zt0 + dm.Ds[rows[j]] @ U[0]
    _write_parquet(out, t, y[:, : len(rows)])


def _run(cmd: list[str]) -> tuple[float, float, float]:
    """Wall s, peak RSS MB and CPU s (user + system) of one child process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode()
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}): {err}")
    return wall, ru.ru_maxrss / 1024.0, ru.ru_utime + ru.ru_stime


def _flexride_cmd(duration_s: float, out: str) -> list[str]:
    opt = ",".join(f"{k}={v}" for k, v in ROAD.items())
    return [
        sys.executable,
        "-m",
        "flexride_ros.cli",
        "simulate",
        "--preset",
        "paper",
        "--road-kind",
        "iso8608",
        "--road-opt",
        opt,
        "--duration",
        str(duration_s),
        "--rate",
        str(RATE),
        "--outputs",
        ",".join(OUTPUTS),
        "--out",
        out,
    ]


def _read(path: str) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    return {n: t.column(n).to_numpy() for n in t.column_names}


def _csv_writers(rows: int) -> tuple[float, float]:
    """MB/s of the streaming CSV writer and of numpy.savetxt %.17g on the same (rows, 5) data."""
    rng = np.random.default_rng(0)
    data = np.column_stack(
        [np.arange(rows) / RATE, rng.standard_normal((rows, 4)) * [1e-2, 1e-3, 3.0, 5e-3]]
    )
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "w.csv"
        t0 = time.process_time()
        with open_table_writer(path, ["time", *OUTPUTS]) as w:
            for k in range(0, rows, 1 << 18):
                w.write(data[k : k + (1 << 18)])
        new = path.stat().st_size / 1e6 / (time.process_time() - t0)
        buf = io.BytesIO()
        t0 = time.process_time()
        np.savetxt(buf, data, fmt="%.17g", delimiter=",")
        old = len(buf.getvalue()) / 1e6 / (time.process_time() - t0)
    return new, old


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m bench.simulate", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--hours", type=float, default=1.0, help="duration of the comparison job (default 1 h)"
    )
    ap.add_argument("--no-10h", action="store_true", help="skip the 10 h peak-RSS run")
    ap.add_argument("--child", choices=("lsim", "lfilter"), help=argparse.SUPPRESS)
    ap.add_argument("--duration", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.child, args.duration, args.out)
        return 0
    D = 3600.0 * args.hours
    n = int(D * RATE) + 1
    print(
        f"job: paper preset, ISO 8608 C at 20 m/s, {D:g} s at {RATE:g} Hz ({n} steps), outputs "
        f"{', '.join(OUTPUTS)}; whole processes (python start, imports, road, simulation, file)"
    )
    with tempfile.TemporaryDirectory(dir=".") as d:
        res, wall_of = {}, {}
        for name, cmd in (
            ("flexride simulate -> .parquet", _flexride_cmd(D, f"{d}/f.parquet")),
            ("flexride simulate -> .csv", _flexride_cmd(D, f"{d}/f.csv")),
            (
                "scipy.signal.lsim -> .parquet",
                [
                    sys.executable,
                    "-m",
                    "bench.simulate",
                    "--child",
                    "lsim",
                    "--duration",
                    str(D),
                    "--out",
                    f"{d}/l.parquet",
                ],
            ),
            (
                "lfilter floor -> .parquet",
                [
                    sys.executable,
                    "-m",
                    "bench.simulate",
                    "--child",
                    "lfilter",
                    "--duration",
                    str(D),
                    "--out",
                    f"{d}/b.parquet",
                ],
            ),
        ):
            wall, rss, cpu = _run(cmd)
            res[name] = cpu
            wall_of[name] = wall
            print(f"  {name:<32} CPU {cpu:8.2f} s  wall {wall:8.2f} s  peak RSS {rss:7.1f} MB")
        # start-up (python, imports, model, discretization, file open) of each job: a 10 ms run
        start = {}
        for name, cmd in (
            ("flexride", _flexride_cmd(0.01, f"{d}/s.parquet")),
            (
                "lsim",
                [
                    sys.executable,
                    "-m",
                    "bench.simulate",
                    "--child",
                    "lsim",
                    "--duration",
                    "0.01",
                    "--out",
                    f"{d}/s2.parquet",
                ],
            ),
            (
                "lfilter",
                [
                    sys.executable,
                    "-m",
                    "bench.simulate",
                    "--child",
                    "lfilter",
                    "--duration",
                    "0.01",
                    "--out",
                    f"{d}/s3.parquet",
                ],
            ),
        ):
            start[name] = _run(cmd)[2]
        print(
            f"  start-up CPU (10 ms jobs): flexride {start['flexride']:.2f} s, "
            f"lsim {start['lsim']:.2f} s, "
            f"lfilter {start['lfilter']:.2f} s"
        )
        if not args.no_10h:
            # before this process reads the result tables: a forked child's peak RSS (wait4)
            # starts from the parent's RSS at the fork (measured: 795 MB when run after _read,
            # 273 MB before)
            wall, rss, cpu = _run(_flexride_cmd(36000.0, f"{d}/ten.parquet"))
            print(
                f"  flexride simulate 10 h -> .parquet  CPU {cpu:8.2f} s  wall {wall:8.2f} s  "
                f"peak RSS {rss:7.1f} MB"
                f"  (goal < 500 MB)"
            )
        csv_mb = os.path.getsize(f"{d}/f.csv") / 1e6
        f, ls, lf = _read(f"{d}/f.parquet"), _read(f"{d}/l.parquet"), _read(f"{d}/b.parquet")
        for label, other in (("lsim", ls), ("lfilter", lf)):
            err = max(
                float(np.max(np.abs(other[o] - f[o])) / np.max(np.abs(f[o]))) for o in OUTPUTS
            )
            print(f"  max |{label} - flexride| / peak over the 4 outputs: {err:.2g}")
        t_f = res["flexride simulate -> .parquet"]
        w_f = wall_of["flexride simulate -> .parquet"]
        for label, key, goal in (
            ("lsim", "scipy.signal.lsim -> .parquet", "<= 0.1"),
            ("lfilter", "lfilter floor -> .parquet", "<= 2"),
        ):
            print(
                f"  ratio flexride(.parquet) / {label:<8} CPU {t_f / res[key]:.3f}  "
                f"wall {w_f / wall_of[key]:.3f}"
                f"  (goal {goal})"
            )
        run_f = t_f - start["flexride"]
        for label, key, short in (
            ("lsim", "scipy.signal.lsim -> .parquet", "lsim"),
            ("lfilter", "lfilter floor -> .parquet", "lfilter"),
        ):
            print(
                f"  ratio without start-up, flexride / {label:<8} "
                f"CPU {run_f / (res[key] - start[short]):.3f}"
            )
        key = "flexride simulate -> .csv"
        print(
            "  ratio flexride(.csv) / lfilter   "
            f"CPU {res[key] / res['lfilter floor -> .parquet']:.3f}"
            f"  (CSV {csv_mb:.0f} MB, {csv_mb / res[key]:.0f} MB per CPU s, whole process)"
        )
    new, old = _csv_writers(min(n, 720_000))
    print(
        f"CSV writer, 5 columns: streaming 9 digits {new:.0f} MB per CPU s, "
        f"numpy.savetxt %.17g {old:.0f} MB per CPU s "
        f"({new / old:.1f}x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
