"""``flexride_sim``: the real-time flexible half-car ride model as a ROS 2 node.

A thin shell over :mod:`flexride_ros.runtime`: it declares parameters, converts messages and
wires.

Topics (relative names, remappable; SI units; pitch positive nose-down = REP 103):

=====================  ===============================  ===========================================
name                   type                             content
=====================  ===============================  ===========================================
road/front, road/rear  std_msgs/Float64 (subscribed,    road elevation under the front/rear spring
                       sensor-data QoS)                 (m, up positive); last sample held
bounce                 std_msgs/Float64                 CG bounce (w(0)+w(L))/2 (m)
pitch                  std_msgs/Float64                 pitch (w(L)-w(0))/L (rad)
deflection             std_msgs/Float64MultiArray       v(x) at ``output.stations`` (m), dim
                                                        "station"
state                  sensor_msgs/JointState           bounce, pitch, eta_1..: positions,
                                                        velocities
body_acceleration      std_msgs/Float64MultiArray       w_tt at [cg, seat_0..] (m/s^2), dim "point"
road/used              sensor_msgs/JointState           front, rear inputs the step used (m, m/s)
beam_marker            visualization_msgs/Marker        LINE_STRIP, deflection x
                                                        marker.exaggeration
comfort                std_msgs/Float64MultiArray       running ISO 2631-1 Wk metrics of accel_cg
                                                        since the start, dim label "a_w,mtvv,vdv"
                                                        size 3: a_w, MTVV (1 s) in m/s^2, VDV in
                                                        m/s^1.75; at comfort.rate_hz (0 = off)
/diagnostics           diagnostic_msgs/DiagnosticArray  step timing: rate, lateness, overruns, CPU;
                                                        input health, recording state, comfort
/clock                 rosgraph_msgs/Clock              the step stamps (publish_clock; see Time)
=====================  ===============================  ===========================================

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
after ``actuators.timeout`` s without a message.  While a stamped command is in force each
step has a *loop delay*: the step minus the step whose ``body_velocity`` that command
answers (1 step for a controller that answers every state within one period); its median,
p99 and max are in /diagnostics (``loop_delay_steps_*``, per window) and in the summary line
(whole run) (:mod:`flexride_ros.runtime.actuator_input`).

The MCAP recording then also holds ``actuator/front``, ``actuator/rear``: the forces each step
used, and ``body_velocity``.

Recording (``record.path``, ``record.topics``; default every topic above): the per-step
topics from the ring rows of the output child; ``beam_marker``, ``comfort`` and
``/diagnostics`` as the CDR bytes published, ``log_time`` = the stamp of the latest step
(:mod:`flexride_ros.runtime.message_tap`; drops, never a wait: ``record_messages_dropped``
in /diagnostics), and this node's own ``/rosout`` and ``/parameter_events`` messages
(:mod:`flexride_ros.ros.own_topics`).

Input policy (documented contract; ``tests/ros/test_node_faults.py`` checks it):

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
  alive (``road_<side>_queue_max_ms`` reports that backlog; tests/ros/test_flood.py).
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
node logs "use_sim_time: waiting for /clock", takes the first ``/clock`` time as
``t_start``, and runs step ``k`` once a ``/clock`` at or past ``t_start + t_k`` has arrived,
stamped ``t_start + t_k`` (so no step is stamped 0 and a ``/clock`` coarser than dt still
gives one stamp per step; a paused ``/clock`` pauses stepping; lateness is then in sim
time).  The sim time of a recorded step is its message ``sequence`` / ``rate_hz``
(``flexride.recording`` metadata). Every step uses the nominal dt. *Lateness* is the time
from a step's deadline to the end of its work (inputs sampled, stepped, recorded,
published); a step whose lateness exceeds one period is an *overrun* (it finished after the
next step was due). Overruns are counted and reported (diagnostics, summary); late steps are
still all computed, with the nominal dt, so the sim catches up and sim time stays locked to
wall time.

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

The run itself is ROS-free, in :mod:`flexride_ros.runtime`: the step cycle, sim time, the
reset handshake and the model hot-swap in :class:`~flexride_ros.runtime.sim_runtime.SimRuntime`,
the /diagnostics values and the progress line in
:class:`~flexride_ros.runtime.diagnostics.DiagnosticsReporter`, and the road feed, deadline
loop, timing, real-time settings, input health, outputs and parameter validation they use;
this module declares the parameters, converts messages (``diagnostic_msgs``, ``/clock``,
``std_srvs/Trigger``, the per-step topics) and wires them.
"""

