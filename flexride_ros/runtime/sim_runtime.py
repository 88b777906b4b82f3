"""The sim node's step cycle, sim time, reset handshake and model hot-swap (ROS-free).

:class:`SimRuntime` holds everything the ``flexride_sim`` node does per step and between
steps that is not ROS: built from the node's parameter values (plain Python values, as
:mod:`.sim_config` takes them), it owns the model, the :class:`~flexride_ros.solver.stepper.
Stepper`, the road feed, the input health and the deadline loop.  Anything ROS is injected:

* ``info`` / ``warn`` / ``error`` (``text``): the node's logger;
* a *sink* (:class:`StepSink`, :meth:`SimRuntime.connect`): the per-step publishing
  (``ros.step_publisher.StepPublisher`` is one);
* ``take(i)`` / ``refresh_inputs()``: the actuator messages the stepping thread reads
  (``ros.polled_inputs.PolledInputs``), actuated models only;
* ``ros_now_ns()`` (:meth:`SimRuntime.begin`): the node's ROS clock, read once at start;
* ``ok()``: False once the node's ROS context has shut down (an error then is a stop).

Step cycle (:meth:`SimRuntime.step`, stepping thread): apply a pending model swap or reset,
sample the road feed, take the actuator forces, step, refuse a non-finite output, then put
``(t_ns, u, y)`` into every output writer and publish through the sink (``body_velocity``
first, the per-step topics every ``publish_decimation`` steps, the marker every
``marker_every`` steps).

Time: step ``k`` is the state at sim time ``k * dt`` (s); its stamp (ns, the node's ROS
clock) is its deadline plus ``ros_offset_ns`` (ROS time - monotonic time, measured at
start), or on sim time (``use_sim_time``) its deadline on ``/clock`` itself.  On sim time
the deadlines follow the latest ``/clock`` taken (:meth:`SimRuntime.on_clock`; times refused
by the :class:`~flexride_ros.runtime.node_tasks.ClockGuard` are counted).

Reset handshake (:meth:`SimRuntime.reset`, any thread but the stepping one): while
stepping, the request is handed to the stepping thread, which applies it before its next
step; the caller waits at most ``max(1 s, 20 dt)``.  Before the start or after the end it
is applied at once.  A reset restarts the stepper at the static equilibrium of its last
input, keeping its time (sim time never jumps back).

Model hot-swap (:meth:`SimRuntime.check_change`, then :meth:`SimRuntime.apply_change`):
a change of solver parameters is validated and its model built off the stepping thread;
the stepping thread installs it before its next step with ``Stepper.set_model`` (physical
state and last input kept, no jump).  A change of the model's size is refused.
"""

from __future__ import annotations

import math
import threading
import time
from fractions import Fraction
from typing import Any, Callable, Collection, Mapping, Protocol

import numpy as np

from ..config.node_params import ConfigError
from ..recording.step_messages import CLOCK_RECEIVED
from ..solver.road import band_note
from ..solver.stepper import Stepper
from . import node_tasks, sim_config
from .actuator_input import ActuatorInput
from .health import InputHealth
from .loop import DeadlineLoop
from .road_feed import RoadFeed, road_source
from .timing import RunMeter, RunSummary, StepTiming

NS_PER_S = 1_000_000_000
#: every this many steps the stepping thread notes which topics have a subscription (only
#: those are published: StepPublisher.refresh_matched)
MATCH_CHECK_STEPS = 16
#: what a reset answers when the stepping thread did not apply it in time
RESET_STALLED = "reset not applied in time (stepping stalled)"
#: the reason a change of ``use_sim_time`` is refused
SIM_TIME_FIXED = (
    "use_sim_time cannot change while the node runs (its steps follow one clock "
    "from the start): restart the node with -p use_sim_time:=..."
)


class StepSink(Protocol):
    """Where the step cycle publishes (stepping thread; stamps in ns on the node's ROS clock,
    road inputs in m, ``y`` the stepper's output buffer)."""

    #: the road input of the last step (m), for the road velocity of ``publish``
    u_prev: tuple[float, float]

    def publish(self, t_ns: int, front: float, rear: float, y: np.ndarray) -> None: ...

    def publish_feedback(self, t_ns: int, y: np.ndarray) -> None: ...

    def publish_marker(self, t_ns: int) -> None: ...

    def refresh_matched(self) -> None: ...


