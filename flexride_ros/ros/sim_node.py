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
/clock                 rosgraph_msgs/Clock                  the step stamps (publish_clock; see Time)
=====================  ===================================  ======================================

With ``actuators.enabled: true`` (model inputs ``front, rear, force_front, force_rear``):

=====================  ===================================  ======================================
body_velocity          sensor_msgs/JointState (published    names front, rear; velocity = absolute
                       every step, first, before the        vertical body velocity at the
                       other topics)                        suspension attachment points (m/s);
                                                            header stamp = the step's stamp
actuator/command       sensor_msgs/JointState (subscribed,  effort = forces (N, positive pushing
                       best effort, depth 1)                the body up, reaction on the wheel or
                                                            road) in name order (front, rear; no
                                                            names: front, rear); header stamp =
                                                            the body_velocity stamp it answers
                                                            (0: unstamped)
actuator/front, /rear  std_msgs/Float64 (subscribed, best   one force each (N), no stamp
                       effort, depth 1)
=====================  ===================================  ======================================

The stepping thread takes the newest actuator message of each topic at the start of every
step (:mod:`.polled_inputs`; no executor callback); the last accepted force is held, zero
after ``actuators.timeout`` s without a message.  While a stamped command is in force each step has a
*loop delay*: the step minus the step whose ``body_velocity`` that command answers (1 step
for a controller that answers every state within one period); its median, p99 and max are
in /diagnostics (``loop_delay_steps_*``, per window) and in the summary line (whole run)
(:mod:`flexride_ros.runtime.actuator_input`).

The MCAP recording then also holds ``actuator/front``, ``actuator/rear``: the forces each step
used, and ``body_velocity``.

Recording (``record.path``, ``record.topics``; default every topic above): the per-step
topics from the ring rows of the output child; ``beam_marker``, ``comfort`` and
``/diagnostics`` as the CDR bytes published, ``log_time`` = the stamp of the latest step
(:mod:`flexride_ros.runtime.message_tap`; drops, never a wait: ``record_messages_dropped``
in /diagnostics), and this node's own ``/rosout`` and ``/parameter_events`` messages
(:mod:`flexride_ros.ros.own_topics`).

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
  on it.  A restart simply resumes (info log).  The check runs in the diagnostics thread
  (its own thread, not an executor timer, so that a flood of road messages cannot delay
  it), so the warning comes within ``road.timeout + diagnostics.period`` after the last
  message's middleware receive time (``MessageInfo.received_timestamp``), not after the
  executor handled it: queued road events under a flood cannot make a stopped publisher look
  alive (``road_<side>_queue_max_ms`` reports that backlog; tests/test_flood.py).
* Publisher count changes on an input topic (``count_publishers`` in the diagnostics thread)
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
no drift).  Stamps (header stamps, ``/clock``, ``/diagnostics``, the recording's
``log_time``) are on the node's ROS clock: the step's deadline in ROS (system) time.  With
``use_sim_time`` the steps follow ``/clock`` (then ``publish_clock`` must be false): the
node logs "use_sim_time: waiting for /clock", takes the first ``/clock`` time as ``t_start``,
and runs step ``k`` once a ``/clock`` at or past ``t_start + t_k`` has arrived, stamped
``t_start + t_k`` (so no step is stamped 0 and a ``/clock`` coarser than dt still gives one
stamp per step; a paused ``/clock`` pauses stepping; lateness is then in sim time).  The sim time of a recorded step is its message ``sequence`` / ``rate_hz``
(``flexride.recording`` metadata). Every step uses the nominal dt. *Lateness* is the time from a step's deadline to
the end of its work (inputs sampled, stepped, recorded, published); a step whose lateness
exceeds one period is an *overrun* (it finished after the next step was due). Overruns are
counted and reported (diagnostics, summary); late steps are still all computed, with the
nominal dt, so the sim catches up and sim time stays locked to wall time.

Scheduling (the measurements behind each choice: docs/measurements.md):

* ``scheduler=thread`` (default): ``realtime.wakers`` stepping threads
  (:meth:`~flexride_ros.runtime.loop.DeadlineLoop.run_waker`) sleeping to absolute deadlines
  and publishing from that thread, pinned to distinct CPUs, waker ``i`` waking
  ``i x realtime.backup_delay`` after each deadline; the executor thread only serves
  subscriptions, services, parameters and diagnostics.