from __future__ import annotations

import functools
import sys
import threading
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from ..config.node_params import ConfigError
from ..recording.step_messages import CLOCK_RECEIVED
from ..runtime import health, node_tasks, realtime, sim_config
from ..runtime.diagnostics import DiagnosticsReporter
from ..runtime.message_tap import MessageTap
from ..runtime.outputs import NodeOutputs, selected_record_topics
from ..runtime.sim_runtime import SimRuntime
from ..runtime.timing import RunSummary
from ..solver.comfort import low_rate_reason
from ..solver.params import ParamsError
from . import messages, parameters
from .checked_parameters import CheckedParameters
from .node_main import (
    guard_clock_subscription,
    make_executor,
    params_file_paths,
    run_node,
    with_message_info,
)
from .own_topics import OwnTopics
from .polled_inputs import PolledInputs
from .step_publisher import RecordedPublisher, StepPublisher

NODE_NAME = "flexride_sim"
#: ``comfort`` Float64MultiArray: dim[0].label (the order of the three values)
COMFORT_LABEL = "a_w,mtvv,vdv"
#: the actuator topics the stepping thread reads (PolledInputs order: ActuatorInput's)
ACTUATOR_INPUTS = (
    ("actuator/command", JointState),
    ("actuator/front", Float64),
    ("actuator/rear", Float64),
)
#: minimum period of repeated warnings of one kind (s)
WARN_THROTTLE_S = health.WARN_THROTTLE_S


def _start_line(v: Mapping[str, Any], rt: SimRuntime) -> str:
    """The node's one start-up line: model, rate, road, scheduler, outputs."""
    return (
        f"{v['model.type']} model{sim_config.modes_note(v, rt.model)}, "
        f"{rt.model.system.n_dof} DOF, {rt.rate_hz} Hz, road {v['road.source']} at "
        f"{v['road.speed']:g} m/s, scheduler {v['scheduler']}, "
        f"record {v['record.path'] or 'off'}, rerun {v['rerun.mode']}"
    )


def _stepping_cpus(v: Mapping[str, Any], info: Callable[[str], Any]) -> list[int | None]:
    """The CPU of each stepping thread (``scheduler`` thread; [None]: one, unpinned)."""
    cpus = realtime.stepping_cpus(int(v["realtime.wakers"]))
    if int(v["realtime.wakers"]) > 1 and cpus == [None]:
        info(
            f"realtime.wakers: {v['realtime.wakers']} requested, 1 CPU available; "
            "one stepping thread"
        )
    return cpus


def _plain(table: Mapping[str, Any], params: list[Parameter]) -> dict[str, Any]:
    """``{name: plain value}`` of ``params``, typed as declared in ``table``."""
    return {
        p.name: parameters.plain(p.value, table[p.name].kind) if p.name in table else p.value
        for p in params
    }


def _on_road(rt: SimRuntime, j: int, msg: Float64, info: Mapping[str, Any] | None) -> None:
    """road/front (j = 0) or road/rear (j = 1): validate, then hold (policy: module doc);
    freshness counts from the message's receive time (``info``)."""
    rx = None if info is None else info.get("received_timestamp")
    rt.on_road(j, msg.data, rx)


def _input_subscriptions(
    node: SimNode, road_topic: bool
) -> tuple[list[tuple[str, Any]], PolledInputs | None]:
    """The road (``road_topic``) and actuator (actuated model: polled by the stepping thread
    at each step, not the executor) subscriptions of ``node``: ``(label, subscription)`` of
    each, and the polled inputs (None: none)."""
    subs: list[tuple[str, Any]] = []
    if road_topic:
        for j, side in enumerate(("front", "rear")):
            sub = node.create_subscription(
                Float64,
                f"road/{side}",
                with_message_info(functools.partial(_on_road, node.runtime, j)),
                qos_profile_sensor_data,
            )
            subs.append((f"road/{side}", sub))
    polled = None
    if node.runtime.actuated:
        polled = PolledInputs(node, ACTUATOR_INPUTS)
        for (name, _), sub in zip(ACTUATOR_INPUTS, polled.subscriptions):
            subs.append((name, sub))
    return subs, polled


def _publisher_counts(node: Node, subs: Sequence[tuple[str, Any]]) -> list[tuple[str, int]]:
    """``(label, publisher count)`` of each watched input topic (diagnostics thread)."""
    publishers = []
    for label, sub in subs:
        try:
            publishers.append((label, node.count_publishers(sub.topic_name)))
        except Exception:  # graph query failed (shutdown): skip this round
            continue
    return publishers


