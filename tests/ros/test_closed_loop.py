"""Skyhook control of the flexible half car in a real ROS graph, and the control law alone.

Closed loop (``@pytest.mark.ros``, ``@pytest.mark.serial``: the loop delay depends on free
CPU): the ``flexride_sim`` node (``actuators.enabled``, ISO 8608 class C road at 20 m/s, fixed
seed, 1 kHz) and the ``flexride_skyhook`` node run as two processes in their own DDS domain.
Two runs on the same road for the same sim time, one after the other, each in its own domain:

* skyhook: ``skyhook.coefficient`` 2000 N s/m, ``skyhook.force_limit`` 2000 N;
* passive: skyhook running with ``enabled:=false`` (it publishes 0 N, so the loop's DDS
  traffic is that of the active run), at nice 19: with 0 N its physics does not depend on
  its timing.  It runs after the skyhook run, not beside it, so that the skyhook loop has
  the CPU (docs/measurements.md, "Closed-loop skyhook test: the two runs one after the other").

Each run records an MCAP file.  The recorded inputs as used (road front/rear and the actuator
forces of every step) are replayed through the solver's :class:`Stepper`; the replay
reproduces the recorded bounce exactly, so its ``accel_cg`` is the node's.  The Wk-weighted
(ISO 2631-1) r.m.s. ``a_w`` of the CG acceleration is computed with ``comfort_metrics`` over
the same sim-time window of both runs (the first ``DISCARD_S`` s left out: DDS discovery, done
~0.13 s into the run as the forces show; the Wk filter starts at rest with the body).

Record length: ``DURATION`` 5 s, a 4 s comfort window.  Over 40 road seeds (offline, same
window, step-mean accelerations) the skyhook/passive a_w ratio has a standard deviation of
0.017 (passive a_w 6.8 %) around 0.82 / 0.83 / 0.85 for a loop delay of 1 / 2 / 3 steps: the
reduction is ~9 standard errors from zero and ``MARGIN`` = 0.92 is 5.2 of them away at the
1-2 steps of a node that gets its CPU (3.7 at 3 steps; a 12 s window: 6.8).  On this test's
road (seed 7) the ratio is 0.84 / 0.85 / 0.88 / 0.91 at 1 / 2 / 3 / 4 steps for 4 s and
0.83 / 0.84 / 0.86 / 0.89 for 12 s: what decides the test is the loop delay (hence
``serial``), not the record length (docs/measurements.md, "Test infrastructure: suite time and the
length of the long tests").

``model.structural_damping = 0.02``: the paper's beam has no structural damping, so its first
bending mode (38.8 Hz) would be damped only by the suspension dampers at the beam ends.
Welded steel frames and bodies have 1-5 % modal damping (joints, trim); 2 % is a
conservative, realistic value.  Even so the bending band (20-60 Hz) carries most of the
passive Wk a_w^2 on this road: the paper's model has no tyres, so the road's short
wavelengths reach the body directly.  The skyhook acts on the absolute body velocity at the
suspension points, which includes the bending motion of the beam ends, so it damps both the
rigid modes and the bending mode; its benefit falls with the loop delay (offline on this road,
a few steps cost a few points, and beyond ~6 ms it is worse than passive), which the test
measures from the recording and prints.
Asserted: skyhook a_w below ``MARGIN`` x passive (MARGIN = 0.92, i.e. at least 8 % lower).

Independent offline check: the same closed loop simulated in pure Python (``Stepper.step_inputs``
with the force computed from the previous step's body velocity, a one-step delay like the DDS
loop at its fastest) on the passive run's recorded road gives a reduction the ROS result must
approach (at least half of it) and cannot beat by more than rounding plus 3 points (a longer
delay only costs): the ROS figure is the physics of the loop, not an artefact.
"""

from __future__ import annotations

import math
import os
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from rosutil import REPO, NodeProcess, TestClient, domain_id, have_rclpy

from bench.closed_loop import matched_delays, node_delay_figures
from flexride_ros.ros.skyhook_node import check_parameter, skyhook_force

