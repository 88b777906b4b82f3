"""Coupled modal / rigid ride model: matrices, outputs, validation, time response vs full FEM.

The time responses use a small exact first-order-hold integrator written here
(independent of flexride_ros.solver.discrete) so that the physics comparison
does not depend on the code under test elsewhere.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from flexride_ros.solver import analytical as an
from flexride_ros.solver import fem
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import (
    Corner,
    ModelOptions,
    OutputOptions,
    RideParams,
    Suspension,
    Vehicle,
)
from flexride_ros.solver.rigid import rigid_frequencies


def params(**model) -> RideParams:
    """Parameters with the analytical basis unless given (these tests are about that basis)."""
    return RideParams(model=ModelOptions(**{"basis": "analytical", **model}))


ASYM = RideParams(
    vehicle=Vehicle(mass=400.0, length=3.0, youngs_modulus=70e9, area_moment=1e-5, density=2700.0),
    suspension=Suspension(front=Corner(20000.0, 1000.0), rear=Corner(60000.0, 1500.0)),
)


def undamped_frequencies(system) -> np.ndarray:
    return np.sqrt(scipy.linalg.eigh(system.K, system.M, eigvals_only=True))


# --- independent exact FOH integrator ------------------------------------------


def foh_response(system, Cq: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """``Cq q(t_k)`` for the road ``u`` (N, 2) linear between samples, from static equilibrium."""
    n, m = system.n_dof, u.shape[1]
    Mi = np.linalg.inv(system.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ system.K, -Mi @ system.C]])
    B1 = np.vstack([np.zeros((n, m)), Mi @ system.C_in])
    B = np.vstack([np.zeros((n, m)), Mi @ system.K_in]) + A @ B1  # z~ = z - B1 u
    nz = 2 * n
    aug = np.zeros((nz + 2 * m, nz + 2 * m))
    aug[:nz, :nz], aug[:nz, nz : nz + m], aug[nz : nz + m, nz + m :] = A * dt, B * dt, np.eye(m)
    E = scipy.linalg.expm(aug)
    Phi, G0, G1 = E[:nz, :nz], E[:nz, nz : nz + m], E[:nz, nz + m :]
    z = np.concatenate([system.static_displacement(u[0]), np.zeros(n)]) - B1 @ u[0]
    y = np.empty((len(u), Cq.shape[0]))
    y[0] = Cq @ z[:n]  # B1 has no displacement rows: q = z~[:n]
    for k in range(len(u) - 1):
        z = Phi @ z + G0 @ u[k] + G1 @ (u[k + 1] - u[k])
        y[k + 1] = Cq @ z[:n]
    return y


def rel_l2(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a - ref, axis=0) / np.linalg.norm(ref, axis=0)


DT, SPEED = 1e-3, 10.0
COMPARED = ["bounce", "pitch", "deflection_mid"]


def bump_road(L: float, duration: float = 2.0) -> np.ndarray:
    """50 mm x 0.5 m half-sine bump at 10 m/s, rear delayed by L / V (model.md §5)."""
    t = np.arange(0.0, duration + DT / 2, DT)

    def bump(tt):
        s = tt * SPEED
        return np.where((s >= 0) & (s <= 0.5), 0.05 * np.sin(np.pi * s / 0.5), 0.0)

    return np.column_stack([bump(t), bump(t - L / SPEED)])


def random_road(L: float, seed: int = 1, duration: float = 4.0) -> np.ndarray:
    """White noise through a 0.5 Hz first-order low-pass (PSD ~ f^-2 above, like ISO 8608),
    10 mm RMS."""
    n = int(round(duration / DT)) + 1
    d = int(round(L / SPEED / DT))  # 425 samples: the delay is an exact number of steps
    white = np.random.default_rng(seed).standard_normal(n + d)
    b, a = scipy.signal.butter(1, 0.5, fs=1 / DT)
    r = scipy.signal.lfilter(b, a, white)
    r *= 0.01 / np.std(r)
    return np.column_stack([r[d:], r[:n]])


@pytest.fixture(scope="module")
def fem_bump():
    p = RideParams()
    u = bump_road(p.vehicle.length)
    sysf = fem.fem_system(p.vehicle, p.suspension, 60)
    return u, foh_response(sysf, fem.fem_output_map(p.vehicle, 60).Cq, u, DT)


def modal_response(n: int, u: np.ndarray, basis: str = "analytical") -> np.ndarray:
    md = build_model(params(flexible_modes=n, basis=basis))
    return foh_response(md.system, md.outputs.select(COMPARED).Cq, u, DT)


# --- frequencies of the coupled system -------------------------------------------


@pytest.mark.parametrize("p", [RideParams(), ASYM], ids=["paper", "asym"])
def test_coupled_frequencies_converge_to_free_frequencies(p):
    """The modal system is a Ritz model: the retained bending modes are represented
    exactly, the two rigid-like ones converge from above as bending shapes are added."""
    errors = []
    for n in (1, 2, 4, 8, 16):
        md = build_model(
            dataclasses.replace(p, model=ModelOptions(basis="analytical", flexible_modes=n))
        )
        w = undamped_frequencies(md.system)
        wa = an.beam_frequencies(p.vehicle, p.suspension, n + 2)
        np.testing.assert_allclose(w[2:], wa[2:], rtol=1e-9)
        err = w[:2] / wa[:2] - 1
        assert np.all(err > -1e-12)
        errors.append(err)
    errors = np.array(errors)
    assert np.all(np.diff(errors, axis=0) < 0)
    assert np.all(errors[-1] < 1e-5) and np.all(errors[0] > 100 * errors[-1])


def test_fem_basis_model_matches_analytical_basis():
    wa = undamped_frequencies(build_model(params(flexible_modes=4)).system)
    wf = undamped_frequencies(build_model(params(flexible_modes=4, basis="fem")).system)
    # FEM basis at the default 60 elements: bending frequencies carry the FEM error
    # (measured 2e-6 at mode 6, h^4 convergence), the rigid-like ones ~1e-9
    np.testing.assert_allclose(wf, wa, rtol=1e-5)
    np.testing.assert_allclose(wf[:2], wa[:2], rtol=1e-7)


# --- statics, signs and output rows ---------------------------------------------


def outputs_at(md, q, qd, qdd, u, ud) -> dict:
    o = md.outputs
    y = o.Cq @ q + o.Cv @ qd + o.Ca @ qdd + o.Du @ u + o.Ddu @ ud
    return dict(zip(o.names, y))


@pytest.mark.parametrize("kind", ["flexible", "rigid"])
def test_static_uniform_lift_and_pitch_sign(kind):
    md = build_model(params(type=kind, flexible_modes=3))
    h = 0.04
    zero = np.zeros(md.system.n_dof)
    q = md.system.static_displacement([h, h])
    y = outputs_at(md, q, zero, zero, np.array([h, h]), np.zeros(2))
    assert abs(y["bounce"] - h) < 1e-14 and abs(y["pitch"]) < 1e-14
    for name, val in y.items():
        if name.startswith(("deflection", "susp_", "eta_")):
            assert abs(val) < 1e-12, name
    # raising the rear: positive pitch (nose-down, REP 103), ends follow the road statically
    q = md.system.static_displacement([0.0, h])
    y = outputs_at(md, q, zero, zero, np.array([0.0, h]), np.zeros(2))
    L = md.wheelbase
    assert y["pitch"] > 0 and abs(y["pitch"] - h / L) < 1e-14
    np.testing.assert_allclose(md.shape_matrix([0.0, L]) @ q, [0.0, h], atol=1e-14)


def test_output_names_follow_architecture_table():
    p = RideParams(
        model=ModelOptions(basis="analytical", flexible_modes=2),
        output=OutputOptions(stations=(0.5, 2.0), seats=(1.0, 3.0)),
    )
    names = build_model(p).outputs.names
    assert names == (
        "bounce",
        "pitch",
        "bounce_velocity",
        "pitch_velocity",
        "bounce_acceleration",
        "pitch_acceleration",
        "eta_1",
        "eta_2",
        "eta_1_velocity",
        "eta_2_velocity",
        "deflection_mid",
        "deflection_0",
        "deflection_1",
        "accel_cg",
        "accel_seat_0",
        "accel_seat_1",
        "susp_defl_front",
        "susp_defl_rear",
        "susp_force_front",
        "susp_force_rear",
    )
    rigid = build_model(dataclasses.replace(p, model=ModelOptions(type="rigid"))).outputs.names
    assert [n for n in names if not n.startswith("eta_")] == list(rigid)
    assert len(build_model(RideParams()).stations) == 11


@pytest.mark.parametrize("kind", ["flexible", "rigid"])
def test_output_rows_against_direct_formulas(kind):
    p = RideParams(
        vehicle=Vehicle(cg_position=1.9 if kind == "rigid" else None),
        model=ModelOptions(basis="analytical", type=kind, flexible_modes=4),
        output=OutputOptions(seats=(0.7, 3.3)),
    )
    md = build_model(p)
    rng = np.random.default_rng(3)
    n = md.system.n_dof
    q, qd, qdd = rng.normal(size=(3, n)) * 0.01
    u, ud = rng.normal(size=(2, 2)) * 0.01
    y = outputs_at(md, q, qd, qdd, u, ud)
    L, s = md.wheelbase, p.suspension
    w = lambda x, vec: (md.shape_matrix([x]) @ vec)[0]  # noqa: E731
    assert (
        abs(y["bounce"] - (w(md.cg_position, q) if kind == "rigid" else (w(0, q) + w(L, q)) / 2))
        < 1e-15
    )
    assert abs(y["pitch"] - (w(L, q) - w(0, q)) / L) < 1e-15
    assert abs(y["accel_cg"] - w(md.cg_position, qdd)) < 1e-15
    assert abs(y["accel_seat_1"] - w(3.3, qdd)) < 1e-15
    for j, (corner, x) in enumerate((("front", 0.0), ("rear", L))):
        c = getattr(s, corner)
        assert abs(y[f"susp_defl_{corner}"] - (w(x, q) - u[j])) < 1e-15
        force = -(c.stiffness * (w(x, q) - u[j]) + c.damping * (w(x, qd) - ud[j]))
        assert abs(y[f"susp_force_{corner}"] - force) < 1e-12 * max(1.0, abs(force))
    v_mid = (md.deflection_matrix([L / 2]) @ q)[0]
    assert abs(y["deflection_mid"] - v_mid) < 1e-15
    for i in range(n - 2 if kind == "flexible" else 0):
        assert y[f"eta_{i + 1}"] == q[2 + i] and y[f"eta_{i + 1}_velocity"] == qd[2 + i]
    if kind == "rigid":
        assert v_mid == 0.0
    else:
        # w(L/2) = chord midpoint + v(L/2)
        assert abs(w(L / 2, q) - y["bounce"] - v_mid) < 1e-15


def test_shape_matrix_reproduces_a_free_mode():
    """A free bending mode W = chord + V is exactly representable: q = [W(0), slope, 1, 0, ...]."""
    md = build_model(params(flexible_modes=3))
    p = md.params
    mode = an.mode_shapes(p.vehicle, p.suspension, 5)[3]  # second bending mode = eta_2
    L = md.wheelbase
    w0, wl = mode.w(np.array([0.0, L]))
    q = np.array([w0, (wl - w0) / L, 0.0, 1.0, 0.0])
    x = np.linspace(0, L, 17)
    np.testing.assert_allclose(md.shape_matrix(x) @ q, mode.w(x), atol=1e-12)
    np.testing.assert_allclose(md.deflection_matrix(x) @ q, mode.v(x), atol=1e-12)
    # and it is an eigenvector of the coupled system
    r = md.system.K @ q - mode.omega**2 * md.system.M @ q
    assert np.linalg.norm(r) < 1e-9 * mode.omega**2 * np.linalg.norm(md.system.M @ q)


def test_rigid_model_matches_rigid_closed_form():
    p = RideParams(
        vehicle=Vehicle(pitch_inertia=1000.0, cg_position=1.8), model=ModelOptions(type="rigid")
    )
    md = build_model(p)
    v, s = p.vehicle, p.suspension
    ref = rigid_frequencies(
        v.mass, 1000.0, 1.8, v.length - 1.8, s.front.stiffness, s.rear.stiffness
    )
    np.testing.assert_allclose(undamped_frequencies(md.system), ref, rtol=1e-12)
    assert md.system.dof_names == ("z_cg", "theta") and md.is_rigid
    # defaults: J = m L^2 / 12 and the CG at L/2
    md0 = build_model(params(type="rigid"))
    np.testing.assert_allclose(md0.system.M, np.diag([v.mass, v.mass * v.length**2 / 12]))


def test_structural_damping_definition():
    zeta = 0.02
    p = RideParams(
        suspension=Suspension(front=Corner(35000.0, 0.0), rear=Corner(32000.0, 0.0)),
        model=ModelOptions(basis="analytical", flexible_modes=4, structural_damping=zeta),
    )
    md = build_model(p)
    S = md.system
    w2, Psi = scipy.linalg.eigh(S.K, S.M)
    modal = Psi.T @ S.C @ Psi
    np.testing.assert_allclose(
        modal[2:, 2:], np.diag(2 * zeta * np.sqrt(w2[2:])), atol=1e-9 * np.sqrt(w2[-1])
    )
    assert np.all(S.C[:2] == 0) and np.all(S.C[:, :2] == 0)  # strain only: no damping of y, theta
    # analytical basis: the eta_i are exact free modes of modal mass m -> diagonal 2 zeta w_i m
    np.testing.assert_allclose(
        S.C[2:, 2:],
        np.diag(2 * zeta * np.sqrt(w2[2:]) * p.vehicle.mass),
        rtol=1e-8,
        atol=1e-8 * S.C[2:, 2:].max(),
    )
    # poles of the damped system: bending modes at zeta (the small rigid/bending coupling
    # of C moves them by O(zeta^2)), rigid-like modes only lightly damped without dampers
    n = S.n_dof
    A = np.block(
        [[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(S.M, S.K), -np.linalg.solve(S.M, S.C)]]
    )
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    ratio = -lam.real / np.abs(lam)
    print("damping ratios of the coupled poles:", ratio)
    assert np.all(ratio[:2] < 0.1 * zeta)
    np.testing.assert_allclose(ratio[2:], zeta, rtol=1e-2)


@pytest.mark.parametrize(
    "key, change",
    [
        ("model.flexible_modes", dict(model=ModelOptions(flexible_modes=-1))),
        ("model.flexible_modes", dict(model=ModelOptions(flexible_modes=39))),
        ("model.flexible_modes", dict(model=ModelOptions(flexible_modes=2.5))),
        ("model.type", dict(model=ModelOptions(type="elastic"))),
        ("model.basis", dict(model=ModelOptions(basis="sine"))),
        ("model.structural_damping", dict(model=ModelOptions(structural_damping=-0.01))),
        ("output.stations", dict(output=OutputOptions(stations=(-0.1, 1.0)))),
        ("output.seats", dict(output=OutputOptions(seats=(5.0,)))),
        (
            "vehicle.cg_position",
            dict(vehicle=Vehicle(cg_position=4.3), model=ModelOptions(type="rigid")),
        ),
        ("vehicle.mass", dict(vehicle=Vehicle(mass=0.0))),
        ("suspension.front.damping", dict(suspension=Suspension(front=Corner(1e4, -1.0)))),
    ],
)
def test_validation_names_the_key(key, change):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        build_model(dataclasses.replace(RideParams(), **change))


# --- time response vs full FEM ---------------------------------------------------


def test_fem_system_statics():
    p = RideParams()
    sysf = fem.fem_system(p.vehicle, p.suspension, 20)
    om = fem.fem_output_map(p.vehicle, 20, stations=(1.0, 3.0))
    h = 0.02
    np.testing.assert_allclose(
        om.Cq @ sysf.static_displacement([h, h]), [h, 0, 0, 0, 0], atol=1e-12
    )
    np.testing.assert_allclose(
        om.Cq @ sysf.static_displacement([0, h]),
        [h / 2, h / p.vehicle.length, 0, 0, 0],
        atol=1e-12,
    )


def test_bump_response_matches_full_fem(fem_bump):
    """model.md §5: errors <= 0.5 % (bounce, pitch) and <= 2 % (mid-span) with 6 bending
    modes, falling as modes are added; the 2-bending-mode figures and the peaks agree with
    the model.md reference computation."""
    u, yf = fem_bump
    errs = np.array([rel_l2(modal_response(n, u), yf) for n in (2, 4, 6)])
    print("bump rel. L2 error (bounce, pitch, deflection_mid) for 2/4/6 bending modes:\n", errs)
    assert np.all(errs[2, :2] <= 5e-3) and errs[2, 2] <= 2e-2
    assert np.all(np.diff(errs, axis=0) < 0)
    # model.md §5, 4 system modes: 3.1e-3 / 9.5e-4 / 9.5e-3 (road discretization details differ
    # slightly)
    np.testing.assert_allclose(errs[0], [3.1e-3, 9.5e-4, 9.5e-3], rtol=0.15)
    np.testing.assert_allclose(np.abs(yf).max(axis=0), [8.28e-3, 7.05e-3, 2.47e-3], rtol=2e-3)


def test_fem_basis_bump_response(fem_bump):
    u, yf = fem_bump
    ya = modal_response(6, u)
    yb = modal_response(6, u, basis="fem")
    assert np.all(rel_l2(yb, ya) < 1e-5)  # same Ritz space up to the basis' FEM error
    assert np.all(rel_l2(yb, yf)[:2] <= 5e-3)


def test_random_road_response_matches_full_fem():
    p = RideParams()
    u = random_road(p.vehicle.length)
    yf = foh_response(
        fem.fem_system(p.vehicle, p.suspension, 60), fem.fem_output_map(p.vehicle, 60).Cq, u, DT
    )
    errs = np.array([rel_l2(modal_response(n, u), yf) for n in (2, 6)])
    print("random road rel. L2 error for 2/6 bending modes:\n", errs)
    assert np.all(errs[1, :2] <= 5e-3) and errs[1, 2] <= 2e-2
    assert np.all(errs[1] < errs[0])


# --- augmented basis (chordless parts of the rigid-like modes added) ---------------

RIG = RideParams(
    vehicle=Vehicle(
        mass=1.7786, length=1.025, youngs_modulus=210e9, area_moment=5.57e-10, density=7850.0
    ),
    suspension=Suspension(front=Corner(13757.0, 2.0), rear=Corner(13757.0, 2.0)),
)


@pytest.mark.parametrize("p", [RideParams(), ASYM, RIG], ids=["paper", "asym", "rig"])
@pytest.mark.parametrize("n", [1, 2, 5])
def test_augmented_basis_reproduces_first_free_modes(p, n):
    """[1, x, V_1..V_{n+2}] holds the free modes 1..n+2 exactly, so the Ritz model returns
    their frequencies to rounding; the plain basis misses the rigid-like ones on the rig."""
    md = build_model(
        dataclasses.replace(p, model=ModelOptions(flexible_modes=n, basis="augmented"))
    )
    assert md.system.n_dof == n + 4
    w = undamped_frequencies(md.system)
    wa = an.beam_frequencies(p.vehicle, p.suspension, n + 2)
    np.testing.assert_allclose(w[: n + 2], wa, rtol=1e-9)
    assert np.all(w[n + 2 :] > wa[-1])  # the two extra Ritz values lie above


def test_augmented_basis_converges_faster_on_a_stiff_suspension():
    """The rig's springs are stiff against its beam (k L^3 / EI ~ 130): with two bending
    modes the plain basis' bounce mode is 16 % high and its response far from the FEM;
    the augmented basis is close to it with the same bending modes."""
    p = RIG
    L, V = p.vehicle.length, 5.0
    t = np.arange(0.0, 0.6 + DT / 2, DT)

    def bump(tt):
        s = tt * V
        return np.where((s >= 0) & (s <= 0.1), 0.002 * np.sin(np.pi * s / 0.1), 0.0)

    u = np.column_stack([bump(t), bump(t - L / V)])
    sysf = fem.fem_system(p.vehicle, p.suspension, 60)
    yf = foh_response(sysf, fem.fem_output_map(p.vehicle, 60).Cq, u, DT)
    errs = {}
    for basis in ("analytical", "augmented"):
        for n in (2, 4):
            md = build_model(
                dataclasses.replace(p, model=ModelOptions(flexible_modes=n, basis=basis))
            )
            errs[basis, n] = rel_l2(
                foh_response(md.system, md.outputs.select(COMPARED).Cq, u, DT), yf
            )
    print("rig bump rel. L2 (bounce, pitch, deflection_mid):", errs)
    # measured: plain 0.45/0.94/0.79 (2 modes), 0.26/0.23/0.47 (4); augmented
    # 2.1e-2/5.8e-3/3.9e-3, 1.1e-3/3e-4/7e-4
    assert np.all(errs["augmented", 2] < errs["analytical", 2] / 10)
    assert np.all(errs["augmented", 2] < 3e-2) and np.all(errs["augmented", 4] < 3e-3)
    assert np.all(errs["augmented", 4] < errs["augmented", 2])


def test_build_model_warns_when_the_plain_basis_misses_the_rigid_like_modes():
    import warnings

    with pytest.warns(RuntimeWarning, match="model.basis: augmented"):
        build_model(
            dataclasses.replace(RIG, model=ModelOptions(basis="analytical", flexible_modes=2))
        )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_model(RideParams())  # paper vehicle: 1.6e-4, no warning
        # (the rig with 2 augmented modes IS outside the issue-14 tolerances: test_convergence.py)
        warnings.filterwarnings("ignore", message=".*estimated truncation error")
        build_model(
            dataclasses.replace(RIG, model=ModelOptions(flexible_modes=2, basis="augmented"))
        )
