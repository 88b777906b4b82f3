"""Real-time Stepper and vectorized simulate_batch.

The stepper is checked against the allocating reference step of the DiscreteModel (itself
validated against solve_ivp / closed forms in test_discrete.py); the batch run against the
stepper, for every method, across chunk boundaries.
"""

from __future__ import annotations

import sys
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st_
from support import random_system, two_mass_system

from flexride_ros.solver.batch import modal_decomposition, simulate_batch
from flexride_ros.solver.discrete import discretize
from flexride_ros.solver.stepper import Stepper
from flexride_ros.solver.system import OutputMap, SecondOrderSystem


def stepper_outputs(dm, u, z0=None):
    st = Stepper(dm, u0=u[0], z0=z0)
    Y = [st.outputs.copy()]
    for k in range(1, len(u)):
        Y.append(st.step_inputs(u[k]).copy())
    return np.array(Y), st


def rough_road(N, m, seed):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(N, m)), axis=0) * 1e-3


def critically_damped_system():
    """Two identical critically damped 1-DOF oscillators: defective (Jordan) poles of Phi."""
    M = np.eye(2)
    K = np.diag([400.0, 400.0])
    C = np.diag([40.0, 40.0])  # c = 2 sqrt(k m): double pole at -20
    s = SecondOrderSystem(M, C, K, np.diag([400.0, 400.0]), np.diag([40.0, 0.0]), ("a", "b"))
    o = OutputMap(
        ("a", "b", "acc_a"),
        np.array([[1.0, 0], [0, 1.0], [0, 0]]),
        np.zeros((3, 2)),
        np.array([[0, 0], [0, 0], [1.0, 0]]),
        np.zeros((3, 2)),
        np.zeros((3, 2)),
        ("m", "m", "m/s^2"),
    )
    return s, o


# ---- stepper ------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["instant", "mean", "triangle"])
def test_stepper_matches_reference_step_and_fast_path(mode):
    s, o = random_system(11)
    dm = discretize(s, o, 4e-3, acceleration_output=mode)
    u = rough_road(200, 2, 1)
    z0 = np.linspace(-1, 1, 6) * 1e-3
    st_fast = Stepper(dm, u0=u[0], z0=z0)
    st_gen = Stepper(dm, u0=u[0], z0=z0)
    zt = dm.to_shifted(z0, u[0])
    hist = dm.start_history(z0, u[0])  # h_{k-4} .. h_{k-1} of the triangle rows
    for k in range(1, len(u)):
        zt_prev, zt = zt, dm.step_shifted(zt, u[k - 1], u[k])
        y_ref = dm.output_after_step(zt_prev, u[k - 1], zt, u[k], history=hist)
        hist = np.vstack([hist[1:], (dm.Hz @ zt + dm.Hu @ u[k])[None]])
        if mode == "instant":
            np.testing.assert_allclose(
                y_ref,
                dm.output_shifted(zt, u[k], (u[k] - u[k - 1]) / dm.dt),
                rtol=0,
                atol=1e-14 * np.abs(y_ref).max(),
            )
        y_fast = st_fast.step(u[k, 0], u[k, 1])
        y_gen = st_gen.step_inputs(u[k])
        tol = 1e-12 * np.abs(y_ref).max()
        if mode == "triangle":
            # the fused step rows and the reference each round h at ~2 eps of |h|; a row weights
            # h by Ch (row sums of |Ch| up to ~3 here) and the kernel by its |weights| (sum 20/3)
            # over dt^2
            eps_h = 4 * np.finfo(float).eps * np.abs(hist).max()
            tol += 20 / 3 * np.abs(dm.Ch).sum(axis=1).max() * eps_h / dm.dt**2
        np.testing.assert_allclose(y_fast, y_ref, rtol=0, atol=tol)
        np.testing.assert_array_equal(y_fast, y_gen)
    np.testing.assert_allclose(st_fast.state, dm.to_physical(zt, u[-1]), rtol=0, atol=1e-14)


def test_initial_outputs_time_and_count():
    s, o = two_mass_system()
    dm = discretize(s, o, 2e-3)
    u0 = np.array([0.02, -0.01])
    st = Stepper(dm, u0=u0, t0=1.5)
    np.testing.assert_allclose(st.state, dm.static_state(u0))
    np.testing.assert_allclose(st.outputs, dm.output(dm.static_state(u0), u0, np.zeros(2)))
    assert st.time_s == 1.5 and st.step_count == 0
    y = st.step(0.02, -0.01)
    assert y is st.step(0.02, -0.01)  # the documented reused buffer
    assert st.step_count == 2 and st.time_s == pytest.approx(1.504, abs=1e-15)
    assert st.get("x1") == y[0] and st.output_names == o.names
    with pytest.raises(KeyError, match="x1"):
        st.get("nope")
    st.reset(u0=[0.0, 0.0], z0=np.array([0.01, 0.0, 0.0, 0.0]))
    assert st.step_count == 0 and st.time_s == 0.0
    np.testing.assert_allclose(st.state, [0.01, 0.0, 0.0, 0.0])
    st.state = np.zeros(4)
    assert st.get("x1") == 0.0


