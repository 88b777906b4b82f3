"""Integration tests of the ``flexride_sim`` / ``flexride_road`` nodes: real rclpy processes
talking over DDS (own ROS_DOMAIN_ID per run, localhost discovery).

Exactness despite DDS timing: the sim node publishes the inputs each step actually used
(``road/used``, stamped with the step's sim time) and its state (``state``: positions and
velocities of bounce, pitch, eta_i, from which the physical state is recovered exactly).
The tests re-run the solver's ``simulate_batch`` on the used inputs from a published state
and compare the published bounce and pitch to ~1e-9.
"""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
from rosutil import (
    NodeProcess,
    TestClient,
    align_sequence,
    batch_from_state,
    contiguous_steps,
    domain_id,
    first_deviation,
    have_rclpy,
    state_matrix,
)

pytestmark = pytest.mark.skipif(
    not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed"
)

RATE = 250  # Hz: real stepping, light enough for a Python test subscriber
DT_NS = 1_000_000_000 // RATE
TOL = 1e-9  # m, rad
NODE = "flexride_sim"


def _model(overrides=None):
    from flexride_ros.ros.messages import StateProjection
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping

    model = build_model(params_from_mapping(dict(overrides or {})))
    dm = discretize(model.system, model.outputs, 1.0 / RATE)
    return dm, StateProjection(dm.output_names, model.outputs.Cq)


def _road(t: float) -> tuple[float, float]:
    """Test road inputs (m): two incommensurate sines."""
    return 0.02 * math.sin(2 * math.pi * 1.3 * t), 0.015 * math.sin(2 * math.pi * 0.9 * t + 1.0)


class Sim:
    def __init__(self) -> None:
        self.domain = domain_id()
        self.proc = NodeProcess(
            "flexride_ros.ros.sim_node",
            {"road.source": "topic", "rate_hz": RATE, "diagnostics.period": 0.5},
            self.domain,
        )
        self.client = TestClient(self.domain)
        self.solver_overrides: dict[str, float] = {}

    def latest_k(self) -> int:
        states, _, _, _ = self.client.snapshot()
        return max(states) if states else 0

    def wait_steps(self, n: int, after: int, timeout: float = 30.0) -> None:
        if not after:
            assert self.client.wait_for(lambda: bool(self.client.states), timeout), (
                self.proc.text()
            )
            after = self.latest_k()
        target = after + n * DT_NS
        assert self.client.wait_for(
            lambda: self.client.states and max(self.client.states) >= target, timeout
        ), f"no state up to {target} ns; node output:\n{self.proc.text()}"


@pytest.fixture(scope="module")
def sim():
    s = Sim()
    try:
        assert s.proc.wait_for_line("flexible model", 60), s.proc.text()
        s.client.drive(_road, rate_hz=100.0)
        yield s
    finally:
        s.client.close()
        rc = s.proc.stop(signal.SIGINT)
        out = s.proc.text()
        assert rc == 0, out
        assert "flexride_sim:" in out and "steps" in out, out


@pytest.mark.ros
def test_outputs_match_batch(sim):
    """Published bounce/pitch equal simulate_batch on the inputs the node used (~1e-9)."""
    sim.wait_steps(400, sim.latest_k())
    states, used, bounce, pitch = sim.client.snapshot()
    steps = contiguous_steps(states, used, DT_NS)
    assert len(steps) >= 300, f"only {len(steps)} consecutive steps received"
    dm, proj = _model()
    res = batch_from_state(dm, proj, states, used, steps)
    ib, ip = dm.index("bounce"), dm.index("pitch")
    pub = state_matrix(states, steps)
    assert np.max(np.abs(pub[:, 0] - res.outputs[:, ib])) < TOL
    assert np.max(np.abs(pub[:, 1] - res.outputs[:, ip])) < TOL
    # the inputs really varied (the comparison is not trivial)
    u = np.array([used[k] for k in steps])
    assert np.ptp(u[:, 0]) > 5e-3 and np.ptp(u[:, 1]) > 5e-3
    assert np.ptp(res.outputs[:, ib]) > 1e-4
    # the bounce and pitch topics carry the same sequence
    for received, col in ((bounce, ib), (pitch, ip)):
        j, err = align_sequence(received, res.outputs[:, col], TOL)
        assert j >= -len(received) and err < TOL, (j, err)


