"""``flexride_sim``: the real-time flexible half-car ride model as a ROS 2 node.

A thin shell over :mod:`flexride_ros.solver`: it declares parameters, converts messages and
schedules steps.

Topics (relative names, remappable; SI units; pitch positive nose-down = REP 103):

=====================  ===================================  ======================================
name                   type                                 content
=====================  ===================================  ======================================
road/front, road/rear  std_msgs/Float64 (subscribed,        road elevation under the front/rear
                       sensor-data QoS)                     spring (m, up positive); last sample held
bounce                 std_msgs/Float64                     CG bounce (w(0)+w(L))/2 (m)
pitch                  std_msgs/Float64                     pitch (w(L)-w(0))/L (rad)
deflection             std_msgs/Float64MultiArray           v(x) at ``output.stations`` (m), dim "station"
state                  sensor_msgs/JointState               bounce, pitch, eta_1..: positions, velocities
body_acceleration      std_msgs/Float64MultiArray           w_tt at [cg, seat_0..] (m/s^2), dim "point"
road/used              sensor_msgs/JointState               front, rear inputs the step used (m, m/s)
beam_marker            visualization_msgs/Marker            LINE_STRIP, deflection x marker.exaggeration
comfort                std_msgs/Float64MultiArray           running ISO 2631-1 Wk metrics of accel_cg
                                                            since the start, dim label "a_w,mtvv,vdv"
                                                            size 3: a_w, MTVV (1 s) in m/s^2, VDV in
                                                            m/s^1.75; at comfort.rate_hz (0 = off)
/diagnostics           diagnostic_msgs/DiagnosticArray      step timing: rate, lateness, overruns, CPU;
                                                            input health, recording state, comfort
/clock                 rosgraph_msgs/Clock                  sim time (publish_clock)
=====================  ===================================  ======================================

With ``actuators.enabled: true`` (model inputs ``front, rear, force_front, force_rear``):

=====================  ===================================  ======================================
actuator/front, /rear  std_msgs/Float64 (subscribed,        actuator force (N, positive pushing the
                       sensor-data QoS)                     body up, reaction on the wheel or road);
                                                            last value held, zero after
                                                            actuators.timeout s without a message
body_velocity          std_msgs/Float64MultiArray           [front, rear] absolute vertical body
                                                            velocity at the suspension attachment
                                                            points (m/s), dim "point" size 2
=====================  ===================================  ======================================

The MCAP recording then also holds ``actuator/front``, ``actuator/rear``: the forces each step
used.

Input policy (documented contract; ``tests/test_node_faults.py`` checks it):

* A road sample that is NaN, Inf or has ``|z| > road.max_abs`` (default 1 m) is *rejected*:
  the last good value is held, the rejection is counted (``road_<side>_rejected`` in
  /diagnostics, level WARN in the window it happened) and warned, throttled to one warning
  per ``WARN_THROTTLE_S`` = 2 s.  The same for actuator forces (NaN, Inf,
  ``|F| > actuators.max_force``).  Nothing invalid ever reaches the solver or a recording.
* Rate: the node steps at its fixed ``rate_hz`` whatever the input rate; each step uses the
  last accepted sample (zero-order hold).  Bursts are absorbed by the subscription queue
  (sensor-data QoS, depth 5: in a burst only the newest samples matter).
* Road publisher stops: after ``road.timeout`` s without a valid message the topic is
  reported *stale* (warning, /diagnostics WARN, ``road_<side>_stale_events``); the last
  sample is HELD, not decayed: a decay would itself be a road the vehicle never saw, while
  a held elevation is a flat road continuing at that height, which leaves the body at rest
  on it.  A restart simply resumes (info log).  The check runs in the diagnostics timer,
  so the warning comes within ``road.timeout + diagnostics.period``.
* Publisher count changes on an input topic (``count_publishers`` in the diagnostics timer)
  are warned; with more than one publisher /diagnostics stays WARN: their samples
  interleave and the last one received wins (no arbitration).
* Actuators: the last accepted force is held; when the step's deadline is more than
  ``actuators.timeout`` s after the last accepted message the force is zero (a timeout is
  counted once per loss: ``actuator_<side>_timeouts``).  Before any message: zero.
* Outputs: a recording (MCAP, rerun) that cannot be opened (unwritable or directory path,
  ``/dev/full``) or fails while running (disk full, file size limit) is disabled with an
  error log and /diagnostics level ERROR (``recording: disabled: ...``); stepping and
  publishing continue; the summary reports the error and the exit code is 1.  A failure
  mid-run leaves the MCAP readable up to its last flush (the writer is not finished).  The
  same holds when the output child process dies or falls 32 s behind (ring full): all its
  outputs are reported disabled, nothing more is queued, stepping goes on (tested).
* Paths from parameters: ``~`` is expanded; a directory is refused (clear error naming the
  parameter); missing parent directories of outputs are created; ``road.file`` must be an
  existing file (exit code 2 otherwise).
* SIGINT / SIGTERM finish the MCAP file (summary written).  The files are written by the
  output child process (below), which also finishes them when the node is killed with
  SIGKILL: it sees end of file on its stdin, drains the ring and closes the MCAP, so every
  step stepped before the kill is in a complete file (tested).  Were the child killed too,
  the MCAP stays readable with the stream reader (``read_messages``) up to its last flush
  (``record.flush_interval``, 0.5 s).

Service ``reset`` (std_srvs/Trigger): back to static equilibrium for the current road input;
sim time keeps running (it never jumps back).

Time: step ``k`` computes the state at sim time ``t_k = k / rate_hz`` (the run starts at
``t_0 = 0``) and is due at wall time ``t_start + t_k`` (absolute deadlines, monotonic clock:
no drift). Every step uses the nominal dt. *Lateness* is the time from a step's deadline to
the end of its work (inputs sampled, stepped, recorded, published); a step whose lateness
exceeds one period is an *overrun* (it finished after the next step was due). Overruns are
counted and reported (diagnostics, summary); late steps are still all computed, with the
nominal dt, so the sim catches up and sim time stays locked to wall time.

Scheduling design, chosen by measurement (2 vCPUs shared with other jobs, load 1-3; 1 kHz):

* ``scheduler=thread`` (default): a dedicated stepping thread sleeping to absolute deadlines
  and publishing from that thread; the executor thread only serves subscriptions, services,
  parameters and diagnostics.
* ``scheduler=timer``: an rclpy wall timer at ``rate_hz / timer.substeps`` running all due
  steps per callback.

Prototype (10 s, a solver-sized matvec + 6 publishes per step): thread CPU 11.6 % of one
core, lateness p50 0.15 ms, p99 0.5 ms; timer/10 substeps CPU 9.8 %, p50 5.4 ms, p99 9.5 ms,
92 % of the steps later than one period; timer/4 substeps CPU 16.4 %, p50 2.3 ms.  Full node
with recording and rerun (``flexride bench-node --duration 10 [--scheduler timer]``): thread
CPU 18 %, p50 0.10 ms, p99 0.52 ms, 99.8 % on time; timer CPU 15.4 %, p50 4.8 ms, p99
9.6 ms, 10 % on time.  The timer saves little CPU and makes every step up to a timer period
late (bursty publishing), so the thread design is the default; the timer stays selectable.

Further measured choices (same bench):

* MCAP recording and rerun: inside the stepping thread a recorder chunk flush (up to 4 ms) and
  a rerun frame (1-6 ms) made 2.6-3 % of the steps overrun; on a writer thread of the node
  0.2-0.8 % (99.24 % on time in a 60 s bench, 99.54 % with recording off: the writer's GIL
  bursts delay the stepping thread).  They now run in a child process with its own GIL
  (:mod:`flexride_ros.recording.output_process`), fed through a shared-memory ring; the
  stepping thread's ``put`` is a copy into shared memory.  The comfort meter runs there too
  (the executor publishes its snapshot).  Only if no child can be started do these sinks run
  on an in-process :class:`OutputWorker` thread, SCHED_FIFO below the executor so that a
  preempted GIL holder cannot stall the stepping (29-61 ms stalls measured with a
  normal-priority comfort thread).
* ``realtime.wakers`` = 2 (default): two stepping threads pinned to the two CPUs, the second
  waking 0.3 ms after each deadline and stepping only if the first has not.  An empty
  absolute-deadline sleep loop here (FIFO) misses 0.1-1 % of 1 ms deadlines (the virtual
  CPU is not run in time); two such loops in two processes pinned to the two CPUs missed
  0.16-0.34 % each and 0-0.06 % both at once (3 runs of 20 s, ``flexride bench-node --floor
  20``): the stalls are mostly per CPU.  In one process the GIL limits
  the gain (a stall of the thread holding it stalls both).  60 s bench, recording + rerun,
  final code (``flexride bench-node --wakers N``, alternating, 2026-12-14): 2 wakers
  99.53-99.78 % on time, CPU 25.3-28.7 % (5 runs); 1 waker 99.05-99.51 %, CPU 20.7-23.4 %
  (3 runs); the sleep-loop floor in the same runs 99.27-99.88 %.  Earlier runs of the same
  design: 2 wakers 99.58-99.85 %, CPU 23.1-26.0 %.  So 2 wakers halve the misses for ~5 %
  of a core (a wakeup of the backup costs ~45 us of CPU on this VM).
* ``executor`` = events (default): rclpy's EventsExecutor (C++) instead of the
  SingleThreadedExecutor.  A ``perf sched`` trace of the bench showed the Python executor
  thread, which rebuilds its wait set in Python on every wakeup, running in the windows of
  the isolated late steps for 15-21 ms of 30 s (20 % of the CPU time there, against 1 %
  overall): a stepping thread waking then waits for the GIL, up to the switch interval per
  handoff.  With the EventsExecutor it was 1.0-1.6 ms.  60 s bench, alternating
  (2026-12-14, 3 runs each): events 99.78-99.89 % on time, CPU 22.0-23.9 %; single
  99.29-99.71 %, CPU 24.2-24.4 %.  Six later runs of events, on a noisier machine (its
  sleep-loop floor 98.76-99.86 %): 99.46-99.74 %, CPU 24.1-26.3 %.  Most of the remaining
  misses come in windows where both virtual CPUs sat idle with a timer due, or woke
  together late (the hypervisor).  Stepping in two processes with no shared GIL
  (:mod:`flexride_ros.ros.bench_redundant`) did no better: 99.63-99.70 % against the
  node's 99.76-99.84 % in alternating runs.  The EventsExecutor is in ``rclpy.experimental``; known
  crashes upstream: ros2/rclpy#1641 (a raising *Task* with one node; fixed by #1718; this
  node schedules no Tasks) and #1644 (open; publishers with event callbacks destroyed during
  discovery; this node creates its publishers once, without event callbacks).  A raising
  callback surfaces from ``spin_once`` as with the Python executor (checked).
  ``executor:=single`` is the way back.
* ``realtime.lock_memory`` (mlockall, used by the bench and ``make run``): this VM runs DAMON
  proactive reclaim (``kdamond``, action pageout); locking keeps the node's pages resident.
  No effect was measurable beyond the run-to-run noise (locked 99.84 / 99.58 %, pageable
  99.68 / 99.74 %), so it stays opt-in.
* The output child runs at nice +10: its work can wait (the ring holds 32 s), the node's
  DDS threads, whose locks the publishing stepping thread takes, should not.
* rerun samples are sent in column batches (``send_columns``, 0.5 s of samples when saving):
  the child's CPU went from 9.8 % to 6.4 % of a core (rerun alone 5.7 -> 2.2 %).
* ``beam_marker`` is pre-serialized too (:class:`~flexride_ros.ros.messages.BeamMarkerCdr`):
  building the Point objects took ~300 us on a cold 1 kHz step, every marker period.
* The per-step messages are published as pre-serialized CDR (``messages.py``): publishing
  the six per-step topics went from 33 to 12 us per step, total CPU from 25.7 % to 18 %.
  So every step is published (``publish_decimation`` = 1) and the 25 % budget still holds.
* ``realtime.priority`` (SCHED_FIFO, used by the bench) and a 0.5 ms GIL switch interval cut
  overruns under load (3.2 % -> 0.09 % in the prototype); ``gc.freeze()`` at start removes
  the 30-120 ms full garbage collections of the ~10^5 objects loaded at startup.
* The default design meets the CPU goal (<= 25 % of a core) in most runs but not the
  on-time goal (>= 99.9 %) in the 60 s bench here; ``flexride bench-node`` prints both, with the
  machine's own sleep-loop floor beside them (``--floor-during``: measured during the run).
"""
from __future__ import annotations