RATE = 1000  # Hz
#: s of sim time per run (a 5 s comfort window when the loop closes at once, 2 s at
#: FIRST_FORCE_S)
DURATION = 6.0
#: the latest sim time of the first actuator force: DDS discovery between the two nodes took
#: up to 2.8 s here (idle, serial phase); before it the loop is open and the forces are 0
FIRST_FORCE_S = 3.5
DISCARD_S = 1.0  # s left out of the comfort window (discovery: forces from ~0.13 s)
C_SKY = 2000.0  # N s/m
F_MAX = 2000.0  # N
SEED = 7
ZETA = 0.02
MARGIN = 0.92  # skyhook a_w < MARGIN * passive a_w (offline 0.84-0.88 at 1-3 steps, seed 7)

SIM_PARAMS = {
    "road.source": "iso8608",
    "road.iso8608.class": "C",
    "road.iso8608.seed": SEED,
    "road.speed": 20.0,
    "actuators.enabled": True,
    "model.structural_damping": ZETA,
    "rate_hz": RATE,
    "duration": DURATION,
}
SOLVER_OVERRIDES = {"actuators.enabled": True, "model.structural_damping": ZETA}
TOPICS = ("road/front", "road/rear", "actuator/front", "actuator/rear", "bounce")

ros = pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed")


# ----------------------------------------------------------------------------------------
# the control law (plain pytest, no ROS)
# ----------------------------------------------------------------------------------------


def test_skyhook_force_law():
    assert skyhook_force(0.1, 2000.0, 1e6) == pytest.approx(-200.0)  # opposes upward motion
    assert skyhook_force(-0.05, 2000.0, 1e6) == pytest.approx(100.0)  # pushes a falling body up
    assert skyhook_force(0.0, 2000.0, 100.0) == 0.0
    assert math.copysign(1.0, skyhook_force(0.0, 2000.0, 100.0)) == 1.0  # no -0.0 on the wire
    assert skyhook_force(5.0, 2000.0, 1500.0) == -1500.0  # saturated
    assert skyhook_force(-5.0, 2000.0, 1500.0) == 1500.0
    assert skyhook_force(1.0, 2000.0, 0.0) == 0.0  # zero limit: no force
    assert skyhook_force(0.3, 0.0, 1500.0) == 0.0
    for bad in (math.nan, math.inf, -math.inf):
        assert skyhook_force(bad, 2000.0, 1500.0) == 0.0  # never NaN to an actuator
    v = np.linspace(-2, 2, 401)
    f = np.array([skyhook_force(x, 3000.0, 1000.0) for x in v])
    assert np.all(np.abs(f) <= 1000.0) and np.all(np.diff(f) <= 0)  # bounded, monotone


def test_skyhook_parameter_checks():
    assert check_parameter("skyhook.coefficient", 2500.0) is None
    assert check_parameter("skyhook.coefficient", 3000) is None
    assert "must be >= 0 and <= 1e+06 N s/m, got -1.0" in check_parameter(
        "skyhook.coefficient", -1.0
    )
    assert "finite" in check_parameter("skyhook.force_limit", math.inf)
    assert "number" in check_parameter("skyhook.force_limit", "big")
    assert "number" in check_parameter("skyhook.force_limit", True)
    assert "bool" in check_parameter("enabled", 1)
    assert check_parameter("enabled", False) is None


# ----------------------------------------------------------------------------------------
# offline closed loop and MCAP replay (shared by the ROS tests)
# ----------------------------------------------------------------------------------------


def _dm():
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping

    model = build_model(params_from_mapping(dict(SOLVER_OVERRIDES)))
    return discretize(model.system, model.outputs, 1.0 / RATE)


