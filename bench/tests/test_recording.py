"""The recording benchmark runs and prints its figures (not a timing test)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mcap")

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_recording_bench_prints_both_rings_and_the_recorders():
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "bench.recording",
            "--steps",
            "300",
            "--ring-rows",
            "3000",
            "--ring-seconds",
            "0.3",
            "--ring-rounds",
            "1",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert re.search(
        r"ring new \(doorbell\)\s*: \d+ k rows/s \(puts back-to-back \d+ k/s\); "
        r"put at 1 kHz: mean [\d.]+ us",
        out,
    ), out
    assert "baseline-s4" in out  # the old ring measured in the same run
    assert "McapRecorder.record_step" in out and "RerunStreamer.log" in out
