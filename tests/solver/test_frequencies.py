"""Natural frequencies and mode shapes: analytical beam-on-springs, Hermite FEM, rigid half car.

Independent checks: model.md §5 reference values, the FEM (a different
discretization of the same physics), the rigid-beam limit, mode orthogonality
and the boundary conditions evaluated on the returned mode objects.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from flexride_ros.solver import analytical as an
from flexride_ros.solver import fem
from flexride_ros.solver.params import Corner, Suspension, Vehicle
from flexride_ros.solver.rigid import rigid_frequencies, rigid_matrices, rigid_system

PAPER = (Vehicle(), Suspension())
RIG = (
    Vehicle(mass=1.7786, length=1.025, area_moment=5.57e-10),
    Suspension(front=Corner(13757.0, 0.0), rear=Corner(13757.0, 0.0)),
)
# asymmetric aluminium-like chassis, rear spring 3x the front
ASYM = (
    Vehicle(mass=400.0, length=3.0, youngs_modulus=70e9, area_moment=1e-5, density=2700.0),
    Suspension(front=Corner(20000.0, 1000.0), rear=Corner(60000.0, 1500.0)),
)
# soft beam on stiff springs (k L^3 / EI ~ 1e3: nearly pinned ends)
SOFT = (
    Vehicle(mass=800.0, length=5.0, area_moment=1e-7),
    Suspension(front=Corner(2e5, 0.0), rear=Corner(1.5e5, 0.0)),
)
# very stiff beam on soft springs (k L / (E I)... k L^3/EI ~ 5e-6: lam ~ 0.05, nearly rigid)
STIFF = (
    Vehicle(youngs_modulus=210e9 * 1e5),
    Suspension(front=Corner(35000.0, 0.0), rear=Corner(20000.0, 0.0)),
)
CASES = {"paper": PAPER, "rig": RIG, "asym": ASYM, "soft": SOFT, "stiff": STIFF}


# --- reference values (model.md §5) ------------------------------------------


def test_paper_vehicle_reference_frequencies():
    w = an.beam_frequencies(*PAPER, 4)
    ref = np.array([10.48375, 18.25535, 243.8931, 670.1126])
    np.testing.assert_allclose(w, ref, rtol=1e-5)


def test_rig_reference_frequencies():
    w = an.beam_frequencies(*RIG, 4)
    ref = np.array([66.8821, 185.5271, 310.9963, 549.700])
    np.testing.assert_allclose(w, ref, rtol=1e-5)


# --- analytical vs FEM ---------------------------------------------------------


@pytest.mark.parametrize("case", list(CASES))
def test_analytical_matches_fem_400_elements(case):
    """First 6 modes within 1e-5. Hermite FEM converges as h^4 (measured error at 400
    elements ~1e-8 for these modes), so the tolerance is not the FEM's error."""
    v, s = CASES[case]
    wa = an.beam_frequencies(v, s, 6)
    wf = fem.fem_frequencies(v, s, 400, 6)
    np.testing.assert_allclose(wa, wf, rtol=1e-5)


@pytest.mark.parametrize("case", ["paper", "rig", "asym", "soft"])
def test_twelve_roots_distinct_ascending_and_match_fem(case):
    """12 roots: none missed or duplicated. Tolerance 1e-6: the FEM error of mode 12
    at 400 elements is ~3e-8 (h^4 convergence, checked against 200 elements below)."""
    v, s = CASES[case]
    wa = an.beam_frequencies(v, s, 12)
    assert np.all(np.diff(wa) > 1e-6 * wa[1:])
    wf400 = fem.fem_frequencies(v, s, 400, 12)
    wf200 = fem.fem_frequencies(v, s, 200, 12)
    np.testing.assert_allclose(wa, wf400, rtol=1e-6)
    # the consistent-mass FEM is an upper bound that converges from above onto the analytical roots
    err200, err400 = wf200 / wa - 1, wf400 / wa - 1
    assert np.all(err200[6:] > 0) and np.all(err400[6:] < err200[6:] / 8)


def test_near_symmetric_matches_symmetric_split():
    """Equal springs use the symmetric/antisymmetric half-beam problems; an
    infinitesimally asymmetric beam takes the general 4x4 path: same roots."""
    v, s = RIG
    s2 = Suspension(front=s.front, rear=Corner(s.rear.stiffness * (1 + 1e-10), 0.0))
    w_sym = an.beam_frequencies(v, s, 12)
    w_gen = an.beam_frequencies(v, s2, 12)
    np.testing.assert_allclose(w_sym, w_gen, rtol=1e-9)
    assert {md.parity for md in an.mode_shapes(v, s, 12)} == {1, -1}
    assert {md.parity for md in an.mode_shapes(v, s2, 12)} == {0}