def read_inputs(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sim times ns, inputs (N, 4) = road front, rear, force front, rear, recorded bounce)."""
    from flexride_ros.recording.mcap_reader import read_messages

    col = {t: i for i, t in enumerate(TOPICS)}
    rows: dict[int, list[float]] = {}
    for topic, t_ns, raw in read_messages(path, ["/" + t for t in TOPICS], decode=False):
        rows.setdefault(t_ns, [math.nan] * len(TOPICS))[col[topic.lstrip("/")]] = (
            struct.unpack_from("<d", raw, 4)[0]
        )
    ts = np.array(sorted(rows), dtype=np.int64)
    data = np.array([rows[t] for t in ts])
    return ts, data[:, :4], data[:, 4]


def replay(dm, u: np.ndarray) -> np.ndarray:
    """Outputs (N, ny) of the recorded inputs from static equilibrium (row 0 = t_0)."""
    from flexride_ros.solver.stepper import Stepper

    st = Stepper(dm, u0=u[0])
    out = np.empty((u.shape[0], dm.n_outputs))
    out[0] = st.outputs
    for k in range(1, u.shape[0]):
        out[k] = st.step_inputs(u[k])
    return out


def offline_closed_loop(
    dm, road: np.ndarray, c: float, limit: float, delay: int = 1
) -> np.ndarray:
    """Closed loop in pure Python: the force of step k from the body velocity of step k - delay.

    ``road`` (N, 2) front/rear; returns the outputs (N, ny) (row 0 = t_0, forces 0 there).
    """
    from flexride_ros.solver.stepper import Stepper

    ivf, ivr = dm.index("body_velocity_front"), dm.index("body_velocity_rear")
    n = road.shape[0]
    u = np.zeros(4)
    u[:2] = road[0]
    st = Stepper(dm, u0=u)
    out = np.empty((n, dm.n_outputs))
    out[0] = st.outputs
    for k in range(1, n):
        u[0], u[1] = road[k]
        if k - delay >= 0:
            y = out[k - delay]
            u[2] = skyhook_force(y[ivf], c, limit)
            u[3] = skyhook_force(y[ivr], c, limit)
        out[k] = st.step_inputs(u)
    return out


def wk_rms(accel_cg: np.ndarray, discard_s: float = DISCARD_S) -> float:
    from flexride_ros.solver.comfort import comfort_metrics

    # row 0 is t_0 (at rest); the window starts discard_s into the run (DISCARD_S unless given)
    return comfort_metrics(accel_cg[1:], RATE, "Wk", discard_s=discard_s).a_w


def comfort_start_s(runs) -> float:
    """Start of the comfort window of the ROS runs: DISCARD_S, or 0.5 s after the first actuator
    force when the two nodes matched late (once ~1.9 s into a run under load), so that the
    skyhook run's window holds the closed loop only; every a_w compared uses the same window."""
    return max(DISCARD_S, runs["skyhook"]["first_force_s"] + 0.5)


# ----------------------------------------------------------------------------------------
# the two runs in a real ROS graph
# ----------------------------------------------------------------------------------------


def _niced(increment: int):
    """preexec_fn: lower the child's CPU priority (its children, the output process, inherit
    it)."""

    def apply() -> None:
        os.nice(increment)

    return apply


class _Pair:
    """One closed loop: a skyhook node and a sim node in their own DDS domain, recording."""

    def __init__(self, tmp_path, name: str, enabled: bool, nice: int = 0) -> None:
        self.name, self.domain, self.nice = name, domain_id(), nice
        self.path = tmp_path / f"{name}.mcap"
        self.sim: NodeProcess | None = None
        self.sky = NodeProcess(
            "flexride_ros.ros.skyhook_node",
            {"skyhook.coefficient": C_SKY, "skyhook.force_limit": F_MAX, "enabled": enabled},
            self.domain,
            preexec_fn=_niced(nice) if nice else None,
        )

    def start_sim(self) -> None:
        assert self.sky.wait_for_line("skyhook c =", 60), self.sky.text()
        self.t0 = time.monotonic()
        self.sim = NodeProcess(
            "flexride_ros.ros.sim_node",
            {**SIM_PARAMS, "record.path": str(self.path)},
            self.domain,
            preexec_fn=_niced(self.nice) if self.nice else None,
        )

    def finish(self) -> dict:
        assert self.sim is not None
        rc = self.sim.wait(timeout=DURATION + 90)
        wall = time.monotonic() - self.t0
        assert rc == 0, self.sim.text()
        sky_rc = self.sky.stop()
        assert sky_rc == 0, self.sky.text()
        sim_text, sky_text = self.sim.text(), self.sky.text()
        summary = [ln for ln in sim_text.splitlines() if ln.startswith("flexride_sim:")]
        print(
            f"\n[{self.name}, nice {self.nice}] {summary[-1] if summary else sim_text[-400:]} "
            f"(process wall {wall:.1f} s)"
        )
        print(f"[{self.name}] {[ln for ln in sky_text.splitlines() if 'answered' in ln]}")
        ts, u, bounce = read_inputs(self.path)
        return {
            "ts": ts,
            "u": u,
            "bounce": bounce,
            "sim_text": sim_text,
            "sky_text": sky_text,
            "path": self.path,
        }

    def kill(self) -> None:
        for p in (self.sim, self.sky):
            if p is not None and p.proc.poll() is None:
                p.stop()


