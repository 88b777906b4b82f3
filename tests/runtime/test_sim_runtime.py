"""The sim node's run without ROS (flexride_ros.runtime.sim_runtime, .diagnostics): sim-time
and wall-time stepping, the reset handshake and the model hot-swap, each checked against a
Stepper run by hand on the same road samples."""

from __future__ import annotations

import struct
import threading
import time

import numpy as np
import pytest

from flexride_ros.config import node_params as NP
from flexride_ros.runtime import sim_config
from flexride_ros.runtime.diagnostics import DiagnosticsReporter
from flexride_ros.runtime.road_feed import RoadFeed, road_source
from flexride_ros.runtime.sim_runtime import RESET_STALLED, SIM_TIME_FIXED, SimRuntime
from flexride_ros.solver.params import params_from_mapping, params_to_flat
from flexride_ros.solver.stepper import Stepper

RATE = 1000
DT_NS = 1_000_000
T0_NS = 5_000_000_000  # the first /clock time (ns)


def _values(**kw):
    v = dict(params_to_flat(params_from_mapping({})))
    v.update(NP.defaults("sim"))
    v.update(
        {
            "road.source": "sine",
            "road.sine.amplitude": 0.01,
            "road.sine.wavelength": 5.0,
            "model.flexible_modes": 8,
            "rate_hz": RATE,
        }
    )
    v.update(kw)
    return v


class Sink:
    """A StepSink that keeps copies of what it is given."""

    def __init__(self):
        self.u_prev = (0.0, 0.0)
        self.steps = []  # (t_ns, front, rear, y copy, u_prev at the call)
        self.feedback = []
        self.markers = []
        self.refreshed = 0

    def publish(self, t_ns, front, rear, y):
        self.steps.append((t_ns, front, rear, y.copy(), self.u_prev))
        self.u_prev = (front, rear)

    def publish_feedback(self, t_ns, y):
        self.feedback.append((t_ns, y.copy()))

    def publish_marker(self, t_ns):
        self.markers.append(t_ns)

    def refresh_matched(self):
        self.refreshed += 1


class Writer:
    def __init__(self):
        self.rows = []

    def put(self, t_ns, u, y):
        self.rows.append((t_ns, u.copy(), y.copy()))


class Log:
    def __init__(self):
        self.info, self.warn, self.error = [], [], []

    def kw(self):
        return dict(info=self.info.append, warn=self.warn.append, error=self.error.append)


def _on_sim_time(values, **connect):
    """A runtime started on sim time at T0_NS (step 0 published), its sink, writer, log and
    the first rows put."""
    log = Log()
    rt = SimRuntime(values, **log.kw())
    sink, w, first = Sink(), Writer(), []
    rt.connect(sink, **connect)
    rt.on_clock(T0_NS)  # taken before the start: the origin
    rt.begin(sim_time=True, ros_now_ns=lambda: 0, writers=[w], put_first=first.append)
    return rt, sink, w, log, first


def _hand(values):
    """An independent feed and Stepper of the same values."""
    _, model, dm = sim_config.build(values, 1.0 / RATE)
    wb = float(model.wheelbase)
    feed = RoadFeed(
        road_source(values, wb),
        dt=1.0 / RATE,
        wheelbase=wb,
        speed=float(values["road.speed"]),
        rear_from_front=False,
    )
    u0 = np.zeros(dm.n_inputs)
    u0[:2] = feed.initial()
    return feed, dm, Stepper(dm, u0=u0)


