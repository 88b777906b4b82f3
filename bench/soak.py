"""``make soak`` (``python -m bench.soak``): a long run of the ``flexride_sim`` node that checks
for memory growth, time drift and step errors.

The sim node runs as a child process (``python -m flexride_ros.ros.sim_node``, exactly as
deployed) for ``--duration`` s of sim time at ``--rate-hz`` with MCAP recording on (a
temporary file unless ``--record PATH``) and the built-in ISO 8608 road.  The soak process:

* samples the child's RSS (``psutil``) every ``--sample-period`` s;
* subscribes to ``/diagnostics`` (one report per second from the node: ``steps``,
  ``overruns``) and records the wall time of each report.  The node runs in a namespace of
  its own (``/flexride_soak_<pid>``) and only reports whose ``hardware_id`` is its fully
  qualified name count (other sim nodes on the same domain are ignored and counted);
* at the end reads the node's summary line (steps, overruns, error) and its exit code, and
  the MCAP summary (message counts per topic).

Figures (printed, and written as JSON with ``--json``):

* ``rss_start_mb`` (first sample after stepping started), ``rss_end_mb`` (last sample before
  the node exited), ``rss_peak_mb``;
* ``rss_slope_mb_per_h``: least-squares slope of RSS against time over the samples after
  ``--warmup`` s of stepping (the first seconds allocate caches, DDS buffers and MCAP chunk
  buffers once; the output rings are paged in when they are made, and the warm-up still
  covers one wrap of the 16384-row ring, see :func:`default_warmup`). RSS is the node's plus
  its output child process's (the shared ring is counted in both);
* ``steps`` vs ``expected_steps = duration * rate``; and the running *drift*: for each
  diagnostics report ``steps - rate * (t_wall - t_origin)``, where ``t_origin`` (the wall time
  of sim time 0) is estimated as the earliest ``t_wall - steps / rate`` over the reports
  (reports arrive late, never early, so that is the tightest bound).  A node that steps on
  absolute deadlines shows a lag of a few ms (delivery latency and lateness) that does not
  grow; a node that loses time shows a growing lag.  ``drift_max_s`` is the largest lag,
  ``drift_slope_s_per_h`` its trend (least squares);
* ``overruns`` (steps finished more than one period late; reported, not judged: they depend
  on the machine's load) and ``error`` (the node's step / recording error, if any);
* ``mcap_messages`` per topic; each per-step topic is checked equal to ``steps + 1`` (step 0 is
  recorded too); the message topics (marker, comfort, diagnostics, rosout, parameter events)
  are not.

Verdict (exit code 1 with the reasons, 0 if all hold): the node exited with code 0 and no
error, ``steps == expected_steps``, every per-step MCAP topic holds ``steps + 1`` messages,
``rss_slope_mb_per_h <= --max-rss-slope`` and ``drift_max_s <= --max-drift``.  Exit code 2:
bad arguments.

Memory that grows *by design* of the MCAP writer (``mcap`` 1.6 Python ``Writer``): it keeps
one ``ChunkIndex`` per written chunk (with a dict of per-channel message-index offsets) in
memory until it writes the summary at close.  Measured with ``tracemalloc``: ~900 bytes per
chunk; the recorder's 64 KiB chunks close ~7.8 times a second at 1 kHz, i.e. ~26 MB/h
(soak figures with and without recording: docs/measurements.md).  The report prints this
expected figure (``mcap_index_mb_per_h`` = chunks per hour x ``MCAP_INDEX_BYTES_PER_CHUNK``)
next to the measured slope.  The default threshold (10 MB/h) is NOT widened for it: a run of
hours at 1 kHz would grow by tens of MB per hour of recording, which is a finding (larger
chunks or file rotation in the recorder would bound it), not noise.  A leak of one small
object per step at 1 kHz (>= 50 bytes) would be >= 180 MB/h.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from flexride_ros.cli.checks import OneLineParser
from flexride_ros.recording.output_worker import OutputWorker
from flexride_ros.recording.step_messages import MESSAGE_TOPICS

DEFAULT_MAX_SLOPE_MB_H = 10.0
DEFAULT_MAX_DRIFT_S = 0.5
#: heap kept per MCAP chunk by the mcap writer until close (ChunkIndex + offsets dict; measured)
MCAP_INDEX_BYTES_PER_CHUNK = 900.0

_SUMMARY_RE = re.compile(
    r"flexride_sim: (?P<steps>\d+) steps \((?P<sim>[\d.]+) s sim time\) "
    r"in (?P<wall>[\d.]+) s wall, "
    r"achieved (?P<rate>[\d.]+) Hz.*?overruns (?P<overruns>\d+)"
)


@dataclass
class SoakResult:
    """Everything a soak run measured (see the module docstring)."""

    duration_s: float = 0.0
    rate_hz: int = 0
    wall_s: float = 0.0
    exit_code: int | None = None
    steps: int = 0
    expected_steps: int = 0
    achieved_rate_hz: float = math.nan
    overruns: int = 0
    error: str = ""
    rss_start_mb: float = math.nan
    rss_end_mb: float = math.nan
    rss_peak_mb: float = math.nan
    rss_slope_mb_per_h: float = math.nan
    rss_fit_window_s: float = 0.0
    rss_samples: int = 0
    drift_max_s: float = math.nan
    drift_last_s: float = math.nan
    drift_slope_s_per_h: float = math.nan
    diagnostics_reports: int = 0
    foreign_reports: int = 0  # /diagnostics of other sim nodes on the domain (ignored)
    mcap_path: str = ""
    mcap_bytes: int = 0
    mcap_messages: dict[str, int] = field(default_factory=dict)
    mcap_chunks: int = 0
    mcap_index_mb_per_h: float = math.nan  # expected RSS growth from the writer's chunk index
    failures: list[str] = field(default_factory=list)
    rss_trace: list[tuple[float, float]] = field(
        default_factory=list
    )  # (s since stepping start, MB)

    @property
    def ok(self) -> bool:
        return not self.failures

    def text(self) -> str:
        lines = [
            f"soak: {self.duration_s:g} s at {self.rate_hz} Hz, {self.wall_s:.1f} s wall, "
            "node exit "
            f"code {self.exit_code}",
            f"  steps {self.steps} of {self.expected_steps} expected, achieved "
            f"{self.achieved_rate_hz:.2f} Hz, overruns {self.overruns}"
            f" ({100.0 * self.overruns / max(self.steps, 1):.3f} %), step errors: "
            f"{self.error or 'none'}",
            f"  RSS start {self.rss_start_mb:.1f} MB, end {self.rss_end_mb:.1f} MB, peak "
            f"{self.rss_peak_mb:.1f} MB; slope {self.rss_slope_mb_per_h:+.2f} MB/h over "
            f"{self.rss_fit_window_s:.0f} s ({self.rss_samples} samples)",
            "  drift (lag of steps behind wall time x rate): "
            f"max {1e3 * self.drift_max_s:.1f} ms, "
            f"last {1e3 * self.drift_last_s:.1f} ms, "
            f"trend {1e3 * self.drift_slope_s_per_h:+.1f} ms/h "
            f"({self.diagnostics_reports} reports"
            + (
                f"; {self.foreign_reports} of other sim nodes ignored)"
                if self.foreign_reports
                else ")"
            ),
        ]
        if self.mcap_path:
            counts = sorted(set(self.mcap_messages.values()))
            lines.append(
                f"  MCAP {self.mcap_bytes / 1e6:.1f} MB, {len(self.mcap_messages)} topics x "
                f"{'/'.join(str(c) for c in counts) or '?'} messages, {self.mcap_chunks} chunks "
                f"(the writer's in-memory chunk index: ~{self.mcap_index_mb_per_h:.1f} MB/h of "
                f"the RSS slope)"
            )
        else:
            lines.append("  recording off")
        lines.append("  verdict: " + ("PASS" if self.ok else "FAIL: " + "; ".join(self.failures)))
        return "\n".join(lines)


# ----------------------------------------------------------------------------------------
# ROS-free analysis (unit-tested with synthetic data)
# ----------------------------------------------------------------------------------------


def rss_slope(
    t_s: Sequence[float], rss_mb: Sequence[float], warmup_s: float
) -> tuple[float, float, int]:
    """Least-squares RSS slope (MB/h) over the samples with ``t >= warmup_s``.

    Returns ``(slope, fit window s, samples used)``; nan slope with fewer than 3 samples.
    """
    t = np.asarray(t_s, float)
    r = np.asarray(rss_mb, float)
    sel = t >= warmup_s
    t, r = t[sel], r[sel]
    if t.size < 3 or np.ptp(t) <= 0:
        return math.nan, 0.0, int(t.size)
    slope = np.polyfit(t, r, 1)[0]
    return float(slope * 3600.0), float(np.ptp(t)), int(t.size)


def drift(
    t_wall: Sequence[float], steps: Sequence[int], rate_hz: float
) -> tuple[float, float, float]:
    """Lag of ``steps`` behind ``rate * (t_wall - t_origin)`` (s): ``(max, last, trend s/h)``.

    ``t_origin`` is estimated as ``min(t_wall - steps / rate)`` (reports arrive late, never
    early), so every lag is >= 0; a constant lag is latency, a growing one drift.
    """
    t = np.asarray(t_wall, float)
    k = np.asarray(steps, float)
    if t.size == 0:
        return math.nan, math.nan, math.nan
    lag = t - k / rate_hz
    lag = lag - lag.min()
    trend = float(np.polyfit(t, lag, 1)[0] * 3600.0) if t.size >= 3 and np.ptp(t) > 0 else math.nan
    return float(lag.max()), float(lag[-1]), trend


def ring_steps() -> int:
    """Rows of the sim node's output ring (``OutputWorker`` capacity, default 16384)."""
    try:
        return int(inspect.signature(OutputWorker).parameters["capacity"].default)
    except Exception:
        return 1 << 14