* ``scheduler=timer``: an rclpy wall timer at ``rate_hz / timer.substeps`` running all due
  steps per callback (:meth:`~flexride_ros.runtime.loop.DeadlineLoop.run_due`).
* ``executor``: ``events`` (default; rclpy.experimental.EventsExecutor, waits in C++) or
  ``single`` (SingleThreadedExecutor).  Known upstream EventsExecutor issues: ros2/rclpy#1641
  (a raising Task; this node schedules none) and #1644 (publishers with event callbacks
  destroyed during discovery; this node has none).
* MCAP, rerun and the comfort meter run in an output child process
  (:mod:`flexride_ros.runtime.outputs`); ``realtime.priority`` (SCHED_FIFO),
  ``realtime.lock_memory`` (mlockall), a 0.5 ms GIL switch interval and ``gc.freeze()`` at
  start are set through :mod:`flexride_ros.runtime.realtime`.

The ROS-free parts live in :mod:`flexride_ros.runtime` (road feed, deadline loop, timing,
real-time settings, input health, outputs, parameter validation); this module declares,
wires and holds the callbacks.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from fractions import Fraction
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from ..config.node_params import ConfigError
from ..runtime import health as H
from ..runtime import node_tasks as NT
from ..runtime import realtime as RT
from ..recording.step_messages import CLOCK_RECEIVED
from ..runtime import sim_config
from ..runtime.actuator_input import ActuatorInput
from ..runtime.loop import DeadlineLoop
from ..runtime.message_tap import MessageTap
from ..runtime.outputs import NodeOutputs, selected_record_topics
from ..runtime.road_feed import RoadFeed, road_source
from ..runtime.timing import RunMeter, RunSummary, StepTiming
from ..solver.comfort import low_rate_reason
from ..solver.params import ParamsError
from ..solver.stepper import Stepper
from . import messages as M
from . import parameters as P
from .node_main import guard_clock_subscription, make_executor, params_file_paths, run_node, with_message_info
from .checked_parameters import CheckedParameters
from .own_topics import OwnTopics
from .polled_inputs import PolledInputs
from .step_publisher import RecordedPublisher, StepPublisher

NODE_NAME = "flexride_sim"
NS_PER_S = 1_000_000_000
#: ``comfort`` Float64MultiArray: dim[0].label (the order of the three values)
COMFORT_LABEL = "a_w,mtvv,vdv"
#: every this many steps the stepping thread notes which topics have a subscription (only
#: those are published: StepPublisher.refresh_matched)
MATCH_CHECK_STEPS = 16
#: the actuator topics the stepping thread reads (PolledInputs order: ActuatorInput's)
ACTUATOR_INPUTS = (("actuator/command", JointState), ("actuator/front", Float64), ("actuator/rear", Float64))
#: minimum period of repeated warnings of one kind (s)
WARN_THROTTLE_S = H.WARN_THROTTLE_S


