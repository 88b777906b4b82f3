"""The state-space export as python-control and scipy users take it (arrays in, a system out).

* Velocity-input form (road displacement AND road velocity as explicit inputs, E = 0):
  ``control.forced_response`` with the exact derivative of a smooth road equals
  ``simulate_batch`` on the same road, and both converge to the same continuous answer.
* The shifted form's ``(A, B, C, D)`` alone drops ``E``: the accelerations are wrong (this
  is what the velocity form is for), and ``to_scipy()`` refuses those outputs.
* ``scipy.signal.lsim`` of ``to_scipy()`` equals ``simulate_batch`` where it applies.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

control = pytest.importorskip("control")

from flexride_ros.solver import build_model, discretize, simulate_batch, state_space  # noqa: E402

W1, W2 = 2 * np.pi * 1.1, 2 * np.pi * 3.7  # rad/s, road harmonics
T_RAMP = 0.3  # s, smooth start (the road and its slope start at 0)


def road(t):
    s = np.clip(t, 0.0, None)
    ramp = 1.0 - np.exp(-((s / T_RAMP) ** 2))
    return (0.01 * np.sin(W1 * s) + 0.004 * np.sin(W2 * s + 0.3)) * ramp


def road_velocity(t):
    """The exact derivative of :func:`road` (m/s), written out (not a finite difference)."""
    s = np.clip(t, 0.0, None)
    g = np.exp(-((s / T_RAMP) ** 2))
    f = 0.01 * np.sin(W1 * s) + 0.004 * np.sin(W2 * s + 0.3)
    df = 0.01 * W1 * np.cos(W1 * s) + 0.004 * W2 * np.cos(W2 * s + 0.3)
    return np.where(t > 0.0, df * (1.0 - g) + f * 2.0 * s / T_RAMP**2 * g, 0.0)


def _roads(model, dt, duration_s=1.0):
    t = np.arange(0.0, duration_s + dt / 2, dt)
    tau = model.wheelbase / 10.0  # 10 m/s: rear = front delayed
    u = np.column_stack([road(t), road(t - tau)])
    du = np.column_stack([road_velocity(t), road_velocity(t - tau)])
    return t, u, du


def _batch_with_exact_velocity(model, dt, t, u, du):
    """simulate_batch, its u' feed-through re-based from the left difference to the exact u'.

    The batch run's state is exact for the piecewise-linear road; only its outputs' direct
    ``E u'`` term uses the left slope (u_k - u_{k-1}) / dt, an O(dt) convention. Replacing it
    by the exact derivative makes both sides describe the same smooth road.
    """
    res = simulate_batch(
        discretize(model, dt, acceleration_output="instant"), u
    )  # sample values, as lsim
    left = np.vstack([np.zeros((1, u.shape[1])), np.diff(u, axis=0) / dt])
    return res, res.outputs + (du - left) @ state_space(model).E.T


def _rel_err(y, ref):
    scale = np.abs(ref).max(axis=0)
    e = np.abs(y - ref).max(axis=0) / np.where(scale > 0, scale, 1.0)
    return np.where(scale > 0, e, np.abs(y).max(axis=0))


def test_velocity_form_in_python_control_equals_simulate_batch(model):
    ssv = state_space(model, velocity_inputs=True)
    assert ssv.input_names == ("front", "rear", "front_velocity", "rear_velocity")
    assert not np.any(ssv.E) and not np.any(ssv.B1)
    sysv = control.ss(ssv.A, ssv.B, ssv.C, ssv.D)  # taken as is: proper, no E
    worst = {}
    for dt in (2e-4, 1e-4):
        t, u, du = _roads(model, dt)
        res, ref = _batch_with_exact_velocity(model, dt, t, u, du)
        y = control.forced_response(
            sysv, T=t, U=np.hstack([u, du]).T, X0=np.zeros(len(ssv.A))
        ).outputs.T
        err = _rel_err(y, ref)
        worst[dt] = err
        # The two discretizations differ only inside each sample: the batch drives the state
        # with the secant slope of the road, forced_response with the linear interpolation of
        # its exact derivative -- a zero-mean difference whose effect is O((w dt)^2 / 12) of
        # a mode's own response. The worst output is the 670 rad/s bending mode's velocity:
        # (670 * 1e-4)^2 / 12 = 3.7e-4 at dt = 0.1 ms; 1e-3 leaves a margin of about 2.
        tol = 1e-3 * (dt / 1e-4) ** 2
        assert err.max() < tol, (dt, res.names[int(np.argmax(err))], err.max())
        # the accelerations, which the dropped-E system gets wrong below, to 1e-5
        assert err[res.index("accel_cg")] < 1e-5 * (dt / 1e-4) ** 2
    # and both converge to the same continuous answer: halving dt divides the gap by 4
    i = int(np.argmax(worst[1e-4]))
    assert 3.5 < worst[2e-4][i] / worst[1e-4][i] < 4.5


def test_shifted_abcd_alone_drops_e_and_to_scipy_refuses_those_outputs(model):
    dt = 1e-4
    t, u, du = _roads(model, dt)
    ss = state_space(model)
    res, ref = _batch_with_exact_velocity(model, dt, t, u, du)
    y = control.forced_response(
        control.ss(ss.A, ss.B, ss.C, ss.D), T=t, U=u.T, X0=np.zeros(len(ss.A))
    ).outputs.T
    i = res.index("accel_cg")
    # without E u' the CG acceleration is off by the order of itself on this road
    assert np.abs(y[:, i] - ref[:, i]).max() > 0.2 * np.abs(ref[:, i]).max()
    with pytest.raises(ValueError, match="accel_cg"):
        ss.to_scipy()
    with pytest.raises(ValueError, match="velocity_inputs"):
        ss.to_scipy(["bounce", "accel_cg"])


def test_lsim_of_to_scipy_equals_simulate_batch(model):
    """Shifted form, outputs without E: exact for the piecewise-linear road (lsim interp=True is
    the same first-order hold), so the two agree to rounding (1e-8 of each output's peak)."""
    dt = 1e-3
    t, u, _ = _roads(model, dt, duration_s=2.0)
    res = simulate_batch(model.discretize(dt), u)
    ss = state_space(model)
    names = [n for n, row in zip(ss.output_names, ss.E) if not np.any(row)]
    assert {"bounce", "pitch", "deflection_mid", "susp_defl_front"} <= set(names)
    z0 = model.discretize(dt).static_state(u[0])
    _, y, _ = scipy.signal.lsim(ss.to_scipy(names), u, t, X0=ss.initial_state(z0, u[0]))
    ref = np.column_stack([res[n] for n in names])
    assert _rel_err(y, ref).max() < 1e-8


def test_lsim_of_the_velocity_form_equals_python_control(model):
    """Scipy and python-control take the same arrays and agree (the same FOH algorithm)."""
    dt = 5e-4
    t, u, du = _roads(model, dt)
    ssv = state_space(model, velocity_inputs=True)
    U = np.hstack([u, du])
    _, y_scipy, _ = scipy.signal.lsim(ssv.to_scipy(), U, t)
    y_ctl = control.forced_response(control.ss(ssv.A, ssv.B, ssv.C, ssv.D), T=t, U=U.T).outputs.T
    assert _rel_err(y_scipy, y_ctl).max() < 1e-8


def test_velocity_form_of_an_actuated_model_keeps_the_force_inputs():
    from support import WHEELS

    from flexride_ros.solver import params_from_mapping

    m = build_model(params_from_mapping({**WHEELS, "actuators.enabled": True}))
    ssv = state_space(m, velocity_inputs=True)
    assert ssv.input_names == (
        "front",
        "rear",
        "force_front",
        "force_rear",
        "front_velocity",
        "rear_velocity",
    )
    assert ssv.input_units == ("m", "m", "N", "N", "m/s", "m/s")
    # the same frequency response as the shifted form with u' = j w u (forces have no u' term)
    ss = state_space(m)
    w = 37.0
    n = len(ss.A)
    H_shift = ss.C @ np.linalg.solve(1j * w * np.eye(n) - ss.A, ss.B) + ss.D + 1j * w * ss.E
    Hv = ssv.C @ np.linalg.solve(1j * w * np.eye(n) - ssv.A, ssv.B) + ssv.D
    H_vel = Hv[:, :4] + 1j * w * np.hstack([Hv[:, 4:], np.zeros((Hv.shape[0], 2))])
    np.testing.assert_allclose(H_vel, H_shift, rtol=1e-9, atol=1e-9 * np.abs(H_shift).max())