def default_warmup(duration_s: float, rate_hz: float) -> float:
    """RSS-fit warm-up (s): ``max(min(60, duration / 4), ring fill time + 2 s)``.

    The node's output rings (:class:`~flexride_ros.recording.output_worker.OutputWorker`,
    :class:`~flexride_ros.recording.output_process.OutputProcess`) are paged in when made;
    before they were, RSS grew by ~0.25 MB/s at 1 kHz until the ring had wrapped once
    (16384 steps = 16.4 s), and the warm-up still spans one wrap to stay clear of any such
    first-pass growth (not a leak).  Capped below the duration.
    """
    w = max(min(60.0, 0.25 * duration_s), ring_steps() / float(rate_hz) + 2.0)
    return min(w, 0.8 * duration_s)


def verdict(res: SoakResult, *, max_slope_mb_h: float, max_drift_s: float) -> list[str]:
    """Reasons why the soak failed (empty: passed)."""
    out = []
    if res.exit_code != 0:
        out.append(f"node exit code {res.exit_code}")
    if res.error:
        out.append(f"step error: {res.error}")
    if res.steps != res.expected_steps:
        out.append(f"steps {res.steps} != expected {res.expected_steps} (duration x rate)")
    if not math.isfinite(res.rss_slope_mb_per_h):
        out.append("too few RSS samples after the warm-up for a slope")
    elif res.rss_slope_mb_per_h > max_slope_mb_h:
        out.append(f"RSS slope {res.rss_slope_mb_per_h:.2f} MB/h > {max_slope_mb_h:g} MB/h")
    if not math.isfinite(res.drift_max_s):
        out.append("no diagnostics received (drift unknown)")
    elif res.drift_max_s > max_drift_s:
        out.append(f"drift {res.drift_max_s:.3f} s > {max_drift_s:g} s")
    if res.mcap_path:
        per_step = {k: v for k, v in res.mcap_messages.items() if not _message_topic(k)}
        bad = {k: v for k, v in per_step.items() if v != res.steps + 1}
        if not res.mcap_messages:
            out.append("MCAP recording has no messages / unreadable summary")
        elif bad:
            out.append(f"MCAP message counts {bad} != steps + 1 = {res.steps + 1}")
    return out


