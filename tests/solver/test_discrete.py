"""Exact FOH discretization (flexride_ros.solver.discrete) against independent computations.

Independent references: the continuous system is rebuilt here from M, C, K with
``np.linalg.solve`` (not with the module under test), integrated with ``solve_ivp`` (DOP853,
restarted at every sample so the integrator never steps over the kinks of the piecewise
linear road), or solved in closed form for constant / linear inputs with ``expm(A t)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp
from support import random_system, two_mass_system  # noqa: E402

from flexride_ros.solver.discrete import DiscreteModel, discretize
from flexride_ros.solver.stepper import Stepper
from flexride_ros.solver.system import OutputMap, SecondOrderSystem

# ---- test systems -------------------------------------------------------------------------


def ref_matrices(s: SecondOrderSystem):
    """Independent ``z' = A z + B0 u + B1 u'``."""
    n, m = s.n_dof, s.n_inputs
    A = np.block(
        [[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(s.M, s.K), -np.linalg.solve(s.M, s.C)]]
    )
    B0 = np.vstack([np.zeros((n, m)), np.linalg.solve(s.M, s.K_in)])
    B1 = np.vstack([np.zeros((n, m)), np.linalg.solve(s.M, s.C_in)])
    return A, B0, B1


def ref_output(s: SecondOrderSystem, o: OutputMap, z, u, du):
    """Outputs straight from the definition y = Cq q + Cv q' + Ca q'' + Du u + Ddu u'."""
    n = s.n_dof
    q, qd = z[:n], z[n:]
    qdd = np.linalg.solve(s.M, s.K_in @ u + s.C_in @ du - s.C @ qd - s.K @ q)
    return o.Cq @ q + o.Cv @ qd + o.Ca @ qdd + o.Du @ u + o.Ddu @ du


def run_stepper(dm: DiscreteModel, u: np.ndarray, z0=None):
    """Physical states and outputs at every sample (row 0 = initial)."""
    st = Stepper(dm, u0=u[0], z0=z0)
    Z, Y = [st.state], [st.outputs.copy()]
    for k in range(1, len(u)):
        Y.append(st.step_inputs(u[k]).copy())
        Z.append(st.state)
    return np.array(Z), np.array(Y)


def ivp_reference(
    s: SecondOrderSystem, o: OutputMap, u: np.ndarray, dt: float, z0, mode: str = "instant"
):
    """solve_ivp over each FOH interval (u' constant on it), outputs with the left slope;
    ``mode="mean"``: the acceleration terms as ``Ca (q'_k - q'_{k-1}) / dt`` (step means);
    ``mode="triangle"``: as ``Ca`` times the 5-tap kernel (-a, 1+4a, -(2+6a), 1+4a, -a) / dt^2,
    a = 1/6, on ``q_k .. q_{k-4}``, with ``q_{-j} = q_0 - j dt q'_0`` before the start."""
    A, B0, B1 = ref_matrices(s)
    n = s.n_dof
    z = np.array(z0, float)
    Z, Y = [z.copy()], [ref_output(s, o, z, u[0], np.zeros(s.n_inputs))]
    scale = max(1e-300, np.abs(u).max())
    for k in range(1, len(u)):
        du = (u[k] - u[k - 1]) / dt

        def f(t, x, uk=u[k - 1], du=du):
            return A @ x + B0 @ (uk + du * t) + B1 @ du

        sol = solve_ivp(f, (0.0, dt), z, method="DOP853", rtol=1e-13, atol=1e-15 * scale)
        z_prev, z = z, sol.y[:, -1]
        Z.append(z.copy())
        y = ref_output(s, o, z, u[k], du)
        if mode in ("mean", "triangle"):
            qdd = np.linalg.solve(s.M, s.K_in @ u[k] + s.C_in @ du - s.C @ z[n:] - s.K @ z[:n])
            y = y - o.Ca @ qdd
        if mode == "mean":
            y = y + o.Ca @ (z[n:] - z_prev[n:]) / dt
        Y.append(y)
    Z, Y = np.array(Z), np.array(Y)
    if mode == "triangle":
        a = 1.0 / 6.0
        taps = (-a, 1 + 4 * a, -(2 + 6 * a), 1 + 4 * a, -a)
        q = np.vstack([Z[0, :n] - j * dt * Z[0, n:] for j in (3, 2, 1)] + [Z[:, :n]])
        for k in range(1, len(u)):  # q[k + 3] = q_k
            Y[k] += o.Ca @ sum(taps[j] * q[k + 3 - j] for j in range(5)) / dt**2
    return Z, Y


# ---- FOH against the continuous system ----------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("mode", ["instant", "mean", "triangle"])
def test_foh_matches_solve_ivp_random_system(seed, mode):
    s, o = random_system(seed)
    dt = 0.013
    rng = np.random.default_rng(100 + seed)
    u = np.cumsum(rng.normal(size=(40, 2)), axis=0) * 1e-2  # rough piecewise-linear road
    z0 = rng.normal(size=2 * s.n_dof) * 1e-2
    dm = discretize(s, o, dt, acceleration_output=mode)
    Z, Y = run_stepper(dm, u, z0)
    Zr, Yr = ivp_reference(s, o, u, dt, z0, mode)
    # DOP853 at rtol 1e-13 over 40 intervals: global error ~1e-11 relative.
    assert np.abs(Z - Zr).max() <= 1e-9 * np.abs(Zr).max()
    assert np.abs(Y - Yr).max() <= 1e-9 * np.abs(Yr).max()


def test_foh_matches_solve_ivp_two_mass():
    s, o = two_mass_system()
    dt = 2e-3
    t = np.arange(120) * dt
    u = np.column_stack(
        [0.05 * np.sin(2 * np.pi * 3.0 * t), 0.03 * np.sign(np.sin(2 * np.pi * 5.0 * t))]
    )
    dm = discretize(s, o, dt, acceleration_output="instant")
    Z, Y = run_stepper(dm, u)
    Zr, Yr = ivp_reference(s, o, u, dt, dm.static_state(u[0]))
    for j in range(Y.shape[1]):  # per output: each has its own scale (m, m/s^2, N)
        assert np.abs(Y[:, j] - Yr[:, j]).max() <= 1e-9 * np.abs(Yr[:, j]).max(), o.names[j]
    assert np.abs(Z - Zr).max() <= 1e-9 * np.abs(Zr).max()


def test_constant_input_is_exact():
    """Constant road from a non-equilibrium state: z(t) = z_s + expm(A t) (z0 - z_s)."""
    s, o = two_mass_system()
    dt = 1e-3
    A, _, _ = ref_matrices(s)
    a = np.array([0.04, -0.02])
    z0 = np.array([0.01, -0.005, 0.2, 0.1])
    q_s = np.linalg.solve(s.K, s.K_in @ a)
    z_s = np.concatenate([q_s, np.zeros(2)])
    u = np.tile(a, (300, 1))
    Z, Y = run_stepper(discretize(s, o, dt, acceleration_output="instant"), u, z0)
    for k in (1, 7, 150, 299):
        zr = z_s + scipy.linalg.expm(A * k * dt) @ (z0 - z_s)
        np.testing.assert_allclose(Z[k], zr, rtol=0, atol=1e-12 * np.abs(z0).max() + 1e-14)
        yr = ref_output(s, o, zr, a, np.zeros(2))
        np.testing.assert_allclose(Y[k], yr, rtol=1e-10, atol=1e-10 * np.abs(yr).max())


@pytest.mark.parametrize("seed", [3, 4])
def test_linear_input_is_exact(seed):
    """U = a + b t: z = z_p(t) + expm(A t) (z0 - z_p(0)) with the polynomial particular
    solution."""
    s, o = random_system(seed, n=4, m=2)
    dt = 0.02
    A, _, _ = ref_matrices(s)
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=2) * 0.05, rng.normal(size=2) * 0.3
    z0 = rng.normal(size=8) * 0.01
    Kinv = np.linalg.inv(s.K)
    qp1 = Kinv @ s.K_in @ b  # q_p' (constant)
    qp0 = Kinv @ (s.K_in @ a + s.C_in @ b - s.C @ qp1)  # q_p(0)

    def zp(t):
        return np.concatenate([qp0 + qp1 * t, qp1])

    t = np.arange(60) * dt
    u = a + np.outer(t, b)
    Z, Y = run_stepper(discretize(s, o, dt, acceleration_output="instant"), u, z0)
    for k in (1, 2, 30, 59):
        zr = zp(t[k]) + scipy.linalg.expm(A * t[k]) @ (z0 - zp(0.0))
        np.testing.assert_allclose(Z[k], zr, rtol=0, atol=1e-11 * np.abs(zr).max())
        yr = ref_output(s, o, zr, u[k], b)
        np.testing.assert_allclose(Y[k], yr, rtol=0, atol=1e-10 * np.abs(yr).max())


