"""Sweep throughput (cases/s) with 1 and 2 Dask workers, for method spectral and time, one run.

``python -m bench.sweep [--cases 48] [--length 500] [--repeat 1]`` prints a table and a
Markdown copy for docs/measurements.md.

For each method the same design (Latin hypercube over the four spring and damper rates of the
paper vehicle with wheels, class C, 20 m/s; time method: a 500 m seeded road at 1 kHz, 2 s
discarded) runs in this process (``--workers 0``, the baseline) and on a warm LocalCluster of
1 and of 2 worker processes (one thread each). A cluster is started and warmed (the solver
imported, one case run) before its clock starts, so the figure is the sweep itself: spec
cases -> Parquet rows, progress and part files included; cluster start-up is printed apart.
The metrics are the same for both methods: a_w, susp_travel_rms, tyre_load_rms.

Also printed, because a shared machine's load moves the wall-clock figures: cases per CPU
second (this process plus the workers: the cost of a case including the Dask overhead) and
how busy the workers were (sum of the cases' wall times / (workers x sweep wall time): near
100 % means the dispatch keeps every worker fed and the throughput is set by the CPU the
workers get).
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
import textwrap
import time
from pathlib import Path

from flexride_ros.cli.checks import OneLineParser

SPEC = """
    base: paper
    fixed: {{wheels.front.mass: 40, wheels.front.tyre_stiffness: 200000,
            wheels.rear.mass: 40, wheels.rear.tyre_stiffness: 200000}}
    method: {method}
    design: lhs
    samples: {cases}
    seed: {seed}
    parameters:
      suspension.front.damping: {{min: 800, max: 6000, log: true}}
      suspension.rear.damping: {{min: 800, max: 6000, log: true}}
      suspension.front.stiffness: {{min: 20000, max: 50000}}
      suspension.rear.stiffness: {{min: 20000, max: 50000}}
    road: {road}
    {time}
    metrics: [a_w, susp_travel_rms, tyre_load_rms]
    """


def spec_text(method: str, cases: int, length_m: float, seed: int) -> str:
    if method == "time":
        road = f"{{classes: [C], speeds_mps: [20], seeds: [1], length_m: {length_m:g}}}"
        tcfg = "time: {rate_hz: 1000, discard_s: 2}"
    else:
        road, tcfg = "{classes: [C], speeds_mps: [20]}", ""
    return textwrap.dedent(
        SPEC.format(method=method, cases=cases, seed=seed, road=road, time=tcfg)
    ).lstrip()


def _warm(n_workers: int):
    import dask
    from distributed import Client, LocalCluster

    from flexride_ros.sweep.metrics import evaluate_cases
    from flexride_ros.sweep.spec import parse_spec

    t0 = time.perf_counter()
    with dask.config.set(
        {"distributed.worker.profile.enabled": False}
    ):  # as run_sweep's LocalCluster
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    client = Client(cluster)
    tasks = []
    for method in ("spectral", "time"):
        warm = parse_spec(spec_text(method, 1, 100, 999))
        tasks.append(warm.cases[0].task(warm.metrics))
    # one case of each method on every worker: imports the solver there before timing
    for w in client.scheduler_info()["workers"]:
        client.submit(evaluate_cases, tasks, workers=[w], pure=False).result()
    return cluster, client, time.perf_counter() - t0


def run(method: str, workers: int, cases: int, length_m: float, seed: int, tmp: Path) -> dict:
    from flexride_ros.sweep.execute import run_sweep
    from flexride_ros.sweep.metrics import evaluate_cases
    from flexride_ros.sweep.spec import parse_spec

    spec = parse_spec(spec_text(method, cases, length_m, seed), f"bench-{method}.yaml")
    if not workers:  # the same warm-up in this process
        warm = parse_spec(spec_text(method, 1, 100, 999))
        evaluate_cases([warm.cases[0].task(warm.metrics)])
    out = tmp / f"{method}-{workers}-{seed}.parquet"
    startup = 0.0
    cluster = client = None
    if workers:
        cluster, client, startup = _warm(workers)
    try:
        cpu0 = _worker_cpu(client) + time.process_time()
        t0 = time.perf_counter()
        summary = run_sweep(
            spec,
            out,
            workers=0 if not workers else workers,
            scheduler=cluster.scheduler_address if cluster else None,
            quiet=True,
            log=lambda _msg: None,
        )
        wall = time.perf_counter() - t0
        cpu = _worker_cpu(client) + time.process_time() - cpu0
    finally:
        if client is not None:
            client.close()
            cluster.close()
    assert summary.ran == len(spec.cases) and summary.failed == 0, summary
    import pyarrow.parquet as pq

    busy = sum(pq.read_table(out, columns=["elapsed_s"]).column("elapsed_s").to_pylist())
    return {
        "method": method,
        "workers": workers,
        "cases": summary.ran,
        "wall_s": wall,
        "cases_per_s": summary.ran / wall,
        "startup_s": startup,
        "cpu_s": cpu,
        "busy": busy / (max(workers, 1) * wall),
    }


def _worker_cpu(client) -> float:
    """CPU seconds used so far by the cluster's worker processes (0 without a cluster)."""
    if client is None:
        return 0.0
    return float(sum(client.run(time.process_time).values()))


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m bench.sweep", description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=48, help="design points per method (default 48)")
    ap.add_argument(
        "--length", type=float, default=500.0, help="time-method road length, m (default 500)"
    )
    ap.add_argument(
        "--repeat", type=int, default=1, help="rounds of all configurations (default 1)"
    )
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    rows = []
    try:
        for r in range(args.repeat):
            for method in ("spectral", "time"):
                for workers in (0, 1, 2):
                    rows.append(run(method, workers, args.cases, args.length, 100 + r, tmp))
                    x = rows[-1]
                    print(
                        f"  {method:<8} workers {workers}: {x['cases']} cases in "
                        f"{x['wall_s']:.2f} s = "
                        f"{x['cases_per_s']:.1f} cases/s, "
                        f"{x['cases'] / x['cpu_s']:.1f} cases per CPU-s, workers "
                        f"busy {100 * x['busy']:.0f} % "
                        f"(cluster start + warm-up {x['startup_s']:.1f} s)",
                        flush=True,
                    )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load = os.getloadavg()
    print(
        f"\nsweep throughput ({os.cpu_count()} CPUs, "
        f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; "
        f"best of {args.repeat})"
    )
    print(
        "| method | in-process (cases/s) | 1 worker (cases/s) | 2 workers (cases/s) "
        "| 2 w / 1 w | 1 w / in-process "
        "| cases per CPU-s: in-process, 1 w, 2 w | workers busy: 1 w, 2 w |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for method in ("spectral", "time"):
        sel = {
            w: [x for x in rows if x["method"] == method and x["workers"] == w] for w in (0, 1, 2)
        }
        best = {w: max(x["cases_per_s"] for x in sel[w]) for w in sel}
        eff = {w: max(x["cases"] / x["cpu_s"] for x in sel[w]) for w in sel}
        busy = {w: max(x["busy"] for x in sel[w]) for w in sel}
        print(
            f"| {method} | {best[0]:.1f} | {best[1]:.1f} | {best[2]:.1f} | "
            f"{best[2] / best[1]:.2f} | "
            f"{best[1] / best[0]:.2f} | {eff[0]:.1f}, {eff[1]:.1f}, {eff[2]:.1f} | "
            f"{100 * busy[1]:.0f} %, {100 * busy[2]:.0f} % |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