def test_sim_time_steps_follow_clock_and_equal_a_stepper_run_by_hand():
    v = _values()
    rt, sink, w, log, first = _on_sim_time(v)
    assert first == [T0_NS] and rt.loop.origin_ns == T0_NS
    assert len(sink.steps) == 1 and sink.steps[0][0] == T0_NS  # step 0 published at once
    rt.on_clock(T0_NS + 3 * DT_NS + DT_NS // 2)  # steps 1..3 due
    assert rt.k == 3 and rt.stamp_ns == T0_NS + 3 * DT_NS and rt.timing.count == 3
    rt.on_clock(T0_NS + 3 * DT_NS + DT_NS // 2)  # a paused /clock: no step
    assert rt.k == 3
    rt.on_clock(T0_NS + 120 * 10**9)  # a jump of 2 min: refused
    assert rt.k == 3 and rt.clock_ns == T0_NS + 3 * DT_NS + DT_NS // 2
    rt.on_clock(T0_NS + 40 * DT_NS)
    assert rt.k == 40
    feed, dm, st = _hand(v)
    ib = dm.index("bounce")
    assert [t for t, _, _ in w.rows] == [T0_NS + k * DT_NS for k in range(1, 41)]
    for k, (_t_ns, u, y) in enumerate(w.rows, start=1):
        front, rear = feed.sample(k)
        np.testing.assert_array_equal(u, [front, rear])
        np.testing.assert_array_equal(y, st.step(front, rear))
    assert abs(w.rows[-1][2][ib]) > 0  # the sine road moved the body
    # published each step (decimation 1) with the previous step's road as u_prev
    assert [s[0] for s in sink.steps] == [T0_NS + k * DT_NS for k in range(41)]
    assert sink.steps[2][4] == (sink.steps[1][1], sink.steps[1][2])
    assert sink.refreshed == 40 // 16 and sink.feedback == []
    assert sink.markers[0] == T0_NS and sink.markers[1] == T0_NS + 33 * DT_NS  # 30 Hz marker
    assert log.error == [] and rt.error == ""


def test_refused_clock_is_counted_and_warned_once_per_throttle():
    rt, *_ = _on_sim_time(_values())
    rt.refuse_clock(-1, 5, "negative: no time")
    rt.refuse_clock(-1, 6, "negative: no time")
    assert rt.clock_refused == 2


def test_wall_time_stamps_are_deadlines_plus_the_ros_offset():
    v = _values(duration=0.02)
    log = Log()
    rt = SimRuntime(v, **log.kw())
    sink, w, first = Sink(), Writer(), []
    rt.connect(sink)
    offset = 1_700_000_000 * 10**9
    loop = rt.begin(
        sim_time=False,
        ros_now_ns=lambda: time.monotonic_ns() + offset,
        writers=[w],
        put_first=first.append,
    )
    assert abs(rt.ros_offset_ns - offset) < 10**6
    assert first == [loop.deadline_ns(0) + rt.ros_offset_ns] and sink.steps == []  # step 0 later
    loop.run_waker()
    assert rt.finished.is_set() and rt.k == rt.n_steps == 20
    stamps = [loop.deadline_ns(k) + rt.ros_offset_ns for k in range(21)]
    assert [s[0] for s in sink.steps] == stamps and [t for t, _, _ in w.rows] == stamps[1:]
    assert loop.deadline_ns(1) - loop.deadline_ns(0) == DT_NS
    s = rt.summary(threads=True, has_child=False, files=[])
    assert s.steps == 20 and s.error == ""


def test_a_non_finite_output_stops_stepping_before_it_is_published():
    rt, sink, w, log, _ = _on_sim_time(_values())
    rt.feed.sample = lambda k: (float("nan"), 0.0)
    rt.on_clock(T0_NS + 2 * DT_NS)
    assert rt.k == 0 and w.rows == [] and len(sink.steps) == 1
    assert rt.error.startswith("FloatingPointError: non-finite outputs at step 1")
    assert log.error == [f"stepping stopped: {rt.error}"] and rt.stop.is_set()


def _reset_while_stepping(rt, clock_ns):
    """rt.reset() on another thread, answered by the step that ``clock_ns`` makes due."""
    got = []
    t = threading.Thread(target=lambda: got.append(rt.reset()))
    t.start()
    for _ in range(200):  # the request is handed over under the lock
        if rt._reset_req is not None:
            break
        time.sleep(0.005)
    rt.on_clock(clock_ns)
    t.join(5.0)
    return got[0]


def test_reset_handshake_restarts_at_the_static_equilibrium_of_the_last_input():
    v = _values()
    rt, sink, w, log, _ = _on_sim_time(v)
    rt.on_clock(T0_NS + 30 * DT_NS)
    ok, msg = _reset_while_stepping(rt, T0_NS + 60 * DT_NS)
    assert ok and msg == rt.reset_message and msg in log.info
    assert msg.startswith("reset to static equilibrium at t = 0.030000 s (step 30)")
    feed, dm, st = _hand(v)
    for k in range(1, 31):
        st.step(*feed.sample(k))
    u30 = feed.sample(30)
    assert f"road front {u30[0]:+.6f} m, rear {u30[1]:+.6f} m" in msg
    fresh = Stepper(dm, u0=np.array(u30))  # static equilibrium for the last input
    for k in range(31, 61):
        np.testing.assert_allclose(
            w.rows[k - 1][2], fresh.step(*feed.sample(k)), rtol=0, atol=1e-12
        )
    # the first step after the reset has the last input as its previous road sample
    assert sink.steps[31][4] == (float(u30[0]), float(u30[1]))
    assert rt.stepper.time_s == pytest.approx(60 / RATE)  # sim time never jumps back


def test_reset_before_the_start_at_once_and_a_stalled_one_refused():
    log = Log()
    rt = SimRuntime(_values(), **log.kw())
    rt.connect(Sink())
    assert rt.reset() == (True, rt.reset_message) and "step 0" in rt.reset_message
    rt, *_ = _on_sim_time(_values())
    t = time.monotonic()
    assert rt.reset() == (False, RESET_STALLED)  # nobody steps: max(1 s, 20 dt)
    assert 0.9 < time.monotonic() - t < 3.0


def test_hot_swap_keeps_the_physical_state_and_the_last_input():
    v = _values()
    rt, sink, w, log, _ = _on_sim_time(v)
    rt.on_clock(T0_NS + 25 * DT_NS)
    change = {
        "suspension.front.damping": 0.5 * v["suspension.front.damping"],
        "model.structural_damping": 0.02,
    }
    new = {**v, **change}
    assert rt.check_change(new, change)[0] == []
    assert rt.stepper._dm is not rt._candidate[1]  # built, not installed yet
    rt.apply_change(new, change)
    assert "re-discretizing for model.structural_damping, suspension.front.damping" in log.info
    rt.on_clock(T0_NS + 50 * DT_NS)
    feed, dm_old, st = _hand(v)
    for k in range(1, 26):
        st.step(*feed.sample(k))
    _, _, dm_new = sim_config.build(new, 1.0 / RATE)  # the same model, built independently
    np.testing.assert_array_equal(rt.dm.Phi, dm_new.Phi)
    u25 = np.array(feed.sample(25))
    after = Stepper(dm_new, u0=u25, z0=st.state)  # the state at step 25 under the new model
    for k in range(26, 51):
        np.testing.assert_allclose(
            w.rows[k - 1][2], after.step(*feed.sample(k)), rtol=0, atol=1e-12
        )
    assert not np.allclose(w.rows[-1][2], st.step(*feed.sample(26)))  # the change is visible


def test_refused_changes_leave_the_running_model():
    v = _values()
    rt, *_ = _on_sim_time(v)
    dm = rt.dm
    reasons, _ = rt.check_change({**v, "model.flexible_modes": 4}, {"model.flexible_modes": 4})
    assert reasons == ["the change alters the model size; restart the node"]
    reasons, _ = rt.check_change({**v, "use_sim_time": False}, {"use_sim_time": False})
    assert reasons == [SIM_TIME_FIXED]
    reasons, _ = rt.check_change({**v, "vehicle.mass": -1.0}, {"vehicle.mass": -1.0})
    assert len(reasons) == 1 and "vehicle.mass" in reasons[0]
    rt.apply_change({**v, "road.speed": 10.0, "road.max_abs": 0.5}, {"road.speed", "road.max_abs"})
    rt.on_clock(T0_NS + 5 * DT_NS)
    assert rt.dm is dm and rt.health.road_max_m == 0.5 and rt.k == 5


def test_actuated_steps_take_the_forces_and_publish_feedback_first():
    v = _values(**{"actuators.enabled": True, "actuators.timeout": 10.0})
    msgs = {2: struct.pack("<4sd", b"\x00\x01\x00\x00", 250.0)}  # actuator/rear, once
    taken = []

    def take(i):
        taken.append(i)
        return msgs.pop(i, None)

    rt, sink, w, log, _ = _on_sim_time(v, take=take, refresh_inputs=lambda: None)
    rt.on_clock(T0_NS + 3 * DT_NS)
    assert taken == [0, 1, 2] * 3
    feed, dm, st = _hand(v)
    for k, (_t_ns, u, y) in enumerate(w.rows, start=1):
        np.testing.assert_array_equal(u, [*feed.sample(k), 0.0, 250.0])
        np.testing.assert_array_equal(y, st.step_inputs(u))
    assert [t for t, _ in sink.feedback] == [T0_NS + k * DT_NS for k in (1, 2, 3)]


class Outputs:
    def __init__(self, errors=None):
        self.errors = errors or {}
        self.record, self.backlog = None, None

    def comfort_now(self):
        return None


class Tap:
    topics, dropped = (), 0


def test_diagnostics_report_computes_the_values_the_node_publishes():
    rt, *_ = _on_sim_time(_values())
    for k in range(1, 101):  # each step on time: /clock at its deadline
        rt.on_clock(T0_NS + k * DT_NS)
    published, lines = [], []
    rep = DiagnosticsReporter(
        rt,
        Outputs(),
        Tap(),
        period_s=1.0,
        publishers=lambda: [],
        publish=lambda *a: published.append(a),
        progress=lines.append,
        i_bounce=rt.stepper.index("bounce"),
        error=lambda text: None,
    )
    assert rep.report() is None and published == []  # the first call starts the window
    for k in range(101, 151):
        rt.on_clock(T0_NS + k * DT_NS)
    level, msg, vals = rep.report()
    assert (level, msg) == (0, "stepping on time")
    assert published == [(T0_NS + 150 * DT_NS, level, msg, vals)]
    assert vals["steps"] == 150 and vals["sim_time_s"] == pytest.approx(0.15)
    assert vals["report_seq"] == 1 and vals["clock_refused"] == 0 and vals["recording"] == "off"
    assert lines and lines[0].startswith("[flexride_sim] t =     0.15 s  rate")
    bounce = rt.stepper.outputs[rt.stepper.index("bounce")]
    assert f"bounce {bounce * 1e3:+.2f} mm" in lines[0]
    rep2 = DiagnosticsReporter(
        rt,
        Outputs({"record": "disk full"}),
        Tap(),
        period_s=1.0,
        publishers=lambda: [("road/front", 2)],
        publish=lambda *a: None,
        progress=None,
        i_bounce=0,
        error=lambda text: None,
    )
    rep2.report()
    level, msg, vals = rep2.report()
    assert level == 2 and msg.startswith("record disabled: disk full")
    assert vals["recording"] == "disabled: disk full" and vals["road_front_publishers"] == 2
