"""Step-mean acceleration outputs (``model.acceleration_output: mean``, solver/discrete.py).

Definition under test: an output row with an acceleration term ``Ca q''`` reports at ``t_k`` the
exact mean of that term over ``(t_{k-1}, t_k]``, i.e. ``Ca (q'(t_k) - q'(t_{k-1})) / dt``; its
other terms stay sample values. Independent reference: the continuous system rebuilt here from
M, C, K with ``np.linalg.solve`` and run through ``scipy.signal.lsim`` (FOH, ``interp=True``),
whose velocities at the samples are differenced here. Tolerance: lsim's velocities are exact to
~1e-13 of their scale; differencing over one step multiplies that by ``1 / (w dt)`` for the
slowest content, so 1e-8 of each column's peak leaves orders of margin and still catches a
wrong interval (the instantaneous value differs by > 1e-2 of the peak on these roads).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from support import random_system, two_mass_system

from flexride_ros.solver import build_model, discretize, params_from_mapping, simulate_batch
from flexride_ros.solver.discrete import DEFAULT_ACCELERATION_OUTPUT
from flexride_ros.solver.params import ParamsError, RideParams
from flexride_ros.solver.stepper import Stepper
from flexride_ros.solver.streaming import simulate_chunked


def _rough_road(N, m, seed, scale=1e-3):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(N, m)), axis=0) * scale


def _lsim_reference(s, o, u, dt, z0):
    """Mean-convention outputs from lsim velocities (module docstring)."""
    n, m = s.n_dof, s.n_inputs
    A = np.block(
        [[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(s.M, s.K), -np.linalg.solve(s.M, s.C)]]
    )
    B0 = np.vstack([np.zeros((n, m)), np.linalg.solve(s.M, s.K_in)])
    B1 = np.vstack([np.zeros((n, m)), np.linalg.solve(s.M, s.C_in)])
    # shifted state z~ = z - B1 u removes u' (model.md §7); z = z~ + B1 u
    sysc = scipy.signal.StateSpace(A, B0 + A @ B1, np.eye(2 * n), B1)
    t = np.arange(len(u)) * dt
    _, z, _ = scipy.signal.lsim(sysc, u, t, X0=z0 - B1 @ u[0], interp=True)
    q, qd = z[:, :n], z[:, n:]
    du = np.vstack([np.zeros((1, m)), np.diff(u, axis=0) / dt])
    sample = q @ o.Cq.T + qd @ o.Cv.T + u @ o.Du.T + du @ o.Ddu.T
    mean_acc = np.vstack([np.zeros((1, o.Ca.shape[0])), np.diff(qd @ o.Ca.T, axis=0) / dt])
    # row 0: the instantaneous value at rest with zero road velocity
    qdd0 = np.linalg.solve(s.M, s.K_in @ u[0] - s.C @ qd[0] - s.K @ q[0])
    y = sample + mean_acc
    y[0] = sample[0] + o.Ca @ qdd0
    return y


def _stepper_outputs(dm, u, z0=None):
    st = Stepper(dm, u0=u[0], z0=z0)
    return np.array([st.outputs.copy()] + [st.step_inputs(u[k]).copy() for k in range(1, len(u))])


@pytest.mark.parametrize("case", ["two_mass", "random0", "random1"])
def test_mean_equals_lsim_velocity_difference(case):
    if case == "two_mass":
        s, o = two_mass_system()
        dt, z0 = 2e-3, None
    else:
        s, o = random_system(int(case[-1]) + 30, n=4, ny=8)  # rows mix Ca with every other term
        dt, z0 = 5e-3, np.random.default_rng(3).normal(size=8) * 1e-3
    u = _rough_road(400, 2, 4, scale=1e-2)
    dm = discretize(s, o, dt, acceleration_output="mean")
    assert dm.acceleration_output == "mean" and len(dm.mean_rows) > 0
    z0 = dm.static_state(u[0]) if z0 is None else z0
    ref = _lsim_reference(s, o, u, dt, z0)
    scale = np.abs(ref).max(axis=0)
    got = _stepper_outputs(dm, u, z0)
    assert np.all(np.abs(got - ref) <= 1e-8 * scale), np.max(np.abs(got - ref) / scale, axis=0)
    for method in ("modal", "blocked", "dlsim"):
        r = simulate_batch(dm, u, z0, method=method, chunk=61)
        assert np.all(np.abs(r.outputs - ref) <= 1e-8 * scale), method
    # the test can fail: the instantaneous acceleration is far from the step mean on this road
    inst = _stepper_outputs(discretize(s, o, dt, acceleration_output="instant"), u, z0)
    rows = list(dm.mean_rows)
    assert np.max(np.abs(inst[:, rows] - ref[:, rows]) / scale[rows]) > 1e-2


def test_mean_rows_and_untouched_rows():
    s, o = two_mass_system()
    dm_m = discretize(s, o, 1e-3, acceleration_output="mean")
    dm_i = discretize(s, o, 1e-3, acceleration_output="instant")
    assert [o.names[i] for i in dm_m.mean_rows] == ["a1", "a2"] and dm_i.mean_rows == ()
    u = _rough_road(300, 2, 5)
    y_m, y_i = simulate_batch(dm_m, u).outputs, simulate_batch(dm_i, u).outputs
    other = [j for j in range(len(o.names)) if j not in dm_m.mean_rows]
    np.testing.assert_array_equal(y_m[:, other], y_i[:, other])  # same GEMM columns
    np.testing.assert_array_equal(y_m[0], y_i[0])  # row 0: instantaneous
    # the step mean of a1 is the velocity difference of v1 over the step
    v1, a1 = o.names.index("v1"), o.names.index("a1")
    np.testing.assert_allclose(
        y_m[1:, a1], np.diff(y_m[:, v1]) / 1e-3, rtol=0, atol=1e-9 * np.abs(y_m[:, a1]).max()
    )


@pytest.mark.parametrize("mode", ["triangle", "mean", "instant"])
def test_ride_model_stepper_batch_streaming_agree(mode):
    # analytical basis: the models whose solver rounding is below 1e-10 (test_stepper_batch.py)
    rm = build_model(
        params_from_mapping(
            {
                "model.flexible_modes": 4,
                "model.basis": "analytical",
                "model.acceleration_output": mode,
            }
        )
    )
    dm = rm.discretize(1e-3)
    assert dm.acceleration_output == mode
    u = _rough_road(3000, 2, 6, scale=1e-4)
    Y = _stepper_outputs(dm, u)
    scale = np.abs(Y).max(axis=0)
    scale[scale == 0] = 1.0
    for method in ("modal", "blocked"):
        r = simulate_batch(dm, u, method=method, chunk=700)
        assert np.all(np.abs(r.outputs - Y) <= 1e-10 * scale), method
    ch = simulate_chunked(dm, u, 777)
    assert np.all(np.abs(ch.outputs - Y) <= 1e-10 * scale)
    cols = [dm.index("accel_cg"), dm.index("bounce")]
    sub = simulate_batch(dm, u, names=["accel_cg", "bounce"])  # a subset keeps its mean rows
    assert np.all(np.abs(sub.outputs - Y[:, cols]) <= 1e-10 * scale[cols])


def test_key_default_and_errors():
    assert DEFAULT_ACCELERATION_OUTPUT == RideParams().model.acceleration_output
    s, o = two_mass_system()
    assert discretize(s, o, 1e-3).acceleration_output == DEFAULT_ACCELERATION_OUTPUT
    rm = build_model(
        params_from_mapping(
            {
                "model.flexible_modes": 2,
                "model.basis": "analytical",
                "model.acceleration_output": "instant",
            }
        )
    )
    assert discretize(rm, 1e-3).acceleration_output == "instant"
    assert discretize(rm, 1e-3, acceleration_output="mean").acceleration_output == "mean"
    with pytest.raises(ValueError, match="acceleration_output"):
        discretize(s, o, 1e-3, acceleration_output="average")
    with pytest.raises(ParamsError, match="model.acceleration_output"):
        params_from_mapping({"model.acceleration_output": "average"})
