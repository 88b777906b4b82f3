"""``flexride simulate --road BAG`` on recordings made the way the sim node makes them (no ROS).

A recording is written with :class:`McapRecorder` from a Stepper run of an actuated model
(random road and random actuator forces), under remapped topic names, with the parameters
and ``rate_hz`` stored as the node stores them. Asserted:

* the replay finds the remapped road and force topics from the recording's own topic map
  (``flexride.recording``), without ``--front-topic`` / ``--rear-topic``;
* it applies the recorded forces and reproduces the recorded bounce to 1e-9 m (the same
  discretisation: rounding only), where the same replay without the forces is millimetres off;
* a bag of an actuated model without its force topics replays with 0 N and says so.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from flexride_ros.recording.mcap_recorder import McapRecorder
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import params_from_mapping, params_to_flat
from flexride_ros.solver.stepper import Stepper

RATE_HZ = 500
N = 1000
T0_NS = 1_765_000_000_123_000_000  # a wall-clock stamp, as the node records
NAMES = {
    "road/front": "/x/rf",
    "road/rear": "/car/road/rear",
    "actuator/front": "/af",
    "actuator/rear": "/car/actuator/rear",
    "bounce": "/car/body/bounce",
}


def _recording(path, forces_recorded: bool = True):
    params = params_from_mapping(
        {
            "actuators.enabled": True,
            "model.flexible_modes": 4,
            "suspension.front.stiffness": 41000.0,
        }
    )
    model = build_model(params)
    dm = model.discretize(1.0 / RATE_HZ)
    rng = np.random.default_rng(5)
    road = np.cumsum(rng.normal(scale=2e-4, size=(N, 2)), axis=0)
    forces = rng.uniform(-400.0, 400.0, size=(N, 2))
    u = np.hstack([road, forces])
    st = Stepper(dm, u0=u[0])
    y = np.empty((N, dm.n_outputs))
    y[0] = st.outputs
    for k in range(1, N):
        y[k] = st.step_inputs(u[k])
    stored = {**params_to_flat(params), "rate_hz": RATE_HZ}
    topics = ["road/front", "road/rear", "bounce"] + (
        ["actuator/front", "actuator/rear"] if forces_recorded else []
    )
    with McapRecorder(
        path,
        output_names=dm.output_names,
        dof_names=list(model.system.dof_names),
        station_positions=[],
        bag=True,
        topic_names=NAMES,
        topics=topics,
        actuator_topics=True,
        rate_hz=RATE_HZ,
        metadata={"flexride.parameters": stored},
    ) as rec:
        for k in range(N):
            rec.record_step(
                T0_NS + k * (1_000_000_000 // RATE_HZ), u[k, 0], u[k, 1], y[k], forces=u[k, 2:]
            )
    return dm, u, y


def _simulate(bag, out, *extra):
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "flexride_ros.cli",
            "simulate",
            "--road",
            str(bag),
            "--outputs",
            "bounce",
            "--out",
            str(out),
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )


def test_remapped_actuated_recording_replays_with_its_forces(tmp_path):
    dm, u, y = _recording(tmp_path / "run")
    r = _simulate(tmp_path / "run", tmp_path / "replay.npz")
    assert r.returncode == 0, r.stderr
    assert (
        "using the parameters recorded in" in r.stderr
        and "replaying the actuator forces" in r.stderr
    ), r.stderr
    got = np.load(tmp_path / "replay.npz")
    bounce = y[:, dm.index("bounce")]
    assert got["bounce"].shape == (N,)
    np.testing.assert_allclose(got["bounce"], bounce, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(got["time"]), 1.0 / RATE_HZ, rtol=1e-12)
    # the same inputs without the forces: far from the recording (the check above can fail)
    st = Stepper(dm, u0=np.r_[u[0, :2], 0.0, 0.0])
    passive = [st.outputs[dm.index("bounce")]] + [
        st.step_inputs(np.r_[u[k, :2], 0.0, 0.0])[dm.index("bounce")] for k in range(1, N)
    ]
    assert np.max(np.abs(np.array(passive) - bounce)) > 1e-4


def test_actuated_recording_without_forces_replays_passive_and_says_so(tmp_path):
    _recording(tmp_path / "run", forces_recorded=False)
    r = _simulate(tmp_path / "run", tmp_path / "replay.npz")
    assert r.returncode == 0, r.stderr
    assert "holds no actuator forces; replaying with 0 N" in r.stderr, r.stderr


@pytest.mark.parametrize("given", ["/x/rf", "x/rf"])
def test_an_explicit_front_topic_still_wins(tmp_path, given):
    _recording(tmp_path / "run")
    r = _simulate(tmp_path / "run", tmp_path / "replay.npz", "--front-topic", given)
    assert r.returncode == 0, r.stderr
    r = _simulate(tmp_path / "run", tmp_path / "replay2.npz", "--front-topic", "/nowhere")
    assert r.returncode == 2 and "no topic named /nowhere" in r.stderr, r.stderr


def test_a_bag_directory_without_metadata_points_to_reindex(tmp_path):
    _recording(tmp_path / "run")
    (tmp_path / "run" / "metadata.yaml").unlink()
    r = _simulate(tmp_path / "run", tmp_path / "replay.npz")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no metadata.yaml" in lines[0] and "rosbag2 reindex" in lines[0], (
        r.stderr
    )
    (tmp_path / "empty").mkdir()
    r = _simulate(tmp_path / "empty", tmp_path / "replay.npz")
    assert r.returncode == 2 and "not a road file or a rosbag2 bag" in r.stderr, r.stderr
