"""bench.startup runs and prints one line per tree and command (no timing asserted)."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_startup_bench_prints_a_median_per_command(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "bench.startup", "--runs", "1"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 3 and all(
        "median" in ln and ln.rstrip().endswith("s of 1") for ln in lines
    ), r.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "bench.startup", str(tmp_path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "not a flexride_ros source tree" in bad.stderr, bad.stderr