def test_rigid_beam_limit():
    """EI -> infinity: the two rigid-like modes become the rigid half car with J = m L^2/12."""
    v, s = STIFF
    w = an.beam_frequencies(v, s, 3)
    L = v.length
    wr = rigid_frequencies(
        v.mass, v.mass * L**2 / 12, L / 2, L / 2, s.front.stiffness, s.rear.stiffness
    )
    # the correction is O((w_rigid / w_bending)^2) ~ 1e-10 here
    np.testing.assert_allclose(w[:2], wr, rtol=1e-7)


# --- mode shapes -------------------------------------------------------------


@pytest.mark.parametrize("case", ["paper", "asym", "soft", "rig"])
def test_mode_shapes_boundary_conditions_and_orthogonality(case):
    v, s = CASES[case]
    modes = an.mode_shapes(v, s, 10)
    L, EI, m, rhoA = v.length, v.bending_stiffness, v.mass, v.mass_per_length
    k1, k2 = s.front.stiffness, s.rear.stiffness
    ends = np.array([0.0, L])
    for md in modes:
        k = md.lam / L
        W, W2, W3 = md.w(ends), md.w(ends, 2), md.w(ends, 3)
        # each residual relative to the size of its terms
        assert np.all(np.abs(W2) < 1e-9 * k**2)
        assert abs(EI * W3[0] + k1 * W[0]) < 1e-9 * (EI * k**3 + k1)
        assert abs(EI * W3[1] - k2 * W[1]) < 1e-9 * (EI * k**3 + k2)
        np.testing.assert_allclose(md.v(ends), 0.0, atol=1e-13)
        # the field equation W'''' = k^4 W at interior points
        xi = np.linspace(0.1, 0.9, 5) * L
        np.testing.assert_allclose(md.w(xi, 4), k**4 * md.w(xi), atol=1e-9 * k**4)
    # orthogonality: rho A int W_i W_j = m delta_ij, and the stiffness form gives m w_i^2 delta_ij
    x, wt = an.gauss_legendre(0.0, L, 40)
    W = np.stack([md.w(x) for md in modes], 1)
    Wdd = np.stack([md.w_dd(x) for md in modes], 1)
    w0 = np.array([md.w(np.array([0.0]))[0] for md in modes])
    wl = np.array([md.w(np.array([L]))[0] for md in modes])
    Mm = rhoA * W.T @ (wt[:, None] * W)
    Km = EI * Wdd.T @ (wt[:, None] * Wdd) + k1 * np.outer(w0, w0) + k2 * np.outer(wl, wl)
    om = np.array([md.omega for md in modes])
    np.testing.assert_allclose(Mm, m * np.eye(len(modes)), atol=1e-9 * m)
    np.testing.assert_allclose(Km, m * np.diag(om**2), atol=1e-9 * m * om[-1] ** 2)


def test_mode_shapes_match_fem_vectors():
    v, s = ASYM
    modes = an.mode_shapes(v, s, 8)
    w, Phi = fem.fem_modes(v, s, 200, 8)
    x = np.linspace(0.0, v.length, 201)
    for i, md in enumerate(modes):
        np.testing.assert_allclose(Phi[0::2, i], md.w(x), atol=1e-6)  # same normalization and sign
        np.testing.assert_allclose(Phi[1::2, i], md.w(x, 1), atol=1e-5 * md.lam / v.length)


def test_chordless_integrals_quadrature_and_fem():
    v, s = PAPER
    b = an.chordless_basis(v, s, 6)
    L = v.length
    # adaptive quadrature, independent of the composite Gauss-Legendre rule
    modes = an.mode_shapes(v, s, 8)[2:]
    for i, md in enumerate(modes):
        iv = scipy.integrate.quad(
            lambda x, md=md: md.v(np.array([x]))[0], 0, L, epsabs=1e-13, epsrel=1e-12, limit=200
        )[0]
        ixv = scipy.integrate.quad(
            lambda x, md=md: x * md.v(np.array([x]))[0],
            0,
            L,
            epsabs=1e-13,
            epsrel=1e-12,
            limit=200,
        )[0]
        assert abs(b.int_v[i] - iv) < 1e-12 * L
        assert abs(b.int_xv[i] - ixv) < 1e-12 * L**2
    # FEM chordless basis (exact integrals of Hermite shapes) converges to the same integrals
    bf = fem.fem_chordless_basis(v, s, 6, elements=200)
    np.testing.assert_allclose(bf.int_v, b.int_v, atol=1e-6 * L)
    np.testing.assert_allclose(bf.int_xv, b.int_xv, atol=1e-6 * L**2)
    np.testing.assert_allclose(bf.int_vv, b.int_vv, atol=1e-6 * L)
    np.testing.assert_allclose(
        bf.int_ddvv, b.int_ddvv, rtol=1e-5, atol=1e-6 * np.abs(b.int_ddvv).max()
    )
    np.testing.assert_allclose(b.evaluate([0.0, L]), 0.0, atol=1e-13)