def test_two_steps_equal_one_double_step_for_linear_input():
    """Semigroup: for a linear road, two steps of dt equal one step of 2 dt."""
    s, o = random_system(5)
    u = np.array([[0.01, -0.02], [0.03, 0.0], [0.05, 0.02]])
    z0 = np.linspace(-1, 1, 6) * 1e-2
    Z1, _ = run_stepper(discretize(s, o, 0.01), u, z0)
    Z2, _ = run_stepper(discretize(s, o, 0.02), u[::2], z0)
    np.testing.assert_allclose(Z1[2], Z2[1], rtol=0, atol=1e-13 * np.abs(Z1).max() + 1e-16)


def test_transition_is_matrix_exponential():
    s, o = random_system(6)
    dt = 0.007
    A, B0, B1 = ref_matrices(s)
    dm = discretize(s, o, dt)
    np.testing.assert_allclose(dm.Phi, scipy.linalg.expm(A * dt), rtol=0, atol=1e-13)
    np.testing.assert_allclose(dm.B1, B1, rtol=1e-13, atol=1e-15)
    # Integral identity for a constant input: G0 + G1 = int_0^dt expm(A s) ds (B0 + A B1)
    #                                             = A^-1 (Phi - I) (B0 + A B1).
    G = np.linalg.solve(A, (dm.Phi - np.eye(A.shape[0])) @ (B0 + A @ B1))
    np.testing.assert_allclose(dm.G0 + dm.G1, G, rtol=0, atol=1e-12 * np.abs(G).max())