def test_state_setter_keeps_physical_state():
    s, o = two_mass_system()
    dm = discretize(s, o, 2e-3)
    st = Stepper(dm, u0=[0.05, 0.05])
    z = np.array([0.01, 0.02, -0.3, 0.4])
    st.state = z
    np.testing.assert_allclose(st.state, z, rtol=0, atol=1e-16)
    np.testing.assert_allclose(st.outputs, dm.output(z, [0.05, 0.05], [0.0, 0.0]))


def test_set_model_is_continuous_in_physical_state():
    """Change the damping mid-run: q, q' do not jump; the run continues as a fresh start."""
    s, o = two_mass_system(c1=400.0)
    s2, _ = two_mass_system(c1=2500.0, c3=900.0)
    dm1, dm2 = discretize(s, o, 2e-3), discretize(s2, o, 2e-3)
    u = rough_road(120, 2, 3) * 20
    st = Stepper(dm1, u0=u[0])
    for k in range(1, 60):
        st.step(*u[k])
    z_before = st.state
    y_before = st.outputs.copy()
    st.set_model(dm2)
    np.testing.assert_allclose(st.state, z_before, rtol=0, atol=1e-15)
    # Displacement and velocity outputs (x1, x2, v1, v2) are continuous across the switch.
    np.testing.assert_allclose(st.outputs[:4], y_before[:4], rtol=0, atol=1e-15)
    # Subsequent steps equal a fresh stepper on dm2 started from the same physical state.
    ref = Stepper(dm2, u0=u[59], z0=z_before)
    for k in range(60, 120):
        np.testing.assert_allclose(st.step(*u[k]), ref.step(*u[k]), rtol=1e-13, atol=1e-13)
    assert st.step_count == 119
    # The naive switch (keeping z~) WOULD jump: the test can tell the difference.
    zt_kept = dm1.to_shifted(z_before, u[59])
    assert np.abs(dm2.to_physical(zt_kept, u[59]) - z_before).max() > 1e-6


def test_set_model_new_dt_keeps_time_and_rejects_size_change():
    s, o = two_mass_system()
    st = Stepper(discretize(s, o, 1e-3))
    for _ in range(10):
        st.step(0.0, 0.01)
    st.set_model(discretize(s, o, 5e-3))
    st.step(0.0, 0.01)
    assert st.time_s == pytest.approx(0.015, abs=1e-15) and st.step_count == 11
    s3, o3 = random_system(0, n=3)
    with pytest.raises(ValueError, match="state size"):
        st.set_model(discretize(s3, o3, 1e-3))
    s1, o1 = random_system(0, n=2, m=1)
    with pytest.raises(ValueError, match="inputs"):
        st.set_model(discretize(s1, o1, 1e-3))


def test_generic_inputs_and_shape_errors():
    s, o = random_system(12, n=3, m=3)
    dm = discretize(s, o, 1e-2)
    st = Stepper(dm)
    u = rough_road(30, 3, 4)
    Y, _ = stepper_outputs(dm, u)
    np.testing.assert_allclose(
        Y, simulate_batch(dm, u).outputs, rtol=0, atol=1e-10 * np.abs(Y).max()
    )
    with pytest.raises(TypeError, match="step_inputs"):
        st.step(0.0, 0.0)  # 3-input model: the 2-input fast path refuses
    before = st.state
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        st.step_inputs([1.0, 2.0])
    np.testing.assert_array_equal(st.state, before)
    assert st.step_count == 0
    with pytest.raises(ValueError, match="u0"):
        Stepper(dm, u0=[0.0, 0.0])
    with pytest.raises(ValueError, match="z0"):
        Stepper(dm, z0=np.zeros(5))
    with pytest.raises(TypeError, match="DiscreteModel"):
        Stepper(object())