import gc
import math
import os
import struct
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .. import node_params as NP
from ..recording.output_process import drain_rows, fail_sink
from ..solver.discrete import discretize
from ..solver.model import build_model
from ..solver.params import SOLVER_KEYS, ParamsError, params_from_mapping, params_to_flat
from ..solver.road import RoadConfigError, SampledProfile, SpatialSource, make_road_source
from ..solver.stepper import Stepper

NODE_NAME = "flexride_sim"
NS_PER_S = 1_000_000_000
#: ``comfort`` Float64MultiArray: dim[0].label (the order of the three values)
COMFORT_LABEL = "a_w,mtvv,vdv"
#: minimum period of repeated warnings of one kind (s)
WARN_THROTTLE_S = 2.0
_F64 = struct.Struct("<4sd")


class ConfigError(ValueError):
    """The node's parameters are invalid (message names the parameter)."""


# ----------------------------------------------------------------------------------------
# ROS-free helpers: road feed and step timing
# ----------------------------------------------------------------------------------------


class DelayLine:
    """Front-input history at step resolution, read back with a fractional delay (linear)."""

    def __init__(self, max_delay_steps: int) -> None:
        self._n = max(4, int(max_delay_steps) + 3)
        self._buf = np.zeros(self._n)
        self._k = -1
        self._filled = 0

    def push(self, value: float) -> None:
        self._k += 1
        self._buf[self._k % self._n] = value
        self._filled = min(self._filled + 1, self._n)

    def read(self, delay_steps: float) -> float:
        """Value ``delay_steps`` (>= 0) steps ago; before the first sample the oldest is held."""
        d = min(max(delay_steps, 0.0), self._filled - 1.0)
        i = int(d)
        f = d - i
        a = self._buf[(self._k - i) % self._n]
        if f == 0.0:
            return float(a)
        b = self._buf[(self._k - i - 1) % self._n]
        return float(a + f * (b - a))


class RoadFeed:
    """Road input ``(front, rear)`` (m) for each step ``k`` (sim time ``k dt``).

    * ``source=None`` (``road.source = topic``): the last received samples
      (:attr:`topic_front`, :attr:`topic_rear`, set by the subscriptions) are used.
    * spatial sources (iso8608, bump, sine, csv x/z profile): the front wheel sits at
      ``x0 + distance travelled``; the distance advances by ``speed dt`` per step, so a
      speed change (:meth:`set_speed`) bends the trajectory without a jump. The rear is the
      profile ``wheelbase`` behind the front.
    * time sources (csv/mcap road files): sampled at ``k dt``; with ``rear_from_front`` the
      rear is the front delayed by ``wheelbase / speed``.

    Samples of built-in sources are computed in blocks of ``block`` steps (one vectorized
    call); a speed change recomputes the rest of the block.  Thread model: :meth:`sample`
    runs on the stepping thread, :meth:`set_speed` and the topic setters on another.
    """

    def __init__(self, source: Any, *, dt: float, wheelbase: float, speed: float,
                 rear_from_front: bool, block: int = 100) -> None:
        self.source = source
        self.dt = float(dt)
        self.wheelbase = float(wheelbase)
        self.rear_from_front = bool(rear_from_front)
        self.block = int(block)
        self.topic_front = 0.0
        self.topic_rear = 0.0
        self._speed = float(speed)
        self._new_speed: float | None = None
        self.spatial = isinstance(source, SpatialSource)
        self._fast_eval = self._periodic_evaluator(source.profile) if self.spatial else None
        self._delay: DelayLine | None = None
        if source is None and self.rear_from_front:
            self._delay = DelayLine(int(math.ceil(self.wheelbase / 0.1 / self.dt)))  # slowest speed 0.1 m/s
        self._x = source.x0 if self.spatial else 0.0    # front position at the last sampled step
        self._blk_k0 = 0
        self._blk_front = np.zeros(0)
        self._blk_rear = np.zeros(0)
        self._blk_x = np.zeros(0)

    @property
    def speed(self) -> float:
        return self._speed if self._new_speed is None else self._new_speed

    def set_speed(self, speed: float) -> None:
        """New forward speed (m/s, > 0); applies from the next step."""
        self._new_speed = float(speed)

    def initial(self) -> tuple[float, float]:
        """Input at step 0."""
        if self.source is None:
            if self._delay is not None:
                self._delay.push(self.topic_front)
                return self.topic_front, self.topic_front
            return self.topic_front, self.topic_rear
        if self.spatial:
            f, r = self._profile(np.array([self._x]))
            return float(f[0]), float(r[0])
        f, r = self._time_block(np.array([0.0]))
        return float(f[0]), float(r[0])

    def sample(self, k: int) -> tuple[float, float]:
        """Input at step ``k`` (called once per step, k increasing by one)."""
        src = self.source
        if self._new_speed is not None:
            self._speed = self._new_speed
            self._new_speed = None
            if src is not None:
                self._cut(k)           # recompute the rest of the block with the new speed
        if src is None:
            if self._delay is not None:
                front = self.topic_front
                self._delay.push(front)
                return front, self._delay.read(self.wheelbase / self._speed / self.dt)
            return self.topic_front, self.topic_rear
        i = k - self._blk_k0
        if i < 0 or i >= self._blk_front.shape[0]:
            self._cut(k)
            self._fill(k)
            i = 0
        return float(self._blk_front[i]), float(self._blk_rear[i])

    def _cut(self, k: int) -> None:
        """Drop the samples of steps >= k; ``_x`` becomes the front position of step k-1."""
        i = k - 1 - self._blk_k0
        if self.spatial and 0 <= i < self._blk_x.shape[0]:
            self._x = float(self._blk_x[i])
        self._blk_front = self._blk_front[:0]
        self._blk_rear = self._blk_rear[:0]
        self._blk_x = self._blk_x[:0]

    def _fill(self, k: int) -> None:
        n = self.block
        if self.spatial:
            # self._x is the position of step k-1; positions of steps k .. k+n-1:
            x = self._x + self._speed * self.dt * np.arange(1, n + 1)
            f, r = self._profile(x)
            self._blk_x = x
        else:
            f, r = self._time_block(self.dt * np.arange(k, k + n))
        self._blk_k0 = k
        self._blk_front, self._blk_rear = f, r

    def _profile(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = self._fast_eval
        if f is None:
            p = self.source.profile
            return np.asarray(p(x), float), np.asarray(p(x - self.source.wheelbase), float)
        return f(x), f(x - self.source.wheelbase)

    @staticmethod
    def _periodic_evaluator(profile: Any) -> Callable[[np.ndarray], np.ndarray] | None:
        """Fast linear interpolation of a periodic uniform-grid profile (the ISO road).

        ``np.interp(..., period=)`` re-sorts the whole grid on every call (ms for a 10 km
        road); on a uniform grid the cell index is a division.  Same values to rounding.
        """
        if not (isinstance(profile, SampledProfile) and profile.periodic):
            return None
        s0 = float(profile.s[0])
        dx = float(profile.s[1] - profile.s[0])
        z = np.asarray(profile.z, float)
        n = z.shape[0]
        z_next = np.roll(z, -1)

        def evaluate(x: np.ndarray) -> np.ndarray:
            u = (np.asarray(x, float) - s0) / dx
            i = np.floor(u)
            frac = u - i
            j = np.mod(i, n).astype(np.intp)
            return z[j] + frac * (z_next[j] - z[j])

        return evaluate

    def _time_block(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, r = self.source.sample(t)
        if self.rear_from_front:
            r = self.source.sample(t - self.wheelbase / self._speed)[0]
        return np.asarray(f, float), np.asarray(r, float)


def output_path(value: str, what: str) -> str:
    """Path of an output file from a parameter: ``~`` expanded, a directory refused.

    Missing parent directories are created by the writers (McapRecorder, rerun save).
    Raises ValueError with a message naming the parameter.
    """
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what}: empty path")
    if "\x00" in value:
        raise ValueError(f"{what}: NUL character in the path")
    path = os.path.expanduser(value)
    if path.endswith(os.sep) or os.path.isdir(path):
        raise ValueError(f"{what} = {value!r} is a directory; give a file name")
    parent = os.path.dirname(os.path.abspath(path))
    probe = parent
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if probe and not os.path.isdir(probe):
        raise ValueError(f"{what} = {value!r}: {probe!r} is not a directory")
    return path


def input_path(value: str, what: str) -> str:
    """Path of an input file from a parameter: ``~`` expanded; must be an existing file."""
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what}: empty path")
    path = os.path.expanduser(value)
    if os.path.isdir(path):
        raise ValueError(f"{what} = {value!r} is a directory; give a file name")
    if not os.path.exists(path):
        raise ValueError(f"{what} = {value!r}: no such file")
    return path