# ---- equilibria, conversions, outputs -----------------------------------------------------


def test_static_state_is_fixed_point_and_attractor():
    s, o = two_mass_system()
    dm = discretize(s, o, 5e-3)
    u0 = np.array([0.03, 0.07])
    zs = dm.static_state(u0)
    np.testing.assert_allclose(s.K @ zs[:2], s.K_in @ u0, rtol=1e-13)
    assert np.all(zs[2:] == 0.0)
    # Fixed point of the discrete map (to rounding).
    zt = dm.to_shifted(zs, u0)
    np.testing.assert_allclose(dm.step_shifted(zt, u0, u0), zt, rtol=0, atol=1e-15)
    # From rest at zero, a constant road converges to the equilibrium: run until the slowest
    # pole has decayed by e^-30 (~1e-13), so the transient is below the tolerance.
    A, _, _ = ref_matrices(s)
    sigma = -np.linalg.eigvals(A).real.max()
    n_steps = int(np.ceil(30.0 / (sigma * dm.dt)))
    assert n_steps < 20000  # keeps the test fast
    st = Stepper(dm, u0=np.zeros(2))
    for _ in range(n_steps):
        st.step(*u0)
    np.testing.assert_allclose(st.state, zs, rtol=0, atol=1e-12)


def test_static_force_balance():
    """At rest the two base-spring forces on the bodies cancel (no other external force)."""
    s, o = two_mass_system()
    dm = discretize(s, o, 5e-3)
    u0 = np.array([0.03, 0.07])
    y = dm.output(dm.static_state(u0), u0, np.zeros(2))
    f1, f2 = y[o.index("f1")], y[o.index("f2")]
    assert abs(f1) > 100.0  # non-trivial load path through both bodies
    assert abs(f1 + f2) <= 1e-9 * abs(f1)


