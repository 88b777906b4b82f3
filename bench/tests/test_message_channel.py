"""The message-channel benchmark runs and prints its figures (not a timing test)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from rosutil import domain_id, ros_env

pytest.importorskip("mcap")

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_message_channel_bench_prints_the_sends_and_their_baselines():
    r = subprocess.run(
        [sys.executable, "-m", "bench.message_channel", "--seconds", "0.5"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        env=ros_env(domain_id()),
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert re.search(r"row put \(baseline\)\s*: mean\s+[\d.]+ us", out), out
    assert re.search(r"beam_marker put_message\s*: mean\s+[\d.]+ us", out), out
    assert re.search(r"dropped 0, written \{'beam_marker': 16, '/diagnostics': \d\}", out), out