class SimRuntime:
    """One sim node's run (see the module docstring).

    ``values``: every parameter of the sim node (plain values); raises ConfigError (or
    ParamsError) when they give no model the node can step.  Construct, :meth:`connect`,
    then :meth:`begin`; the deadline loop (:attr:`loop`) runs :meth:`step`.

    Read by other threads: :attr:`k` (the last step computed), :attr:`stamp_ns` (its stamp,
    ns on the node's ROS clock), :attr:`stepper` (its outputs), :attr:`timing`.
    """

    def __init__(
        self,
        values: Mapping[str, Any],
        *,
        info: Callable[[str], Any],
        warn: Callable[[str], Any],
        error: Callable[[str], Any],
    ) -> None:
        v = values
        self._info, self._warn, self._error = info, warn, error
        self.rate_hz = int(v["rate_hz"])
        self.dt = 1.0 / self.rate_hz
        #: the step period (ns): an int, or a Fraction when rate_hz does not divide 1e9 (60 Hz:
        #: deadlines and stamps at floor(k * 1e9 / 60) ns, no drift)
        period_ns = Fraction(NS_PER_S, self.rate_hz)
        self.dt_ns = int(period_ns) if period_ns.denominator == 1 else period_ns
        self.params, self.model, self.dm = sim_config.build(v, self.dt, warn)
        wheelbase = float(self.model.wheelbase)
        source = road_source(v, wheelbase)
        why = band_note(source, self.rate_hz)
        if why is not None:
            warn(f"road: {why}")
        self.feed = RoadFeed(
            source,
            dt=self.dt,
            wheelbase=wheelbase,
            speed=float(v["road.speed"]),
            rear_from_front=bool(v["road.rear_from_front"]),
        )
        names = tuple(self.dm.input_names)
        #: the number of model inputs: 2 (front, rear) or 4 (and the two actuator forces)
        self.n_inputs = len(names)
        self.actuated = names[2:] == ("force_front", "force_rear")
        if self.n_inputs not in (2, 4) or (self.n_inputs == 4 and not self.actuated):
            raise ConfigError(f"model inputs {names} are not supported by the node")
        self._u = np.zeros(self.n_inputs)  # the step's inputs (preallocated)
        self._u[0], self._u[1] = self.feed.initial()
        self.health = InputHealth(
            road_topics=v["road.source"] == "topic",
            actuated=self.actuated,
            road_max_m=float(v["road.max_abs"]),
            road_timeout_s=float(v["road.timeout"]),
            force_max_n=float(v["actuators.max_force"]),
            force_timeout_s=float(v["actuators.timeout"]),
            warn=warn,
            info=info,
        )
        self.stepper = Stepper(self.dm, u0=self._u)
        #: the actuator messages (actuated models), read on the stepping thread
        self.act_in = (
            ActuatorInput(self.health, self.stamp_of, self.rate_hz, self.health.warn_throttled)
            if self.actuated
            else None
        )
        self.marker_every = max(1, int(round(self.rate_hz / float(v["marker.rate_hz"]))))
        self.decimation = int(v["publish_decimation"])
        dur = float(v["duration"])
        #: the last step of the run (0: until stopped)
        self.n_steps = int(round(dur * self.rate_hz)) if dur > 0 else 0
        self.timing = StepTiming(
            round(self.dt_ns), window=int(self.rate_hz * float(v["diagnostics.period"])) + 1
        )
        self.stop = threading.Event()
        self.finished = threading.Event()
        self.meter = RunMeter()
        #: why stepping stopped ("" while it has not failed)
        self.error = ""
        self.k = 0  # the last step computed
        self.stamp_ns = 0  # its stamp on the node's ROS clock (ns)
        self.ros_offset_ns = 0  # ROS time - monotonic time (wall/ROS clock), set at start
        self.sim_time = False  # stepping on /clock (use_sim_time), set at start
        self.clock_ns = 0  # the latest /clock time taken (ns; use_sim_time)
        self.clock_refused = 0  # /clock times refused (ClockGuard)
        self.clock_guard = node_tasks.ClockGuard()
        self.loop: DeadlineLoop | None = None
        self.reset_message = ""
        self._clock_send: Callable[[str, int, bytes], Any] | None = None
        self._candidate: tuple[Any, Any] | None = None  # (model, dm) of a change accepted
        self._pending_dm = None  # set by apply_change, installed by the stepping thread
        self._reset_req: threading.Event | None = None
        self._lock = threading.Lock()
        self._step0_due = False  # step 0 recorded, still to be published (wall time)
        self._sink: Any = None
        self._writers: tuple[Any, ...] = ()
        self._take: Callable[[int], bytes | None] | None = None
        self._refresh_inputs: Callable[[], Any] | None = None
        self._ok: Callable[[], bool] = lambda: True

    # ---- wiring --------------------------------------------------------------------------
    def connect(
        self,
        sink: StepSink,
        *,
        take: Callable[[int], bytes | None] | None = None,
        refresh_inputs: Callable[[], Any] | None = None,
        child_cpu_s: Callable[[], float] | None = None,
        ok: Callable[[], bool] | None = None,
    ) -> None:
        """The sink the steps publish to; ``take(i)``: the newest serialized message of
        actuator input ``i`` (0 ``actuator/command``, 1 ``actuator/front``, 2 ``actuator/rear``)
        or None, and ``refresh_inputs()`` (both needed for actuated models);
        ``child_cpu_s()``: the CPU (s) of the output child process, for the run's meter;
        ``ok()``: False once the node is shutting down."""
        self._sink = sink
        sink.u_prev = (float(self._u[0]), float(self._u[1]))
        self._take, self._refresh_inputs = take, refresh_inputs
        if child_cpu_s is not None:
            self.meter = RunMeter(child_cpu_s)
        if ok is not None:
            self._ok = ok

    @property
    def started(self) -> bool:
        """True once :meth:`begin` made the deadline loop."""
        return self.loop is not None

    def begin(
        self,
        *,
        sim_time: bool,
        ros_now_ns: Callable[[], int],
        writers: Collection[Any],
        put_first: Callable[[int], Any],
        wakers: int = 1,
        step: Callable[[int], Any] | None = None,
        clock_send: Callable[[str, int, bytes], Any] | None = None,
    ) -> DeadlineLoop:
        """Make the deadline loop; step 0 (the initial state) is handed to ``put_first(t_ns)``.

        Wall time: the first deadline is two periods from now, the stamps are the deadlines
        plus ROS time - monotonic time (``ros_now_ns()`` read once).  ``sim_time``: the
        deadlines are on ``/clock`` from the latest time taken (:attr:`clock_ns`); step 0 is
        published now, and every ``/clock`` taken is handed to ``clock_send`` (the
        recording's, or None).  ``writers``: each step's ``put(t_ns, u, y)``; ``wakers``:
        the stepping threads that will call :meth:`DeadlineLoop.run_waker`; ``step``: what
        the loop runs (default :meth:`step`).  The caller starts the loop's threads or
        timer (on sim time: :meth:`on_clock` runs it)."""
        self.sim_time = bool(sim_time)
        self._writers = tuple(writers)
        step = self.step if step is None else step
        if self.sim_time:  # deadlines on /clock: step k due at the first /clock time + k dt
            loop = DeadlineLoop(
                self.dt_ns,
                self.clock_ns,
                step,
                timing=self.timing,
                n_end=self.n_steps,
                stop=self.stop,
                finished=self.finished,
                on_error=self.step_failed,
                now_ns=lambda: self.clock_ns,
            )
        else:
            m0 = time.monotonic_ns()
            ros_ns = ros_now_ns()
            self.ros_offset_ns = ros_ns - (m0 + time.monotonic_ns()) // 2
            loop = DeadlineLoop(
                self.dt_ns,
                time.monotonic_ns() + 2 * round(self.dt_ns),
                step,
                timing=self.timing,
                n_end=self.n_steps,
                stop=self.stop,
                finished=self.finished,
                on_error=self.step_failed,
                wakers=wakers,
            )
        self.loop = loop
        self.stamp_ns = loop.deadline_ns(0) + self.ros_offset_ns
        put_first(self.stamp_ns)
        # step 0 (the initial state) goes on the wire as it is recorded, stamped its deadline,
        # and not before it: on sim time now (its deadline is the /clock time received), on
        # wall time just before step 1 (its deadline is two periods ahead)
        self._step0_due = True
        if self.sim_time:
            self._publish_step0()
            self._clock_send = clock_send
        return loop

    def stamp_of(self, k: int) -> int:
        """Stamp of step ``k`` on the node's ROS clock (ns): its deadline, in wall/ROS time, or
        on ``/clock`` when the node runs on sim time (``use_sim_time``)."""
        return self.loop.deadline_ns(k) + self.ros_offset_ns

    # ---- road topics (executor thread) ----------------------------------------------------
    def on_road(self, j: int, value: float, rx: int | None) -> None:
        """road/front (j = 0) or road/rear (j = 1) ``value`` received at ``rx`` (ns, None:
        unknown): validated by the input health, then held by the road feed."""
        feed = self.feed
        held = feed.topic_front if j == 0 else feed.topic_rear
        if self.health.accept_road(j, value, held, rx):
            if j == 0:
                feed.topic_front = value
            else:
                feed.topic_rear = value

    # ---- sim time (executor thread) -------------------------------------------------------
    def on_clock(self, t_ns: int, raw: bytes = b"") -> None:
        """A ``/clock`` time ``t_ns`` (ns; ``raw``: its serialized message): the latest sim
        time, then every step it made due.  A time the clock guard refuses is ignored (the
        ROS clock's own subscription counts it: :meth:`refuse_clock`)."""
        if self.clock_guard.why(t_ns // NS_PER_S, t_ns % NS_PER_S) is not None:
            return
        if t_ns > self.clock_ns:
            self.clock_ns = t_ns
        loop = self.loop
        if loop is not None and self._clock_send is not None:
            self._clock_send(CLOCK_RECEIVED, t_ns, bytes(raw))  # recorded at its own time
        if loop is not None and self.sim_time:
            loop.run_due()

    def refuse_clock(self, sec: int, nanosec: int, why: str) -> None:
        """A /clock from some participant that the node does not take: dropped, counted."""
        self.clock_refused += 1
        self.health.warn_throttled(
            "clock" if sec < 0 else "clock_jump",
            f"/clock: ignoring {sec}.{nanosec:09d} s ({why}); {self.clock_refused} ignored so far",
        )

    # ---- reset (executor thread) ----------------------------------------------------------
    def reset(self) -> tuple[bool, str]:
        """Back to static equilibrium for the current road input: ``(applied, message)``."""
        if self.started and not self.finished.is_set():
            ev = threading.Event()
            with self._lock:
                self._reset_req = ev
            ok = ev.wait(timeout=max(1.0, 20 * self.dt))
        else:
            self._apply_reset()
            ok = True
        return ok, (self.reset_message if ok else RESET_STALLED)

    def _apply_reset(self) -> None:
        st = self.stepper
        u = st.last_input
        st.reset(u0=u, t0=st.time_s)
        self._sink.u_prev = (float(u[0]), float(u[1]))
        self.reset_message = (
            f"reset to static equilibrium at t = {self.k * self.dt:.6f} s "
            f"(step {self.k}), road front {u[0]:+.6f} m, rear {u[1]:+.6f} m"
        )
        self._info(self.reset_message)

    # ---- parameter changes (executor thread) ----------------------------------------------
    def check_change(
        self, candidate: Mapping[str, Any], changed: Collection[str]
    ) -> tuple[list[str], list[str]]:
        """``(reasons, warnings)`` of a parameter change: ``candidate`` = every value after
        it, ``changed`` = the names it sets.  Reasons: it is refused.  When it changes solver
        parameters the new model is built here (its build warnings returned) and kept for
        :meth:`apply_change`."""
        reasons = sim_config.validate(candidate)
        if "use_sim_time" in changed:
            reasons.append(SIM_TIME_FIXED)
        warnings: list[str] = []
        if not reasons and any(n in sim_config.SOLVER_NAMES for n in changed):
            try:
                self._candidate = sim_config.rebuild(
                    candidate,
                    self.dt,
                    self.dm,
                    self.model.params.model.flexible_modes,
                    warnings.append,
                )
            except ValueError as e:
                reasons.append(str(e))
        return reasons, warnings

    def apply_change(self, values: Mapping[str, Any], changed: Collection[str]) -> None:
        """Apply an accepted change (``values``: every value now): the model built by
        :meth:`check_change` is installed before the next step; road speed and input limits
        change at once."""
        solver_changed = set(changed) & sim_config.SOLVER_NAMES
        if solver_changed and self._candidate is not None:
            (self.model, dm), self._candidate = self._candidate, None
            with self._lock:
                self._pending_dm = dm  # the stepping thread calls Stepper.set_model
            self._info(f"re-discretizing for {', '.join(sorted(solver_changed))}")
        node_tasks.apply_input_settings(values, changed, self.feed, self.health)

    def _take_requests(self) -> None:
        """A model swap, then a reset, handed over by the executor (stepping thread)."""
        with self._lock:
            dm, self._pending_dm = self._pending_dm, None
            ev, self._reset_req = self._reset_req, None
        if dm is not None:
            self.stepper.set_model(dm)
            self.dm = dm
        if ev is not None:
            self._apply_reset()
            ev.set()

    # ---- stepping (stepping thread) -------------------------------------------------------
    def _publish_step0(self) -> None:
        self._step0_due = False
        u0, t0 = self.stepper.last_input, self.loop.deadline_ns(0) + self.ros_offset_ns
        self._sink.publish(t0, float(u0[0]), float(u0[1]), self.stepper.outputs)
        self._sink.publish_marker(t0)

    def step(self, k: int) -> None:
        """One step to sim time ``k dt``: sample, step, record, publish (stepping thread)."""
        if self._step0_due:
            self._publish_step0()
        if self._pending_dm is not None or self._reset_req is not None:
            self._take_requests()
        front, rear = self.feed.sample(k)
        u = self._u
        u[0] = front
        u[1] = rear
        if self.actuated:
            self._take_actuators(k)
            # force freshness is on the monotonic clock: the step's deadline, or now on sim time
            t_wall = time.monotonic_ns() if self.sim_time else self.loop.deadline_ns(k)
            health = self.health
            u[2] = health.force(0, t_wall)
            u[3] = health.force(1, t_wall)
            self.act_in.applied(k, health.act_live[0] or health.act_live[1])
            y = self.stepper.step_inputs(u)
        else:
            y = self.stepper.step(front, rear)
        if not math.isfinite(float(y.sum())):  # never publish or record a non-finite value
            raise FloatingPointError(
                f"non-finite outputs at step {k} (t = {k * self.dt:g} s); stepping stopped"
            )
        # ROS clock; sim time stays k * dt (the recorded sequence)
        t_ns = self.loop.deadline_ns(k) + self.ros_offset_ns
        self.stamp_ns = t_ns
        self.k = k
        sink = self._sink
        if k % MATCH_CHECK_STEPS == 0:
            sink.refresh_matched()
            if self._refresh_inputs is not None:
                self._refresh_inputs()
        if self.actuated:  # the controller's input first: the loop delay starts here
            sink.publish_feedback(t_ns, y)
        for w in self._writers:
            w.put(t_ns, u, y)  # never raises: an output that falls behind is disabled
        if k % self.decimation == 0:
            sink.publish(t_ns, front, rear, y)
        else:
            sink.u_prev = (front, rear)
        if k % self.marker_every == 0:
            sink.publish_marker(t_ns)

    def _take_actuators(self, k: int) -> None:
        """The newest actuator messages, taken for step ``k`` (stepping thread)."""
        take, act = self._take, self.act_in
        raw = take(0)
        if raw is not None:
            act.command(raw, k)
        for j in (0, 1):
            raw = take(1 + j)
            if raw is not None:
                act.plain(j, raw)

    def step_failed(self, e: Exception) -> None:
        """The deadline loop's ``on_error``: the error is kept and logged, unless the node is
        stopping (SIGINT/SIGTERM shut the context down under a publish: a normal stop)."""
        if self.stop.is_set() or not self._ok():
            return
        self.error = f"{type(e).__name__}: {e}"
        self._error(f"stepping stopped: {self.error}")

    # ---- the end ---------------------------------------------------------------------------
    def summary(self, *, threads: bool, has_child: bool, files: Any) -> RunSummary:
        """The run summary so far, with :attr:`error` (``threads``: the loop ran on stepping
        threads, whose CPU it reports; ``has_child``: an output child process; ``files``: the
        files written)."""
        loop = self.loop
        return self.meter.summary(
            self.timing,
            steps_done=self.k,
            dt_s=self.dt,
            rate_hz=self.rate_hz,
            achieved_rate_hz=loop.achieved_rate_hz(self.timing.count) if loop is not None else 0.0,
            thread_cpu_s=loop.thread_cpu_s if loop is not None and threads else None,
            has_child=has_child,
            files=files,
            error=self.error,
            loop_delay=self.act_in.delay.run().text() if self.act_in is not None else "",
        )
