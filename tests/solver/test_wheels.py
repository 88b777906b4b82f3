"""Unsprung masses and tyres (issue 5, item 1) and the actuator force inputs (item 3).

References built here, independently of model.py / discrete.py:
* a full Hermite FEM of the beam (fem.beam_matrices, validated in test_frequencies) with
  the two wheel DOFs and tyres assembled by hand;
* the classic 4-DOF rigid half car with wheels written out entry by entry;
* the time responses by scipy.signal.lsim on the shifted state z~ = z - B1 u (exact for
  a road linear between samples, the same hold the solver uses).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from support import WHEELS, bump_and_random_road, lsim_second_order, rel_l2  # noqa: E402

from flexride_ros.solver import fem
from flexride_ros.solver.batch import simulate_batch
from flexride_ros.solver.discrete import discretize
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import ParamsError, params_from_mapping
from flexride_ros.solver.rigid import rigid_frequencies
from flexride_ros.solver.stepper import Stepper


def P(**kw):
    return params_from_mapping({k.replace("__", "."): v for k, v in kw.items()})


def wp(extra=None):
    return params_from_mapping({**WHEELS, **(extra or {})})


# ---------------------------------------------------------------------------
# independent references


def fem_with_wheels(params, elements=40):
    """Full FEM (uniform beam, springs at the ends) + wheel DOFs [.., z_f, z_r];
    u = road [front, rear].

    Returns (M, C, K, K_in, C_in, ndof_beam)."""
    v, s, w = params.vehicle, params.suspension, params.wheels
    Mb, Kb = fem.beam_matrices(v.mass, v.length, v.bending_stiffness, elements)
    nb = Mb.shape[0]
    N = nb + 2
    M, K, C = np.zeros((N, N)), np.zeros((N, N)), np.zeros((N, N))
    M[:nb, :nb], K[:nb, :nb] = Mb, Kb
    K_in, C_in = np.zeros((N, 2)), np.zeros((N, 2))
    for j, (node, wheel, corner) in enumerate(((0, w.front, s.front), (nb - 2, w.rear, s.rear))):
        iz = nb + j
        for mat, a, at in (
            (K, corner.stiffness, wheel.tyre_stiffness),
            (C, corner.damping, wheel.tyre_damping),
        ):
            mat[node, node] += a
            mat[iz, iz] += a + at
            mat[node, iz] -= a
            mat[iz, node] -= a
        M[iz, iz] = wheel.mass
        K_in[iz, j] = wheel.tyre_stiffness
        C_in[iz, j] = wheel.tyre_damping
    return M, C, K, K_in, C_in, nb


# ---------------------------------------------------------------------------
# defaults unchanged


def test_defaults_unchanged_without_keys():
    base = build_model(P())
    zero = build_model(
        params_from_mapping({k: 0.0 for k in WHEELS} | {"actuators.enabled": False})
    )
    for a in ("M", "C", "K", "K_in", "C_in"):
        assert np.array_equal(getattr(base.system, a), getattr(zero.system, a))
    assert base.system.dof_names == ("y", "theta") + tuple(
        f"eta_{i + 1}" for i in range(base.basis.n)
    )
    assert base.system.input_names == ("front", "rear")
    assert zero.outputs.names == base.outputs.names and base.outputs.names[-1] == "susp_force_rear"
    assert not any(n.startswith(("wheel", "tyre")) for n in base.outputs.names)


def test_dofs_inputs_and_outputs_appended():
    m = build_model(wp())
    base = build_model(P())
    assert m.system.dof_names == base.system.dof_names + ("z_wheel_front", "z_wheel_rear")
    assert m.outputs.names[: len(base.outputs.names)] == base.outputs.names
    assert m.outputs.names[len(base.outputs.names) :] == (
        "wheel_front",
        "wheel_rear",
        "wheel_front_velocity",
        "wheel_rear_velocity",
        "tyre_defl_front",
        "tyre_defl_rear",
        "tyre_load_front",
        "tyre_load_rear",
    )
    # the body block of M is untouched; the road now enters at the tyres only
    n = base.system.n_dof
    assert np.array_equal(m.system.M[:n, :n], base.system.M)
    assert np.all(m.system.K_in[:n] == 0) and np.all(m.system.C_in[:n] == 0)
    assert m.system.K_in[n, 0] == 2.0e5 and m.system.K_in[n + 1, 1] == 1.8e5
    # one wheel only: one extra DOF
    front_only = build_model(
        params_from_mapping({k: v for k, v in WHEELS.items() if "front" in k})
    )
    assert front_only.system.dof_names[-1] == "z_wheel_front" and front_only.system.n_dof == n + 1
    assert "wheel_rear" not in front_only.outputs.names


@pytest.mark.parametrize(
    "mapping, key",
    [
        ({"wheels.front.mass": 40.0}, "wheels.front.tyre_stiffness"),
        ({"wheels.rear.tyre_stiffness": 1e5}, "wheels.rear.mass"),
        ({"wheels.front.mass": -1.0}, "wheels.front.mass"),
        ({"actuators.enabled": "yes"}, "actuators.enabled"),
    ],
)
def test_params_errors_name_the_key(mapping, key):
    with pytest.raises(ParamsError, match=key.replace(".", r"\.")):
        params_from_mapping(mapping, source="car.yaml")


# ---------------------------------------------------------------------------
# time response against the independent FEM with wheels


# measured: 2 modes bounce 2.5e-3 / pitch 5.9e-4, 4 modes 4.9e-4 / 1.6e-4, 8 modes 7.8e-5 / 3.3e-5
@pytest.mark.parametrize("modes, tol", [(2, 5e-3), (4, 1e-3)])
def test_time_response_matches_fem_with_wheels(modes, tol):
    params = wp({"model.flexible_modes": modes})
    model = build_model(params)
    L = params.vehicle.length
    t, u = bump_and_random_road(L)
    dm = discretize(model.system, model.outputs, t[1] - t[0])
    res = simulate_batch(dm, u)

    M, C, K, K_in, C_in, nb = fem_with_wheels(params)
    N = M.shape[0]
    sel = np.zeros((7, N))
    sel[0, 0] = sel[0, nb - 2] = 0.5  # bounce (w0 + wL) / 2
    sel[1, 0], sel[1, nb - 2] = -1.0 / L, 1.0 / L  # pitch
    sel[2, nb], sel[3, nb + 1] = 1.0, 1.0  # wheels
    sel[4, 0], sel[4, nb] = 1.0, -1.0  # suspension working space, front
    sel[5, nb - 2], sel[5, nb + 1] = 1.0, -1.0  # rear
    kt = params.wheels.front.tyre_stiffness
    ct = params.wheels.front.tyre_damping
    sel[6, nb] = -kt  # tyre load front kt (u - z) + ct (u' - z')
    Cv = np.zeros_like(sel)
    Cv[6, nb] = -ct
    Du, Ddu = np.zeros((7, 2)), np.zeros((7, 2))
    Du[6, 0], Ddu[6, 0] = kt, ct
    ref = lsim_second_order(M, C, K, K_in, C_in, sel, Cv, Du, Ddu, t, u)
    names = [
        "bounce",
        "pitch",
        "wheel_front",
        "wheel_rear",
        "susp_defl_front",
        "susp_defl_rear",
        "tyre_load_front",
    ]
    errs = {n: rel_l2(res[n], ref[:, i]) for i, n in enumerate(names)}
    assert errs["bounce"] < tol and errs["pitch"] < tol, errs
    assert max(errs.values()) < 2e-2, errs
    # the comparison is not trivially satisfied: wheels change the response a lot
    no_wheel = build_model(P(model__flexible_modes=modes))
    r0 = simulate_batch(discretize(no_wheel.system, no_wheel.outputs, t[1] - t[0]), u)
    assert rel_l2(r0["bounce"], ref[:, 0]) > 20 * tol


def test_stepper_equals_batch_with_wheels_and_actuators():
    model = build_model(wp({"actuators.enabled": True}))
    dm = discretize(model.system, model.outputs, 1e-3)
    rng = np.random.default_rng(0)
    u = np.column_stack(
        [np.cumsum(rng.normal(size=(300, 2)), axis=0) * 1e-3, rng.normal(size=(300, 2)) * 200]
    )
    st = Stepper(dm, u0=u[0])
    with pytest.raises(TypeError, match="step_inputs"):
        st.step(0.0, 0.0)
    ys = [st.outputs.copy()] + [st.step_inputs(u[k]).copy() for k in range(1, len(u))]
    res = simulate_batch(dm, u)
    np.testing.assert_allclose(
        np.array(ys), res.outputs, rtol=1e-9, atol=1e-9 * np.abs(res.outputs).max()
    )


# ---------------------------------------------------------------------------
# rigid limit: classic 4-DOF half car


def four_dof(m, J, l1, l2, k1, k2, m1, m2, kt1, kt2):
    """Textbook 4-DOF half car q = [z_cg, theta, z_f, z_r] (theta rear up: w_f = z - l1 th,
    w_r = z + l2 th)."""
    M = np.diag([m, J, m1, m2])
    K = np.array(
        [
            [k1 + k2, -k1 * l1 + k2 * l2, -k1, -k2],
            [-k1 * l1 + k2 * l2, k1 * l1**2 + k2 * l2**2, k1 * l1, -k2 * l2],
            [-k1, k1 * l1, k1 + kt1, 0.0],
            [-k2, -k2 * l2, 0.0, k2 + kt2],
        ]
    )
    return np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True))


def test_rigid_model_with_wheels_is_the_classic_four_dof():
    params = wp(
        {"model.type": "rigid", "vehicle.cg_position": 1.9, "vehicle.pitch_inertia": 800.0}
    )
    model = build_model(params)
    assert model.system.dof_names == ("z_cg", "theta", "z_wheel_front", "z_wheel_rear")
    w = np.sqrt(scipy.linalg.eigh(model.system.K, model.system.M, eigvals_only=True))
    ref = four_dof(603.043, 800.0, 1.9, 4.25 - 1.9, 35000.0, 32000.0, 45.0, 38.0, 2.0e5, 1.8e5)
    np.testing.assert_allclose(w, ref, rtol=1e-12)
    # textbook sanity: wheel hop ~ sqrt((k + kt) / mw), body modes ~ rigid 2-DOF on the series
    # rates
    hop = np.sort([np.sqrt((35000 + 2e5) / 45.0), np.sqrt((32000 + 1.8e5) / 38.0)])
    np.testing.assert_allclose(w[2:], hop, rtol=0.03)
    ke = lambda k, kt: k * kt / (k + kt)  # noqa: E731
    body = rigid_frequencies(603.043, 800.0, 1.9, 2.35, ke(35000, 2e5), ke(32000, 1.8e5))
    np.testing.assert_allclose(w[:2], body, rtol=0.02)


def test_stiff_flexible_beam_tends_to_the_four_dof():
    # EI x 1e4: first bending ~2.4e4 rad/s; the rigid-like / wheel modes shift by at most
    # ~(w / w_bend)^2 ~ 1e-5 (measured 3e-7: their bending content is small)
    params = wp({"vehicle.area_moment": 0.26})
    model = build_model(params)
    w = np.sort(np.sqrt(scipy.linalg.eigh(model.system.K, model.system.M, eigvals_only=True)))[:4]
    v = params.vehicle
    ref = four_dof(
        v.mass,
        v.mass * v.length**2 / 12,
        v.length / 2,
        v.length / 2,
        35000.0,
        32000.0,
        45.0,
        38.0,
        2.0e5,
        1.8e5,
    )
    np.testing.assert_allclose(w, ref, rtol=1e-5)
    # the paper's (soft) beam is measurably different: the check can fail
    soft = build_model(wp())
    ws = np.sort(np.sqrt(scipy.linalg.eigh(soft.system.K, soft.system.M, eigvals_only=True)))[:4]
    assert np.max(np.abs(ws / ref - 1)) > 2e-3  # 0.3 % for the paper beam, 20x the tolerance


# ---------------------------------------------------------------------------
# actuators


@pytest.mark.parametrize("wheels", [False, True])
def test_actuator_static_force_balance(wheels):
    params = (wp if wheels else (lambda e: params_from_mapping(e)))({"actuators.enabled": True})
    model = build_model(params)
    assert model.system.input_names == ("front", "rear", "force_front", "force_rear")
    F = np.array([300.0, -120.0])
    q = model.system.static_displacement([0.0, 0.0, *F])
    dm = discretize(model.system, model.outputs, 1e-3)
    y = dm.output(np.concatenate([q, np.zeros_like(q)]), np.array([0.0, 0.0, *F]), np.zeros(4))
    g = lambda n: y[dm.index(n)]  # noqa: E731
    k = np.array([35000.0, 32000.0])
    # the springs alone carry the actuator force (end forces on end springs: no bending)
    np.testing.assert_allclose([g("susp_defl_front"), g("susp_defl_rear")], F / k, rtol=1e-9)
    np.testing.assert_allclose([g("susp_force_front"), g("susp_force_rear")], 0.0, atol=1e-9)
    assert abs(g("deflection_mid")) < 1e-9 * np.max(np.abs(F / k))
    if wheels:  # internal force: the tyres see nothing, the wheels stay on the road
        np.testing.assert_allclose(
            [g("tyre_load_front"), g("tyre_load_rear"), g("wheel_front")], 0.0, atol=1e-7
        )


def test_actuator_frf_matches_time_response():
    """Steady-state sine response to force_front equals the FRF
    (K - w^2 M + j w C)^-1 K_in[:, 2]."""
    model = build_model(wp({"actuators.enabled": True}))
    s = model.system
    dt, w = 1e-3, 12.0
    t = np.arange(0.0, 12.0, dt)
    u = np.zeros((len(t), 4))
    u[:, 2] = 500.0 * np.sin(w * t)
    res = simulate_batch(discretize(s, model.outputs, dt), u)
    H = np.linalg.solve(s.K - w**2 * s.M + 1j * w * s.C, s.K_in[:, 2])
    o = model.outputs
    for name in (
        "bounce",
        "wheel_front",
        "susp_defl_front",
        "tyre_load_front",
        "body_velocity_front",
    ):
        i = o.index(name)
        h = (o.Cq[i] + 1j * w * o.Cv[i] - w**2 * o.Ca[i]) @ H + o.Du[i, 2]
        expected = 500.0 * np.abs(h) * np.sin(w * t + np.angle(h))
        tail = t > 8.0  # slowest decay ~ 1.5 1/s: transient < 1e-5 after 8 s
        err = np.max(np.abs(res[name][tail] - expected[tail])) / (500.0 * np.abs(h))
        assert err < 2e-3, (
            name,
            err,
        )  # FOH of a sine sampled at 1 kHz: (w dt)^2 / 12 ~ 1e-5 per step