@pytest.mark.ros
def test_parameter_rejected_with_reason(sim):
    res = sim.client.set_parameters(NODE, {"marker.frame_id": ""})
    assert not res[0].successful and "marker.frame_id" in res[0].reason, res[0].reason
    res = sim.client.set_parameters(NODE, {"road.speed": 500.0})
    assert not res[0].successful and "road.speed" in res[0].reason, res[0].reason
    res = sim.client.set_parameters(NODE, {"model.flexible_modes": 3})
    assert not res[0].successful and "read-only" in res[0].reason, res[0].reason
    res = sim.client.set_parameters(NODE, {"suspension.front.damping": -1.0})
    assert not res[0].successful and "suspension.front.damping" in res[0].reason, res[0].reason
    assert sim.client.get_parameters(NODE, ["marker.frame_id", "road.speed"]) == [
        "base_link",
        20.0,
    ]
    assert sim.proc.proc.poll() is None


@pytest.mark.ros
def test_dynamic_damping_without_jump(sim):
    """A damping change re-discretizes at one step k_c: the state at k_c - 1 carries over
    exactly and the steps from k_c on follow the new model."""
    dm_old, proj = _model(sim.solver_overrides)
    k_before = sim.latest_k()
    new = {"suspension.front.damping": 6000.0, "model.structural_damping": 0.02}
    res = sim.client.set_parameters_atomically(NODE, new)  # both apply at the same step
    assert res.successful, res.reason
    sim.solver_overrides.update(new)
    assert sim.client.get_parameters(NODE, list(new)) == list(new.values())
    sim.wait_steps(250, sim.latest_k())
    states, used, _, _ = sim.client.snapshot()
    steps = contiguous_steps(states, used, DT_NS, k_from=k_before - 50 * DT_NS)
    assert steps and steps[0] <= k_before and len(steps) > 200
    i_c = first_deviation(dm_old, proj, states, used, steps, TOL)
    assert i_c is not None and i_c > 0, "the new damping had no effect"
    dm_new, _ = _model(sim.solver_overrides)
    tail = steps[i_c - 1 :]
    assert first_deviation(dm_new, proj, states, used, tail, TOL) is None
    # no jump: the first step under the new model moves no more than the ones before
    b = state_matrix(states, steps)[:, 0]
    d = np.abs(np.diff(b))
    assert d[i_c - 1] <= 3 * max(d[max(0, i_c - 20) : i_c - 1].max(), d[i_c : i_c + 20].max())


@pytest.mark.ros
def test_reset_service(sim):
    from std_srvs.srv import Trigger

    dm, proj = _model(sim.solver_overrides)
    k_before = sim.latest_k()
    resp = sim.client.call(Trigger, "reset", Trigger.Request())
    assert resp.success and "static equilibrium" in resp.message, resp.message
    sim.wait_steps(150, sim.latest_k())
    states, used, _, _ = sim.client.snapshot()
    steps = contiguous_steps(states, used, DT_NS, k_from=k_before - 20 * DT_NS)
    i_r = first_deviation(dm, proj, states, used, steps, TOL)
    assert i_r is not None and i_r > 0, "reset had no visible effect"
    # after the reset: static equilibrium for the last input, then stepping on
    tail = steps[i_r - 1 :]
    u_last = np.array(used[tail[0]])
    res = batch_from_state(dm, proj, states, used, tail, z0=dm.static_state(u_last))
    ib, ip = dm.index("bounce"), dm.index("pitch")
    pub = state_matrix(states, tail[1:])
    assert np.max(np.abs(pub - res.outputs[1:, [ib, ip]])) < TOL