@pytest.mark.parametrize("mode", ["instant", "mean", "triangle"])
def test_step_allocates_nothing(mode):
    """10k fast-path steps: no growth in allocated blocks, traced peak far below one array."""
    s, o = random_system(13, n=4, ny=30)
    st = Stepper(discretize(s, o, 1e-3, acceleration_output=mode))
    road = [float(x) for x in np.linspace(0, 0.01, 1000)]
    for _ in range(100):
        st.step(0.001, 0.002)  # warm up (lazy internals)
    tracemalloc.start()
    try:
        blocks0 = sys.getallocatedblocks()
        cur0, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for i in range(10000):
            r = road[i % 1000]
            st.step(r, r)
        cur1, peak = tracemalloc.get_traced_memory()
        blocks1 = sys.getallocatedblocks()
    finally:
        tracemalloc.stop()
    # One (30,) output array would be >= 240 bytes of data plus a ~100-byte header.
    assert peak - cur0 < 200, peak - cur0
    assert cur1 - cur0 < 100
    assert abs(blocks1 - blocks0) <= 5


# ---- batch --------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["auto", "modal", "blocked", "dlsim"])
@pytest.mark.parametrize("seed", [21, 22])
@pytest.mark.parametrize("mode", ["instant", "mean", "triangle"])
def test_batch_equals_stepper(method, seed, mode):
    s, o = random_system(seed, n=4, ny=9)
    dm = discretize(s, o, 3e-3, acceleration_output=mode)
    u = rough_road(700, 2, seed)
    z0 = np.random.default_rng(seed).normal(size=8) * 1e-3
    Y, st = stepper_outputs(dm, u, z0)
    r = simulate_batch(dm, u, z0, method=method, chunk=97)  # many chunk boundaries
    scale = np.abs(Y).max(axis=0)
    assert np.all(np.abs(r.outputs - Y) <= 1e-10 * scale)
    np.testing.assert_allclose(
        r.final_state, st.state, rtol=0, atol=1e-10 * np.abs(st.state).max()
    )
    np.testing.assert_array_equal(r.final_input, u[-1])
    assert r.method == ("modal" if method == "auto" else method)


def test_batch_names_time_and_row0():
    s, o = two_mass_system()
    dm = discretize(s, o, 2e-3)
    u = rough_road(50, 2, 5)
    r_all = simulate_batch(dm, u, t0=0.5)
    r = simulate_batch(dm, u, names=["f2", "x1"], t0=0.5)
    assert r.names == ("f2", "x1") and r.units == ("N", "m")
    # a subset of the output rows is another matrix product (BLAS may sum in another order,
    # and its kernels depend on the arrays' alignment): equal to a few ulps of the column scale
    for name, col in (("x1", r.get("x1")), ("f2", r.outputs[:, 0])):
        ref = r_all.get(name)
        np.testing.assert_allclose(col, ref, rtol=0, atol=1e-13 * np.abs(ref).max(), err_msg=name)
    np.testing.assert_allclose(r.time, 0.5 + 2e-3 * np.arange(50), rtol=0, atol=1e-15)
    y0 = Stepper(dm, u0=u[0]).outputs
    np.testing.assert_allclose(r_all.outputs[0], y0, rtol=0, atol=1e-13 * np.abs(y0).max())
    one = simulate_batch(dm, u[:1])
    assert one.outputs.shape == (1, 8)
    np.testing.assert_array_equal(one.final_state, dm.static_state(u[0]))
    with pytest.raises(KeyError, match="nope"):
        r.get("nope")


def test_batch_defective_poles_fall_back_to_blocked():
    s, o = critically_damped_system()
    dm = discretize(s, o, 1e-3)
    md = modal_decomposition(dm.Phi)
    assert md.cond > 1e6  # the eigenvector matrix is (nearly) singular
    u = rough_road(400, 2, 6)
    Y, _ = stepper_outputs(dm, u)
    r = simulate_batch(dm, u, chunk=64)
    assert r.method == "blocked"
    assert np.all(np.abs(r.outputs - Y) <= 1e-10 * np.abs(Y).max(axis=0))
    with pytest.raises(ValueError, match="ill-conditioned"):
        simulate_batch(dm, u, method="modal")


def test_batch_single_input_1d():
    s, o = random_system(23, n=2, m=1, ny=3)
    dm = discretize(s, o, 1e-2)
    u = rough_road(80, 1, 7)
    Y, _ = stepper_outputs(dm, u)
    r = simulate_batch(dm, u[:, 0])
    np.testing.assert_allclose(r.outputs, Y, rtol=0, atol=1e-10 * np.abs(Y).max())


def test_batch_bad_input_raises():
    s, o = two_mass_system()
    dm = discretize(s, o, 1e-3)
    with pytest.raises(ValueError, match=r"u must have shape \(N, 2\)"):
        simulate_batch(dm, np.zeros((10, 3)))
    with pytest.raises(ValueError, match=r"u must have shape"):
        simulate_batch(dm, np.zeros(10))
    with pytest.raises(ValueError, match="non-finite"):
        simulate_batch(dm, np.full((10, 2), np.nan))
    with pytest.raises(ValueError, match="method"):
        simulate_batch(dm, np.zeros((10, 2)), method="rk4")
    with pytest.raises(ValueError, match="z0"):
        simulate_batch(dm, np.zeros((10, 2)), z0=np.zeros(3))
    with pytest.raises(ValueError, match="chunk"):
        simulate_batch(dm, np.zeros((10, 2)), chunk=3)