class SimNode(CheckedParameters, Node):
    """The ``flexride_sim`` node (see the module docstring).

    Construct, then :meth:`start`; spin an executor until :attr:`finished` or shutdown;
    then :meth:`stop` and :meth:`close`.  ``on_progress(line)`` is called every
    ``diagnostics.period`` with a one-line status (for the CLI's progress output).
    """

    def __init__(self, *, parameter_overrides: Sequence[Parameter] | None = None,
                 on_progress: Callable[[str], None] | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, parameter_overrides=list(parameter_overrides or []), **kwargs)
        self._own = OwnTopics(self)          # /parameter_events subscribed before declaring
        self.clock_refused = 0               # /clock messages refused (NT.ClockGuard)
        self._clock_guard = NT.ClockGuard()
        guard_clock_subscription(self, self._on_bad_clock, self._clock_guard.why)
        self._table = {d.name: d for d in P.sim_decls()}
        self._values: dict[str, Any] = P.declare(self, self._table.values())
        v = self._values
        reasons = sim_config.validate(v, params_file_paths()) or sim_config.output_paths(v)
        if reasons:
            raise ConfigError("; ".join(reasons))
        self._on_progress = on_progress
        if self._on_progress is None and v["progress"]:
            self._on_progress = lambda line: print(line, file=sys.stderr, flush=True)
        self.rate_hz = int(v["rate_hz"])
        #: which rclpy executor :func:`run` spins this node with (``executor`` parameter)
        self.executor_kind = str(v["executor"])
        self.dt = 1.0 / self.rate_hz
        #: the step period (ns): an int, or a Fraction when rate_hz does not divide 1e9 (60 Hz:
        #: deadlines and stamps at floor(k * 1e9 / 60) ns, no drift)
        period_ns = Fraction(NS_PER_S, self.rate_hz)
        self.dt_ns = int(period_ns) if period_ns.denominator == 1 else period_ns
        self._params, self._model, self._dm = sim_config.build(v, self.dt, self.get_logger().warning)
        wheelbase = float(self._model.wheelbase)
        self._feed = RoadFeed(road_source(v, wheelbase), dt=self.dt, wheelbase=wheelbase,
                              speed=float(v["road.speed"]), rear_from_front=bool(v["road.rear_from_front"]))
        names = tuple(self._dm.input_names)
        self._n_in = len(names)
        self._actuated = names[2:] == ("force_front", "force_rear")
        if self._n_in not in (2, 4) or (self._n_in == 4 and not self._actuated):
            raise ConfigError(f"model inputs {names} are not supported by the node")
        self._u = np.zeros(self._n_in)                  # the step's inputs (preallocated)
        self._u[0], self._u[1] = self._feed.initial()
        log = self.get_logger()
        self._health = H.InputHealth(
            road_topics=v["road.source"] == "topic", actuated=self._actuated,
            road_max_m=float(v["road.max_abs"]), road_timeout_s=float(v["road.timeout"]),
            force_max_n=float(v["actuators.max_force"]), force_timeout_s=float(v["actuators.timeout"]),
            warn=log.warning, info=log.info)
        self._stepper = Stepper(self._dm, u0=self._u)
        self._pub = StepPublisher(self, self._model, self._dm, v, rate_hz=self.rate_hz, actuated=self._actuated,
                                  stepper=self._stepper)
        self._pub.u_prev = (float(self._u[0]), float(self._u[1]))
        if bool(v["publish_clock"]) and self.get_clock().ros_time_is_active:
            raise ConfigError("publish_clock = true with use_sim_time = true: the node would stamp "
                              "its steps with the /clock it publishes itself")
        self._marker_every = max(1, int(round(self.rate_hz / float(v["marker.rate_hz"]))))
        self._decim = int(v["publish_decimation"])
        self._make_interfaces(v)
        self._out = NodeOutputs(v, self._model, self._dm, n_inputs=self._n_in, actuated=self._actuated,
                                rate_hz=self.rate_hz, comfort=self._p_comfort is not None,
                                log_error=log.error, log_warning=log.warning,
                                record_topics=self._record_topics())
        # beam_marker, comfort, /diagnostics as published, into the recording
        self._tap = MessageTap(self._out).attach(self._pub.marker, self._p_diag, self._p_comfort)
        self._own.attach(self._tap.sender, lambda: self._stamp_ns)
        if self._out.child_meters_comfort:     # the child meters; the executor publishes its snapshot
            self.create_timer(1.0 / float(v["comfort.rate_hz"]), self._publish_comfort)
        self._outs: tuple[Any, ...] = ()       # what each step is put into (set at start)

        self._pending_dm = None          # set by the parameter callback, applied by the stepper
        self._stashed: tuple[Any, Any] | None = None
        self._reset_req: threading.Event | None = None
        self._reset_msg = ""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.finished = threading.Event()
        self.error = ""
        self._k = 0                      # the last step computed
        self._stamp_ns = 0               # its stamp on the node's ROS clock (ns)
        self._ros_offset_ns = 0          # ROS time - monotonic time (wall/ROS clock), set at start
        self._sim_time = False           # stepping on /clock (use_sim_time), set at start
        self._clock_ns = 0               # the latest /clock time received (ns; use_sim_time)
        self._clock_sub = None
        self._clock_send = None          # records the received /clock (MessageTap sender) or None
        dur = float(v["duration"])
        self.n_steps = int(round(dur * self.rate_hz)) if dur > 0 else 0
        self.timing = StepTiming(round(self.dt_ns), window=int(self.rate_hz * float(v["diagnostics.period"])) + 1)
        self._meter = RunMeter(self._out.child_cpu_s)
        self._rates = H.RateWindow()
        self._loop: DeadlineLoop | None = None
        self._threads: list[threading.Thread] = []
        self._timer = self._clock_timer = None
        self._started = False
        self._step0_due = False           # step 0 recorded, still to be published (wall time)
        self._closed = False
        self._executor_scheduling: RT.ThreadScheduling | None = None   # the executor thread's, before FIFO

        self.context.on_shutdown(self._stop.set)
        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        log.info(f"{v['model.type']} model{sim_config.modes_note(v, self._model)}, {self._model.system.n_dof} DOF, {self.rate_hz} Hz, "
                 f"road {v['road.source']} at {v['road.speed']:g} m/s, scheduler {v['scheduler']}, "
                 f"record {v['record.path'] or 'off'}, rerun {v['rerun.mode']}")

    def _record_topics(self) -> dict[str, tuple[str, Any]]:
        """The topics a recording may hold; ConfigError for a record.topics name it lacks (exit 2)."""
        topics = {**self._pub.record_topics(self, self._actuated, (self._p_diag, self._p_comfort)),
                  **self._own.record_topics()}
        if self.get_clock().ros_time_is_active:        # the /clock it steps on, as received
            topics[CLOCK_RECEIVED] = (self.resolve_topic_name("/clock"), None)   # remapped too
        try:
            if self._values.get("record.path"):     # what is not recorded is not checked
                selected_record_topics(self._values, topics)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        return topics

    def _make_interfaces(self, v: Mapping[str, Any]) -> None:
        q = 10
        self._p_diag = RecordedPublisher(self.create_publisher(DiagnosticArray, "/diagnostics", q), "/diagnostics")
        self._input_subs: list[tuple[str, Any]] = []     # (label, subscription) watched by diagnostics
        if v["road.source"] == "topic":
            for j, side in enumerate(("front", "rear")):
                sub = self.create_subscription(Float64, f"road/{side}",
                                               with_message_info(lambda m, info, j=j: self._on_road(j, m, info)),
                                               qos_profile_sensor_data)
                self._input_subs.append((f"road/{side}", sub))
        self._act_in: ActuatorInput | None = None
        self._polled: PolledInputs | None = None
        if self._actuated:     # read by the stepping thread at each step, not by the executor
            self._act_in = ActuatorInput(self._health, self.stamp_ns, self.rate_hz, self._health.warn_throttled)
            self._polled = PolledInputs(self, ACTUATOR_INPUTS)
            for (name, _), sub in zip(ACTUATOR_INPUTS, self._polled.subscriptions):
                self._input_subs.append((name, sub))
        comfort_on = float(v["comfort.rate_hz"]) > 0
        low_rate = low_rate_reason("Wk", float(self.rate_hz)) if comfort_on else None
        if low_rate is not None:      # no topic, no meter (child or in-process): said once
            self.get_logger().warning(f"comfort: off at rate_hz = {self.rate_hz}: {low_rate}")
        self._p_comfort = (RecordedPublisher(self.create_publisher(Float64MultiArray, "comfort", q), "comfort")
                           if comfort_on and low_rate is None else None)
        self._c_comfort = M.MultiArrayCdr(COMFORT_LABEL, 3)
        self.create_service(Trigger, "reset", self._on_reset)
        # /diagnostics (and stale detection) from a thread of its own, not an executor timer:
        # a road-topic flood queues the executor's events and starved the timer (issue 13 item 4;
        # tests/test_flood.py, docs/measurements.md)
        self._diag_period_s = float(v["diagnostics.period"])
        self._diag_thread: threading.Thread | None = None
        self._diag_seq = 0

    # ---- parameters (executor thread) ----------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a parameter change (runs before the change is stored)."""
        cand = dict(self._values)
        for p in params:
            d = self._table.get(p.name)
            cand[p.name] = P.plain(p.value, d.kind) if d else p.value
        reasons = sim_config.validate(cand)
        if any(p.name == "use_sim_time" for p in params):
            reasons.append("use_sim_time cannot change while the node runs (its steps follow one clock "
                           "from the start): restart the node with -p use_sim_time:=...")
        warnings: list[str] = []        # build warnings of an accepted change: logged and in its reason
        if not reasons and any(p.name in sim_config.SOLVER_NAMES for p in params):
            try:
                self._stashed = sim_config.rebuild(cand, self.dt, self._dm, self._model.params.model.flexible_modes,
                                                   warnings.append)
            except ValueError as e:
                reasons.append(str(e))
        if reasons:
            reason = "; ".join(reasons)
            self.get_logger().warning(f"rejected parameter change: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        for w in warnings:
            self.get_logger().warning(w)
        # rclpy drops the reason of a successful callback result: CheckedParameters returns it
        self._accepted_note = "; ".join(f"accepted with a warning: {w}" for w in warnings)
        return SetParametersResult(successful=True, reason=self._accepted_note)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply an accepted change (speed, damping, structural damping, marker, limits)."""
        for p in params:
            d = self._table.get(p.name)
            self._values[p.name] = P.plain(p.value, d.kind) if d else p.value
        v, names = self._values, {p.name for p in params}
        solver_changed = names & sim_config.SOLVER_NAMES
        if solver_changed and self._stashed is not None:
            (self._model, dm), self._stashed = self._stashed, None
            with self._lock:
                self._pending_dm = dm          # the stepping thread calls Stepper.set_model
            self.get_logger().info(f"re-discretizing for {', '.join(sorted(solver_changed))}")
        NT.apply_input_settings(v, names, self._feed, self._health)
        if "marker.exaggeration" in names:
            self._pub.exaggeration = float(v["marker.exaggeration"])
        if "marker.frame_id" in names:
            self._pub.set_frame_id(str(v["marker.frame_id"]))

    # ---- callbacks (executor thread) -----------------------------------------------------
    def _on_road(self, j: int, msg: Float64, info: Mapping[str, Any] | None = None) -> None:
        """road/front (j = 0) or road/rear (j = 1): validate, then hold (policy: module doc);
        freshness counts from the message's receive time (``info``)."""
        feed = self._feed
        if self._health.accept_road(j, msg.data, feed.topic_front if j == 0 else feed.topic_rear,
                                    None if info is None else info.get("received_timestamp")):
            if j == 0:
                feed.topic_front = msg.data
            else:
                feed.topic_rear = msg.data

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

    def _publish_comfort(self) -> None:
        vals = self._out.comfort_now()
        if vals is not None and "comfort" not in self._out.errors:
            self._p_comfort.publish(self._c_comfort.encode(np.array(vals)), self._stamp_ns)

    def _diagnostics_main(self) -> None:
        """The diagnostics thread: :meth:`_on_diagnostics` every ``diagnostics.period`` (s) on
        absolute deadlines until stop; an error is logged once and ends the reports."""
        self._rates.update(time.monotonic(), self._k, self._meter.process_cpu_s())  # the first window starts now

        def failed(e: Exception) -> None:     # shutdown under a publish, or a bug: say it once
            if not self._stop.is_set() and self.context.ok():
                self.get_logger().error(f"diagnostics stopped: {type(e).__name__}: {e}")
        NT.run_periodic(self._diag_period_s, self._stop, self._on_diagnostics, failed)

    def _on_diagnostics(self) -> None:
        k = self._k
        rates = self._rates.update(time.monotonic(), k, self._meter.process_cpu_s())
        if rates is None or not self._started:
            return
        rate, cpu_pct = rates
        level, msg, vals = H.stepping_status(self.timing, rate_hz=self.rate_hz, achieved_rate_hz=rate,
                                             cpu_pct=cpu_pct, sim_time_s=k * self.dt)
        publishers = []
        for label, sub in self._input_subs:
            try:
                publishers.append((label, self.count_publishers(sub.topic_name)))
            except Exception:   # graph query failed (shutdown): skip this round
                continue
        problems = self._health.report(vals, publishers, (self._feed.topic_front, self._feed.topic_rear))
        if self._act_in is not None:
            self._act_in.report(vals)
        if self._sim_time:
            vals["clock_refused"] = self.clock_refused
        self._diag_seq += 1         # lets a monitor tell lost reports from late ones
        vals["report_seq"] = self._diag_seq
        vals["report_monotonic_s"] = f"{time.monotonic():.6f}"   # a string: %g formatting would keep 0.1 s
        out = self._out
        if self._tap.topics:
            vals["record_messages_dropped"] = self._tap.dropped
        errors = H.outputs_values(vals, dict(out.errors), out.record is not None, out.backlog, out.comfort_now())
        level, msg = H.overall_status(level, msg, problems, errors)
        stamp = self._stamp_ns
        self._p_diag.publish(M.diagnostic_array(stamp, "flexride_sim: stepping", self.get_fully_qualified_name(),
                                                bytes([level]), msg, vals), stamp)
        if self._on_progress is not None:
            self._on_progress(NT.progress_line(
                t_s=k * self.dt, total_s=self.n_steps * self.dt, rate_hz=rate, vals=vals, overruns=self.timing.overruns,
                cpu_pct=cpu_pct, bounce_m=float(self._stepper.outputs[self._pub.i_bounce])))

    # ---- stepping ------------------------------------------------------------------------
    def start(self) -> None:
        """Start stepping: the first deadline is two periods from now. With ``use_sim_time``
        the steps follow ``/clock`` instead: the node waits for the first ``/clock`` (before
        it the ROS time is 0, and so would every stamp be), takes that time as the origin of
        its deadlines, and runs each step once ``/clock`` has passed its deadline (on the
        executor thread, from its own ``/clock`` subscription)."""
        clock = self.get_clock()
        if not clock.ros_time_is_active:
            return self._start_stepping()
        if self._clock_sub is None:
            self._clock_sub = self.create_subscription(
                Clock, "/clock", self._on_clock, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
                raw=True)
        wait = NT.ClockStart(lambda: self._clock_ns, self._start_stepping)
        if self._clock_timer is None and not wait.poll():
            self.get_logger().info("use_sim_time: waiting for /clock")
            self._clock_timer = self.create_timer(0.005, lambda: wait.poll() and self._clock_timer.cancel(),
                                                  clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def _on_bad_clock(self, sec: int, nanosec: int, why: str) -> None:
        """A /clock from some participant that the node does not take: dropped, counted."""
        self.clock_refused += 1
        self._health.warn_throttled("clock" if sec < 0 else "clock_jump", f"/clock: ignoring {sec}.{nanosec:09d} s ({why}); "
                                             f"{self.clock_refused} ignored so far")

    def _on_clock(self, raw: bytes) -> None:
        """A ``/clock`` message (serialized; use_sim_time): the latest sim time, then every step
        it made due."""
        t_ns = M.clock_ns(raw)
        # dropped and counted by _on_bad_clock (rclpy's subscription) when the guard refuses it
        if self._clock_guard.why(t_ns // 10**9, t_ns % 10**9) is not None:
            return
        if t_ns > self._clock_ns:
            self._clock_ns = t_ns
        loop = self._loop
        if loop is not None and self._clock_send is not None:
            self._clock_send(CLOCK_RECEIVED, t_ns, bytes(raw))     # recorded at its own time
        if loop is not None and self._sim_time:
            loop.run_due()

    def _start_stepping(self) -> None:
        if self._started or self._stop.is_set():
            return
        self._started = True
        v, log = self._values, self.get_logger()
        prio = int(v["realtime.priority"])
        self._fifo = NT.FifoRequest(log.warning)
        on_worker = (lambda: self._fifo.apply(prio - 2, "output thread")) if prio > 2 else None   # below the executor
        if v["realtime.lock_memory"]:
            NT.lock_memory(log.info, log.warning)
        self._meter.start()
        thread = v["scheduler"] == "thread"
        cpus = RT.stepping_cpus(int(v["realtime.wakers"])) if thread else [None]
        if thread and int(v["realtime.wakers"]) > 1 and cpus == [None]:
            log.info(f"realtime.wakers: {v['realtime.wakers']} requested, 1 CPU available; one stepping thread")
        # the start-up work first (the output worker, a full collection: 30-90 ms here), then
        # the first deadline: fixed before them, they made the first 30-100 steps late
        self._out.start(self._stepper.last_input, self._stepper.outputs,
                        (lambda vals: self._p_comfort.publish(self._c_comfort.encode(vals), self._stamp_ns))
                        if self._p_comfort is not None else None, on_worker, t0_ns=None)
        self._outs = self._out.writers
        RT.freeze_gc()
        self._sim_time = self.get_clock().ros_time_is_active
        if self._sim_time:        # deadlines on /clock: step k due at the first /clock time + k dt
            loop = DeadlineLoop(self.dt_ns, self._clock_ns, self._step, timing=self.timing, n_end=self.n_steps,
                                stop=self._stop, finished=self.finished, on_error=self._step_failed,
                                now_ns=lambda: self._clock_ns)
        else:
            m0 = time.monotonic_ns()
            ros_ns = self.get_clock().now().nanoseconds
            self._ros_offset_ns = ros_ns - (m0 + time.monotonic_ns()) // 2
            loop = DeadlineLoop(self.dt_ns, time.monotonic_ns() + 2 * round(self.dt_ns), self._step,
                                timing=self.timing, n_end=self.n_steps, stop=self._stop,
                                finished=self.finished, on_error=self._step_failed, wakers=len(cpus))
        self._loop = loop
        self._stamp_ns = loop.deadline_ns(0) + self._ros_offset_ns
        self._out.put_first(self._stamp_ns)
        # step 0 (the initial state) goes on the wire as it is recorded, stamped its deadline, and
        # not before it: on sim time now (its deadline is the /clock time received), on wall
        # time just before step 1 (its deadline is two periods ahead)
        self._step0_due = True
        if self._sim_time:
            self._publish_step0()
        self._diag_thread = threading.Thread(target=self._diagnostics_main, daemon=True, name="flexride-diag")
        self._diag_thread.start()
        if self._sim_time:
            self._clock_send = self._tap.sender(CLOCK_RECEIVED)
            loop.run_due()                     # whatever the latest /clock already made due
        elif thread:
            if prio > 1:
                # a preempted normal-priority GIL holder would stall the FIFO stepping thread
                # (priority inversion): the executor thread runs FIFO one level below it
                self._executor_scheduling = RT.ThreadScheduling()     # given back in close()
                self._fifo.apply(prio - 1, "executor thread")
            self._threads = [threading.Thread(target=self._thread_main, args=(i, c), daemon=True,
                                              name=f"flexride-step{i}") for i, c in enumerate(cpus)]
            for t in self._threads:
                t.start()
        else:
            self._timer = self.create_timer(int(v["timer.substeps"]) * self.dt, self._loop.run_due)

    def stamp_ns(self, k: int) -> int:
        """Stamp of step ``k`` on the node's ROS clock (ns): its deadline, in wall/ROS time, or
        on ``/clock`` when the node runs on sim time (``use_sim_time``)."""
        return self._loop.deadline_ns(k) + self._ros_offset_ns

    def _thread_main(self, index: int, cpu: int | None) -> None:
        """Stepping thread ``index``: real-time settings, then the deadline loop's waker."""
        NT.realtime_thread(int(self._values["realtime.priority"]), cpu, self._fifo, self.get_logger().warning)
        delay = int(round(index * float(self._values["realtime.backup_delay"]) * 1e9))
        self._loop.run_waker(index, delay)

    def _step_failed(self, e: Exception) -> None:
        if self._stop.is_set() or not self.context.ok():
            return      # SIGINT/SIGTERM shut the context down under a publish: a normal stop
        self.error = f"{type(e).__name__}: {e}"
        self.get_logger().error(f"stepping stopped: {self.error}")

    def _apply_reset(self) -> None:
        st = self._stepper
        u = st.last_input
        st.reset(u0=u, t0=st.time_s)
        self._pub.u_prev = (float(u[0]), float(u[1]))
        self._reset_msg = (f"reset to static equilibrium at t = {self._k * self.dt:.6f} s (step {self._k}), "
                           f"road front {u[0]:+.6f} m, rear {u[1]:+.6f} m")
        self.get_logger().info(self._reset_msg)

    def _publish_step0(self) -> None:
        self._step0_due = False
        u0, t0 = self._stepper.last_input, self._loop.deadline_ns(0) + self._ros_offset_ns
        self._pub.publish(t0, float(u0[0]), float(u0[1]), self._stepper.outputs)
        self._pub.publish_marker(t0)

    def _step(self, k: int) -> None:
        """One step to sim time ``k dt``: sample, step, record, publish (stepping thread)."""
        if self._step0_due:
            self._publish_step0()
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
            self._take_actuators(k)
            # force freshness is on the monotonic clock: the step's deadline, or now on sim time
            t_wall = time.monotonic_ns() if self._sim_time else self._loop.deadline_ns(k)
            health = self._health
            u[2] = health.force(0, t_wall)
            u[3] = health.force(1, t_wall)
            self._act_in.applied(k, health.act_live[0] or health.act_live[1])
            y = self._stepper.step_inputs(u)
        else:
            y = self._stepper.step(front, rear)
        if not math.isfinite(float(y.sum())):      # never publish or record a non-finite value
            raise FloatingPointError(f"non-finite outputs at step {k} (t = {k * self.dt:g} s); stepping stopped")
        t_ns = self.stamp_ns(k)        # ROS clock; sim time stays k * dt (the recorded sequence)
        self._stamp_ns = t_ns
        self._k = k
        if k % MATCH_CHECK_STEPS == 0:
            self._pub.refresh_matched()
            if self._polled is not None:
                self._polled.refresh_matched()
        if self._actuated:      # the controller's input first: the loop delay starts here
            self._pub.publish_feedback(t_ns, y)
        for w in self._outs:
            w.put(t_ns, u, y)       # never raises: an output that falls behind is disabled
        if k % self._decim == 0:
            self._pub.publish(t_ns, front, rear, y)
        else:
            self._pub.u_prev = (front, rear)
        if k % self._marker_every == 0:
            self._pub.publish_marker(t_ns)

    def _take_actuators(self, k: int) -> None:
        """The newest actuator messages, taken for step ``k`` (stepping thread)."""
        take, act = self._polled.take, self._act_in
        raw = take(0)
        if raw is not None:
            act.command(raw, k)
        for j in (0, 1):
            raw = take(1 + j)
            if raw is not None:
                act.plain(j, raw)

    # ---- shutdown ------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop stepping (idempotent); waits for the stepping threads."""
        self._stop.set()
        for t in self._threads + ([self._diag_thread] if self._diag_thread is not None else []):
            if t is not threading.current_thread():
                t.join(timeout=5.0)
        for timer in (self._timer, self._clock_timer):
            if timer is not None:
                timer.cancel()
        self.finished.set()

    def close(self) -> RunSummary:
        """Stop, finish the MCAP / rerun files and return the run summary (idempotent)."""
        self.stop()
        if not self._closed:
            self._closed = True
            if self._polled is not None:
                self._polled.destroy()
            if self._executor_scheduling is not None:
                self._executor_scheduling.restore()
            self._meter.end()
            self.error = self.error or self._out.close()
            if self._tap.dropped:
                self.get_logger().warning(f"recording: messages dropped (channel full): {self._tap.drops()}")
        return self.summary()

    def summary(self) -> RunSummary:
        loop = self._loop
        return self._meter.summary(
            self.timing, steps_done=self._k, dt_s=self.dt, rate_hz=self.rate_hz,
            achieved_rate_hz=loop.achieved_rate_hz(self.timing.count) if loop is not None else 0.0,
            thread_cpu_s=loop.thread_cpu_s if loop is not None and self._threads else None,
            has_child=self._out.process is not None, files=self._out.files, error=self.error,
            loop_delay=self._act_in.delay.run().text() if self._act_in is not None else "")


# ----------------------------------------------------------------------------------------
# Entry points
# ----------------------------------------------------------------------------------------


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
    summaries: list[RunSummary] = []

    def finish(node: SimNode) -> int:
        summaries.append(node.close())          # first: stepping stopped, files finished
        print(summaries[0].text(), file=stream, flush=True)
        return 1 if summaries[0].error else 0

    on_progress = (lambda line: print(line, file=stream, flush=True)) if progress else None
    code, _ = run_node(lambda: SimNode(parameter_overrides=P.overrides(overrides), on_progress=on_progress),
                       name=NODE_NAME, args=argv, invalid=(ConfigError, ParamsError),
                       make_executor=lambda n: make_executor(n, n.executor_kind), on_exit=finish)
    return code, (summaries[0] if summaries else None)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``sim`` (``ros2 run flexride_ros sim [--ros-args ...]``)."""
    code, _ = run(sys.argv if args is None else list(args), progress=False, stream=sys.stdout)
    return code


if __name__ == "__main__":
    sys.exit(main())
