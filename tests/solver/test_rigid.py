"""Rigid 2-DOF half car: against scipy.signal.lsim on the same matrices and the closed form."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from flexride_ros.config import load_preset
from flexride_ros.solver.batch import simulate_batch
from flexride_ros.solver.discrete import discretize
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import Corner, ModelOptions, RideParams, Suspension, Vehicle
from flexride_ros.solver.rigid import rigid_frequencies

CASES = {
    "paper_rigid_table3": load_preset("paper_rigid"),
    "offset_cg": RideParams(
        vehicle=Vehicle(mass=1200.0, length=2.7, pitch_inertia=1500.0, cg_position=1.1),
        suspension=Suspension(front=Corner(28000.0, 2100.0), rear=Corner(22000.0, 1700.0)),
        model=ModelOptions(type="rigid"),
    ),
}


def lsim_reference(system, u: np.ndarray, dt: float) -> np.ndarray:
    """Bounce (z_cg) and pitch by scipy.signal.lsim with FOH, built here from M, C, K only.

    The damper input u' is removed with z~ = z - B1 u (B1 has no displacement rows, so the
    displacements are read directly from z~)."""
    n = system.n_dof
    Mi = np.linalg.inv(system.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ system.K, -Mi @ system.C]])
    B1 = np.vstack([np.zeros((n, 2)), Mi @ system.C_in])
    B = np.vstack([np.zeros((n, 2)), Mi @ system.K_in]) + A @ B1
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    q0 = np.linalg.solve(system.K, system.K_in @ u[0])
    x0 = np.concatenate([q0, np.zeros(n)]) - B1 @ u[0]
    t = np.arange(len(u)) * dt
    _, y, _ = scipy.signal.lsim(
        scipy.signal.StateSpace(A, B, C, np.zeros((n, 2))), u, t, X0=x0, interp=True
    )
    return y


@pytest.mark.parametrize("name", CASES)
def test_rigid_model_agrees_with_lsim(name):
    params = CASES[name]
    model = build_model(params)
    assert model.system.dof_names == ("z_cg", "theta")
    dt, speed = 1e-3, 12.0
    t = np.arange(0.0, 4.0, dt)
    rng = np.random.default_rng(7)
    front = np.convolve(rng.standard_normal(len(t)), np.ones(50) / 50, mode="same") * 0.01
    delay = int(round(model.wheelbase / speed / dt))
    u = np.column_stack([front, np.concatenate([np.zeros(delay), front[:-delay]])])
    res = simulate_batch(discretize(model.system, model.outputs, dt), u)
    ref = lsim_reference(model.system, u, dt)
    for j, name_out in enumerate(("bounce", "pitch")):
        y = res[name_out]
        assert np.max(np.abs(y - ref[:, j])) <= 1e-9 * np.max(np.abs(ref[:, j]))


@pytest.mark.parametrize("name", CASES)
def test_rigid_frequencies_closed_form(name):
    params = CASES[name]
    system = build_model(params).system
    w_eig = np.sort(np.sqrt(scipy.linalg.eigh(system.K, system.M, eigvals_only=True)))
    v, s = params.vehicle, params.suspension
    L = v.length
    a = v.cg_position or L / 2
    J = v.pitch_inertia or v.mass * L**2 / 12
    np.testing.assert_allclose(
        np.sort(rigid_frequencies(v.mass, J, a, L - a, s.front.stiffness, s.rear.stiffness)),
        w_eig,
        rtol=1e-12,
    )
    # and by hand: det(K - w^2 M) = 0 is a quadratic in w^2 (bounce z, pitch theta about the CG)
    k1, k2, m = s.front.stiffness, s.rear.stiffness, v.mass
    kzz, kzt, ktt = k1 + k2, k2 * (L - a) - k1 * a, k1 * a**2 + k2 * (L - a) ** 2
    pa, pb, pc = m * J, -(kzz * J + ktt * m), kzz * ktt - kzt**2
    roots = np.sort(np.sqrt(np.roots([pa, pb, pc]).real))
    np.testing.assert_allclose(roots, w_eig, rtol=1e-10)


def test_rigid_pitch_sign_rear_up_is_positive():
    model = build_model(
        dataclasses.replace(load_preset("paper"), model=ModelOptions(type="rigid"))
    )
    q = model.system.static_displacement([0.0, 0.01])  # lift the rear road 10 mm
    y = model.outputs.Cq @ q
    assert y[model.outputs.index("pitch")] > 0