class StepTiming:
    """Lateness statistics of the stepping loop (lateness in ns, >= 0 normally).

    A window ring (the last ``window`` steps) gives the diagnostics percentiles; a
    cumulative 10 us histogram gives the run's percentiles; the maximum and the overrun
    count (lateness > one period) are exact.  An *episode* is a run of consecutive overruns:
    one stall of S seconds makes about S x rate_hz overruns in one episode, so ``episodes`` and
    ``longest_episode`` (steps) tell a few long stalls from many isolated late steps.
    """

    BIN_NS = 10_000
    NBINS = 20_000          # 200 ms

    def __init__(self, period_ns: int, window: int) -> None:
        self.period_ns = int(period_ns)
        self.window = np.zeros(max(16, int(window)), dtype=np.int64)
        self.count = 0
        self.overruns = 0
        self.episodes = 0
        self.longest_episode = 0
        self._run = 0               # overruns in a row so far
        self.max_ns = 0
        self.hist = np.zeros(self.NBINS, dtype=np.int64)

    def add(self, late_ns: int) -> None:
        c = self.count
        self.window[c % self.window.shape[0]] = late_ns
        self.count = c + 1
        if late_ns > self.period_ns:
            self.overruns += 1
            r = self._run = self._run + 1
            if r == 1:
                self.episodes += 1
            if r > self.longest_episode:
                self.longest_episode = r
        else:
            self._run = 0
        if late_ns > self.max_ns:
            self.max_ns = late_ns
        b = late_ns // self.BIN_NS
        self.hist[b if 0 <= b < self.NBINS else (0 if b < 0 else self.NBINS - 1)] += 1

    def window_stats(self) -> dict[str, float]:
        """p50/p99/max lateness (ms) over the last window of steps."""
        n = min(self.count, self.window.shape[0])
        if n == 0:
            return {"p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
        w = self.window[:n] if n < self.window.shape[0] else self.window
        p50, p99 = np.percentile(w, [50, 99])
        return {"p50_ms": p50 / 1e6, "p99_ms": p99 / 1e6, "max_ms": float(w.max()) / 1e6}

    def run_percentile_ms(self, q: float) -> float:
        """Percentile ``q`` (0-100) of the whole run (upper edge of the 10 us bin)."""
        total = int(self.hist.sum())
        if total == 0:
            return math.nan
        i = int(np.searchsorted(np.cumsum(self.hist), math.ceil(q / 100.0 * total)))
        return (i + 1) * self.BIN_NS / 1e6


class OutputWorker:
    """Runs the MCAP recorder, the rerun streamer and the comfort meter off the stepping thread.

    The stepping thread only copies each step's ``(t_ns, u, y)`` (``u``: the model inputs as
    used, ``n_inputs`` of them) into a preallocated ring (:meth:`put`, ~1 us, no allocation);
    a worker thread wakes every ``period_s`` and hands the new rows, in order, to ``sinks``
    (``{name: sink}``, callables ``sink(t_ns, u_list, y_row)``).  Measured on the 2-core
    machine under load: a chunk flush of the recorder takes up to 4 ms and a rerun frame
    1-6 ms, which inside the stepping thread made 1-3 % of the 1 kHz steps overrun.

    A sink that raises is *disabled* (the others go on) and its error kept in
    :attr:`sink_errors` (``{name: message}``); :attr:`on_sink_error` (if set) is called
    once with ``(name, message)`` from the worker thread.  That is how a full disk stops
    the recording cleanly while stepping continues.  If the ring overflows (the worker fell
    ``capacity`` rows behind) :attr:`error` is set, every sink is reported failed and no more
    rows are taken (nothing is dropped silently; the files hold a complete prefix).
    :meth:`close` drains the remaining rows before returning.
    """

    def __init__(self, ny: int, sinks: Mapping[str, Callable[[int, list, np.ndarray], Any]],
                 capacity: int = 1 << 14, period_s: float = 0.01, n_inputs: int = 2,
                 priority: int = 0) -> None:
        self._cap = int(capacity)
        self._m = int(n_inputs)
        self._t = np.zeros(self._cap, dtype=np.int64)
        self._u = np.zeros((self._cap, self._m))
        self._y = np.zeros((self._cap, ny))
        for arr in (self._t, self._u, self._y):    # map the pages now, not on the stepping thread
            arr.fill(0)
        self._sinks = dict(sinks)
        self._period = float(period_s)
        self._priority = int(priority)
        self.produced = 0
        self.consumed = 0
        self.error = ""
        self.sink_errors: dict[str, str] = {}
        self.on_sink_error: Callable[[str, str], Any] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="flexride-output", daemon=True)
        self._thread.start()

    def put(self, t_ns: int, u: np.ndarray, y: np.ndarray) -> None:
        """Queue one step (stepping thread); ``u`` has ``n_inputs`` entries."""
        if self.error:
            return
        n = self.produced
        if n - self.consumed >= self._cap:
            # no more rows (the files keep a complete prefix); every sink reported failed
            self.error = f"output worker fell {self._cap} steps behind; outputs stopped at sim time {t_ns * 1e-9:.3f} s"
            for name in list(self._sinks):
                fail_sink(self._sinks, name, self.error, self._failed)
            return
        i = n % self._cap
        self._t[i] = t_ns
        self._u[i] = u
        self._y[i] = y
        self.produced = n + 1

    def _drain(self) -> None:
        drain_rows(self._t, self._u, self._y, self.consumed, self.produced, self._sinks, self._failed,
                   progress=self._set_consumed)

    def _set_consumed(self, n: int) -> None:
        self.consumed = n

    def _failed(self, name: str, msg: str) -> None:
        self.sink_errors[name] = msg
        cb = self.on_sink_error
        if cb is not None:
            try:
                cb(name, msg)
            except Exception:
                pass

    def _run(self) -> None:
        if self._priority > 0:
            # a normal-priority GIL holder preempted by other processes stalls a FIFO stepping
            # thread waiting for the GIL (priority inversion; measured: 29-61 ms stalls)
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._priority))
            except (OSError, AttributeError):
                pass
        try:
            while not self._stop.wait(self._period):
                self._drain()
            self._drain()
        except Exception as e:   # pragma: no cover - sinks are guarded individually
            self.error = f"{type(e).__name__}: {e}"

    @property
    def sinks(self) -> tuple[str, ...]:
        return tuple(self._sinks)

    @property
    def backlog(self) -> int:
        return self.produced - self.consumed

    def close(self, timeout_s: float = 30.0) -> None:
        """Drain everything queued, then stop the worker thread."""
        self._stop.set()
        self._thread.join(timeout=timeout_s)


@dataclass
class RunSummary:
    """What a finished run reports (also returned by :func:`run`)."""

    steps: int = 0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    rate_hz: float = 0.0
    achieved_rate_hz: float = 0.0
    overruns: int = 0
    overrun_episodes: int = 0       # runs of consecutive overruns
    longest_overrun_steps: int = 0  # the longest such run
    on_time_pct: float = 100.0
    late_p50_ms: float = math.nan
    late_p99_ms: float = math.nan
    late_max_ms: float = math.nan
    cpu_pct: float = math.nan
    step_thread_cpu_pct: float = math.nan
    output_process_cpu_pct: float = math.nan   # the MCAP / rerun child (included in cpu_pct)
    #: the stepping window on the monotonic clock (time.monotonic(), s): start and stop
    monotonic_start_s: float = math.nan
    monotonic_end_s: float = math.nan
    files: list[str] = field(default_factory=list)
    error: str = ""

    def text(self) -> str:
        files = ", ".join(self.files) if self.files else "none"
        return (
            f"flexride_sim: {self.steps} steps ({self.sim_time_s:.3f} s sim time) in "
            f"{self.wall_time_s:.3f} s wall, achieved {self.achieved_rate_hz:.1f} Hz of "
            f"{self.rate_hz:g} Hz; lateness p50 {self.late_p50_ms:.3f} ms, p99 "
            f"{self.late_p99_ms:.3f} ms, max {self.late_max_ms:.3f} ms; overruns "
            f"{self.overruns} in {self.overrun_episodes} episodes, longest {self.longest_overrun_steps} "
            f"steps ({self.on_time_pct:.3f} % on time); CPU {self.cpu_pct:.1f} % of "
            f"one core (stepping threads {self.step_thread_cpu_pct:.1f} %, output process "
            f"{self.output_process_cpu_pct:.1f} %); files written: {files}."
            + (f" ERROR: {self.error}" if self.error else "")
        )


# ----------------------------------------------------------------------------------------
# Parameter table: solver keys + node keys
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Decl:
    name: str
    kind: str            # bool | int | float | str | floats
    default: Any
    description: str
    read_only: bool
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()