@pytest.mark.ros
def test_diagnostics(sim):
    from diagnostic_msgs.msg import DiagnosticArray

    from flexride_ros.ros.messages import diagnostic_values

    got = []
    sub = sim.client.node.create_subscription(DiagnosticArray, "/diagnostics", got.append, 10)
    try:
        assert sim.client.wait_for(lambda: len(got) >= 2, 30.0)
    finally:
        sim.client.node.destroy_subscription(sub)
    vals = diagnostic_values(got[-1])
    for key in (
        "achieved_rate_hz",
        "lateness_p50_ms",
        "lateness_p99_ms",
        "lateness_max_ms",
        "overruns",
        "overrun_episodes",
        "longest_overrun_steps",
        "cpu_pct_one_core",
    ):
        assert key in vals, vals
    assert abs(float(vals["achieved_rate_hz"]) - RATE) < 0.2 * RATE, vals
    n, e, longest = (
        int(float(vals[k])) for k in ("overruns", "overrun_episodes", "longest_overrun_steps")
    )
    assert (
        e <= n
        and longest <= n
        and (n == 0) == (e == 0) == (longest == 0)
        and (e == 0 or longest >= 1)
    ), vals


# ----------------------------------------------------------------------------------------
# built-in road, duration, MCAP recording, rerun, SIGTERM, replay through the road node
# ----------------------------------------------------------------------------------------


def _read_mcap(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        out: dict[str, list] = {}
        for schema, channel, message, ros in reader.iter_decoded_messages():
            # recorded names are fully qualified (/bounce): keyed here by the node-relative name
            out.setdefault(channel.topic.lstrip("/"), []).append(
                (message.log_time, schema.name, ros)
            )
    return summary, out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 1 s run at 1 kHz on the built-in bump road with MCAP + rerun recording.

    With a single stepping thread (``realtime.wakers`` 1); the ``sim`` fixture runs the default
    two (topic road, reset and dynamic parameters stepped by either thread)."""
    tmp = tmp_path_factory.mktemp("rec")
    mcap_path, rrd_path = tmp / "run.mcap", tmp / "run.rrd"
    p = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "road.source": "bump",
            "road.speed": 10.0,
            "road.bump.start": 1.0,
            "duration": 1.0,
            "realtime.wakers": 1,
            "record.path": str(mcap_path),
            "rerun.mode": "save",
            "rerun.path": str(rrd_path),
        },
        domain_id(),
    )
    rc = p.wait(timeout=90)
    return rc, p.text(), mcap_path, rrd_path


@pytest.mark.ros
def test_duration_summary_and_recording(recorded):
    rc, out, mcap_path, rrd_path = recorded
    assert rc == 0, out
    assert "flexride_sim: 1000 steps" in out and str(mcap_path) in out, out
    assert rrd_path.stat().st_size > 0
    summary, msgs = _read_mcap(mcap_path)
    assert summary is not None and summary.chunk_indexes
    types = {t: m[0][1] for t, m in msgs.items()}
    assert (
        types["bounce"] == "std_msgs/msg/Float64"
        and types["state"] == "sensor_msgs/msg/JointState"
    )
    _assert_every_step_recorded_and_replayed(msgs, 1000)


def _assert_every_step_recorded_and_replayed(msgs, n_steps: int, rate_hz: int = 1000) -> None:
    """Each recorded topic holds step 0 and the ``n_steps`` steps at strictly increasing log
    times, and the batch solver run over the recorded road inputs gives the recorded bounce."""
    for topic in ("road/front", "road/rear", "bounce", "pitch", "state", "deflection"):
        times = [m[0] for m in msgs[topic]]
        assert len(times) == n_steps + 1, topic  # step 0 (t = 0) and the n steps
        # stamps on the ROS clock: step k at the first step's stamp + k dt, exactly
        assert np.all(np.diff(times) == 1_000_000_000 // rate_hz), topic
    # offline replay of the recorded inputs reproduces the recorded bounce
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping

    model = build_model(params_from_mapping({}))
    dm = discretize(model.system, model.outputs, 1.0 / rate_hz)
    u = np.array([[f[2].data, r[2].data] for f, r in zip(msgs["road/front"], msgs["road/rear"])])
    assert u[:, 0].max() > 0.04 and u[:, 1].max() > 0.04  # the bump passed both axles
    res = simulate_batch(dm, u)
    bounce = np.array([m[2].data for m in msgs["bounce"]])
    assert np.max(np.abs(res.outputs[:, dm.index("bounce")] - bounce)) < TOL


@pytest.mark.ros
@pytest.mark.parametrize("executor", ["events", "single"])
def test_timer_scheduler_records_every_step_with_either_executor(tmp_path, executor):
    """Scheduler = timer: the executor's wall timer runs the steps (timer.substeps per call)."""
    mcap_path = tmp_path / "timer.mcap"
    p = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            "road.source": "bump",
            "road.speed": 10.0,
            "road.bump.start": 0.1,
            "duration": 0.5,
            "scheduler": "timer",
            "timer.substeps": 5,
            "executor": executor,
            "record.path": str(mcap_path),
        },
        domain_id(),
    )
    rc = p.wait(timeout=90)
    out = p.text()
    assert rc == 0 and "flexride_sim: 500 steps" in out, out
    _, msgs = _read_mcap(mcap_path)
    _assert_every_step_recorded_and_replayed(msgs, 500)