def parse_summary(text: str) -> dict[str, Any] | None:
    """Steps, sim time, wall time, achieved rate, overruns and error of the node's summary."""
    matches = list(_SUMMARY_RE.finditer(text))
    if not matches:
        return None
    m = matches[-1]  # the last summary of the text
    line_end = text.find("\n", m.start())
    line = text[m.start() : line_end if line_end >= 0 else len(text)]
    err = line.split(" ERROR: ", 1)[1].strip() if " ERROR: " in line else ""
    return {
        "steps": int(m["steps"]),
        "sim_time_s": float(m["sim"]),
        "wall_s": float(m["wall"]),
        "achieved_rate_hz": float(m["rate"]),
        "overruns": int(m["overruns"]),
        "error": err,
    }


def mcap_chunks(path: str) -> int:
    """Number of chunks in the MCAP summary (0 if unreadable)."""
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        return 0 if summary is None else len(summary.chunk_indexes)
    except Exception:
        return 0


def _message_topic(topic: str) -> bool:
    """True for a topic recorded at its own rate (beam_marker, comfort, /diagnostics, /rosout,
    /parameter_events: ``MESSAGE_TOPICS``), not once per step; ``topic`` is fully qualified."""
    return topic.rsplit("/", 1)[-1] in {k.rsplit("/", 1)[-1] for k in MESSAGE_TOPICS}


