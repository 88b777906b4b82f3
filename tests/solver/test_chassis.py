"""General chassis (issue 5, item 2): offset springs, non-uniform beam, lumped masses.

The reference is a full Hermite FEM assembled here from scratch (own element loop, own
mesh: finer, with nodes at every breakpoint), simulated with scipy.signal.lsim on the
shifted state (test_wheels.lsim_second_order), independent of chassis.py / discrete.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from support import bump_and_random_road, lsim_second_order, rel_l2

from flexride_ros.solver.analytical import beam_frequencies as natural_frequencies
from flexride_ros.solver.batch import simulate_batch
from flexride_ros.solver.chassis import chassis_fem, chassis_free_modes, mass_properties
from flexride_ros.solver.discrete import discretize
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import ParamsError, params_from_mapping

CAR = {
    "vehicle.length": 4.0,
    "suspension.front.position": 0.5,
    "suspension.rear.position": 0.6,
    "chassis.segment_ends": [1.2, 2.8, 4.0],
    "chassis.segment_bending_stiffness": [3.0e6, 6.0e6, 2.0e6],
    "chassis.segment_mass_per_length": [90.0, 140.0, 70.0],
    "chassis.lumped_positions": [0.6, 2.2],
    "chassis.lumped_masses": [150.0, 160.0],
    "chassis.lumped_inertias": [8.0, 0.0],
}


def reference_fem(p, h=0.04):
    """Independent FEM (M, C, K, K_in, C_in, nodes, i_front, i_rear) of the chassis on its
    springs."""
    L = p.vehicle.length
    s, ch = p.suspension, p.chassis
    x1, x2 = s.front.position, L - s.rear.position
    brk = np.unique(
        np.round(np.concatenate([[0, L, x1, x2], ch.segment_ends, ch.lumped_positions]), 12)
    )
    nodes = np.concatenate(
        [[0.0]]
        + [np.linspace(a, b, int(np.ceil((b - a) / h)) + 1)[1:] for a, b in zip(brk[:-1], brk[1:])]
    )
    ndof = 2 * len(nodes)
    M, K = np.zeros((ndof, ndof)), np.zeros((ndof, ndof))
    ends = np.array(ch.segment_ends)
    for e in range(len(nodes) - 1):
        le = nodes[e + 1] - nodes[e]
        seg = int(np.searchsorted(ends, 0.5 * (nodes[e] + nodes[e + 1])))
        mu, EI = ch.segment_mass_per_length[seg], ch.segment_bending_stiffness[seg]
        Me = (
            mu
            * le
            / 420
            * np.array(
                [
                    [156, 22 * le, 54, -13 * le],
                    [22 * le, 4 * le**2, 13 * le, -3 * le**2],
                    [54, 13 * le, 156, -22 * le],
                    [-13 * le, -3 * le**2, -22 * le, 4 * le**2],
                ]
            )
        )
        Ke = (
            EI
            / le**3
            * np.array(
                [
                    [12, 6 * le, -12, 6 * le],
                    [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                    [-12, -6 * le, 12, -6 * le],
                    [6 * le, 2 * le**2, -6 * le, 4 * le**2],
                ]
            )
        )
        M[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += Me
        K[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += Ke
    for x, m, J in zip(ch.lumped_positions, ch.lumped_masses, ch.lumped_inertias):
        i = int(np.argmin(np.abs(nodes - x)))
        M[2 * i, 2 * i] += m
        M[2 * i + 1, 2 * i + 1] += J
    C = np.zeros_like(K)
    K_in, C_in = np.zeros((ndof, 2)), np.zeros((ndof, 2))
    idx = [2 * int(np.argmin(np.abs(nodes - x))) for x in (x1, x2)]
    for j, (i, c) in enumerate(zip(idx, (s.front, s.rear))):
        K[i, i] += c.stiffness
        C[i, i] += c.damping
        K_in[i, j], C_in[i, j] = c.stiffness, c.damping
    return M, C, K, K_in, C_in, nodes, idx


def hermite_row(nodes, x):
    """Row r with w(x) = r @ dofs (Hermite cubic)."""
    e = min(int(np.searchsorted(nodes, x, side="right")) - 1, len(nodes) - 2)
    h = nodes[e + 1] - nodes[e]
    s = (x - nodes[e]) / h
    r = np.zeros(2 * len(nodes))
    r[2 * e : 2 * e + 4] = [
        1 - 3 * s**2 + 2 * s**3,
        h * (s - 2 * s**2 + s**3),
        3 * s**2 - 2 * s**3,
        h * (s**3 - s**2),
    ]
    return r


def test_mass_properties_closed_form():
    p = params_from_mapping(CAR)
    m, xcg, J = mass_properties(p)
    assert m == pytest.approx(1.2 * 90 + 1.6 * 140 + 1.2 * 70 + 310.0, rel=1e-14)
    fem = chassis_fem(p)
    r1, rx = fem.rigid_vectors()
    assert r1 @ fem.M @ r1 == pytest.approx(
        m, rel=1e-12
    )  # the FEM mass matrix holds the same body
    assert (rx @ fem.M @ r1) / m + fem.x_front == pytest.approx(xcg, rel=1e-12)
    rc = rx - (xcg - fem.x_front) * r1
    assert rc @ fem.M @ rc == pytest.approx(J, rel=1e-12)
    assert fem.x_front == pytest.approx(0.5, abs=1e-12) and fem.x_rear == pytest.approx(
        3.4, abs=1e-12
    )


def test_free_modes_match_independent_fem():
    p = params_from_mapping(CAR)
    w, _ = chassis_free_modes(chassis_fem(p, 200), 6)
    M, _, K, *_ = reference_fem(p, h=0.02)
    # inverse pencil (mu = 1 / w^2): the plain eigh(K, M) loses the soft modes (model.md §6)
    ref = np.sort(1.0 / np.sqrt(scipy.linalg.eigh(M, K, eigvals_only=True)[::-1][:6]))
    np.testing.assert_allclose(w, ref, rtol=2e-6)


def test_uniform_beam_fem_basis_agrees_with_analytical():
    base = params_from_mapping({"model.flexible_modes": 4, "model.basis": "analytical"})
    v = base.vehicle
    uni = {
        "chassis.segment_ends": [v.length],
        "chassis.segment_bending_stiffness": [v.bending_stiffness],
        "chassis.segment_mass_per_length": [v.mass_per_length],
        "model.flexible_modes": 4,
        "model.basis": "analytical",
    }
    exact = natural_frequencies(v, base.suspension, 6)
    # free modes of the FEM model vs the characteristic determinant
    w, _ = chassis_free_modes(chassis_fem(params_from_mapping(uni)), 6)
    np.testing.assert_allclose(w, exact, rtol=1e-5)
    # augmented reduced model: its first n + 2 frequencies are the exact free ones
    aug = build_model(params_from_mapping({**uni, "model.basis": "augmented"}))
    assert aug.basis.source == "fem-general"
    wa = np.sort(np.sqrt(scipy.linalg.eigh(aug.system.K, aug.system.M, eigvals_only=True)))[:6]
    np.testing.assert_allclose(wa, exact, rtol=1e-5)
    # plain chordless basis: the same Ritz model as the analytical path
    gen, ana = build_model(params_from_mapping(uni)), build_model(base)
    wg = np.sqrt(scipy.linalg.eigh(gen.system.K, gen.system.M, eigvals_only=True))
    wn = np.sqrt(scipy.linalg.eigh(ana.system.K, ana.system.M, eigvals_only=True))
    np.testing.assert_allclose(wg, wn, rtol=1e-5)
    assert gen.outputs.names == ana.outputs.names


def test_coordinates_semantics_offset_springs():
    p = params_from_mapping(CAR)
    model = build_model(p)
    assert model.wheelbase == pytest.approx(2.9) and model.beam_length == 4.0
    assert model.attachments == pytest.approx((0.5, 3.4))
    s = model.system
    # equal road lift: the body follows rigidly (bounce = lift, no pitch, no bending)
    q = s.static_displacement([0.01, 0.01])
    np.testing.assert_allclose(model.shape_matrix(np.linspace(0, 4, 9)) @ q, 0.01, rtol=1e-9)
    # rear road up -> nose down -> positive pitch (REP 103); chord through the attachments
    q = s.static_displacement([0.0, 0.029])
    assert q[1] == pytest.approx(0.029 / 2.9, rel=1e-9)
    o = model.outputs
    _, xcg, _ = mass_properties(p)
    assert o.Cq[o.index("bounce"), :2] @ [1.0, 1.0] == pytest.approx(1.0 + xcg - 0.5)
    assert model.cg_position == pytest.approx(xcg)


@pytest.mark.parametrize(
    "mapping, key",
    [
        (
            {"suspension.front.position": 2.0, "suspension.rear.position": 2.5},
            "suspension.rear.position",
        ),
        (
            {
                "chassis.segment_ends": [1.0, 4.0],
                "chassis.segment_bending_stiffness": [1e6],
                "chassis.segment_mass_per_length": [90.0, 80.0],
            },
            "chassis.segment_bending_stiffness",
        ),
        (
            {
                "chassis.segment_ends": [1.0, 4.0],
                "chassis.segment_bending_stiffness": [1e6, 1e6],
                "chassis.segment_mass_per_length": [90.0, 80.0],
            },
            "chassis.segment_ends",
        ),
        (
            {"chassis.lumped_positions": [1.0], "chassis.lumped_masses": []},
            "chassis.lumped_masses",
        ),
        (
            {"chassis.lumped_positions": [9.0], "chassis.lumped_masses": [10.0]},
            "chassis.lumped_positions",
        ),
        (
            {
                "chassis.lumped_positions": [1.0],
                "chassis.lumped_masses": [10.0],
                "model.type": "rigid",
                "vehicle.pitch_inertia": 100.0,
            },
            "vehicle.pitch_inertia",
        ),
    ],
)
def test_chassis_params_errors(mapping, key):
    with pytest.raises(ParamsError, match=rf"car\.yaml: {key.replace('.', chr(92) + '.')}"):
        params_from_mapping(mapping, source="car.yaml")


def _reference_response(p, t, u, stations):
    M, C, K, K_in, C_in, nodes, (i1, i2) = reference_fem(p)
    d = nodes[i2 // 2] - nodes[i1 // 2]
    _, xcg, _ = mass_properties(p)
    x1 = nodes[i1 // 2]
    rows = []
    wf, wr = np.eye(len(M))[i1], np.eye(len(M))[i2]
    rows.append(wf + (xcg - x1) * (wr - wf) / d)  # bounce: chord at the CG
    rows.append((wr - wf) / d)  # pitch
    for x in stations:  # v(x) = w(x) - chord(x)
        rows.append(hermite_row(nodes, x) - (wf + (x - x1) * (wr - wf) / d))
    Cq = np.array(rows)
    z = np.zeros((len(rows), 2))
    return lsim_second_order(M, C, K, K_in, C_in, Cq, 0 * Cq, z, z, t, u)


def test_modal_time_response_converges_to_full_fem():
    p0 = params_from_mapping(CAR)
    wheelbase = 2.9
    t, u = bump_and_random_road(wheelbase, T=2.0)
    stations = [0.0, 2.0, 4.0]  # front overhang tip, mid, rear tip
    ref = _reference_response(p0, t, u, stations)
    names = ["bounce", "pitch", "deflection_0", "deflection_1", "deflection_2"]
    errs = []
    for n in (1, 2, 4, 8):
        p = params_from_mapping(
            {
                **CAR,
                "model.flexible_modes": n,
                "model.basis": "analytical",  # plain basis
                "output.stations": stations,
            }
        )
        model = build_model(p)
        res = simulate_batch(discretize(model.system, model.outputs, t[1] - t[0]), u)
        errs.append([rel_l2(res[k], ref[:, i]) for i, k in enumerate(names)])
    errs = np.array(errs)
    # measured: see the report; every output improves from 1 to 8 modes by well over 10x
    assert np.all(errs[-1] < errs[0] / 10), errs
    assert np.all(np.diff(errs[:, :2], axis=0) < 0), errs  # bounce/pitch fall monotonically
    assert np.all(errs[-1, :2] < 2e-3) and np.all(errs[-1] < 2e-2), errs


def test_general_chassis_with_wheels_and_actuators_builds_and_balances():
    p = params_from_mapping(
        {
            **CAR,
            "wheels.front.mass": 40.0,
            "wheels.front.tyre_stiffness": 2e5,
            "wheels.rear.mass": 40.0,
            "wheels.rear.tyre_stiffness": 2e5,
            "actuators.enabled": True,
        }
    )
    model = build_model(p)
    assert model.system.dof_names[-2:] == ("z_wheel_front", "z_wheel_rear")
    F = np.array([200.0, 100.0])
    q = model.system.static_displacement([0.0, 0.0, *F])
    np.testing.assert_allclose(
        model.shape_matrix(list(model.attachments)) @ q - q[-2:], F / [35000.0, 32000.0], rtol=1e-9
    )
    np.testing.assert_allclose(q[-2:], 0.0, atol=1e-12)


def test_rigid_general_chassis_uses_the_mass_distribution():
    p = params_from_mapping({**CAR, "model.type": "rigid"})
    model = build_model(p)
    m, xcg, J = mass_properties(p)
    np.testing.assert_allclose(np.diag(model.system.M), [m, J])
    # front spring at x1 = 0.5: K[0, 1] = k2 l2 - k1 l1
    assert model.system.K[0, 1] == pytest.approx(32000.0 * (3.4 - xcg) - 35000.0 * (xcg - 0.5))