def _status_kb(key: str) -> float:
    """A ``/proc/self/status`` figure in kB (nan if unavailable)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return float(line.split()[1])
    except OSError:
        pass
    return math.nan


def parameter_table() -> tuple[_Decl, ...]:
    """Every parameter the sim node declares (solver keys first)."""
    out = []
    defaults = params_to_flat(params_from_mapping({}))
    for spec in SOLVER_KEYS:
        kind = "floats" if spec.kind == "floats" else spec.kind
        default = spec.default if kind == "floats" else defaults.get(spec.name, spec.default)
        desc = f"{spec.doc} ({spec.unit})" if spec.unit else spec.doc
        if spec.choices:
            desc += "; one of " + ", ".join(spec.choices)
        out.append(_Decl(spec.name, kind, default, desc, spec.name not in NP.DYNAMIC_SOLVER_KEYS,
                         spec.minimum, spec.maximum, spec.choices))
    for p in NP.node_params("sim"):
        lo, hi = p.range if p.range is not None else (None, None)
        desc = f"{p.description} ({p.unit})" if p.unit else p.description
        out.append(_Decl(p.name, "floats" if p.kind == "float_array" else p.kind, p.default, desc,
                         p.read_only, lo, hi, p.choices))
    return tuple(out)


_SOLVER_NAMES = frozenset(k.name for k in SOLVER_KEYS)


# ----------------------------------------------------------------------------------------
# The node
# ----------------------------------------------------------------------------------------

import rclpy  # noqa: E402  (after the ROS-free helpers, which the tests import alone)
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,  # noqa: E402
                                ParameterType, SetParametersResult)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from . import messages as M  # noqa: E402

_PTYPE = {"bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
          "float": ParameterType.PARAMETER_DOUBLE, "str": ParameterType.PARAMETER_STRING,
          "floats": ParameterType.PARAMETER_DOUBLE_ARRAY}
_BIG = sys.float_info.max


def _descriptor(d: _Decl) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=d.description, read_only=d.read_only)
    if d.kind == "floats":
        # an empty default cannot carry a type in rclpy: typed by the value given
        desc.dynamic_typing = True
        desc.additional_constraints = "list of numbers (m from the front end)"
    if d.choices:
        desc.additional_constraints = "one of: " + ", ".join(d.choices)
    if d.kind == "float" and (d.lo is not None or d.hi is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(d.lo if d.lo is not None else -_BIG),
            to_value=float(d.hi if d.hi is not None and math.isfinite(d.hi) else _BIG), step=0.0)]
    if d.kind == "int" and (d.lo is not None or d.hi is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(d.lo if d.lo is not None else -2**63),
            to_value=int(d.hi if d.hi is not None else 2**63 - 1), step=1)]
    return desc


def _plain(value: Any, kind: str) -> Any:
    """Parameter value -> Python value of ``kind`` (arrays as lists of floats)."""
    if kind == "floats":
        return [] if value is None else [float(v) for v in value]
    if kind == "float" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class SimNode(Node):
    """The ``flexride_sim`` node (see the module docstring).

    Construct, then :meth:`start`; spin an executor until :attr:`finished` or shutdown;
    then :meth:`stop` and :meth:`close`.  ``on_progress(line)`` is called every
    ``diagnostics.period`` with a one-line status (for the CLI's progress output).
    """

    def __init__(self, *, parameter_overrides: Sequence[Parameter] | None = None,
                 on_progress: Callable[[str], None] | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, parameter_overrides=list(parameter_overrides or []), **kwargs)
        self._on_progress = on_progress
        self._table = {d.name: d for d in parameter_table()}
        self._declare_all()
        self._values: dict[str, Any] = {
            n: _plain(self.get_parameter(n).value, d.kind) for n, d in self._table.items()}
        reasons = self._validate(self._values)
        if reasons:
            raise ConfigError("; ".join(reasons))
        v = self._values
        if self._on_progress is None and v["progress"]:
            self._on_progress = lambda line: print(line, file=sys.stderr, flush=True)
        self.rate_hz = int(v["rate_hz"])
        #: which rclpy executor :func:`run` spins this node with (``executor`` parameter)
        self.executor_kind = str(v["executor"])
        self.dt = 1.0 / self.rate_hz
        self.dt_ns = NS_PER_S // self.rate_hz if NS_PER_S % self.rate_hz == 0 else None
        if self.dt_ns is None:
            raise ConfigError(f"rate_hz = {self.rate_hz} must divide 1e9 (integer ns period)")
        self._build_model(v)
        self._build_road(v)
        self._init_inputs(v)
        self._stepper = Stepper(self._dm, u0=self._u)
        self._u_prev = (float(self._u[0]), float(self._u[1]))
        self._make_messages(v)
        self._make_interfaces(v)
        self._record_spec: dict[str, Any] | None = None   # McapRecorder / RerunStreamer kwargs,
        self._rerun_spec: dict[str, Any] | None = None    # run by the output child process
        self._outproc: Any = None                          # recording.output_process.OutputProcess
        self._comfort = None
        self._worker: OutputWorker | None = None
        self._outs: tuple[Any, ...] = ()                   # what each step is put into
        self._inproc_sinks: dict[str, Callable] = {}       # fallback: MCAP / rerun on the thread
        self._inproc_closers: dict[str, Callable] = {}
        self._files: list[str] = []
        self._output_errors: dict[str, str] = {}
        self._open_outputs(v)

        self._pending_dm = None          # set by the parameter callback, applied by the stepper
        self._stashed: tuple[frozenset, Any] | None = None
        self._reset_req: threading.Event | None = None
        self._reset_msg = ""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.finished = threading.Event()
        self.error = ""
        self._k = 0
        dur = float(v["duration"])
        self.n_steps = int(round(dur * self.rate_hz)) if dur > 0 else 0
        self.timing = StepTiming(self.dt_ns, window=int(self.rate_hz * float(v["diagnostics.period"])) + 1)
        self._thread: threading.Thread | None = None
        self._threads: list[threading.Thread] = []
        self._step_lock = threading.Lock()   # one stepping thread at a time (realtime.wakers)
        self._timer = None
        self._t_origin_ns = 0
        self._t_done_ns = 0
        self._wall0 = self._cpu0 = 0.0
        self._thread_cpu = [0.0]       # per stepping thread, s
        self._diag_prev: tuple[float, int, float] | None = None
        self._diag_counts_prev: tuple[int, ...] = (0, 0, 0, 0)
        self._started = False
        self._closed = False

        self.context.on_shutdown(self._stop.set)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.get_logger().info(
            f"{v['model.type']} model, {self._model.system.n_dof} DOF, {self.rate_hz} Hz, "
            f"road {v['road.source']} at {v['road.speed']:g} m/s, scheduler {v['scheduler']}, "
            f"record {v['record.path'] or 'off'}, rerun {v['rerun.mode']}")

    # ---- parameters ----------------------------------------------------------------------
    def _declare_all(self) -> None:
        overrides = getattr(self, "_parameter_overrides", None)
        for name, d in self._table.items():
            if d.kind == "float" and isinstance(overrides, dict) and name in overrides:
                ov = overrides[name]
                if ov.type_ == Parameter.Type.INTEGER:   # YAML "35000" for a double: accept it
                    overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(ov.value))
            default = d.default
            if d.kind == "floats":
                default = [float(x) for x in default] if default else []
            self.declare_parameter(name, default, _descriptor(d))

    def _validate(self, values: Mapping[str, Any]) -> list[str]:
        """Reasons why ``values`` (all parameters) are rejected; builds nothing."""
        reasons = NP.validate({k: v for k, v in values.items() if k not in _SOLVER_NAMES})
        fid = values.get("marker.frame_id", "x")
        if not fid or fid.startswith("/") or any(c.isspace() for c in fid):
            reasons.append(f"marker.frame_id = {fid!r} must be a non-empty frame name without "
                           "a leading '/' or spaces")
        for key in ("output.stations", "output.seats"):
            try:
                _plain(values.get(key, []), "floats")
            except (TypeError, ValueError):
                reasons.append(f"{key} must be a list of numbers, got {values.get(key)!r}")
        if not reasons:
            try:
                params_from_mapping(self._solver_mapping(values), source="parameters",
                                    allowed_extra=NP.node_parameter_names())
            except ParamsError as e:
                reasons.append(str(e))
        return reasons

    @staticmethod
    def _solver_mapping(values: Mapping[str, Any]) -> dict[str, Any]:
        out = {}
        for k in _SOLVER_NAMES:
            if k in values:
                out[k] = _plain(values[k], "floats") if k.startswith("output.") else values[k]
        return out

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a parameter change (runs before the change is stored)."""
        cand = dict(self._values)
        for p in params:
            d = self._table.get(p.name)
            cand[p.name] = _plain(p.value, d.kind) if d else p.value
        reasons = self._validate(cand)
        changed = frozenset(p.name for p in params if p.name in _SOLVER_NAMES)
        if not reasons and changed:
            try:
                rp = params_from_mapping(self._solver_mapping(cand), source="parameters")
                model = build_model(rp)
                dm = discretize(model.system, model.outputs, self.dt)
                if dm.n_state != self._dm.n_state or dm.output_names != self._dm.output_names:
                    reasons.append("the change alters the model size; restart the node")
                else:
                    self._stashed = (changed, dm, model)
            except (ValueError, ParamsError) as e:
                reasons.append(f"model rebuild failed: {e}")
        if reasons:
            reason = "; ".join(reasons)
            self.get_logger().warning(f"rejected parameter change: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True, reason="")

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply an accepted change (speed, damping, structural damping, marker)."""
        for p in params:
            d = self._table.get(p.name)
            self._values[p.name] = _plain(p.value, d.kind) if d else p.value
        names = {p.name for p in params}
        if names & _SOLVER_NAMES and self._stashed is not None:
            _, dm, model = self._stashed
            self._stashed = None
            self._model = model
            with self._lock:
                self._pending_dm = dm          # the stepping thread calls Stepper.set_model
            self.get_logger().info(f"re-discretizing for {', '.join(sorted(names & _SOLVER_NAMES))}")
        if "road.speed" in names:
            self._feed.set_speed(float(self._values["road.speed"]))
        if "road.max_abs" in names:
            self._road_max = float(self._values["road.max_abs"])
        if "road.timeout" in names:
            self._road_timeout = float(self._values["road.timeout"])
        if "actuators.timeout" in names:
            self._act_timeout_ns = int(float(self._values["actuators.timeout"]) * NS_PER_S)
        if "actuators.max_force" in names:
            self._act_max = float(self._values["actuators.max_force"])
        if "marker.exaggeration" in names:
            self._exaggeration = float(self._values["marker.exaggeration"])
        if "marker.frame_id" in names:
            self._frame_id = str(self._values["marker.frame_id"])
            # encoded here (executor thread): the stepping thread only swaps the reference
            self._c_marker = M.BeamMarkerCdr(self._beam.x_marker, self._frame_id)

    # ---- setup ---------------------------------------------------------------------------
    def _build_model(self, v: Mapping[str, Any]) -> None:
        rp = params_from_mapping(self._solver_mapping(v), source="parameters")
        try:
            self._model = build_model(rp)
            self._dm = discretize(self._model.system, self._model.outputs, self.dt)
        except ValueError as e:
            raise ConfigError(str(e)) from e
        self._params = rp

    def _build_road(self, v: Mapping[str, Any]) -> None:
        kind = v["road.source"]
        common = dict(speed=float(v["road.speed"]), wheelbase=float(self._model.wheelbase))
        try:
            if kind == "topic":
                src = None
            elif kind == "iso8608":
                src = make_road_source("iso8608", road_class=v["road.iso8608.class"],
                                       seed=int(v["road.iso8608.seed"]),
                                       length=float(v["road.iso8608.length"]), **common)
            elif kind == "bump":
                src = make_road_source("bump", height=float(v["road.bump.height"]),
                                       length=float(v["road.bump.length"]),
                                       start=float(v["road.bump.start"]), **common)
            elif kind == "sine":
                src = make_road_source("sine", amplitude=float(v["road.sine.amplitude"]),
                                       wavelength=float(v["road.sine.wavelength"]), **common)
            elif kind == "csv":
                src = make_road_source("csv", path=input_path(v["road.file"], "road.file"), **common)
            elif kind == "mcap":
                src = make_road_source("mcap", path=input_path(v["road.file"], "road.file"),
                                       front_topic=v["road.mcap.front_topic"],
                                       rear_topic=v["road.mcap.rear_topic"], **common)
            else:  # pragma: no cover - guarded by the choices
                raise ConfigError(f"road.source {kind!r}")
        except (RoadConfigError, ValueError, OSError) as e:
            raise ConfigError(f"road.source = {kind}: {e}") from e
        self._feed = RoadFeed(src, dt=self.dt, wheelbase=self._model.wheelbase,
                              speed=float(v["road.speed"]), rear_from_front=bool(v["road.rear_from_front"]))

    def _init_inputs(self, v: Mapping[str, Any]) -> None:
        """Input vector, actuator and road-topic bookkeeping (see the module docstring)."""
        names = tuple(self._dm.input_names)
        self._n_in = len(names)
        self._actuated = names[2:] == ("force_front", "force_rear")
        if self._n_in not in (2, 4) or (self._n_in == 4 and not self._actuated):
            raise ConfigError(f"model inputs {names} are not supported by the node")
        self._u = np.zeros(self._n_in)                  # the step's inputs (preallocated)
        f0, r0 = self._feed.initial()
        self._u[0], self._u[1] = f0, r0
        self._road_max = float(v["road.max_abs"])
        self._road_timeout = float(v["road.timeout"])
        self._act_timeout_ns = int(float(v["actuators.timeout"]) * NS_PER_S)
        self._act_max = float(v["actuators.max_force"])
        # per input topic j (0 front, 1 rear): last accepted message wall time (ns, monotonic)
        self._road_rx: list[int | None] = [None, None]
        self._road_msgs = [0, 0]
        self._road_rejected = [0, 0]
        self._road_stale = [False, False]
        self._road_stale_events = [0, 0]
        self._act: list[tuple[float, int] | None] = [None, None]   # (force N, rx ns): one atomic store
        self._act_live = [False, False]
        self._act_msgs = [0, 0]
        self._act_rejected = [0, 0]
        self._act_timeouts = [0, 0]
        self._pub_counts: dict[str, int] = {}
        self._t_init_ns = time.monotonic_ns()

    def _make_messages(self, v: Mapping[str, Any]) -> None:
        names = self._dm.output_names
        idx = {n: i for i, n in enumerate(names)}
        self._i_bounce, self._i_pitch = idx["bounce"], idx["pitch"]
        S = len(self._model.stations)
        i0 = idx.get("deflection_0", 0)
        self._sl_defl = slice(i0, i0 + S)
        nseat = len(self._model.seats)
        ia = idx["accel_cg"]
        self._sl_acc = slice(ia, ia + 1 + nseat)
        self._proj = M.StateProjection(names, self._model.outputs.Cq)
        # JointState straight from the outputs when the model has every velocity output
        vel_names = [f"{n}_velocity" for n in self._proj.names]
        self._i_pos = np.array([idx[n] for n in self._proj.names], dtype=np.intp)
        self._i_vel = (np.array([idx[n] for n in vel_names], dtype=np.intp)
                       if all(n in idx for n in vel_names) else None)
        # fixed-shape CDR encoders of the per-step messages (layouts documented in messages.py)
        self._c_defl = M.MultiArrayCdr("station", S)
        self._c_acc = M.MultiArrayCdr("point", 1 + nseat)
        self._c_state = M.JointStateCdr(self._proj.names)
        self._c_used = M.JointStateCdr(("front", "rear"))
        nj = len(self._proj.names)
        self._v_pos, self._v_vel = np.zeros(nj), np.zeros(nj)
        self._v_upos, self._v_uvel = np.zeros(2), np.zeros(2)
        self._m_clock = Clock()
        npts = int(v["marker.points"])
        xs = np.linspace(0.0, self._model.wheelbase, npts)
        self._beam = M.BeamShape(self._model.shape_matrix(xs), self._model.deflection_matrix(xs), xs,
                                 self._model.wheelbase)
        self._exaggeration = float(v["marker.exaggeration"])
        self._frame_id = str(v["marker.frame_id"])
        self._c_marker = M.BeamMarkerCdr(self._beam.x_marker, self._frame_id)
        self._marker_every = max(1, int(round(self.rate_hz / float(v["marker.rate_hz"]))))
        self._decim = int(v["publish_decimation"])
        self._publish_clock = bool(v["publish_clock"])
        self._nq = self._model.system.n_dof
        if self._actuated:
            self._i_bvel = np.array([idx["body_velocity_front"], idx["body_velocity_rear"]], dtype=np.intp)
            self._v_bvel = np.zeros(2)
            self._c_bvel = M.MultiArrayCdr("point", 2)
        self._c_comfort = M.MultiArrayCdr(COMFORT_LABEL, 3)

    def _make_interfaces(self, v: Mapping[str, Any]) -> None:
        q = 10
        self._p_bounce = self.create_publisher(Float64, "bounce", q)
        self._p_pitch = self.create_publisher(Float64, "pitch", q)
        self._p_defl = self.create_publisher(Float64MultiArray, "deflection", q)
        self._p_state = self.create_publisher(JointState, "state", q)
        self._p_acc = self.create_publisher(Float64MultiArray, "body_acceleration", q)
        self._p_used = self.create_publisher(JointState, "road/used", q)
        self._p_marker = self.create_publisher(Marker, "beam_marker", q)
        self._p_diag = self.create_publisher(DiagnosticArray, "/diagnostics", q)
        self._p_clock = (self.create_publisher(
            Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
            if self._publish_clock else None)
        self._input_subs: list[tuple[str, Any]] = []     # (label, subscription) watched by diagnostics
        if v["road.source"] == "topic":
            for j, side in enumerate(("front", "rear")):
                sub = self.create_subscription(Float64, f"road/{side}",
                                               lambda m, j=j: self._on_road(j, m), qos_profile_sensor_data)
                self._input_subs.append((f"road/{side}", sub))
        self._p_bvel = None
        if self._actuated:
            self._p_bvel = self.create_publisher(Float64MultiArray, "body_velocity", q)
            for j, side in enumerate(("front", "rear")):
                sub = self.create_subscription(Float64, f"actuator/{side}",
                                               lambda m, j=j: self._on_actuator(j, m), qos_profile_sensor_data)
                self._input_subs.append((f"actuator/{side}", sub))
        self._p_comfort = (self.create_publisher(Float64MultiArray, "comfort", q)
                           if float(v["comfort.rate_hz"]) > 0 else None)
        self.create_service(Trigger, "reset", self._on_reset)
        self._diag_timer = self.create_timer(float(v["diagnostics.period"]), self._on_diagnostics)

    def _open_outputs(self, v: Mapping[str, Any]) -> None:
        """Validate the output paths here; the output child process opens and writes the files."""
        from ..solver.statespace import state_space
        model, dm = self._model, self._dm
        if v["record.path"]:
            meta = {
                "flexride.parameters": {k: self._values[k] for k in sorted(self._values)},
                "flexride.model": {
                    "dt_s": dm.dt, "dof_names": list(model.system.dof_names),
                    "M": model.system.M.tolist(), "C": model.system.C.tolist(),
                    "K": model.system.K.tolist(), "K_in": model.system.K_in.tolist(),
                    "C_in": model.system.C_in.tolist(), "wheelbase_m": model.wheelbase,
                    "stations_m": model.stations.tolist(), "seats_m": model.seats.tolist(),
                },
                # continuous state space for control design (the same as `flexride ss`)
                "flexride.state_space": {k: (a.tolist() if isinstance(a, np.ndarray) else a)
                                         for k, a in state_space(model).items()},
            }
            try:
                path = output_path(v["record.path"], "record.path")
                self._record_spec = dict(
                    path=path, output_names=list(dm.output_names),
                    dof_names=list(model.system.dof_names), station_positions=model.stations.tolist(),
                    metadata=meta, flush_interval_s=float(v["record.flush_interval"]),
                    actuator_topics=self._actuated)
                self._files.append(v["record.path"])
            except (OSError, ValueError) as e:
                self._output_failed_at_open("record", str(e))
        if v["rerun.mode"] != "off":
            try:
                rpath = output_path(v["rerun.path"], "rerun.path") if v["rerun.mode"] == "save" else v["rerun.path"]
                self._rerun_spec = dict(
                    mode=v["rerun.mode"], path=rpath, url=v["rerun.url"],
                    rate_hz=float(v["rerun.rate_hz"]), output_names=list(dm.output_names),
                    stations_m=model.stations.tolist(), length_m=model.wheelbase,
                    exaggeration=float(v["marker.exaggeration"]))
                if v["rerun.mode"] == "save":
                    self._files.append(v["rerun.path"])
            except (OSError, ValueError) as e:
                self._output_failed_at_open("rerun", str(e))
        comfort = ({"fs_hz": float(self.rate_hz), "index": dm.output_names.index("accel_cg")}
                   if self._p_comfort is not None else None)
        if self._record_spec or self._rerun_spec or comfort:
            from ..recording.output_process import OutputProcess, open_sinks
            try:
                # started now: its ~2 s of imports overlap the rest of the node's start
                self._outproc = OutputProcess(dm.n_outputs, self._n_in, record=self._record_spec,
                                              rerun=self._rerun_spec, comfort=comfort)
                self._outproc.on_sink_error = self._on_output_failed
                if comfort:
                    # the child meters; the executor publishes its latest snapshot
                    self.create_timer(1.0 / float(v["comfort.rate_hz"]), self._publish_comfort)
            except OSError as e:
                # e.g. RLIMIT_FSIZE below the ring's size, or no fork/exec allowed: same outputs,
                # written by a thread of this process (more GIL contention with the stepping)
                self.get_logger().warning(f"output process unavailable ({e}); MCAP / rerun are "
                                          "written by a thread of this process")
                self._inproc_sinks, self._inproc_closers = open_sinks(
                    self._record_spec, self._rerun_spec, self._output_failed_at_open)

    def _comfort_now(self) -> tuple[float, float, float] | None:
        """``(a_w, MTVV, VDV)`` of accel_cg so far (m/s^2, m/s^2, m/s^1.75), or None."""
        if self._comfort is not None:
            rc = self._comfort
            return (rc.a_w, rc.mtvv, rc.vdv)
        if self._outproc is not None:
            return self._outproc.comfort()
        return None

    def _publish_comfort(self) -> None:
        vals = self._comfort_now()
        if vals is not None and "comfort" not in self._output_errors:
            self._p_comfort.publish(self._c_comfort.encode(np.array(vals)))

    def _output_failed_at_open(self, name: str, message: str) -> None:
        v = self._values
        if name == "record":
            self._output_errors["record"] = message
            self.get_logger().error(f"record.path: {message}; recording is disabled, stepping continues")
        else:
            self._output_errors["rerun"] = f"rerun.mode = {v['rerun.mode']}: {message}"
            self.get_logger().error(f"rerun.mode = {v['rerun.mode']}: {message}; rerun is disabled, "
                                    "stepping continues")
        path = v["record.path"] if name == "record" else v["rerun.path"]
        if path in self._files:
            self._files.remove(path)

    # ---- callbacks (executor thread) -----------------------------------------------------
    def _on_road(self, j: int, msg: Float64) -> None:
        """road/front (j = 0) or road/rear (j = 1): validate, then hold (policy: module doc)."""
        z = msg.data
        if not abs(z) <= self._road_max:           # also False for NaN
            self._road_rejected[j] += 1
            side = "front" if j == 0 else "rear"
            held = self._feed.topic_front if j == 0 else self._feed.topic_rear
            self.get_logger().warning(
                f"road/{side}: rejected sample {z!r} (NaN, Inf or |z| > road.max_abs = "
                f"{self._road_max:g} m); holding the last good value {held:+.6g} m "
                f"({self._road_rejected[j]} rejected so far)", throttle_duration_sec=WARN_THROTTLE_S)
            return
        if j == 0:
            self._feed.topic_front = z
        else:
            self._feed.topic_rear = z
        self._road_rx[j] = time.monotonic_ns()
        self._road_msgs[j] += 1

    def _on_actuator(self, j: int, msg: Float64) -> None:
        """actuator/front (j = 0) or actuator/rear (j = 1): force (N), held until actuators.timeout."""
        f = msg.data
        if not abs(f) <= self._act_max:
            self._act_rejected[j] += 1
            self.get_logger().warning(
                f"actuator/{'front' if j == 0 else 'rear'}: rejected force {f!r} (NaN, Inf or |F| > "
                f"actuators.max_force = {self._act_max:g} N); holding the last good value",
                throttle_duration_sec=WARN_THROTTLE_S)
            return
        self._act[j] = (f, time.monotonic_ns())
        self._act_msgs[j] += 1

    def _force(self, j: int, t_wall_ns: int) -> float:
        """Actuator force for the step due at wall time ``t_wall_ns`` (stepping thread)."""
        a = self._act[j]
        if a is None:
            return 0.0
        if t_wall_ns - a[1] > self._act_timeout_ns:
            if self._act_live[j]:
                self._act_live[j] = False
                self._act_timeouts[j] += 1
                self.get_logger().warning(
                    f"actuator/{'front' if j == 0 else 'rear'}: no message for "
                    f"{(t_wall_ns - a[1]) * 1e-9:.3f} s > actuators.timeout: force set to zero "
                    f"({self._act_timeouts[j]} timeouts)", throttle_duration_sec=WARN_THROTTLE_S)
            return 0.0
        self._act_live[j] = True
        return a[0]

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        ev = threading.Event()
        if self._started and not self.finished.is_set():
            with self._lock:
                self._reset_req = ev
            ok = ev.wait(timeout=max(1.0, 20 * self.dt))
        else:
            self._apply_reset()
            ok = True
        response.success = bool(ok)
        response.message = self._reset_msg if ok else "reset not applied in time (stepping stalled)"
        return response

    def _child_cpu_s(self) -> float:
        """CPU time of the output child process (s; still known after it has finished)."""
        return self._outproc.child_cpu_s if self._outproc is not None else 0.0

    def _process_cpu_s(self) -> float:
        """CPU time of this process and of its output child process (s)."""
        return time.process_time() + self._child_cpu_s()

    def _on_diagnostics(self) -> None:
        now = time.monotonic()
        cpu = self._process_cpu_s()
        k = self._k
        prev = self._diag_prev
        self._diag_prev = (now, k, cpu)
        if prev is None or not self._started:
            return
        wall = now - prev[0]
        rate = (k - prev[1]) / wall if wall > 0 else math.nan
        cpu_pct = 100.0 * (cpu - prev[2]) / wall if wall > 0 else math.nan
        ws = self.timing.window_stats()
        t = self.timing
        level = DiagnosticStatus.OK
        msg = "stepping on time"
        if t.overruns and ws["max_ms"] > 1e3 * self.dt:
            level, msg = DiagnosticStatus.WARN, "overruns in the last window"
        vals = {
            "rate_hz": float(self.rate_hz), "achieved_rate_hz": rate,
            "lateness_p50_ms": ws["p50_ms"], "lateness_p99_ms": ws["p99_ms"],
            "lateness_max_ms": ws["max_ms"], "overruns": t.overruns, "steps": t.count,
            "overrun_episodes": t.episodes, "longest_overrun_steps": t.longest_episode,
            "on_time_pct": 100.0 * (1 - t.overruns / t.count) if t.count else 100.0,
            "cpu_pct_one_core": cpu_pct, "sim_time_s": k * self.dt,
        }
        problems, errors = self._check_inputs(vals)
        out_err = dict(self._output_errors)   # a snapshot: the reader thread may add to it
        errors += [f"{name} disabled: {m}" for name, m in out_err.items()]
        vals["recording"] = ("disabled: " + out_err["record"] if "record" in out_err
                             else ("on" if self._record_spec is not None else "off"))
        if self._outproc is not None:
            vals["output_backlog_steps"] = self._outproc.backlog
        cv = self._comfort_now()
        if cv is not None:
            vals.update({"comfort_a_w_m_s2": cv[0], "comfort_mtvv_m_s2": cv[1],
                         "comfort_vdv_m_s175": cv[2]})
        if errors:
            level, msg = DiagnosticStatus.ERROR, "; ".join(errors + problems)
        elif problems:
            level = DiagnosticStatus.WARN
            msg = "; ".join(problems + ([msg] if msg != "stepping on time" else []))
        self._p_diag.publish(M.diagnostic_array(k * self.dt_ns, "flexride_sim: stepping",
                                                self.get_fully_qualified_name(), level, msg, vals))
        if self._on_progress is not None:
            total = f" / {self.n_steps * self.dt:g} s" if self.n_steps else ""
            self._on_progress(
                f"[flexride_sim] t = {k * self.dt:8.2f} s{total}  rate {rate:7.1f} Hz  "
                f"late p50 {ws['p50_ms']:.3f} p99 {ws['p99_ms']:.3f} max {ws['max_ms']:.3f} ms  "
                f"overruns {t.overruns}  cpu {cpu_pct:.1f} %  bounce "
                f"{self._stepper.outputs[self._i_bounce] * 1e3:+.2f} mm")

    def _check_inputs(self, vals: dict[str, Any]) -> tuple[list[str], list[str]]:
        """Input health for the diagnostics timer: stale road topics, publisher count changes,
        rejected samples, actuator timeouts. Adds to ``vals``; returns (warnings, errors)."""
        problems: list[str] = []
        now = time.monotonic_ns()
        for label, sub in self._input_subs:
            try:
                n = self.count_publishers(sub.topic_name)
            except Exception:   # graph query failed (shutdown): skip this round
                continue
            key = label.replace("/", "_")
            vals[f"{key}_publishers"] = n
            old = self._pub_counts.get(label)
            self._pub_counts[label] = n
            if old is not None and n != old:
                self.get_logger().warning(
                    f"{label}: publisher count changed {old} -> {n}"
                    + ("; messages of all publishers interleave (the last one received wins)" if n > 1 else ""))
            if n > 1:
                problems.append(f"{n} publishers on {label}")
        prev = self._diag_counts_prev
        cur = tuple(self._road_rejected + self._act_rejected)
        self._diag_counts_prev = cur
        if self._input_subs and self._values["road.source"] == "topic":
            for j, side in enumerate(("front", "rear")):
                rx = self._road_rx[j]
                age = (now - (rx if rx is not None else self._t_init_ns)) * 1e-9
                vals[f"road_{side}_messages"] = self._road_msgs[j]
                vals[f"road_{side}_rejected"] = self._road_rejected[j]
                vals[f"road_{side}_age_s"] = age if rx is not None else math.inf
                stale = age > self._road_timeout
                if stale and not self._road_stale[j]:
                    self._road_stale_events[j] += 1
                    self.get_logger().warning(
                        f"road/{side}: no valid message for {age:.2f} s (road.timeout = "
                        f"{self._road_timeout:g} s); holding the last sample "
                        f"{self._feed.topic_front if j == 0 else self._feed.topic_rear:+.6g} m")
                elif not stale and self._road_stale[j]:
                    self.get_logger().info(f"road/{side}: messages again")
                self._road_stale[j] = stale
                vals[f"road_{side}_stale"] = stale
                vals[f"road_{side}_stale_events"] = self._road_stale_events[j]
                if stale:
                    problems.append(f"road/{side} stale ({age:.1f} s), last sample held")
        if self._actuated:
            for j, side in enumerate(("front", "rear")):
                a = self._act[j]
                live = a is not None and now - a[1] <= self._act_timeout_ns
                vals[f"actuator_{side}_force_n"] = a[0] if live else 0.0
                vals[f"actuator_{side}_messages"] = self._act_msgs[j]
                vals[f"actuator_{side}_rejected"] = self._act_rejected[j]
                vals[f"actuator_{side}_timeouts"] = self._act_timeouts[j]
                vals[f"actuator_{side}_active"] = live
        if cur != prev:
            problems.append(f"{sum(cur) - sum(prev)} input samples rejected (NaN, Inf or out of range)")
        return problems, []

    # ---- stepping ------------------------------------------------------------------------
    def start(self) -> None:
        """Start stepping (the first deadline is one period from now)."""
        if self._started:
            return
        self._started = True
        sinks = self._make_sinks()
        if sinks:
            prio = int(self._values["realtime.priority"])
            self._worker = OutputWorker(self._dm.n_outputs, sinks, n_inputs=self._n_in,
                                        priority=prio - 2 if prio > 2 else 0)
            self._worker.on_sink_error = lambda name, msg: self._on_output_failed(name, msg, False)
        self._outs = tuple(w for w in (self._outproc, self._worker) if w is not None)
        for w in self._outs:
            # step 0 (t = 0, the initial equilibrium) too, so that an offline replay of the
            # recorded inputs from static equilibrium reproduces the recorded outputs exactly
            w.put(0, self._stepper.last_input, self._stepper.outputs)
        # A full (generation 2) garbage collection scans every object of the process (numpy,
        # scipy, rerun, DDS bindings: ~10^6) while holding the GIL, which stalled the stepping
        # thread for up to ~120 ms. Move everything allocated so far out of the collector's
        # reach; what the run allocates later is young and cheap to scan.
        gc.collect()
        gc.freeze()
        if self._values["realtime.lock_memory"]:
            self._lock_memory()
        self._wall0 = time.monotonic()
        self._cpu0 = self._process_cpu_s()
        self._t_origin_ns = time.monotonic_ns() + 2 * self.dt_ns
        if self._values["scheduler"] == "thread":
            prio = int(self._values["realtime.priority"])
            if prio > 1:
                # the executor thread holds the GIL at times: if a normal-priority holder is
                # preempted by other processes, the FIFO stepping thread waits (priority
                # inversion), so it runs FIFO one level below the stepping thread.
                self._sched_fifo(prio - 1, "executor thread")
            cpus = self._waker_cpus()
            self._thread_cpu = [0.0] * len(cpus)
            self._threads = [threading.Thread(target=self._thread_main, args=(i, c), daemon=True,
                                              name=f"flexride-step{i}") for i, c in enumerate(cpus)]
            self._thread = self._threads[0]
            for t in self._threads:
                t.start()
        else:
            period = int(self._values["timer.substeps"]) * self.dt
            self._timer = self.create_timer(period, self._on_timer)

    def _make_sinks(self) -> dict[str, Callable[[int, list, np.ndarray], Any]]:
        """Sinks of the in-process output thread, used only when the output child process
        (:mod:`flexride_ros.recording.output_process`: MCAP, rerun, comfort) could not be
        started."""
        sinks: dict[str, Callable[[int, list, np.ndarray], Any]] = dict(self._inproc_sinks)
        if self._p_comfort is not None and self._outproc is None:   # else the child meters
            from ..solver.comfort import RunningComfort
            self._comfort = rc = RunningComfort(float(self.rate_hz), "Wk")
            i_acc = self._dm.output_names.index("accel_cg")
            every = max(1, int(round(self.rate_hz / float(self._values["comfort.rate_hz"]))))
            dt_ns, pub, enc = self.dt_ns, self._p_comfort, self._c_comfort
            vals = np.zeros(3)

            def comfort_sink(t_ns: int, u: list, y: np.ndarray) -> None:
                rc.update(y.item(i_acc))
                if (t_ns // dt_ns) % every == 0:
                    vals[0], vals[1], vals[2] = rc.a_w, rc.mtvv, rc.vdv
                    pub.publish(enc.encode(vals))

            sinks["comfort"] = comfort_sink
        return sinks

    def _on_output_failed(self, name: str, message: str, at_open: bool = False) -> None:
        """An output failed (reader / worker thread): disable that output, report, go on."""
        if at_open:
            self._output_failed_at_open(name, message)
            return
        what = {"record": f"MCAP recording {self._values['record.path']!r}",
                "rerun": f"rerun ({self._values['rerun.mode']})", "comfort": "comfort metrics"}[name]
        self._output_errors[name] = message
        if name == "record" and self._values["record.path"] in self._files:
            self._files.remove(self._values["record.path"])
        self.get_logger().error(f"{what} failed and is disabled, stepping continues: {message}")

    def _lock_memory(self) -> bool:
        """mlockall(MCL_CURRENT | MCL_FUTURE [| MCL_ONFAULT]): a guard against page-outs (this VM
        runs DAMON proactive reclaim) and their faults taken while a thread holds the GIL.  On
        this VM no effect was measurable beyond the run-to-run noise (module docstring)."""
        import ctypes
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
        if soft != resource.RLIM_INFINITY and os.geteuid() != 0:
            # with MCL_FUTURE every later allocation would count against the limit and fail
            # beyond it (DDS, numpy): refuse up front instead of failing mid-run
            self.get_logger().warning(f"realtime.lock_memory: RLIMIT_MEMLOCK is {soft // 1024} KiB, not "
                                      "unlimited; memory stays pageable")
            return False
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            # MCL_ONFAULT (4, Linux >= 4.4): lock the pages in use and those touched later,
            # without faulting in every reserved stack and arena (~1 GB with it off)
            if libc.mlockall(1 | 2 | 4) == 0 or libc.mlockall(1 | 2) == 0:
                self.get_logger().info(f"realtime.lock_memory: memory locked (resident "
                                       f"{_status_kb('VmRSS') / 1024:.0f} MB)")
                return True
            err = ctypes.get_errno()
            reason = os.strerror(err)
        except (OSError, AttributeError) as e:
            reason = str(e)
        self.get_logger().warning(f"realtime.lock_memory: mlockall refused ({reason}); memory stays pageable")
        return False

    def _sched_fifo(self, prio: int, what: str) -> bool:
        """SCHED_FIFO at ``prio`` for the calling thread (Linux: pid 0 = this thread)."""
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            return True
        except (OSError, AttributeError) as e:
            self.get_logger().warning(f"realtime.priority: SCHED_FIFO {prio} refused for the {what} "
                                      f"({e}); normal scheduling")
            return False

    def _set_priority(self, cpu: int | None = None) -> None:
        prio = int(self._values["realtime.priority"])
        sys.setswitchinterval(0.0005)   # a GIL holder yields within 0.5 ms (default 5 ms)
        if prio > 0:
            self._sched_fifo(prio, "stepping thread")
        if cpu is not None:
            try:
                os.sched_setaffinity(0, {cpu})
            except (OSError, AttributeError) as e:
                self.get_logger().warning(f"realtime.wakers: cannot pin a stepping thread to CPU {cpu} ({e})")

    def _waker_cpus(self) -> list[int | None]:
        """One CPU per stepping thread (``realtime.wakers``, capped at the CPUs this process may use).

        A single waker is not pinned; several are pinned to distinct CPUs, since the point is
        that a stall of one virtual CPU (measured here: 0.2-0.8 % of 1 ms wakeups late by more
        than a period, uncorrelated between the two vCPUs) does not stall the others.
        """
        n = int(self._values["realtime.wakers"])
        try:
            cpus = sorted(os.sched_getaffinity(0))
        except (OSError, AttributeError):
            cpus = list(range(os.cpu_count() or 1))
        if n <= 1 or len(cpus) <= 1:
            if n > 1:
                self.get_logger().info(f"realtime.wakers: {n} requested, 1 CPU available; one stepping thread")
            return [None]
        return cpus[: min(n, len(cpus))]

    def _thread_main(self, index: int = 0, cpu: int | None = None) -> None:
        """A stepping thread: sleep to the next due step (+ ``index`` x ``realtime.backup_delay``), run every due step.

        With ``realtime.wakers`` = N > 1 there are N of these, pinned to distinct CPUs; a
        non-blocking step lock lets exactly one step at a time, so the steps stay strictly
        sequential whatever thread runs them. Waker 0 wakes at the deadline; waker i at the
        deadline + i x backup delay, finds the step already done (the usual case) and goes back
        to sleep, or does it because waker 0 was stalled.
        """
        self._set_priority(cpu)
        period, origin = self.dt_ns, self._t_origin_ns
        delay = int(round(index * float(self._values["realtime.backup_delay"]) * 1e9))
        n_end = self.n_steps
        timing_add = self.timing.add
        monotonic_ns, sleep = time.monotonic_ns, time.sleep
        step_lock, stop = self._step_lock, self._stop
        target = 1
        try:
            while not stop.is_set():
                if n_end and self._k >= n_end:
                    break
                k_next = max(self._k + 1, target)
                last = bool(n_end) and k_next >= n_end
                if last:
                    k_next = n_end                 # never aim past the end while steps remain
                wake = origin + k_next * period + delay
                now = monotonic_ns()
                if wake > now:
                    sleep((wake - now) * 1e-9)
                if stop.is_set():
                    break
                # another waker is stepping: aim at the next step, or (for the last one) wait
                # for it, so that no waker ends the run while steps remain
                if not (step_lock.acquire(timeout=0.05) if last else step_lock.acquire(blocking=False)):
                    target = k_next + 1
                    continue
                try:
                    while not stop.is_set():
                        k = self._k + 1
                        deadline = origin + k * period
                        if deadline > monotonic_ns() or (n_end and k > n_end):
                            break
                        self._step(k)
                        done = monotonic_ns()
                        timing_add(done - deadline)
                        self._t_done_ns = done
                        if k % 1000 == 0:
                            self._thread_cpu[index] = time.thread_time()
                        if n_end and k >= n_end:
                            self.finished.set()
                            break
                finally:
                    step_lock.release()
                target = self._k + 1
        except Exception as e:  # surfaced in the summary and the exit code
            self._step_failed(e)
            stop.set()                         # the other wakers stop too
        self._thread_cpu[index] = time.thread_time()
        self.finished.set()   # a waker ends only on stop, an error, or with the last step done

    def _on_timer(self) -> None:
        """scheduler = timer: run every step whose deadline has passed."""
        if self.finished.is_set():
            return
        period, origin = self.dt_ns, self._t_origin_ns
        try:
            while True:
                k = self._k + 1
                deadline = origin + k * period
                if deadline > time.monotonic_ns() or self._stop.is_set():
                    break
                self._step(k)
                self._t_done_ns = time.monotonic_ns()
                self.timing.add(self._t_done_ns - deadline)
                if self.n_steps and k >= self.n_steps:
                    self.finished.set()
                    break
        except Exception as e:
            self._step_failed(e)
            self.finished.set()

    def _step_failed(self, e: Exception) -> None:
        if self._stop.is_set() or not self.context.ok():
            return      # SIGINT/SIGTERM shut the context down under a publish: a normal stop
        self.error = f"{type(e).__name__}: {e}"
        self.get_logger().error(f"stepping stopped: {self.error}")

    def _apply_reset(self) -> None:
        st = self._stepper
        u = st.last_input
        st.reset(u0=u, t0=st.time_s)
        self._u_prev = (float(u[0]), float(u[1]))
        self._reset_msg = (f"reset to static equilibrium at t = {self._k * self.dt:.6f} s (step {self._k}), "
                           f"road front {u[0]:+.6f} m, rear {u[1]:+.6f} m")
        self.get_logger().info(self._reset_msg)

    def _step(self, k: int) -> None:
        """One step to sim time ``k dt``: sample, step, record, publish."""
        if self._pending_dm is not None or self._reset_req is not None:
            with self._lock:
                dm, self._pending_dm = self._pending_dm, None
                ev, self._reset_req = self._reset_req, None
            if dm is not None:
                self._stepper.set_model(dm)
                self._dm = dm
            if ev is not None:
                self._apply_reset()
                ev.set()
        front, rear = self._feed.sample(k)
        u = self._u
        u[0] = front
        u[1] = rear
        if self._actuated:
            t_wall = self._t_origin_ns + k * self.dt_ns     # the step's deadline
            u[2] = self._force(0, t_wall)
            u[3] = self._force(1, t_wall)
            y = self._stepper.step_inputs(u)
        else:
            y = self._stepper.step(front, rear)
        t_ns = k * self.dt_ns
        self._k = k
        for w in self._outs:
            w.put(t_ns, u, y)       # never raises: an output that falls behind is disabled
        if k % self._decim == 0:
            self._publish(k, t_ns, front, rear, y)
        else:
            self._u_prev = (front, rear)
        if k % self._marker_every == 0:
            self._publish_marker(t_ns)

    def _publish(self, k: int, t_ns: int, front: float, rear: float, y: np.ndarray) -> None:
        """Publish the outputs of step ``k`` as pre-serialized CDR (see messages.py)."""
        hdr_f64 = _F64.pack
        self._p_bounce.publish(hdr_f64(M.CDR_HEADER, y.item(self._i_bounce)))
        self._p_pitch.publish(hdr_f64(M.CDR_HEADER, y.item(self._i_pitch)))
        self._p_defl.publish(self._c_defl.encode(y[self._sl_defl]))
        self._p_acc.publish(self._c_acc.encode(y[self._sl_acc]))
        sec, nsec = divmod(t_ns, NS_PER_S)
        pos, vel = self._v_pos, self._v_vel
        if self._i_vel is not None:
            y.take(self._i_pos, out=pos)
            y.take(self._i_vel, out=vel)
        else:
            self._proj.fill(self._stepper.state, pos, vel)
        self._p_state.publish(self._c_state.encode(sec, nsec, pos, vel))
        f0, r0 = self._u_prev
        up, uv = self._v_upos, self._v_uvel
        up[0] = front
        up[1] = rear
        uv[0] = (front - f0) * self.rate_hz
        uv[1] = (rear - r0) * self.rate_hz
        self._p_used.publish(self._c_used.encode(sec, nsec, up, uv))
        self._u_prev = (front, rear)
        if self._p_bvel is not None:
            y.take(self._i_bvel, out=self._v_bvel)
            self._p_bvel.publish(self._c_bvel.encode(self._v_bvel))
        if self._p_clock is not None:
            clk = self._m_clock.clock
            clk.sec = sec
            clk.nanosec = nsec
            self._p_clock.publish(self._m_clock)

    def _publish_marker(self, t_ns: int) -> None:
        q = self._stepper.state[: self._nq]
        self._p_marker.publish(self._c_marker.encode(t_ns, self._beam.heights(q, self._exaggeration)))

    # ---- shutdown ------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop stepping (idempotent); waits for the stepping thread."""
        self._stop.set()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=5.0)
        if self._timer is not None:
            self._timer.cancel()
        self.finished.set()

    def close(self) -> RunSummary:
        """Stop, finish the MCAP / rerun files and return the run summary (idempotent)."""
        self.stop()
        if not self._closed:
            self._closed = True
            self._wall1 = time.monotonic()
            self._cpu1 = time.process_time()          # + the child's, once it has finished
            for w in (self._worker, self._outproc):
                if w is not None:
                    w.close()
                    if w.error:
                        self.error = self.error or f"recording: {w.error}"
                    if w.backlog and not w.error:
                        self.error = self.error or f"recording: {w.backlog} steps not written"
            for name, close in self._inproc_closers.items():
                try:
                    close()
                except Exception as e:
                    self.error = self.error or f"{name}: {e}"
            if self._outproc is not None:
                for name, msg in self._outproc.closed_report.get("errors", {}).items():
                    self.error = self.error or f"{name}: {msg}"
            for name, msg in dict(self._output_errors).items():
                self.error = self.error or f"{name} disabled: {msg}"
        return self.summary()

    def achieved_rate_hz(self) -> float:
        """Steps per second of wall time from the start (t_0) to the end of the last step."""
        span = self._t_done_ns - self._t_origin_ns
        return self.timing.count / (span * 1e-9) if self.timing.count and span > 0 else 0.0

    def summary(self) -> RunSummary:
        t = self.timing
        end = getattr(self, "_wall1", time.monotonic())
        cpu_end = (self._cpu1 + self._child_cpu_s()) if hasattr(self, "_cpu1") else self._process_cpu_s()
        wall = max(end - self._wall0, 1e-9) if self._started else 0.0
        s = RunSummary(
            steps=t.count, sim_time_s=self._k * self.dt, wall_time_s=wall, rate_hz=self.rate_hz,
            monotonic_start_s=self._wall0 if self._started else math.nan,
            monotonic_end_s=end if self._started else math.nan,
            achieved_rate_hz=self.achieved_rate_hz(), overruns=t.overruns,
            overrun_episodes=t.episodes, longest_overrun_steps=t.longest_episode,
            on_time_pct=100.0 * (1.0 - t.overruns / t.count) if t.count else 100.0,
            late_p50_ms=t.run_percentile_ms(50), late_p99_ms=t.run_percentile_ms(99),
            late_max_ms=t.max_ns / 1e6 if t.count else math.nan,
            cpu_pct=100.0 * (cpu_end - self._cpu0) / wall if wall else math.nan,
            step_thread_cpu_pct=100.0 * sum(self._thread_cpu) / wall if wall and self._threads else math.nan,
            output_process_cpu_pct=(100.0 * self._child_cpu_s() / wall
                                    if wall and self._outproc is not None else math.nan),
            files=list(self._files), error=self.error)
        return s


# ----------------------------------------------------------------------------------------
# Entry points
# ----------------------------------------------------------------------------------------


def _overrides(values: Mapping[str, Any] | None) -> list[Parameter]:
    out = []
    for name, value in (values or {}).items():
        if isinstance(value, (list, tuple)):
            out.append(Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in value]))
        else:
            out.append(Parameter(name, value=value))
    return out