def mcap_counts(path: str) -> dict[str, int]:
    """Message count per topic from the MCAP summary (``{}`` if unreadable)."""
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        if summary is None or summary.statistics is None:
            return {}
        counts = summary.statistics.channel_message_counts
        return {summary.channels[cid].topic: int(n) for cid, n in counts.items()}
    except Exception:
        return {}


# ----------------------------------------------------------------------------------------
# The run
# ----------------------------------------------------------------------------------------


class _DiagListener:
    """``/diagnostics`` subscriber in its own rclpy context: (wall time, steps) per report."""

    def __init__(self, domain: int | None, hardware_id: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.reports: list[tuple[float, int, int]] = []  # (monotonic, steps, overruns)
        self.hardware_id = hardware_id  # the node's fully qualified name: other sim nodes
        self.foreign = 0  # on the same domain report on /diagnostics too
        self._rclpy = rclpy
        self.context = Context()
        kw = {} if domain is None else {"domain_id": domain}
        rclpy.init(context=self.context, **kw)
        self.node = rclpy.create_node("flexride_soak", context=self.context)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_diag(self, msg) -> None:
        now = time.monotonic()
        for st in msg.status:
            if not st.name.startswith("flexride_sim"):
                continue
            if st.hardware_id != self.hardware_id:
                self.foreign += 1
                continue
            vals = {kv.key: kv.value for kv in st.values}
            try:
                self.reports.append((now, int(float(vals["steps"])), int(float(vals["overruns"]))))
            except (KeyError, ValueError):
                pass

    def _spin(self) -> None:
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except Exception:
            pass

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        except Exception:
            pass
        self._rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)