@pytest.mark.ros
def test_recording_metadata_and_cli_replay(recorded, tmp_path):
    """The parameters, model matrices and state space are in the MCAP metadata, and
    `flexride simulate --road LOG.mcap` reproduces the recorded bounce and pitch."""
    import json
    import subprocess
    import sys

    from mcap.reader import make_reader

    _, _, mcap_path, _ = recorded
    with open(mcap_path, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert {"flexride.parameters", "flexride.model", "flexride.state_space"} <= set(meta)
    A = np.array(json.loads(meta["flexride.state_space"]["A"]))
    M = np.array(json.loads(meta["flexride.model"]["M"]))
    assert A.shape == (2 * M.shape[0], 2 * M.shape[0])
    out = tmp_path / "replay.npz"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "flexride_ros.cli",
            "simulate",
            "--road",
            str(mcap_path),
            "--rate",
            "1000",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    replay = np.load(out)
    _, msgs = _read_mcap(mcap_path)
    for topic in ("bounce", "pitch"):
        recorded_y = np.array([m[2].data for m in msgs[topic]])
        assert len(replay[topic]) == len(recorded_y)
        assert np.max(np.abs(replay[topic] - recorded_y)) < TOL


@pytest.mark.ros
def test_sigterm_finishes_recording(tmp_path):
    path = tmp_path / "term.mcap"
    p = NodeProcess(
        "flexride_ros.ros.sim_node", {"record.path": str(path), "rate_hz": 500}, domain_id()
    )
    assert p.wait_for_line("flexible model", 60), p.text()
    time.sleep(1.5)
    rc = p.stop(signal.SIGTERM)
    out = p.text()
    assert rc == 0, out
    assert "steps" in out and "ERROR" not in out, out
    summary, msgs = _read_mcap(path)
    assert summary is not None  # finished: summary section written
    n = len(msgs["bounce"])
    assert n > 100 and all(
        len(msgs[t]) == n for t in ("road/front", "road/rear", "pitch", "state")
    )


@pytest.mark.ros
def test_road_node_replays_mcap_into_sim(recorded):
    """Road node (mcap source, real time, looping) -> sim node (topic source): every nonzero
    front and rear input the sim used is one of the recorded samples.

    The recording is 1 s of a 50 mm bump passing the front axle and then the rear one, 50 ms
    each at 10 m/s: with the sim at the recording's 1 kHz a loop gives ~50 nonzero samples per
    axle; the test waits (up to 120 s, a loop a second) until the sim has used more than 20
    distinct ones on each axle, the bump's top (> 40 mm) among them.  Both nodes start at once
    (what the road node sends before the sim listens comes again in the next loop)."""
    _, _, mcap_path, _ = recorded
    _, msgs = _read_mcap(mcap_path)
    rec = {side: np.sort([m[2].data for m in msgs[f"road/{side}"]]) for side in ("front", "rear")}
    dom = domain_id()
    client = TestClient(dom)
    sim_p = NodeProcess(
        "flexride_ros.ros.sim_node", {"road.source": "topic", "rate_hz": 1000}, dom
    )
    road_p = NodeProcess(
        "flexride_ros.ros.road_node",
        {"road.source": "mcap", "road.file": str(mcap_path), "road.loop": True},
        dom,
    )
    try:
        assert sim_p.wait_for_line("flexible model", 60), sim_p.text()

        def bump_seen(i: int) -> bool:
            vals = {
                u[i] for u in list(client.used.values()) if abs(u[i]) > 1e-6
            }  # wait_for holds client.lock
            return len(vals) > 20 and max(vals) > 0.04

        # both axles' bumps seen, the top included: distinct values, since a sample the road node
        # sent late is held by the sim for many steps; a loop the sim or this client missed part
        # of (a loaded machine) comes again in the next one
        ok = client.wait_for(lambda: bump_seen(0) and bump_seen(1), 120)
        _, used, _, _ = client.snapshot()
        assert ok, (
            [max([abs(u[i]) for u in used.values()], default=0) for i in (0, 1)],
            road_p.text() + sim_p.text(),
        )
        for i, side in enumerate(("front", "rear")):
            vals = [u[i] for u in used.values() if abs(u[i]) > 1e-6]
            # the recorded samples (to interpolation rounding: replay resamples at its rate)
            r = rec[side]
            j = np.clip(np.searchsorted(r, vals), 1, len(r) - 1)
            near = np.minimum(np.abs(r[j] - vals), np.abs(r[j - 1] - vals))
            assert near.max() < 1e-9, (side, near.max())
    finally:
        client.close()
        assert road_p.stop(signal.SIGINT) == 0, road_p.text()
        assert sim_p.stop(signal.SIGINT) == 0, sim_p.text()


# ----------------------------------------------------------------------------------------
# In-process pieces of the node (no DDS traffic)
# ----------------------------------------------------------------------------------------


def test_node_parameter_table():
    from flexride_ros.config import node_params

    names = node_params.node_parameter_names()
    for key in (
        "rate_hz",
        "duration",
        "publish_clock",
        "road.source",
        "road.speed",
        "road.rear_from_front",
        "road.iso8608.class",
        "road.iso8608.seed",
        "road.bump.height",
        "road.bump.length",
        "road.sine.amplitude",
        "road.sine.wavelength",
        "road.file",
        "road.mcap.front_topic",
        "road.mcap.rear_topic",
        "record.path",
        "rerun.mode",
        "rerun.path",
        "rerun.url",
        "rerun.rate_hz",
        "marker.exaggeration",
        "marker.frame_id",
    ):
        assert key in names
    assert node_params.get("rate_hz").read_only and not node_params.get("road.speed").read_only
    assert node_params.validate(node_params.defaults()) == []
    assert any("road.speed" in r for r in node_params.validate({"road.speed": 0.0}))
    assert any("rerun.mode" in r for r in node_params.validate({"rerun.mode": "tv"}))
    assert any(
        "road.file" in r for r in node_params.validate({"road.source": "csv", "road.file": ""})
    )
    table = node_params.markdown_table()
    assert "| `road.speed` | float | `20.0` | m/s | yes |" in table
    # the shared YAML loads with the solver's loader when the node keys are allowed
    from flexride_ros.config import load_params

    p = load_params(str(__import__("rosutil").REPO / "config" / "sim.yaml"), allowed_extra=names)
    assert p.vehicle.mass == 603.043 and p.output.seats == (1.5, 2.8)


def test_cdr_encoders_round_trip():
    """The node publishes pre-serialized CDR; rclpy must decode it to the same message."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from flexride_ros.ros import messages as M

    for label, n in (("station", 11), ("point", 1), ("point", 3)):
        d = np.arange(n, dtype=float) * 0.1 - 0.3
        m = deserialize_message(M.MultiArrayCdr(label, n).encode(d), Float64MultiArray)
        assert (
            m.layout.dim[0].label == label and m.layout.dim[0].size == n == m.layout.dim[0].stride
        )
        assert m.layout.data_offset == 0 and list(m.data) == d.tolist()
    for names in (
        ("bounce", "pitch", "eta_1", "eta_2"),
        ("front", "rear"),
        ("bounce", "pitch", "eta_1"),
    ):
        p, v = np.linspace(-1, 1, len(names)), np.linspace(2, 3, len(names))
        j = deserialize_message(M.JointStateCdr(names).encode(12, 345, p, v), JointState)
        assert list(j.name) == list(names) and (j.header.stamp.sec, j.header.stamp.nanosec) == (
            12,
            345,
        )
        assert (
            list(j.position) == p.tolist()
            and list(j.velocity) == v.tolist()
            and len(j.effort) == 0
        )
    assert M.float64_cdr(-1.25) == serialize_message(Float64(data=-1.25))


@pytest.mark.parametrize(
    "n, frame", [(21, "base_link"), (2, "map"), (7, "a/very/long/frame_id_x")]
)
def test_beam_marker_cdr_equals_rclpy_serialization(n, frame):
    """The patched template decodes to the message rclpy would serialize, field for field.

    (Not byte for byte: rclpy leaves CDR alignment padding uninitialized.)"""
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import Marker

    from flexride_ros.ros import messages as M

    x = np.linspace(2.5, -2.5, n)
    enc = M.BeamMarkerCdr(x, frame)
    rng = np.random.default_rng(n)
    for t_ns in (0, 1_000_000, 123 * 10**9 + 456_789_012):
        z = rng.standard_normal(n) * 0.01
        ref = serialize_message(
            M.fill_beam_marker(M.beam_marker_message(n), x.tolist(), z.tolist(), frame, t_ns)
        )
        got = enc.encode(t_ns, z)
        assert len(got) == len(ref)
        m = deserialize_message(got, Marker)
        assert m == deserialize_message(ref, Marker)
        assert m.header.frame_id == frame and m.type == Marker.LINE_STRIP and len(m.points) == n
        assert [p.z for p in m.points] == z.tolist() and [p.x for p in m.points] == x.tolist()


@pytest.mark.ros
def test_wheels_and_lumped_mass_in_the_node(tmp_path):
    """Issue 5 models run in the node: the state carries the wheel DOFs and the recorded
    outputs equal the batch solver on the recorded inputs."""
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping

    solver = {
        "wheels.front.mass": 40.0,
        "wheels.front.tyre_stiffness": 2.0e5,
        "wheels.front.tyre_damping": 100.0,
        "wheels.rear.mass": 35.0,
        "wheels.rear.tyre_stiffness": 2.0e5,
        "wheels.rear.tyre_damping": 100.0,
        "chassis.lumped_positions": [1.2],
        "chassis.lumped_masses": [80.0],
        "chassis.lumped_inertias": [0.0],
    }
    path = tmp_path / "w.mcap"
    p = NodeProcess(
        "flexride_ros.ros.sim_node",
        {
            **solver,
            "road.source": "bump",
            "road.speed": 10.0,
            "road.bump.start": 0.5,
            "duration": 0.8,
            "record.path": str(path),
        },
        domain_id(),
    )
    assert p.wait(timeout=90) == 0, p.text()
    _, msgs = _read_mcap(path)
    state = msgs["state"][-1][2]
    assert list(state.name)[-2:] == ["wheel_front", "wheel_rear"]
    model = build_model(params_from_mapping(solver))
    dm = discretize(model.system, model.outputs, 1e-3)
    u = np.array([[f[2].data, r[2].data] for f, r in zip(msgs["road/front"], msgs["road/rear"])])
    res = simulate_batch(dm, u)
    for topic in ("bounce", "pitch"):
        y = np.array([m[2].data for m in msgs[topic]])
        assert np.max(np.abs(res[topic] - y)) < TOL
    assert np.max(np.abs(res["tyre_load_front"])) > 1.0  # the bump reached the tyres


@pytest.mark.ros
@pytest.mark.parametrize("stall_at", [180, 199])
def test_two_wakers_run_every_step_when_one_stalls_near_the_end(stall_at):
    """A waker stalled inside a step near the end (holding the step lock): the other must not
    end the run early; all n steps run, each exactly once, in order."""
    import rclpy

    from flexride_ros.ros import parameters as P
    from flexride_ros.ros import sim_node as S

    rclpy.init(args=[], domain_id=domain_id())
    node = None
    try:
        node = S.SimNode(
            parameter_overrides=P.overrides(
                {"duration": 0.2, "rate_hz": 1000, "realtime.wakers": 2, "comfort.rate_hz": 0.0}
            )
        )
        done = []
        orig = node._step

        def step(k: int) -> None:
            if k == stall_at:
                time.sleep(0.03)  # 30 steps' worth, lock held
            orig(k)
            done.append(k)

        node._step = step
        t_before = time.monotonic()
        node.start()
        assert node.finished.wait(10.0)
        s = node.close()
        t_after = time.monotonic()
        assert done == list(range(1, 201)), (len(done), done[-5:])
        # the stepping window on the monotonic clock (bench-node --floor-during uses it)
        assert t_before <= s.monotonic_start_s < s.monotonic_end_s <= t_after
        assert s.monotonic_end_s - s.monotonic_start_s == pytest.approx(s.wall_time_s, rel=1e-9)
        assert s.steps == 200 and node._k == 200
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.ros
def test_make_executor_events_single_and_the_fallback_when_events_is_missing(monkeypatch):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from flexride_ros.ros import node_main
    from flexride_ros.ros import parameters as P
    from flexride_ros.ros import sim_node as S

    rclpy.init(args=[], domain_id=domain_id())
    nodes = []
    try:

        def node(kind: str):
            n = S.SimNode(
                parameter_overrides=P.overrides({"executor": kind, "comfort.rate_hz": 0.0})
            )
            nodes.append(n)
            return n

        ex = S.make_executor(node("events"), "events")
        assert type(ex).__name__ == "EventsExecutor"
        ex.shutdown()
        assert isinstance(S.make_executor(node("single"), "single"), SingleThreadedExecutor)
        warnings = []
        n = node("events")
        monkeypatch.setattr(
            n, "get_logger", lambda: type("L", (), {"warning": staticmethod(warnings.append)})()
        )
        monkeypatch.setattr(node_main, "EventsExecutor", None)  # an rclpy without it
        assert isinstance(S.make_executor(n, n.executor_kind), SingleThreadedExecutor)
        assert len(warnings) == 1 and "'events' is not available" in warnings[0]
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.ros
@pytest.mark.parametrize(
    "module, args, needle",
    [
        (
            "flexride_ros.ros.road_node",
            ["-p", "road.source:=topic"],
            "flexride_road: invalid parameters: road.source = topic makes no sense",
        ),
        (
            "flexride_ros.ros.road_node",
            ["-p", "road.source:=csv", "-p", "road.file:=/nonexistent.csv"],
            "flexride_road: invalid parameters: road.source = csv: "
            "road.file = '/nonexistent.csv': no such file",
        ),
        (
            "flexride_ros.ros.sim_node",
            ["-p", "road.source:=mcap", "-p", "road.file:=/nonexistent.mcap"],
            "flexride_sim: invalid parameters: road.source = mcap: "
            "road.file = '/nonexistent.mcap': no such file",
        ),
    ],
)
def test_invalid_startup_parameters_one_line_exit_2(module, args, needle):
    """The one node main loop (ros/node_main.py) and the one road-source selection: a bad road
    is one line naming the parameter and exit code 2, for the sim and the road node alike."""
    import subprocess
    import sys

    from rosutil import REPO, ros_env

    res = subprocess.run(
        [sys.executable, "-m", module, "--ros-args", *args],
        cwd=REPO,
        env=ros_env(domain_id()),
        capture_output=True,
        text=True,
        timeout=60,
    )
    out = res.stdout + res.stderr
    assert res.returncode == 2, out
    assert needle in out and "Traceback" not in out, out