def make_executor(node: SimNode) -> Executor:
    """The executor for ``node`` as its ``executor`` parameter says.

    ``events`` is rclpy's EventsExecutor (rclpy.experimental, C++). The SingleThreadedExecutor
    rebuilds its wait set in Python on every wakeup while holding the GIL; a stepping thread
    that wakes meanwhile waits for the GIL, up to the switch interval per handoff. Measured
    with ``flexride bench-node`` (20 s, 4 alternating pairs): isolated missed steps (runs of at
    most 3) fell from 25-40 to 13-20 per 20 000 steps, on time 99.62-99.85 % -> 99.83-99.90 %.
    """
    if node.executor_kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError as e:
            node.get_logger().warning(f"executor: 'events' is not available in this rclpy ({e}); "
                                      "using 'single' (SingleThreadedExecutor)")
        else:
            return EventsExecutor(context=node.context)
    return SingleThreadedExecutor(context=node.context)


def run(argv: Sequence[str] | None = None, *, overrides: Mapping[str, Any] | None = None,
        progress: bool = True, stream=None) -> tuple[int, RunSummary | None]:
    """Run the node until ``duration`` (or SIGINT/SIGTERM) and print a summary.

    ``argv``: ROS arguments (``["--ros-args", "-p", "duration:=30", "--params-file", F]``);
    ``overrides``: parameter values that win over argv (e.g. ``{"record.path": "runs/x.mcap"}``).
    With ``progress`` a status line goes to ``stream`` (default stderr) every
    ``diagnostics.period``. Returns ``(exit code, summary)``: 0 ok, 1 stepping/recording
    error, 2 invalid parameters.
    """
    stream = sys.stderr if stream is None else stream
    args = list(argv) if argv is not None else None
    rclpy.init(args=args)
    node: SimNode | None = None
    executor: Executor | None = None
    summary = None
    code = 0
    try:
        node = SimNode(parameter_overrides=_overrides(overrides),
                       on_progress=(lambda line: print(line, file=stream, flush=True)) if progress else None)
        executor = make_executor(node)
        executor.add_node(node)
        node.start()
        while rclpy.ok() and not node.finished.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (ConfigError, ParamsError) as e:
        print(f"flexride_sim: invalid parameters: {e}", file=stream, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            summary = node.close()          # first: stepping stopped, files finished
            print(summary.text(), file=stream, flush=True)
            if summary.error:
                code = 1
        if executor is not None:
            try:
                executor.shutdown()         # before the node is destroyed: it holds the node's handles
            except Exception as e:          # noqa: BLE001 - the run's result is already out
                print(f"flexride_sim: executor shutdown: {type(e).__name__}: {e}", file=stream, flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code, summary


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``sim`` (``ros2 run flexride_ros sim [--ros-args ...]``)."""
    code, _ = run(sys.argv if args is None else list(args), progress=False, stream=sys.stdout)
    return code


if __name__ == "__main__":
    sys.exit(main())