def run_soak(
    *,
    duration_s: float = 3600.0,
    rate_hz: int = 1000,
    record: str | None = None,
    keep_record: bool = False,
    no_record: bool = False,
    warmup_s: float | None = None,
    sample_period_s: float = 1.0,
    domain: int | None = None,
    params_file: str | None = None,
    extra_params: Sequence[str] = (),
    max_slope_mb_h: float = DEFAULT_MAX_SLOPE_MB_H,
    max_drift_s: float = DEFAULT_MAX_DRIFT_S,
    log=None,
) -> SoakResult:
    """Run the soak (blocking) and return its :class:`SoakResult` (``failures`` filled)."""
    import psutil

    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    res = SoakResult(
        duration_s=float(duration_s),
        rate_hz=int(rate_hz),
        expected_steps=int(round(duration_s * rate_hz)),
    )
    if warmup_s is None:
        warmup_s = default_warmup(duration_s, rate_hz)
    tmpdir = None
    if no_record:
        record = ""
    elif record is None:
        tmpdir = tempfile.mkdtemp(prefix="flexride_soak_")
        record = os.path.join(tmpdir, "soak.mcap")
    res.mcap_path = record

    # a namespace of its own: its /diagnostics reports are told apart from any other sim
    # node on the same domain by their hardware_id (the node's fully qualified name)
    namespace = f"flexride_soak_{os.getpid()}"
    cmd = [
        sys.executable,
        "-m",
        "flexride_ros.ros.sim_node",
        "--ros-args",
        "-r",
        f"__ns:=/{namespace}",
    ]
    if params_file:
        cmd += ["--params-file", params_file]
    for kv in (
        f"duration:={float(duration_s)!r}",
        f"rate_hz:={int(rate_hz)}",
        *([f"record.path:={record}"] if record else []),
        "diagnostics.period:=1.0",
        *extra_params,
    ):
        cmd += ["-p", kv]
    env = dict(os.environ)
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONUNBUFFERED"] = "1"

    listener = _DiagListener(
        domain
        if domain is not None
        else (int(env["ROS_DOMAIN_ID"]) if env.get("ROS_DOMAIN_ID", "").isdigit() else None),
        f"/{namespace}/flexride_sim",
    )
    lines: list[str] = []
    t0 = time.monotonic()
    proc = subprocess.Popen(
        cmd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)  # type: ignore[arg-type]
    reader.start()
    ps = psutil.Process(proc.pid)
    samples: list[tuple[float, float]] = []  # (monotonic, MB)
    log(
        f"soak: sim node pid {proc.pid}, {duration_s:g} s at {rate_hz} Hz, "
        f"recording {record or 'off'}"
    )
    next_log = t0 + 60.0
    try:
        nxt = time.monotonic()
        while proc.poll() is None:
            try:
                rss = ps.memory_info().rss
            except psutil.Error:
                break
            try:  # + the output child process (MCAP / rerun); the shared ring counts twice
                rss += sum(c.memory_info().rss for c in ps.children(recursive=True))
            except psutil.Error:
                pass
            samples.append((time.monotonic(), rss / 1e6))
            now = time.monotonic()
            if now >= next_log and listener.reports:
                _, k, ov = listener.reports[-1]
                log(
                    f"soak: {now - t0:7.0f} s wall, step {k}, overruns {ov}, "
                    f"RSS {samples[-1][1]:.1f} MB"
                )
                next_log += 60.0
            nxt += sample_period_s
            time.sleep(max(0.0, nxt - time.monotonic()))
    except KeyboardInterrupt:
        log("soak: interrupted; stopping the node")
        proc.send_signal(signal.SIGINT)
        res.failures.append("interrupted")
    finally:
        try:
            res.exit_code = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            res.exit_code = proc.wait(timeout=10)
        reader.join(timeout=5)
        listener.close()
    res.wall_s = time.monotonic() - t0
    out = "".join(lines)

    summ = parse_summary(out)
    if summ is not None:
        res.steps, res.achieved_rate_hz = summ["steps"], summ["achieved_rate_hz"]
        res.overruns, res.error = summ["overruns"], summ["error"]
    else:
        res.error = "no summary from the node: " + out.strip()[-500:]

    # stepping starts right after the first diagnostics period; use the first report's
    # estimate of sim time 0 as the origin of the RSS trace
    reps = listener.reports
    res.diagnostics_reports = len(reps)
    res.foreign_reports = listener.foreign
    if reps:
        t_step0 = min(t - k / rate_hz for t, k, _ in reps)
        res.drift_max_s, res.drift_last_s, res.drift_slope_s_per_h = drift(
            [r[0] for r in reps], [r[1] for r in reps], rate_hz
        )
    else:
        t_step0 = t0
    trace = [(t - t_step0, mb) for t, mb in samples if t >= t_step0]
    res.rss_trace = [(round(t, 3), round(mb, 3)) for t, mb in trace]
    if trace:
        res.rss_start_mb, res.rss_end_mb = trace[0][1], trace[-1][1]
        res.rss_peak_mb = max(mb for _, mb in trace)
        res.rss_slope_mb_per_h, res.rss_fit_window_s, res.rss_samples = rss_slope(
            [t for t, _ in trace], [mb for _, mb in trace], warmup_s
        )

    if record and os.path.exists(record):
        res.mcap_chunks = mcap_chunks(record)
        if res.duration_s > 0:
            res.mcap_index_mb_per_h = (
                res.mcap_chunks * MCAP_INDEX_BYTES_PER_CHUNK / 1e6 * 3600.0 / res.duration_s
            )
        res.mcap_bytes = os.path.getsize(record)
        res.mcap_messages = mcap_counts(record)
    res.failures += verdict(res, max_slope_mb_h=max_slope_mb_h, max_drift_s=max_drift_s)
    if res.failures and summ is None:
        res.failures.append("node output tail: " + out.strip()[-300:])
    if tmpdir is not None and not keep_record:
        try:
            os.remove(record)
            os.rmdir(tmpdir)
        except OSError:
            pass
        res.mcap_path = res.mcap_path + " (deleted)"
    return res


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="python -m bench.soak",
        description="Run the flexride_sim node for a long time with recording on and check "
        "memory growth (RSS slope), drift (steps vs elapsed time x rate) and step errors.",
    )
    p.add_argument("--duration", type=float, default=3600.0, help="sim time to run (s) [3600]")
    p.add_argument("--rate-hz", type=int, default=1000, help="step rate (Hz) [1000]")
    p.add_argument(
        "--record", metavar="PATH", help="MCAP file to record to [a temporary file, deleted]"
    )
    p.add_argument("--keep-record", action="store_true", help="keep the temporary MCAP file")
    p.add_argument(
        "--no-record",
        action="store_true",
        help="run without recording (separates the node's memory from the MCAP writer's)",
    )
    p.add_argument(
        "--warmup",
        type=float,
        help="seconds excluded from the RSS fit [max(min(60, duration/4), ring fill + 2 s)]",
    )
    p.add_argument("--sample-period", type=float, default=1.0, help="RSS sampling period (s) [1]")
    p.add_argument(
        "--max-rss-slope",
        type=float,
        default=DEFAULT_MAX_SLOPE_MB_H,
        help=f"fail above this RSS slope (MB/h) [{DEFAULT_MAX_SLOPE_MB_H:g}]",
    )
    p.add_argument(
        "--max-drift",
        type=float,
        default=DEFAULT_MAX_DRIFT_S,
        help=f"fail above this lag of steps behind wall time (s) [{DEFAULT_MAX_DRIFT_S:g}]",
    )
    p.add_argument(
        "--domain-id", type=int, help="ROS_DOMAIN_ID for the node and the listener [environment]"
    )
    p.add_argument("--params-file", help="ROS 2 params file for the sim node")
    p.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="extra sim node parameter (repeatable)",
    )
    p.add_argument("--json", metavar="PATH", help="write the figures (and the RSS trace) as JSON")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    p = build_parser()
    try:
        a = p.parse_args(list(argv) if argv is not None else None)
    except SystemExit as e:
        return int(e.code or 0)
    errs = []
    if not (math.isfinite(a.duration) and a.duration > 0):
        errs.append("--duration must be > 0")
    if not 1 <= a.rate_hz <= 10000:
        errs.append("--rate-hz must be in 1..10000")
    if a.warmup is not None and not (0 <= a.warmup < a.duration):
        errs.append("--warmup must be in [0, duration)")
    if not a.sample_period > 0:
        errs.append("--sample-period must be > 0")
    if a.domain_id is not None and not 0 <= a.domain_id <= 232:
        errs.append("--domain-id must be in 0..232")
    for kv in a.param:
        if ":=" not in kv:
            errs.append(f"-p {kv!r}: expected NAME:=VALUE")
    if errs:
        print("soak: " + "; ".join(errs), file=sys.stderr)
        return 2
    if a.no_record and a.record:
        print("soak: --no-record and --record exclude each other", file=sys.stderr)
        return 2
    res = run_soak(
        duration_s=a.duration,
        rate_hz=a.rate_hz,
        record=a.record,
        keep_record=a.keep_record,
        no_record=a.no_record,
        warmup_s=a.warmup,
        sample_period_s=a.sample_period,
        domain=a.domain_id,
        params_file=a.params_file,
        extra_params=a.param,
        max_slope_mb_h=a.max_rss_slope,
        max_drift_s=a.max_drift,
    )
    print(res.text(), flush=True)
    if a.json:
        d = asdict(res)
        d["ok"] = res.ok
        Path(a.json).write_text(json.dumps(d, indent=1))
    return 0 if res.ok else 1


if __name__ == "__main__":
    sys.exit(main())