@pytest.fixture(scope="module")
def loops(tmp_path_factory):
    """The skyhook run, then the passive run, each in its own DDS domain.

    The skyhook run, whose loop delay is measured, has the CPU to itself.  The passive run
    (forces exactly 0 N, so its physics does not depend on its timing) runs at the lowest CPU
    priority (nice 19); its steps may be late, every one is still recorded, and its replay and
    road are checked exactly."""
    tmp = tmp_path_factory.mktemp("closed_loop")
    pairs = {
        "skyhook": _Pair(tmp, "skyhook", enabled=True),
        "passive": _Pair(tmp, "passive", enabled=False, nice=19),
    }
    try:
        runs = {}
        for name, pair in pairs.items():
            pair.start_sim()
            runs[name] = pair.finish()
        dm = _dm()
    finally:
        for pair in pairs.values():
            pair.kill()
    for r in runs.values():
        r["y"] = replay(dm, r["u"])
        f = np.flatnonzero(np.any(r["u"][:, 2:] != 0.0, axis=1))
        r["first_force_s"] = f[0] / RATE if f.size else math.nan
    print(
        f"\nfirst nonzero actuator force at sim t = {runs['skyhook']['first_force_s']:.3f} s "
        f"(comfort window from {DISCARD_S} s)"
    )
    return dm, runs


