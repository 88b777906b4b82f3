"""The soak tool (``make soak`` = ``python -m bench.soak``): a CI-sized real run of
the sim node (subprocess, DDS, MCAP recording on), and its analysis on synthetic data.

CI soak: 30 s of sim time at 1 kHz (~35 s wall).  Asserted: node exit code 0, no step error,
exactly ``duration x rate`` steps, every MCAP topic holding ``steps + 1`` messages, the lag
of the step count behind wall time x rate below 0.5 s, and an RSS slope below
``CI_MAX_SLOPE_MB_H`` = 150 MB/h.

Why 150 MB/h: the fit window of a 30 s run is short (the first 18.4 s are the warm-up: the
node's 16384-row output ring is paged in on its first wrap, +4 MB at 1 kHz, see
``soak.default_warmup``), and RSS moves in malloc-arena / page steps of ~0.1 MB, which over an
11 s window is up to ~30-40 MB/h of apparent slope (measured: -10 .. +40 MB/h on quiet runs).
The leaks that matter in a 1 kHz loop are per-step ones: one leaked 24-byte float per step is
86 MB/h, one small object or message per step (>= 48 bytes) >= 170 MB/h, one array >= 360 MB/h.
150 MB/h keeps the test green on noise and red on any per-step leak of ~42 bytes or more.
Slower leaks are for the long soak (default 1 h, threshold 10 MB/h), whose figures are in
the report.  Overruns are printed, not asserted (they measure the shared machine's load).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from rosutil import REPO, domain_id, have_rclpy, ros_env

from bench import soak

CI_DURATION = 30.0
CI_MAX_SLOPE_MB_H = 150.0
CI_MAX_DRIFT_S = 0.5


# ----------------------------------------------------------------------------------------
# analysis (no ROS)
# ----------------------------------------------------------------------------------------


def test_rss_slope_flat_noisy_and_leaking():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 600.0, 1.0)
    flat = 160.0 + 0.05 * rng.standard_normal(t.size)
    s, window, n = soak.rss_slope(t, flat, warmup_s=60.0)
    assert abs(s) < 2.0 and n == 540 and window == pytest.approx(539.0)
    leak = flat + 20.0 / 3600.0 * t  # 20 MB/h
    s, _, _ = soak.rss_slope(t, leak, warmup_s=60.0)
    assert s == pytest.approx(20.0, abs=2.0)
    # the warm-up is excluded: a one-off 5 MB rise in the first minute is no slope
    warm = flat + np.where(t < 30, 5.0 * t / 30, 5.0)
    assert abs(soak.rss_slope(t, warm, warmup_s=60.0)[0]) < 2.0
    assert math.isnan(soak.rss_slope(t[:2], flat[:2], 0.0)[0])


def test_drift_constant_lag_vs_losing_time():
    rate = 1000.0
    t = 100.0 + np.arange(0, 600.0)  # report wall times (s)
    rng = np.random.default_rng(1)
    latency = 0.002 + 0.003 * rng.random(t.size)  # delivery jitter only
    steps = np.round((t - 100.0 - latency) * rate)
    mx, last, trend = soak.drift(t, steps, rate)
    assert mx < 0.006 and abs(trend) < 0.05 * 3600 / 600
    lose = np.round((t - 100.0) * rate * 0.999)  # 0.1 % slow: 0.6 s behind after 600 s
    mx, last, trend = soak.drift(t, lose, rate)
    assert mx == pytest.approx(0.6, abs=0.01) and last == pytest.approx(mx) and trend > 3.0


def test_verdict_names_each_failure():
    ok = soak.SoakResult(
        duration_s=10,
        rate_hz=1000,
        exit_code=0,
        steps=10000,
        expected_steps=10000,
        rss_slope_mb_per_h=1.0,
        drift_max_s=0.01,
        mcap_path="x.mcap",
        mcap_messages={
            "/bounce": 10001,
            "/pitch": 10001,
            "/beam_marker": 334,
            "/diagnostics": 20,
            "/rosout": 3,
            "/car/comfort": 21,
        },
    )
    assert soak.verdict(ok, max_slope_mb_h=10, max_drift_s=0.5) == []  # message topics: own rates
    cases = {
        "exit code": dict(exit_code=1),
        "step error": dict(error="RuntimeError: boom"),
        "steps 9990": dict(steps=9990, mcap_messages={"bounce": 9991}),
        "RSS slope": dict(rss_slope_mb_per_h=25.0),
        "too few RSS": dict(rss_slope_mb_per_h=math.nan),
        "drift": dict(drift_max_s=0.7),
        "no diagnostics": dict(drift_max_s=math.nan),
        "MCAP message counts": dict(mcap_messages={"bounce": 10001, "pitch": 9000}),
        "no messages": dict(mcap_messages={}),
    }
    for needle, change in cases.items():
        bad = soak.SoakResult(**{**ok.__dict__, **change})
        reasons = soak.verdict(bad, max_slope_mb_h=10, max_drift_s=0.5)
        assert any(needle in r for r in reasons), (needle, reasons)


def test_default_warmup_covers_the_output_ring():
    # 1 kHz: the 16384-row ring wraps after 16.4 s; the fit starts after it
    assert soak.default_warmup(3600, 1000) == 60.0
    assert soak.default_warmup(30, 1000) == pytest.approx(16.384 + 2.0)
    assert soak.default_warmup(10, 1000) == pytest.approx(8.0)  # capped below the duration


def test_usage_errors_exit_2(capsys):
    assert soak.main(["--duration", "0"]) == 2
    assert soak.main(["--duration", "10", "--warmup", "20"]) == 2
    assert soak.main(["--duration", "10", "-p", "rate_hz=5"]) == 2
    err = capsys.readouterr().err
    assert "--duration" in err and "--warmup" in err and "NAME:=VALUE" in err


def test_parse_summary_reads_the_nodes_own_summary():
    """The parser follows the sim node's RunSummary.text() (fails if that format changes)."""
    from flexride_ros.runtime.timing import RunSummary

    s = RunSummary(
        steps=30000,
        sim_time_s=30.0,
        wall_time_s=30.01,
        rate_hz=1000,
        achieved_rate_hz=999.94,
        overruns=42,
        on_time_pct=99.86,
        late_p50_ms=0.1,
        late_p99_ms=0.9,
        late_max_ms=12.0,
        cpu_pct=20.0,
        step_thread_cpu_pct=12.0,
        files=["a.mcap"],
        error="",
    )
    got = soak.parse_summary("[INFO] starting\n" + s.text() + "\n")
    assert got == {
        "steps": 30000,
        "sim_time_s": 30.0,
        "wall_s": 30.01,
        "achieved_rate_hz": 999.9,
        "overruns": 42,
        "error": "",
    }
    s.error = "recording: disk full"
    assert soak.parse_summary(s.text())["error"] == "recording: disk full"
    assert soak.parse_summary("nothing here") is None


