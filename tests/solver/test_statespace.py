"""State-space export (issue 5, item 4): files round-trip, and the exported (A, B, C, D, E)
simulated with scipy.signal.lsim equals simulate_batch."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal
from support import WHEELS

from flexride_ros.solver.batch import simulate_batch
from flexride_ros.solver.discrete import discretize
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import params_from_mapping
from flexride_ros.solver.statespace import export_state_space, load_state_space, state_space


def lsim_exported(ss, t, u, z0=None):
    """Y = lsim(A, B, C, D) + E u' (left difference of u, the solver's convention)."""
    x0 = np.zeros(len(ss["A"])) if z0 is None else z0 - ss["B1"] @ u[0]
    _, y, _ = scipy.signal.lsim(
        scipy.signal.StateSpace(ss["A"], ss["B"], ss["C"], ss["D"]), u, t, X0=x0
    )
    du = np.vstack([np.zeros((1, u.shape[1])), np.diff(u, axis=0) / (t[1] - t[0])])
    return y + du @ ss["E"].T


# 2 analytical modes: with the 16-mode default (modes to ~15 kHz, w dt ~ 100) lsim's own expm
# agrees with the batch only to ~1e-5, which would hide an export error of that size.
_SMALL = {"model.basis": "analytical", "model.flexible_modes": 2}


@pytest.mark.parametrize(
    "mapping",
    [
        _SMALL,
        {
            **_SMALL,
            **WHEELS,
            "actuators.enabled": True,
            "output.seats": [1.0, 3.0],
            "model.structural_damping": 0.02,
        },
        {
            "model.type": "rigid",
            "wheels.front.mass": 40.0,
            "wheels.front.tyre_stiffness": 2e5,
            "actuators.enabled": True,
        },
    ],
)
def test_lsim_of_export_equals_simulate_batch(mapping, tmp_path):
    model = build_model(params_from_mapping(mapping))
    dt = 1e-3
    t = np.arange(0.0, 1.5, dt)
    rng = np.random.default_rng(1)
    m = model.system.n_inputs
    u = np.cumsum(rng.normal(size=(len(t), m)), axis=0) * 1e-3
    u[0] = 0.0
    if m == 4:
        u[:, 2:] = 300.0 * rng.normal(size=(len(t), 2))
        u[0, 2:] = 0.0
    ss = load_state_space(export_state_space(model, tmp_path / "m.npz"))
    res = simulate_batch(
        discretize(model.system, model.outputs, dt, acceleration_output="instant"), u
    )
    y = lsim_exported(ss, t, u)
    scale = np.maximum(np.abs(res.outputs).max(axis=0), 1e-300)
    err = np.max(np.abs(y - res.outputs) / scale)
    assert err < 1e-8, err
    assert ss["output_names"] == list(res.names) and ss["input_names"] == list(
        model.system.input_names
    )


def test_json_and_npz_agree_and_are_documented(tmp_path):
    model = build_model(params_from_mapping({**WHEELS, "actuators.enabled": True}))
    a = load_state_space(export_state_space(model, tmp_path / "m.json"))
    b = load_state_space(export_state_space(model, tmp_path / "m.npz"))
    for k in ("A", "B", "C", "D", "E", "B1"):
        np.testing.assert_array_equal(a[k], b[k])
    for k in ("state_names", "input_names", "input_units", "output_names", "output_units"):
        assert a[k] == b[k]
    doc = json.loads((tmp_path / "m.json").read_text())
    assert "x = z - B1 u" in doc["convention"] and doc["input_units"] == ["m", "m", "N", "N"]
    n = model.system.n_dof
    assert len(a["state_names"]) == 2 * n and a["A"].shape == (2 * n, 2 * n)
    # force inputs never shift the state and have no derivative feedthrough
    assert np.all(a["B1"][:, 2:] == 0) and np.all(a["E"][:, 2:] == 0)
    # the derivative feedthrough is real for the damper-force outputs (exported, not dropped)
    assert a["E"][a["output_names"].index("tyre_load_front"), 0] == pytest.approx(150.0)
    with pytest.raises(ValueError, match="use .npz or .json"):
        export_state_space(model, tmp_path / "m.mat")


def test_state_space_from_system_and_outputs():
    model = build_model(params_from_mapping({}))
    a = state_space(model)
    b = state_space(system=model.system, outputs=model.outputs)
    np.testing.assert_array_equal(a["A"], b["A"])
    dm = discretize(model.system, model.outputs, 1e-3)
    np.testing.assert_allclose(a["B"], dm.B, rtol=1e-14, atol=0)
    np.testing.assert_allclose(a["D"], dm.Ds, rtol=1e-14, atol=0)
    np.testing.assert_allclose(a["E"], dm.Dd, rtol=1e-14, atol=0)
