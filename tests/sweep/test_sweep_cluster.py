"""flexride sweep on real Dask clusters: a LocalCluster of 2 worker processes and a scheduler and
two workers started as separate processes on 127.0.0.1 give the same results as in-process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / ".venv" / "bin"
SPEC = """
    method: time
    fixed: {wheels.front.mass: 40, wheels.front.tyre_stiffness: 200000,
            wheels.rear.mass: 40, wheels.rear.tyre_stiffness: 200000}
    design: lhs
    samples: 6
    seed: 3
    parameters:
      suspension.front.damping: {min: 1000, max: 5000, log: true}
      suspension.rear.stiffness: {min: 20000, max: 50000}
      model.flexible_modes: [1, 2, 3]
    road: {classes: [B, D], speeds_mps: [20], seeds: [1, 2], length_m: 200}
    time: {rate_hz: 500, discard_s: 1}
    metrics: [a_w, vdv, mtvv, susp_travel_rms, susp_travel_peak, tyre_load_rms, \
deflection_mid_peak]
    """
CASES = 6 * 2 * 2
# columns that hold results; elapsed_s, worker and run_id describe the run, not the case
VOLATILE = ("elapsed_s", "worker", "run_id")

pytestmark = pytest.mark.slow


def sweep(spec: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    r = subprocess.run(
        [str(BIN / "flexride"), "sweep", str(spec), "--out", str(out), "--quiet", *options],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    return r


def results(out: Path) -> tuple[list[dict], set[str]]:
    rows = pq.read_table(out).to_pylist()
    assert len(rows) == CASES and all(r["error"] is None for r in rows)
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows], {
        r["worker"] for r in rows
    }


@pytest.fixture
def external_cluster(tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1; yields the scheduler
    address."""
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [
        subprocess.Popen(
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            env=env,
        )
    ]
    try:
        deadline = time.monotonic() + 90
        while not sched_file.exists():
            assert procs[0].poll() is None and time.monotonic() < deadline, (
                "dask scheduler did not start"
            )
            time.sleep(0.1)
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        str(BIN / "dask"),
                        "worker",
                        "--scheduler-file",
                        str(sched_file),
                        "--host",
                        "127.0.0.1",
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    start_new_session=True,
                    env=env,
                )
            )
        address = json.loads(sched_file.read_text())["address"]
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=90)
            pids = set(client.run(os.getpid).values())
        yield address, pids
    finally:
        for p in reversed(procs):
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def test_same_results_in_process_on_a_local_cluster_and_on_an_external_scheduler(
    tmp_path, external_cluster
):
    spec = tmp_path / "spec.yaml"
    spec.write_text(textwrap.dedent(SPEC).lstrip())
    local, local_workers = None, None

    r = sweep(spec, tmp_path / "local.parquet", "--workers", "2")
    assert "a local Dask cluster of 2 workers" in r.stderr
    local, local_workers = results(tmp_path / "local.parquet")
    assert len(local_workers) == 2  # both worker processes did cases

    address, worker_pids = external_cluster
    r = sweep(spec, tmp_path / "external.parquet", "--scheduler", address)
    assert address in r.stderr
    external, external_workers = results(tmp_path / "external.parquet")
    assert {int(w.rsplit(":", 1)[1]) for w in external_workers} <= worker_pids
    assert len(external_workers) == 2

    sweep(spec, tmp_path / "inproc.parquet", "--workers", "0")
    inproc, inproc_workers = results(tmp_path / "inproc.parquet")
    assert len(inproc_workers) == 1
    assert not inproc_workers & local_workers and not local_workers & external_workers

    # the same cases with the same results: every case carries its own road seed. Floats to
    # 1e-9 relative, not bit for bit: a worker process runs BLAS on one thread (distributed
    # sets OPENBLAS_NUM_THREADS=1) and its kernels depend on the arrays' alignment, so sums
    # may round differently in the last bits; a wrong seed or parameter is O(1) off.
    same_results(local, inproc)
    same_results(external, inproc)


def same_results(got: list[dict], want: list[dict]) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g.keys() == w.keys(), (g, w)
        for k, v in w.items():
            if isinstance(v, float) and isinstance(g[k], float):
                assert g[k] == pytest.approx(v, rel=1e-9, abs=1e-300), (k, g, w)
            else:
                assert g[k] == v, (k, g, w)