# ----------------------------------------------------------------------------------------
# a real, CI-sized soak
# ----------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.serial  # the drift bound needs the CPU the node asks for
@pytest.mark.ros
@pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed")
def test_short_soak(tmp_path):
    domain = domain_id()
    out = tmp_path / "soak.json"
    cmd = [
        sys.executable,
        "-m",
        "bench.soak",
        "--duration",
        str(CI_DURATION),
        "--domain-id",
        str(domain),
        "--max-rss-slope",
        str(CI_MAX_SLOPE_MB_H),
        "--max-drift",
        str(CI_MAX_DRIFT_S),
        "--record",
        str(tmp_path / "soak.mcap"),
        "--json",
        str(out),
    ]
    res = subprocess.run(
        cmd,
        cwd=REPO,
        env=ros_env(domain),
        capture_output=True,
        text=True,
        timeout=CI_DURATION + 80,
    )
    print(res.stdout)
    assert out.exists(), res.stdout + res.stderr
    d = json.loads(out.read_text())
    expected = int(CI_DURATION * 1000)
    assert d["exit_code"] == 0, res.stdout + res.stderr
    assert d["error"] == "", d["error"]
    assert d["steps"] == d["expected_steps"] == expected
    assert d["diagnostics_reports"] >= CI_DURATION * 0.8
    assert 0.0 <= d["drift_max_s"] < CI_MAX_DRIFT_S, d["drift_max_s"]
    assert d["rss_samples"] >= 8 and math.isfinite(d["rss_slope_mb_per_h"])
    assert d["rss_slope_mb_per_h"] < CI_MAX_SLOPE_MB_H, d["rss_trace"]
    per_step = {k: v for k, v in d["mcap_messages"].items() if not soak._message_topic(k)}
    assert per_step and set(per_step.values()) == {expected + 1}, d["mcap_messages"]
    assert len(per_step) < len(d["mcap_messages"])  # the message topics are in the bag too
    assert d["ok"] and res.returncode == 0, res.stdout + res.stderr