# ---- with the real ride model (when the physics module is present) -----------------------


@pytest.mark.parametrize("modes", [2, 6])
def test_ride_model_batch_equals_stepper(modes):
    model = pytest.importorskip("flexride_ros.solver.model")
    from flexride_ros.solver.params import ModelOptions, RideParams

    # the analytical basis: the models this 1e-10 agreement was set for (the augmented default's
    # modes up to ~15 kHz make the modal decomposition's rounding ~3e-9)
    rm = model.build_model(
        RideParams(model=ModelOptions(flexible_modes=modes, basis="analytical"))
    )
    dm = discretize(rm.system, rm.outputs, 1e-3)
    # 50 mm x 0.5 m half-sine bump at 10 m/s, rear delayed by wheelbase / speed.
    t = np.arange(800) * 1e-3

    def bump(tt):
        x = 10.0 * tt - 0.2
        return np.where((x > 0) & (x < 0.5), 0.05 * np.sin(np.pi * np.clip(x, 0, 0.5) / 0.5), 0.0)

    u = np.column_stack([bump(t), bump(t - rm.wheelbase / 10.0)])
    Y, st = stepper_outputs(dm, u)
    r = simulate_batch(dm, u, chunk=300)
    assert r.method == "modal"
    scale = np.abs(Y).max(axis=0)
    scale[scale == 0] = 1.0
    assert np.all(np.abs(r.outputs - Y) <= 1e-10 * scale)
    # Before the bump the car rests at its static equilibrium: every output is 0 there.
    assert np.abs(Y[:10]).max() == 0.0
    assert np.abs(r["bounce"]).max() > 1e-3  # and the bump does move it (mm scale)


def test_batch_matches_scipy_lsim():
    """scipy.signal.lsim (interp=True) on the continuous shifted system, u' term added: the
    instantaneous outputs (the step means: tests/solver/test_accel_output.py)."""
    import scipy.signal

    s, o = two_mass_system()
    dm = discretize(s, o, 2e-3, acceleration_output="instant")
    u = rough_road(300, 2, 8) * 10
    sysc = scipy.signal.StateSpace(dm.A, dm.B, dm.Cz, dm.Ds)
    x0 = dm.to_shifted(dm.static_state(u[0]), u[0])
    _, y, _ = scipy.signal.lsim(sysc, u, np.arange(300) * dm.dt, X0=x0, interp=True)
    du = np.vstack([np.zeros((1, 2)), np.diff(u, axis=0) / dm.dt])
    y = y + du @ dm.Dd.T
    r = simulate_batch(dm, u)
    assert np.all(np.abs(r.outputs - y) <= 1e-9 * np.abs(y).max(axis=0))


def test_batch_out_buffer():
    s, o = two_mass_system()
    dm = discretize(s, o, 2e-3)
    u = rough_road(100, 2, 9)
    buf = np.full((100, 8), np.nan)
    r = simulate_batch(dm, u, out=buf)
    assert r.outputs is buf and np.all(np.isfinite(buf))
    np.testing.assert_array_equal(buf, simulate_batch(dm, u).outputs)
    with pytest.raises(ValueError, match="out must be"):
        simulate_batch(dm, u, out=np.zeros((100, 7)))


@settings(max_examples=15, deadline=None)
@given(
    n=st_.integers(1, 5),
    m=st_.integers(1, 3),
    ny=st_.integers(1, 6),
    seed=st_.integers(0, 2**31 - 1),
    dt=st_.sampled_from([1e-4, 1e-3, 1e-2, 0.1]),
    N=st_.integers(1, 150),
    chunk=st_.integers(16, 64),
)
def test_batch_equals_stepper_property(n, m, ny, seed, dt, N, chunk):
    s, o = random_system(seed, n=n, m=m, ny=ny)
    dm = discretize(s, o, dt)
    u = rough_road(N, m, seed)
    Y, stp = stepper_outputs(dm, u)
    r = simulate_batch(dm, u, chunk=chunk)
    scale = np.abs(Y).max(axis=0) + 1e-300
    assert np.all(np.abs(r.outputs - Y) <= 1e-10 * scale)
    np.testing.assert_allclose(
        r.final_state, stp.state, rtol=0, atol=1e-10 * (np.abs(stp.state).max() + 1e-300)
    )
