"""Sweep throughput (cases/s) in-process and on 1 and 2 Dask workers, for method spectral and
time, one run; optionally against the code of another git revision measured in the same run.

``python -m bench.sweep [--cases 48] [--methods spectral,time] [--workers 0,1,2]
[--length 500] [--repeat 1] [--baseline REV [--baseline-cases 200]]`` prints a table and a
Markdown copy for docs/measurements.md.

For each method the same design (Latin hypercube over the four spring and damper rates of the
paper vehicle with wheels, class C; spectral: two speeds, 15 and 25 m/s, as config/sweep.yaml,
so ``--cases`` / 2 design points; time: 20 m/s, a 500 m seeded road at 1 kHz, 2 s discarded)
runs in this process (``--workers 0``) and on a warm LocalCluster of 1 and of 2 worker
processes (one thread each). A cluster is started and warmed (the solver imported, one case
run) before its clock starts, so the figure is the sweep itself: spec cases -> Parquet rows,
progress and part files included; cluster start-up is printed apart. The metrics are the same
for both methods: a_w, susp_travel_rms, tyre_load_rms. Every run has a fresh, empty
``FLEXRIDE_CACHE_DIR``, so no result kept on disk by an earlier run is reused.

``--baseline REV``: the same configurations run the code of git revision ``REV`` too (a
``git archive`` copy of its ``flexride_ros/`` and ``config/``, on ``PYTHONPATH`` in a child
process, workers included), on ``--baseline-cases`` cases (default: ``--cases``, at most
200: the old code may be slow); the table gives both and their ratio of cases/s.

Also printed, because a shared machine's load moves the wall-clock figures: cases per CPU
second (this process plus the workers: the cost of a case including the Dask overhead) and
how busy the workers were (sum of the cases' wall times / (workers x sweep wall time): near
100 % means the dispatch keeps every worker fed and the throughput is set by the CPU the
workers get).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from bench.options import positive_int
from flexride_ros.cli.checks import OneLineParser

ROOT = Path(__file__).resolve().parents[1]

SPEC = """
    base: paper
    fixed: {{wheels.front.mass: 40, wheels.front.tyre_stiffness: 200000,
            wheels.rear.mass: 40, wheels.rear.tyre_stiffness: 200000}}
    method: {method}
    design: lhs
    samples: {samples}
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
    """The benchmark spec with about ``cases`` cases (spectral: two speeds per point)."""
    if method == "time":
        road = f"{{classes: [C], speeds_mps: [20], seeds: [1], length_m: {length_m:g}}}"
        tcfg = "time: {rate_hz: 1000, discard_s: 2}"
        samples = cases
    else:
        road, tcfg = "{classes: [C], speeds_mps: [15, 25]}", ""
        samples = max(1, math.ceil(cases / 2))
    return textwrap.dedent(
        SPEC.format(method=method, samples=samples, seed=seed, road=road, time=tcfg)
    ).lstrip()


def _warm(n_workers: int):
    import dask
    from distributed import Client, LocalCluster

    from flexride_ros.sweep import execute
    from flexride_ros.sweep.metrics import evaluate_cases
    from flexride_ros.sweep.spec import parse_spec

    # as run_sweep's LocalCluster (code without cluster_config: its former setting)
    config = getattr(
        execute, "cluster_config", lambda: {"distributed.worker.profile.enabled": False}
    )()
    t0 = time.perf_counter()
    with dask.config.set(config):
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
    os.environ["FLEXRIDE_CACHE_DIR"] = str(tmp / f"cache-{method}-{workers}-{seed}")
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


def _baseline_tree(rev: str, tmp: Path) -> Path:
    """A ``git archive`` copy of ``rev``'s package and presets."""
    tree = tmp / "baseline"
    tree.mkdir()
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "flexride_ros", "config"],
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    return tree


