"""The `flexride` CLI as a user runs it: a real subprocess, real files."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def flexride(*args, check=True):
    res = subprocess.run(
        [sys.executable, "-m", "flexride_ros.cli", *map(str, args)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check:
        assert res.returncode == 0, res.stderr[-3000:]
    return res


def test_modes_json_is_pure_and_matches_reference():
    res = flexride("modes", "--preset", "paper", "--count", "4", "--json")
    data = json.loads(res.stdout)  # nothing but JSON on stdout
    assert set(data) == {"omega_rad_s", "frequency_hz"}
    w = np.array(data["omega_rad_s"])
    # model.md §5 converged reference values (rad/s)
    np.testing.assert_allclose(w, [10.48375, 18.25535, 243.8931, 670.1126], rtol=1e-5)
    np.testing.assert_allclose(np.array(data["frequency_hz"]) * 2 * np.pi, w, rtol=1e-12)
    assert np.all(np.diff(w) > 0)


def test_modes_fem_agrees_with_analytical():
    a = json.loads(flexride("modes", "--preset", "rig", "--count", "6", "--json").stdout)
    f = json.loads(
        flexride(
            "modes",
            "--preset",
            "rig",
            "--count",
            "6",
            "--json",
            "--method",
            "fem",
            "--elements",
            "200",
        ).stdout
    )
    np.testing.assert_allclose(f["omega_rad_s"], a["omega_rad_s"], rtol=1e-5)


def test_rigid_modes_use_the_closed_form():
    res = flexride("modes", "--preset", "paper_rigid", "--count", "2", "--json")
    w = np.array(json.loads(res.stdout)["omega_rad_s"])
    assert w.shape == (2,) and np.all(w > 0)


def _write_road(path, t, front, rear):
    np.savetxt(
        path,
        np.column_stack([t, front, rear]),
        delimiter=",",
        header="time,front,rear",
        comments="",
    )


def test_simulate_csv_roundtrip_matches_batch(tmp_path):
    from flexride_ros.config import load_preset
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model

    # irregular time stamps: the CLI resamples linearly onto 1/rate
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.5e-3, 3e-3, 800))
    t -= t[0]
    front = 0.02 * np.sin(2 * np.pi * 1.3 * t)
    rear = 0.02 * np.sin(2 * np.pi * 1.3 * (t - 0.3))
    road = tmp_path / "road.csv"
    _write_road(road, t, front, rear)
    out = tmp_path / "out.csv"
    flexride("simulate", "--preset", "paper", "--road", road, "--out", out, "--rate", 500)
    data = np.genfromtxt(out, delimiter=",", names=True)
    for col in (
        "time",
        "bounce",
        "pitch",
        "deflection_mid",
        "accel_cg",
        "susp_force_front",
        "eta_1",
    ):
        assert col in data.dtype.names
    tt = np.arange(len(data)) / 500.0
    np.testing.assert_allclose(data["time"], tt, atol=1e-12)
    assert tt[-1] <= t[-1] < tt[-1] + 1 / 500
    u = np.column_stack([np.interp(tt, t, front), np.interp(tt, t, rear)])
    model = build_model(load_preset("paper"))
    ref = simulate_batch(discretize(model.system, model.outputs, 1 / 500), u)
    for name in ("bounce", "pitch", "deflection_mid"):
        # the CSV carries 9 significant digits (half a unit of the 9th: <= 5e-9 relative)
        np.testing.assert_allclose(
            data[name], ref.outputs[:, ref.names.index(name)], rtol=5.1e-9, atol=0
        )


def test_simulate_npz_and_overrides(tmp_path):
    t = np.linspace(0, 1, 101)
    np.savez(tmp_path / "road.npz", time=t, front=0.01 * t, rear=0.0 * t)
    flexride(
        "simulate",
        "--road",
        tmp_path / "road.npz",
        "--out",
        tmp_path / "o.npz",
        "--model",
        "rigid",
    )
    data = np.load(tmp_path / "o.npz")
    assert "eta_1" not in data.files and len(data["time"]) == 1001
    flexride(
        "simulate",
        "--road",
        tmp_path / "road.npz",
        "--out",
        tmp_path / "o6.npz",
        "--flexible-modes",
        6,
    )
    assert "eta_6" in np.load(tmp_path / "o6.npz").files


@pytest.mark.parametrize(
    "content, needle",
    [
        ("time,front\n0,0\n1,0\n", "rear"),
        ("time,front,rear\n0,0,0\n0,0,0\n", "line 3"),
        ("time,front,rear\n0,0,0\n1,nan,0\n", "line 3"),
        ("", "empty"),
    ],
)
def test_simulate_bad_road_is_one_line_exit_2(tmp_path, content, needle):
    road = tmp_path / "bad.csv"
    road.write_text(content)
    res = flexride("simulate", "--road", road, "--out", tmp_path / "o.csv", check=False)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "bad.csv" in lines[0] and needle in lines[0], res.stderr


def test_bad_params_file_exit_2(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text("vehicle:\n  mass: -3\n")
    res = flexride("modes", "--params", p, check=False)
    assert res.returncode == 2 and "vehicle.mass" in res.stderr and "Traceback" not in res.stderr


def test_ss_export_json_and_npz(tmp_path):
    import scipy.linalg

    from flexride_ros.solver.statespace import load_state_space

    flexride("ss", "--preset", "paper", "--out", tmp_path / "m.json")
    flexride("ss", "--preset", "paper", "--model", "rigid", "--out", tmp_path / "r.npz")
    ss = load_state_space(tmp_path / "m.json")
    from flexride_ros.config import load_preset
    from flexride_ros.solver import build_model

    nz = 2 * build_model(load_preset("paper")).system.n_dof  # [q, q'] of the preset's model
    assert np.asarray(ss["A"]).shape == (nz, nz) and ss["input_names"] == ["front", "rear"]
    # the poles of A are those of the second-order model: |lambda| of the undamped pair ~ omega_n
    poles = scipy.linalg.eigvals(np.asarray(ss["A"]))
    assert np.all(poles.real < 0)
    rigid = load_state_space(tmp_path / "r.npz")
    assert rigid["A"].shape == (4, 4) and "bounce" in rigid["output_names"]
    res = flexride("ss", "--out", tmp_path / "m.txt", check=False)
    assert res.returncode == 2 and "m.txt" in res.stderr


def test_simulate_actuator_model_runs_passive(tmp_path):
    """A model with actuator inputs simulates a road file with zero actuator force."""
    t = np.linspace(0, 0.5, 51)
    np.savez(tmp_path / "road.npz", time=t, front=0.01 * np.sin(8 * t), rear=0.0 * t)
    p = tmp_path / "act.yaml"
    p.write_text("actuators:\n  enabled: true\n")
    flexride(
        "simulate", "--params", p, "--road", tmp_path / "road.npz", "--out", tmp_path / "a.npz"
    )
    flexride("simulate", "--road", tmp_path / "road.npz", "--out", tmp_path / "b.npz")
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    # same physics; only the rounding of the larger expm differs (the default's stiffest retained
    # mode, ~15 kHz, has w dt ~ 100 at 1 ms: rounding ~2e-8 of the peak, 1e-13 with 2 modes)
    np.testing.assert_allclose(
        a["bounce"], b["bounce"], rtol=0, atol=1e-7 * np.max(np.abs(b["bounce"]))
    )


def test_simulate_road_chunks_join_exactly():
    """The CLI runs long roads in chunks (for the progress bar): the joins must be exact."""
    from flexride_ros.cli.commands import simulate_road

    rng = np.random.default_rng(11)
    u = np.cumsum(rng.normal(size=(2500, 2)), axis=0) * 1e-4
    t = np.arange(len(u)) * 1e-3
    # the analytical basis: the 16-mode augmented default rounds each restart at ~3e-8 of the peak
    # (the stiff modes' accelerations; the same with the former join code),
    # tests/solver/test_streaming.py
    from flexride_ros.solver.params import params_from_mapping

    params = params_from_mapping({"model.flexible_modes": 2, "model.basis": "analytical"})
    names, _, whole = simulate_road(params, t, u, 1000.0)
    _, _, chunked = simulate_road(params, t, u, 1000.0, chunk=333)
    np.testing.assert_allclose(chunked, whole, rtol=0, atol=1e-12 * np.abs(whole).max())


def test_simulate_says_when_the_rate_cannot_carry_the_generated_road(tmp_path):
    from support import run_cli

    args = ["simulate", "--preset", "paper", "--road-kind", "iso8608", "--duration", "0.5"]
    rc, _, err = run_cli(
        *args, "--road-opt", "speed=40", "--rate", "500", "--out", "a.csv", cwd=tmp_path
    )
    assert rc == 0, err
    assert "400 Hz" in err and "raise the rate above 800 Hz" in err, err
    rc, _, err = run_cli(
        *args, "--road-opt", "speed=40", "--rate", "1000", "--out", "b.csv", cwd=tmp_path
    )
    assert rc == 0 and "Nyquist" not in err, err