def test_shift_roundtrip_and_output_forms_agree():
    s, o = random_system(7)
    dm = discretize(s, o, 0.01)
    rng = np.random.default_rng(7)
    z, u, du = rng.normal(size=6), rng.normal(size=2), rng.normal(size=2)
    zt = dm.to_shifted(z, u)
    np.testing.assert_allclose(dm.to_physical(zt, u), z, rtol=1e-15, atol=1e-15)
    y = ref_output(s, o, z, u, du)
    np.testing.assert_allclose(dm.output(z, u, du), y, rtol=1e-12, atol=1e-12 * np.abs(y).max())
    np.testing.assert_allclose(
        dm.output_shifted(zt, u, du), y, rtol=1e-12, atol=1e-12 * np.abs(y).max()
    )
    assert dm.state_names == ("q0", "q1", "q2", "q0_dot", "q1_dot", "q2_dot")
    assert dm.output_names == o.names and dm.input_names == ("u0", "u1")
    assert dm.index("y3") == 3


def test_stiff_mode_large_step_is_stable_and_exact():
    """A 5 kHz mode with dt = 10 ms (omega dt = 314): exact, no blow-up."""
    M = np.diag([1.0, 1.0])
    K = np.diag([100.0, (2 * np.pi * 5000.0) ** 2])
    C = np.diag([2.0, 2 * 0.02 * 2 * np.pi * 5000.0])
    s = SecondOrderSystem(M, C, K, np.diag([100.0, 1.0]), np.zeros((2, 2)), ("a", "b"))
    o = OutputMap(
        ("a", "b"),
        np.eye(2),
        np.zeros((2, 2)),
        np.zeros((2, 2)),
        np.zeros((2, 2)),
        np.zeros((2, 2)),
        ("m", "m"),
    )
    dm = discretize(s, o, 0.01)
    assert max(abs(np.linalg.eigvals(dm.Phi))) < 1.0
    A, _, _ = ref_matrices(s)
    z0 = np.array([0.0, 0.0, 0.0, 1.0])
    Z, _ = run_stepper(dm, np.zeros((20, 2)), z0)
    np.testing.assert_allclose(Z[19], scipy.linalg.expm(A * 0.19) @ z0, rtol=0, atol=1e-12)


# ---- errors -------------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf, "abc", None])
def test_bad_dt_raises(dt):
    s, o = two_mass_system()
    with pytest.raises(ValueError, match="dt"):
        discretize(s, o, dt)


def test_mismatched_outputs_and_types_raise():
    s, _ = two_mass_system()
    _, o3 = random_system(0, n=3)
    with pytest.raises(ValueError, match="dofs"):
        discretize(s, o3, 1e-3)
    _, o1 = random_system(0, n=2, m=1)
    with pytest.raises(ValueError, match="inputs"):
        discretize(s, o1, 1e-3)
    with pytest.raises(TypeError, match="system"):
        discretize("not a system", o3, 1e-3)


def test_singular_mass_raises():
    s, o = two_mass_system()
    bad = SecondOrderSystem(np.diag([1.0, 0.0]), s.C, s.K, s.K_in, s.C_in, s.dof_names)
    with pytest.raises(ValueError, match="M"):
        discretize(bad, o, 1e-3)


def test_bad_vectors_raise():
    s, o = two_mass_system()
    dm = discretize(s, o, 1e-3)
    with pytest.raises(ValueError, match="u0"):
        dm.static_state([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="z"):
        dm.to_shifted(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="du"):
        dm.output(np.zeros(4), np.zeros(2), [np.nan, 0.0])


def test_matrices_are_read_only():
    s, o = two_mass_system()
    dm = discretize(s, o, 1e-3)
    with pytest.raises(ValueError):
        dm.Phi[0, 0] = 1.0