def _run_baseline(tree: Path, args: tuple, tmp: Path) -> dict:
    """:func:`run` in a child process whose ``flexride_ros`` is the one in ``tree``."""
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{ROOT}")
    tmp = tmp / "baseline-runs"  # its own results files
    tmp.mkdir(exist_ok=True)
    proc = subprocess.run(
        [sys.executable, "-m", "bench.sweep", "--child", json.dumps([*args, str(tmp)])],
        cwd=tmp,
        env=env,
        capture_output=True,
        text=True,
    )
    if proc.returncode:
        raise RuntimeError(f"baseline run {args} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _line(x: dict, label: str) -> str:
    return (
        f"  {label:<9}{x['method']:<8} workers {x['workers']}: {x['cases']} cases in "
        f"{x['wall_s']:.2f} s = {x['cases_per_s']:.1f} cases/s, "
        f"{x['cases'] / x['cpu_s']:.1f} cases per CPU-s, workers "
        f"busy {100 * x['busy']:.0f} % (cluster start + warm-up {x['startup_s']:.1f} s)"
    )


def _table(rows: list[dict], methods, workers, baseline: bool, repeat: int) -> None:
    load = os.getloadavg()
    print(
        f"\nsweep throughput ({os.cpu_count()} CPUs, "
        f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; best of {repeat})"
    )
    print(
        "| method | workers | cases | cases/s | cases per CPU-s | workers busy "
        + (
            "| baseline cases | baseline cases/s | baseline cases per CPU-s | speed-up |"
            if baseline
            else "|"
        )
    )
    print("|---|---|---|---|---|---|" + ("---|---|---|---|" if baseline else ""))
    for method in methods:
        for w in workers:
            sel = [x for x in rows if x["method"] == method and x["workers"] == w]
            new = [x for x in sel if not x.get("baseline")]
            old = [x for x in sel if x.get("baseline")]
            best = max(new, key=lambda x: x["cases_per_s"])
            line = (
                f"| {method} | {w} | {best['cases']} | {best['cases_per_s']:.1f} | "
                f"{max(x['cases'] / x['cpu_s'] for x in new):.1f} | "
                f"{100 * max(x['busy'] for x in new):.0f} % |"
            )
            if old:
                ob = max(old, key=lambda x: x["cases_per_s"])
                line += (
                    f" {ob['cases']} | {ob['cases_per_s']:.2f} | "
                    f"{max(x['cases'] / x['cpu_s'] for x in old):.2f} | "
                    f"{best['cases_per_s'] / ob['cases_per_s']:.0f}x |"
                )
            print(line)


def _names(text: str, known: tuple[str, ...]) -> tuple[str, ...]:

    got = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [g for g in got if g not in known]
    if not got or bad:
        raise argparse.ArgumentTypeError(
            f"expected a comma list of {', '.join(known)}, got {text!r}"
        )
    return got


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m bench.sweep", description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=positive_int, default=48, help="cases per method (default 48)")
    ap.add_argument(
        "--methods",
        type=lambda t: _names(t, ("spectral", "time")),
        default=("spectral", "time"),
        help="comma list (default spectral,time)",
    )
    ap.add_argument(
        "--workers",
        type=lambda t: tuple(int(w) for w in _names(t, ("0", "1", "2"))),
        default=(0, 1, 2),
        help="comma list of 0 (in-process), 1, 2 (default 0,1,2)",
    )
    ap.add_argument(
        "--length", type=float, default=500.0, help="time-method road length, m (default 500)"
    )
    ap.add_argument(
        "--repeat", type=positive_int, default=1, help="rounds of all configurations (default 1)"
    )
    ap.add_argument("--baseline", metavar="REV", help="also run git revision REV's code")
    ap.add_argument(
        "--baseline-cases",
        type=positive_int,
        help="cases per baseline configuration (default: --cases, at most 200)",
    )
    ap.add_argument("--child", help=__import__("argparse").SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:  # one configuration for --baseline, in the baseline's tree
        method, workers, cases, length, seed, tmp = json.loads(args.child)
        print(json.dumps(run(method, workers, cases, length, seed, Path(tmp))))
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    rows = []
    try:
        tree = _baseline_tree(args.baseline, tmp) if args.baseline else None
        base_cases = args.baseline_cases or min(args.cases, 200)
        for r in range(args.repeat):
            for method in args.methods:
                for workers in args.workers:
                    rows.append(run(method, workers, args.cases, args.length, 100 + r, tmp))
                    print(_line(rows[-1], "this"), flush=True)
                    if tree is not None:
                        cfg = (method, workers, base_cases, args.length, 100 + r)
                        rows.append(dict(_run_baseline(tree, cfg, tmp), baseline=True))
                        print(_line(rows[-1], args.baseline[:9]), flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    _table(rows, args.methods, args.workers, tree is not None, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