@ros
@pytest.mark.slow
@pytest.mark.serial
@pytest.mark.ros
def test_recordings_complete_and_replay_exact(loops):
    dm, runs = loops
    n = int(round(DURATION * RATE)) + 1
    for name, r in runs.items():
        assert r["u"].shape == (n, 4), (name, r["u"].shape)
        assert np.all(np.diff(r["ts"]) == 1_000_000_000 // RATE), name
        assert np.all(np.isfinite(r["u"])), name
        # the replay of the recorded inputs reproduces the node's published state exactly
        err = np.max(np.abs(r["y"][:, dm.index("bounce")] - r["bounce"]))
        assert err < 1e-9, (name, err)
    # same road in both runs (same seed, same sim times)
    assert np.array_equal(runs["passive"]["u"][:, :2], runs["skyhook"]["u"][:, :2])
    assert np.ptp(runs["passive"]["u"][:, 0]) > 0.01  # a real road, m
    # passive: the actuators carried exactly 0 N; skyhook: forces on most of the steps
    assert np.all(runs["passive"]["u"][:, 2:] == 0.0)
    f = runs["skyhook"]["u"][:, 2:]
    # from the first force on (the DDS match of the two nodes: ~0.13 s idle, 1.2 s seen under
    # load): forces on nearly every step; the loop must be closed well within the run
    first = int(np.flatnonzero(np.any(f != 0.0, axis=1))[0])
    assert first < FIRST_FORCE_S * RATE, f"first actuator force only at {first / RATE:.3f} s"
    live = np.mean(f[first:] != 0.0)
    assert live > 0.95, (
        f"actuator forces on only {live:.1%} of the steps after the first at {first / RATE:.3f} s"
    )
    assert np.max(np.abs(f)) <= F_MAX


@ros
@pytest.mark.slow
@pytest.mark.serial
@pytest.mark.ros
def test_forces_are_the_skyhook_law_with_a_causal_delay(loops):
    """Every recorded force is the control law applied to the body velocity of an EARLIER
    step (delay >= 1 step): the loop really goes through the skyhook node and DDS."""
    dm, runs = loops
    r = runs["skyhook"]
    ivf, ivr = dm.index("body_velocity_front"), dm.index("body_velocity_rear")
    d_f = matched_delays(r["u"][:, 2], r["y"][:, ivf], C_SKY, F_MAX)
    d_r = matched_delays(r["u"][:, 3], r["y"][:, ivr], C_SKY, F_MAX)
    d = np.concatenate([d_f, d_r])
    sat = np.mean(np.abs(r["u"][:, 2:]) >= F_MAX)
    hist = {k: float(np.mean(d == k)) for k in range(0, 6)}
    print(
        "\nloop delay (steps of 1 ms): "
        + ", ".join(f"{k}: {100 * v:.1f} %" for k, v in hist.items())
        + f", >5: {100 * np.mean(d > 5):.1f} %, unmatched {100 * np.mean(d < 0):.2f} %, "
        f"median {np.median(d[d >= 0]):.0f}, p99 {np.percentile(d[d >= 0], 99):.0f}; "
        f"saturated {100 * sat:.2f} % of the steps"
    )
    # forces on most steps from the first one on (the DDS match of the two nodes: ~0.13 s idle,
    # up to ~1.9 s seen when the four nodes of both loops start together under load)
    first_s = r["first_force_s"]
    assert first_s < FIRST_FORCE_S, f"first actuator force only at {first_s:.3f} s"
    assert d.size > 0.8 * 2 * (DURATION - first_s) * RATE, (d.size, first_s)
    assert np.mean(d < 0) < 0.001, "forces that are no skyhook response to a published velocity"
    assert not np.any(d == 0), "a force computed from the same step's velocity (acausal)"
    assert np.median(d[d >= 0]) <= 10, "the loop delay is not the one of an event-driven node"
    # the node's own figure (from the stamps the skyhook echoes) is the one matched here
    node = node_delay_figures(node_loop_delay(r["sim_text"]))
    ok = d[d >= 0]
    assert node is not None, r["sim_text"][-600:]
    assert node[0] == int(np.median(ok)), (node, np.median(ok))
    assert abs(node[1] - int(np.percentile(ok, 99, method="inverted_cdf"))) <= 1, node


def node_loop_delay(sim_text: str) -> str:
    """The ``loop delay ...`` figures of the sim's summary line ('' if none)."""
    line = [ln for ln in sim_text.splitlines() if ln.startswith("flexride_sim:")][-1]
    return line.split("loop delay ", 1)[1].split(";", 1)[0] if "loop delay " in line else ""


@ros
@pytest.mark.slow
@pytest.mark.serial
@pytest.mark.ros
def test_a_user_written_controller_closes_the_loop(tmp_path):
    """examples/skyhook_controller.py (plain rclpy, rclpy.spin, message objects) in the loop:
    every force is the skyhook law of an earlier step's velocity, the node measures the loop
    delay from the stamps it echoes, and that figure is the one matched in the recording."""
    from flexride_ros.recording.mcap_reader import read_messages

    domain = domain_id()
    path = tmp_path / "user.mcap"
    ctl = NodeProcess(
        "",
        {"skyhook.coefficient": C_SKY, "skyhook.force_limit": F_MAX},
        domain,
        cmd=[sys.executable, str(REPO / "examples" / "skyhook_controller.py")],
    )
    sim = None
    try:
        time.sleep(1.0)
        assert ctl.proc.poll() is None, ctl.text()
        sim = NodeProcess(
            "flexride_ros.ros.sim_node",
            {**SIM_PARAMS, "duration": 5.0, "record.path": str(path)},
            domain,
        )
        assert sim.wait(timeout=90) == 0, sim.text()
    finally:
        rc = ctl.stop(signal.SIGINT)
        if sim is not None and sim.proc.poll() is None:
            sim.stop()
    assert rc == 0, ctl.text()
    from flexride_ros.recording.cdr import read_joint_state

    rows: dict[int, list] = {}
    for topic, t_ns, raw in read_messages(
        path, ["/body_velocity", "/actuator/front", "/actuator/rear"], decode=False
    ):
        val = (
            read_joint_state(raw).velocity
            if topic == "/body_velocity"
            else struct.unpack_from("<d", raw, 4)
        )
        rows.setdefault(t_ns, {})[topic] = val
    ts = sorted(rows)
    v = np.array([rows[t]["/body_velocity"] for t in ts])
    f = np.array([[rows[t]["/actuator/front"][0], rows[t]["/actuator/rear"][0]] for t in ts])
    d = np.concatenate([matched_delays(f[:, j], v[:, j], C_SKY, F_MAX) for j in (0, 1)])
    ok = d[d >= 0]
    print(
        f"\nuser controller: {sim.text().splitlines()[-1]}\n"
        f"matched delay: median {np.median(ok):.0f}, "
        f"p99 {np.percentile(ok, 99):.0f}, {d.size} forces, {np.sum(d < 0)} unmatched"
    )
    on = np.flatnonzero(np.any(f != 0.0, axis=1))
    assert on.size and on[0] < FIRST_FORCE_S * RATE, on[:1]  # the loop closed (DDS discovery)
    assert d.size > 0.9 * 2 * (len(ts) - on[0]), (d.size, len(ts), on[0])  # and stayed closed
    assert np.mean(d < 0) < 0.001 and not np.any(d == 0)  # the law, causally
    node = node_delay_figures(node_loop_delay(sim.text()))
    assert node is not None and node[0] == int(np.median(ok)), (node, np.median(ok))
    assert abs(node[1] - int(np.percentile(ok, 99, method="inverted_cdf"))) <= 1, node


@ros
@pytest.mark.slow
@pytest.mark.serial
@pytest.mark.ros
def test_flexride_simulate_replays_the_skyhook_recording_with_its_forces(loops, tmp_path):
    """``flexride simulate --road <skyhook recording>`` applies the recorded actuator forces
    (the model is actuated from the recorded parameters) and reproduces the recorded bounce;
    without them the replay would be off by millimetres (checked on the same inputs)."""
    import subprocess
    import sys

    dm, runs = loops
    r = runs["skyhook"]
    out = tmp_path / "replay.npz"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "flexride_ros.cli",
            "simulate",
            "--road",
            str(r["path"]),
            "--outputs",
            "bounce",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert "replaying the actuator forces recorded in" in res.stderr, res.stderr
    got = np.load(out)["bounce"]
    assert got.shape == r["bounce"].shape
    np.testing.assert_allclose(got, r["bounce"], rtol=0, atol=1e-9)
    u0 = r["u"].copy()
    u0[:, 2:] = 0.0
    assert (
        np.max(np.abs(replay(dm, u0)[:, dm.index("bounce")] - r["bounce"])) > 1e-4
    )  # the forces matter


@ros
@pytest.mark.slow
@pytest.mark.serial
@pytest.mark.ros
def test_skyhook_lowers_weighted_body_acceleration(loops):
    """The must-show figure: Wk a_w of the CG acceleration, skyhook vs passive."""
    dm, runs = loops
    ia = dm.index("accel_cg")
    t0 = comfort_start_s(runs)
    a_p = wk_rms(runs["passive"]["y"][:, ia], t0)
    a_s = wk_rms(runs["skyhook"]["y"][:, ia], t0)
    print(
        f"\nclosed loop over DDS, ISO 8608 C at 20 m/s, seed {SEED}, zeta {ZETA}, "
        f"{DURATION - t0:g} s window: Wk a_w passive {a_p:.4f} m/s^2, skyhook "
        f"{a_s:.4f} m/s^2, ratio {a_s / a_p:.4f} ({100 * (1 - a_s / a_p):.1f} % lower)"
    )
    assert a_p > 0.5  # the road really excites the body
    assert a_s < MARGIN * a_p, (a_p, a_s)


@ros
@pytest.mark.slow
@pytest.mark.serial
@pytest.mark.ros
def test_offline_closed_loop_gives_a_comparable_reduction(loops):
    dm, runs = loops
    ia = dm.index("accel_cg")
    road = runs["passive"]["u"][:, :2]
    y_pas = offline_closed_loop(dm, road, 0.0, F_MAX)
    y_sky = offline_closed_loop(dm, road, C_SKY, F_MAX, delay=1)
    y_sky2 = offline_closed_loop(dm, road, C_SKY, F_MAX, delay=2)
    # the offline passive run is the ROS passive run (the recorded inputs ARE the road)
    np.testing.assert_allclose(y_pas[:, ia], runs["passive"]["y"][:, ia], rtol=0, atol=1e-9)
    t0 = comfort_start_s(runs)
    a_p = wk_rms(y_pas[:, ia], t0)
    red_off = 1 - wk_rms(y_sky[:, ia], t0) / a_p
    red_off2 = 1 - wk_rms(y_sky2[:, ia], t0) / a_p
    red_ros = 1 - wk_rms(runs["skyhook"]["y"][:, ia], t0) / wk_rms(runs["passive"]["y"][:, ia], t0)
    print(
        f"\nWk a_w reduction: offline delay 1 step {100 * red_off:.1f} %, delay 2 steps "
        f"{100 * red_off2:.1f} %, ROS graph {100 * red_ros:.1f} %"
    )
    assert red_off > 1 - MARGIN  # the physics alone gives the margin
    assert red_ros >= 0.5 * red_off, (red_ros, red_off)
    assert red_ros <= red_off + 0.03, (red_ros, red_off)  # a delay >= 1 step cannot do better


# ----------------------------------------------------------------------------------------
# the skyhook node alone over DDS: law, saturation, parameters
# ----------------------------------------------------------------------------------------


@ros
@pytest.mark.ros
def test_skyhook_node_answers_and_validates_parameters():
    """body_velocity in, one actuator/command out per message: effort = the law in name order
    front, rear, stamped with the velocity's stamp; bad messages ignored and counted."""
    from sensor_msgs.msg import JointState

    domain = domain_id()
    sky = NodeProcess(
        "flexride_ros.ros.skyhook_node",
        {"skyhook.coefficient": 1000, "skyhook.force_limit": 300.0},
        domain,
    )
    client = TestClient(domain, name="skyhook_test_client")
    got: list[tuple[tuple[str, ...], tuple[int, int], tuple[float, ...]]] = []
    seq = iter(range(1, 10**6))
    try:
        assert sky.wait_for_line("skyhook c = 1000", 60), (
            sky.text()
        )  # an int accepted for a double
        client.node.create_subscription(
            JointState,
            "actuator/command",
            lambda m: client._append(
                got, (tuple(m.name), (m.header.stamp.sec, m.header.stamp.nanosec), tuple(m.effort))
            ),
            10,
        )
        pub = client.node.create_publisher(JointState, "body_velocity", 10)

        def velocity(v, names=("front", "rear")) -> tuple[int, int]:
            msg = JointState(name=list(names), velocity=list(v))
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000, next(seq)
            pub.publish(msg)
            return msg.header.stamp.sec, msg.header.stamp.nanosec

        def exchange(v: list[float], expect: tuple[float, float], timeout: float = 15.0) -> None:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                stamp = velocity(v)
                if client.wait_for(
                    lambda stamp=stamp: any(
                        g == (("front", "rear"), stamp, expect) for g in got[-5:]
                    ),
                    0.2,
                ):
                    return
            raise AssertionError(f"no {expect} for {v}: got {got[-3:]}\n" + sky.text())

        exchange([0.1, -0.2], (-100.0, 200.0))
        exchange([1.0, -1.0], (-300.0, 300.0))  # saturated
        res = client.set_parameters("flexride_skyhook", {"skyhook.coefficient": -5.0})
        assert not res[0].successful and "skyhook.coefficient" in res[0].reason, res[0].reason
        res = client.set_parameters("flexride_skyhook", {"skyhook.force_limit": math.nan})
        assert not res[0].successful, res[0].reason
        assert client.get_parameters(
            "flexride_skyhook", ["skyhook.coefficient", "skyhook.force_limit"]
        ) == [1000.0, 300.0]  # state unchanged
        exchange([0.1, -0.2], (-100.0, 200.0))
        res = client.set_parameters(
            "flexride_skyhook", {"skyhook.coefficient": 2000.0, "skyhook.force_limit": 1e4}
        )
        assert all(r.successful for r in res), [r.reason for r in res]
        exchange([0.1, -0.2], (-200.0, 400.0))
        n_before = len(got)
        velocity([math.nan, 0.1])  # ignored, counted
        time.sleep(0.5)  # the node keeps only the newest message (depth 1)
        exchange([0.1, -0.2], (-200.0, 400.0))
        velocity([0.1])  # too short: ignored
        time.sleep(0.5)
        res = client.set_parameters("flexride_skyhook", {"enabled": False})
        assert res[0].successful, res[0].reason
        exchange([0.1, -0.2], (0.0, 0.0))  # disabled: 0 N, still alive
        assert all(math.isfinite(x) for _, _, e in got[n_before:] for x in e)
        assert client.set_parameters("flexride_skyhook", {"enabled": True})[0].successful
        exchange([0.1, -0.2], (-200.0, 400.0))
        # SIGINT: the node's last word is 0 N on both actuators, unstamped
        assert sky.stop(signal.SIGINT) == 0, sky.text()
        assert client.wait_for(lambda: got[-1] == (("front", "rear"), (0, 0), (0.0, 0.0)), 20.0), (
            got[-3:]
        )
    finally:
        client.close()
        rc = sky.stop()
    assert rc == 0, sky.text()
    assert "2 ignored" in sky.text(), sky.text()


@ros
@pytest.mark.ros
@pytest.mark.parametrize(
    "arg, needle",
    [
        ("skyhook.coefficient:=-5.0", "skyhook.coefficient: must be >= 0 and <= 1e+06 N s/m"),
        ("enabled:=3", "enabled: expected a bool, e.g. -p enabled:=true; got 3"),
    ],
)
def test_skyhook_node_invalid_startup_parameters_exit_2(arg, needle):
    from rosutil import REPO, ros_env

    res = subprocess.run(
        [sys.executable, "-m", "flexride_ros.ros.skyhook_node", "--ros-args", "-p", arg],
        cwd=REPO,
        env=ros_env(domain_id()),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2, res.stdout + res.stderr
    assert needle in res.stderr and "Traceback" not in res.stderr, res.stderr


# ----------------------------------------------------------------------------------------
# why DURATION is enough (offline, no ROS; ~1 min):
# `PYTHONPATH=tests:. python tests/ros/test_closed_loop.py`
# ----------------------------------------------------------------------------------------


def window_statistics(
    seeds=range(40), windows_s=(2.0, 3.0, 4.0, 6.0, 12.0), delays=(1, 2, 3)
) -> str:
    """Skyhook/passive Wk a_w ratio over road seeds for comfort windows of ``windows_s`` (after
    ``DISCARD_S``) with the offline closed loop at ``delays`` steps: mean, standard deviation
    (the standard error of one run's ratio) and worst seed; a markdown table."""
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping
    from flexride_ros.solver.road import make_road_source

    model = build_model(params_from_mapping(dict(SOLVER_OVERRIDES)))
    dm = _dm()
    ia = dm.index("accel_cg")
    t = np.arange(int((DISCARD_S + max(windows_s)) * RATE) + 1) / RATE
    ratios = np.empty((len(seeds), len(windows_s), len(delays)))
    passive = np.empty((len(seeds), len(windows_s)))
    for i, seed in enumerate(seeds):
        road = np.column_stack(
            make_road_source(
                "iso8608", road_class="C", seed=seed, speed=20.0, wheelbase=model.wheelbase
            ).sample(t)
        )
        y_p = offline_closed_loop(dm, road, 0.0, F_MAX)[:, ia]
        y_s = [offline_closed_loop(dm, road, C_SKY, F_MAX, delay=d)[:, ia] for d in delays]
        for j, w in enumerate(windows_s):
            n = int(round((DISCARD_S + w) * RATE)) + 1
            passive[i, j] = wk_rms(y_p[:n])
            ratios[i, j] = [wk_rms(y[:n]) / passive[i, j] for y in y_s]
    lines = [
        "| window (s) | passive a_w sd | "
        + " | ".join(f"ratio, delay {d}: mean / sd / worst" for d in delays)
        + " |",
        "|---|---|" + "---|" * len(delays),
    ]
    for j, w in enumerate(windows_s):
        cells = [
            f"{ratios[:, j, k].mean():.3f} / {ratios[:, j, k].std(ddof=1):.3f} / "
            f"{ratios[:, j, k].max():.3f}"
            for k in range(len(delays))
        ]
        lines.append(
            f"| {w:g} | {100 * passive[:, j].std(ddof=1) / passive[:, j].mean():.1f} % | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(window_statistics())