def test_bad_input_raises_naming_parameter():
    with pytest.raises(ValueError, match="vehicle.area_moment"):
        an.beam_frequencies(Vehicle(area_moment=-1.0), Suspension(), 4)
    with pytest.raises(ValueError, match="suspension.rear.stiffness"):
        an.beam_frequencies(Vehicle(), Suspension(rear=Corner(0.0, 0.0)), 4)
    with pytest.raises(ValueError, match="count"):
        an.beam_frequencies(Vehicle(), Suspension(), 0)
    with pytest.raises(ValueError, match="elements"):
        fem.fem_frequencies(Vehicle(), Suspension(), 0, 4)


# --- rigid half car ----------------------------------------------------------


def test_rigid_closed_form_matches_eigvals():
    rng = np.random.default_rng(7)
    for _ in range(200):
        m, J = rng.uniform(1, 2000), rng.uniform(0.1, 5000)
        l1, l2 = rng.uniform(0.0, 3.0), rng.uniform(0.05, 3.0)
        k1, k2 = 10 ** rng.uniform(2, 6, size=2)
        M, _, K, _, _ = rigid_matrices(m, J, l1, l2, k1, k2)
        ref = np.sqrt(np.sort(scipy.linalg.eigh(K, M, eigvals_only=True)))
        np.testing.assert_allclose(rigid_frequencies(m, J, l1, l2, k1, k2), ref, rtol=1e-10)


def test_rigid_paper_vehicle_pitch_frequency():
    """model.md §8.2: J_cg = m L^2/12 gives 18.26 rad/s, the paper's J = m L^2/3 gives 9.13.

    Those figures are the uncoupled pitch frequency sqrt(K_thth / J); the weak
    k1 != k2 bounce-pitch coupling moves the eigenvalues slightly (18.266, 9.093).
    """
    v, s = PAPER
    m, L = v.mass, v.length
    k1, k2 = s.front.stiffness, s.rear.stiffness
    for J, ref, idx in ((m * L**2 / 12, 18.26, 1), (m * L**2 / 3, 9.13, 0)):
        M, _, K, _, _ = rigid_matrices(m, J, L / 2, L / 2, k1, k2)
        assert abs(np.sqrt(K[1, 1] / J) - ref) < 0.005  # model.md quotes 2 decimals
        w = rigid_frequencies(m, J, L / 2, L / 2, k1, k2)
        # with m L^2/3 the pitch mode falls below bounce, hence idx
        assert abs(w[idx] / np.sqrt(K[1, 1] / J) - 1) < 5e-3
        # coupling splits the uncoupled values apart (Rayleigh bounds)
        lo, hi = sorted([np.sqrt(K[0, 0] / m), np.sqrt(K[1, 1] / J)])
        assert w[0] < lo and w[1] > hi


def test_rigid_system_statics_and_sign():
    m, J, l1, l2, k1, k2 = 600.0, 900.0, 1.2, 1.6, 3e4, 4e4
    sysr = rigid_system(m, J, l1, l2, k1, k2, 2000.0, 2500.0)
    h = 0.03
    np.testing.assert_allclose(sysr.static_displacement([h, h]), [h, 0.0], atol=1e-15)
    # rear raised by h: theta = h / wheelbase > 0 (nose-down, REP 103), CG rises h l1 / L
    z, th = sysr.static_displacement([0.0, h])
    np.testing.assert_allclose([z, th], [h * l1 / (l1 + l2), h / (l1 + l2)], rtol=1e-12)
    assert th > 0
    with pytest.raises(ValueError, match="vehicle.pitch_inertia"):
        rigid_system(m, -1.0, l1, l2, k1, k2)