def _record_topics(node: SimNode) -> dict[str, tuple[str, Any]]:
    """The topics a recording of ``node`` may hold; ConfigError for a record.topics name it
    lacks (exit 2)."""
    others = (node._p_diag, node._p_comfort)
    topics = {
        **node._pub.record_topics(node, node.runtime.actuated, others),
        **node._own.record_topics(),
    }
    if node.get_clock().ros_time_is_active:  # the /clock it steps on, as received
        topics[CLOCK_RECEIVED] = (node.resolve_topic_name("/clock"), None)  # remapped too
    try:
        if node._values.get("record.path"):  # what is not recorded is not checked
            selected_record_topics(node._values, topics)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return topics


class SimNode(CheckedParameters, Node):
    """The ``flexride_sim`` node (see the module docstring).

    Construct, then :meth:`start`; spin an executor until :attr:`finished` or shutdown;
    then :meth:`stop` and :meth:`close`.  ``on_progress(line)`` is called every
    ``diagnostics.period`` with a one-line status (for the CLI's progress output).  The
    run itself (stepping, sim time, reset, model swap) is :attr:`runtime`, a
    :class:`~flexride_ros.runtime.sim_runtime.SimRuntime`; its reports are a
    :class:`~flexride_ros.runtime.diagnostics.DiagnosticsReporter`.
    """

    def __init__(
        self,
        *,
        parameter_overrides: Sequence[Parameter] | None = None,
        on_progress: Callable[[str], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(NODE_NAME, parameter_overrides=list(parameter_overrides or []), **kwargs)
        self._own = OwnTopics(self)  # /parameter_events subscribed before declaring
        self._table = {d.name: d for d in parameters.sim_decls()}
        self._values: dict[str, Any] = parameters.declare(self, self._table.values())
        v, log = self._values, self.get_logger()
        reasons = sim_config.validate(v, params_file_paths()) or sim_config.output_paths(v)
        if reasons:
            raise ConfigError("; ".join(reasons))
        if on_progress is None and v["progress"]:
            on_progress = functools.partial(print, file=sys.stderr, flush=True)
        #: which rclpy executor :func:`run` spins this node with (``executor`` parameter)
        self.executor_kind = str(v["executor"])
        self.runtime = rt = SimRuntime(v, info=log.info, warn=log.warning, error=log.error)
        guard_clock_subscription(self, rt.refuse_clock, rt.clock_guard.why)
        self.rate_hz, self.dt, self.finished = rt.rate_hz, rt.dt, rt.finished
        #: the deadline loop's step (looked up when stepping starts)
        self._step = rt.step
        self._pub = StepPublisher(
            self, rt.model, rt.dm, v, rate_hz=rt.rate_hz, actuated=rt.actuated, stepper=rt.stepper
        )
        if bool(v["publish_clock"]) and self.get_clock().ros_time_is_active:
            raise ConfigError(
                "publish_clock = true with use_sim_time = true: the node would stamp "
                "its steps with the /clock it publishes itself"
            )
        self._make_interfaces(v)
        self._out = NodeOutputs(
            v,
            rt.model,
            rt.dm,
            n_inputs=rt.n_inputs,
            actuated=rt.actuated,
            rate_hz=rt.rate_hz,
            comfort=self._p_comfort is not None,
            log_error=log.error,
            log_warning=log.warning,
            record_topics=_record_topics(self),
        ).open()
        polled = self._polled
        rt.connect(
            self._pub,
            take=polled.take if polled else None,
            refresh_inputs=polled.refresh_matched if polled else None,
            child_cpu_s=self._out.child_cpu_s,
            ok=self.context.ok,
        )
        # beam_marker, comfort, /diagnostics as published, into the recording
        self._tap = MessageTap(self._out).attach(self._pub.marker, self._p_diag, self._p_comfort)
        self._own.attach(self._tap.sender, lambda: rt.stamp_ns)
        if self._out.child_meters_comfort:  # the child meters; the executor publishes its snapshot
            self.create_timer(1.0 / float(v["comfort.rate_hz"]), self._publish_comfort)
        self._diag = DiagnosticsReporter(
            rt,
            self._out,
            self._tap,
            period_s=float(v["diagnostics.period"]),
            publishers=functools.partial(_publisher_counts, self, self._input_subs),
            publish=self._publish_diagnostics,
            progress=on_progress,
            i_bounce=self._pub.i_bounce,
            error=log.error,
            ok=self.context.ok,
        )
        self._clock_sub = None
        self._threads: list[threading.Thread] = []
        self._timer = self._clock_timer = None
        self._started = False
        self._closed = False
        #: the executor thread's scheduling before FIFO (given back in close())
        self._executor_scheduling: realtime.ThreadScheduling | None = None

        self.context.on_shutdown(rt.stop.set)
        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        log.info(_start_line(v, rt))

    @property
    def _k(self) -> int:
        """The last step computed (0 before the first)."""
        return self.runtime.k

    def _make_interfaces(self, v: Mapping[str, Any]) -> None:
        q = 10
        self._p_diag = RecordedPublisher(
            self.create_publisher(DiagnosticArray, "/diagnostics", q), "/diagnostics"
        )
        #: (label, subscription) of each input topic, watched by diagnostics
        self._input_subs, self._polled = _input_subscriptions(self, v["road.source"] == "topic")
        comfort_on = float(v["comfort.rate_hz"]) > 0
        low_rate = low_rate_reason("Wk", float(self.rate_hz)) if comfort_on else None
        if low_rate is not None:  # no topic, no meter (child or in-process): said once
            self.get_logger().warning(f"comfort: off at rate_hz = {self.rate_hz}: {low_rate}")
        self._p_comfort = (
            RecordedPublisher(self.create_publisher(Float64MultiArray, "comfort", q), "comfort")
            if comfort_on and low_rate is None
            else None
        )
        self._c_comfort = messages.MultiArrayCdr(COMFORT_LABEL, 3)
        self.create_service(Trigger, "reset", self._on_reset)

    # ---- parameters (executor thread) ----------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a parameter change (runs before the change is stored)."""
        changed = _plain(self._table, params)
        reasons, warnings = self.runtime.check_change({**self._values, **changed}, changed)
        if reasons:
            reason = "; ".join(reasons)
            self.get_logger().warning(f"rejected parameter change: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        for w in warnings:  # build warnings of an accepted change: logged, in its reason
            self.get_logger().warning(w)
        # rclpy drops the reason of a successful callback result: CheckedParameters returns it
        self._accepted_note = "; ".join(f"accepted with a warning: {w}" for w in warnings)
        return SetParametersResult(successful=True, reason=self._accepted_note)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply an accepted change (speed, damping, structural damping, marker, limits)."""
        changed = _plain(self._table, params)
        self._values.update(changed)
        v = self._values
        self.runtime.apply_change(v, changed.keys())
        if "marker.exaggeration" in changed:
            self._pub.exaggeration = float(v["marker.exaggeration"])
        if "marker.frame_id" in changed:
            self._pub.set_frame_id(str(v["marker.frame_id"]))

    # ---- callbacks (executor thread) -----------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        ok, message = self.runtime.reset()
        response.success = bool(ok)
        response.message = message
        return response

    def _publish_comfort(self) -> None:
        vals = self._out.comfort_now()
        if vals is not None and "comfort" not in self._out.errors:
            self._p_comfort.publish(self._c_comfort.encode(np.array(vals)), self.runtime.stamp_ns)

    def _publish_diagnostics(self, stamp: int, level: int, msg: str, vals: dict[str, Any]) -> None:
        name = self.get_fully_qualified_name()
        diag = messages.diagnostic_array(
            stamp, "flexride_sim: stepping", name, bytes([level]), msg, vals
        )
        self._p_diag.publish(diag, stamp)

    def _on_clock(self, raw: bytes) -> None:
        """A ``/clock`` message (serialized; use_sim_time): the latest sim time, then every step
        it made due."""
        self.runtime.on_clock(messages.clock_ns(raw), raw)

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
                Clock,
                "/clock",
                self._on_clock,
                QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
                raw=True,
            )
        wait = node_tasks.ClockStart(lambda: self.runtime.clock_ns, self._start_stepping)
        if self._clock_timer is None and not wait.poll():
            self.get_logger().info("use_sim_time: waiting for /clock")
            self._clock_timer = self.create_timer(
                0.005,
                lambda: wait.poll() and self._clock_timer.cancel(),
                clock=RosClock(clock_type=ClockType.STEADY_TIME),
            )

    def _start_stepping(self) -> None:
        rt = self.runtime
        if self._started or rt.stop.is_set():
            return
        self._started = True
        v, log = self._values, self.get_logger()
        prio = int(v["realtime.priority"])
        self._fifo = node_tasks.FifoRequest(log.warning)
        on_worker = (
            (lambda: self._fifo.apply(prio - 2, "output thread")) if prio > 2 else None
        )  # below the executor
        if v["realtime.lock_memory"]:
            node_tasks.lock_memory(log.info, log.warning)
        rt.meter.start()
        thread = v["scheduler"] == "thread"
        cpus = _stepping_cpus(v, log.info) if thread else [None]
        # the start-up work first (the output worker, a full collection: 30-90 ms here), then
        # the first deadline: fixed before them, they made the first 30-100 steps late
        comfort = self._p_comfort
        self._out.start(
            rt.stepper.last_input,
            rt.stepper.outputs,
            (lambda vals: comfort.publish(self._c_comfort.encode(vals), rt.stamp_ns))
            if comfort is not None
            else None,
            on_worker,
            t0_ns=None,
        )
        realtime.freeze_gc()
        sim_time = self.get_clock().ros_time_is_active
        loop = rt.begin(
            sim_time=sim_time,
            ros_now_ns=lambda: self.get_clock().now().nanoseconds,
            writers=self._out.writers,
            put_first=self._out.put_first,
            wakers=len(cpus),
            step=self._step,
            clock_send=self._tap.sender(CLOCK_RECEIVED),
        )
        self._diag.start()
        if sim_time:
            loop.run_due()  # whatever the latest /clock already made due
        elif thread:
            if prio > 1:
                # a preempted normal-priority GIL holder would stall the FIFO stepping thread
                # (priority inversion): the executor thread runs FIFO one level below it
                self._executor_scheduling = realtime.ThreadScheduling()  # given back in close()
                self._fifo.apply(prio - 1, "executor thread")
            self._threads = [
                threading.Thread(
                    target=self._thread_main, args=(i, c), daemon=True, name=f"flexride-step{i}"
                )
                for i, c in enumerate(cpus)
            ]
            for t in self._threads:
                t.start()
        else:
            self._timer = self.create_timer(int(v["timer.substeps"]) * self.dt, loop.run_due)

    def _thread_main(self, index: int, cpu: int | None) -> None:
        """Stepping thread ``index``: real-time settings, then the deadline loop's waker."""
        node_tasks.realtime_thread(
            int(self._values["realtime.priority"]), cpu, self._fifo, self.get_logger().warning
        )
        delay = int(round(index * float(self._values["realtime.backup_delay"]) * 1e9))
        self.runtime.loop.run_waker(index, delay)

    # ---- shutdown ------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop stepping (idempotent); waits for the stepping threads."""
        self.runtime.stop.set()
        diag = self._diag.thread
        for t in self._threads + ([diag] if diag is not None else []):
            if t is not threading.current_thread():
                t.join(timeout=5.0)
        for timer in (self._timer, self._clock_timer):
            if timer is not None:
                timer.cancel()
        self.finished.set()

    def close(self) -> RunSummary:
        """Stop, finish the MCAP / rerun files and return the run summary (idempotent)."""
        self.stop()
        rt = self.runtime
        if not self._closed:
            self._closed = True
            if self._polled is not None:
                self._polled.destroy()
            if self._executor_scheduling is not None:
                self._executor_scheduling.restore()
            rt.meter.end()
            rt.error = rt.error or self._out.close()
            if self._tap.dropped:
                self.get_logger().warning(
                    f"recording: messages dropped (channel full): {self._tap.drops()}"
                )
        return self.summary()

    def summary(self) -> RunSummary:
        return self.runtime.summary(
            threads=bool(self._threads),
            has_child=self._out.process is not None,
            files=self._out.files,
        )


# ----------------------------------------------------------------------------------------
# Entry points
# ----------------------------------------------------------------------------------------


def run(
    argv: Sequence[str] | None = None,
    *,
    overrides: Mapping[str, Any] | None = None,
    progress: bool = True,
    stream=None,
) -> tuple[int, RunSummary | None]:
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
        summaries.append(node.close())  # first: stepping stopped, files finished
        print(summaries[0].text(), file=stream, flush=True)
        return 1 if summaries[0].error else 0

    on_progress = (lambda line: print(line, file=stream, flush=True)) if progress else None
    code, _ = run_node(
        lambda: SimNode(
            parameter_overrides=parameters.overrides(overrides), on_progress=on_progress
        ),
        name=NODE_NAME,
        args=argv,
        invalid=(ConfigError, ParamsError),
        make_executor=lambda n: make_executor(n, n.executor_kind),
        on_exit=finish,
    )
    return code, (summaries[0] if summaries else None)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``sim`` (``ros2 run flexride_ros sim [--ros-args ...]``)."""
    code, _ = run(sys.argv if args is None else list(args), progress=False, stream=sys.stdout)
    return code


if __name__ == "__main__":
    sys.exit(main())
