"""Tests of flexride_ros.solver.analysis: FRF, impulse / sine responses, the paper's method.

Every number is checked against an independent computation (closed form, a different
numerical route, or the reference values of docs/model.md) with a tolerance justified next
to the assertion.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from flexride_ros.solver import analysis as an
from flexride_ros.solver.discrete import continuous_state_space, discretize
from flexride_ros.solver.params import Corner, ModelOptions, RideParams, Suspension, Vehicle

build_model = pytest.importorskip("flexride_ros.solver.model").build_model

# The paper vehicle (model.md §5, Table 4), spelled out rather than relying on defaults.
PAPER = RideParams(
    vehicle=Vehicle(
        mass=603.043, length=4.25, youngs_modulus=210e9, area_moment=2.6e-5, density=7850.0
    ),
    suspension=Suspension(front=Corner(35000.0, 2570.0), rear=Corner(32000.0, 2480.0)),
    model=ModelOptions(type="flexible", flexible_modes=2, basis="analytical"),
)
L = PAPER.vehicle.length


def with_model(params: RideParams, **kw) -> RideParams:
    return dataclasses.replace(params, model=dataclasses.replace(params.model, **kw))


@pytest.fixture(scope="module")
def flex():
    return build_model(PAPER)


@pytest.fixture(scope="module")
def flex4():
    return build_model(with_model(PAPER, flexible_modes=4))


# ---------------------------------------------------------------------------
# the paper's erratum (model.md §8.3): per-mode summation gives ~4x the coupled bounce


def _paper_sine_road(t, amp=0.01, w=1.57, speed=1.0):
    """The paper's sine test: front A sin(w t); the rear meets the same road L / V later
    (model.md §8.5; the paper: "same sinusoid with a phase lag computed from the length of
    the vehicle and the velocity", V = 1 m/s, 30 s)."""
    tau = L / speed

    def s(tt):
        return np.where(tt >= 0, amp * np.sin(w * tt), 0.0)

    return np.column_stack([s(t), s(t - tau)])


def test_paper_erratum_per_mode_summation_four_times_bounce(flex):
    w, amp, dt, T = 1.57, 0.01, 5e-3, 30.0
    t = np.arange(int(round(T / dt)) + 1) * dt
    u = _paper_sine_road(t, amp, w)
    last = t >= T - 4 * 2 * math.pi / w  # last 4 whole periods (settled after ~5 s)

    paper = an.paper_per_mode_response(PAPER, u, dt, n_modes=4)
    ib = paper.index("bounce")
    amp_paper = an.fit_sinusoid(t[last], paper.y[last, ib], w)[0][0]

    coupled = an.sine_response(
        flex.system,
        flex.outputs,
        amp,
        w,
        T,
        dt,
        input="both",
        wheelbase_m=flex.wheelbase,
        speed_mps=1.0,
    )
    amp_coupled = coupled.amplitude[coupled.index("bounce")]

    # model.md §8.3 quotes 0.0401 m and 0.0100 m (3 significant digits: +-5e-5 rounding);
    # the FOH + fit error here is ~1e-6 relative. Tolerance = the rounding of the quoted values.
    assert amp_paper == pytest.approx(0.0401, abs=5e-5)
    assert amp_coupled == pytest.approx(0.0100, abs=5e-5)
    # "rigid motion counted once per mode": each 3-DOF system reproduces the coupled
    # low-frequency bounce (bending contributions at 1.57 rad/s are O((1.57/243)^2) ~ 4e-5).
    assert amp_paper / amp_coupled == pytest.approx(4.0, rel=1e-3)

    # Same numbers from the frequency domain (independent route: no time stepping).
    Hp = an.paper_per_mode_frf(PAPER, [w], 4, input="both", wheelbase_m=L, speed_mps=1.0)
    Hc = an.frf(flex.system, flex.outputs, [w], input="both", wheelbase_m=L, speed_mps=1.0)
    # FOH gain error (w dt)^2 / 12 ~ 1e-6, transient after 26 s ~ exp(-4 * 20): 1e-4 is ample.
    assert amp_paper == pytest.approx(amp * abs(Hp["bounce"][0]), rel=1e-4)
    assert amp_coupled == pytest.approx(amp * abs(Hc["bounce"][0]), rel=1e-4)


def test_per_mode_systems_are_sub_blocks_of_the_coupled_model(flex4):
    subs = an.paper_per_mode_systems(PAPER, 4)
    S = flex4.system
    assert len(subs) == 4
    for i, (s, o) in enumerate(subs):
        ix = np.ix_([0, 1, 2 + i], [0, 1, 2 + i])
        for name in ("M", "C", "K"):
            np.testing.assert_array_equal(getattr(s, name), getattr(S, name)[ix])
        np.testing.assert_array_equal(s.K_in, S.K_in[[0, 1, 2 + i]])
        np.testing.assert_array_equal(s.C_in, S.C_in[[0, 1, 2 + i]])
        assert o.names == flex4.outputs.names


def test_paper_method_with_one_mode_is_the_coupled_model():
    """With one bending mode the only difference (the summation) disappears."""
    p1 = with_model(PAPER, flexible_modes=1)
    m1 = build_model(p1)
    w = np.array([0.0, 1.57, 10.0, 100.0, 250.0])
    Hp = an.paper_per_mode_frf(p1, w, 1, input="front").H
    Hc = an.frf(m1.system, m1.outputs, w, input="front").H
    np.testing.assert_allclose(Hp, Hc, rtol=1e-12, atol=1e-14 * np.abs(Hc).max())


def test_paper_per_mode_static_bounce_equals_number_of_modes():
    """Static in-phase road: every 3-DOF system lifts by 1, the paper adds them up."""
    for n in (2, 3):
        H = an.paper_per_mode_frf(PAPER, [0.0], n, input="both")
        assert H["bounce"][0].real == pytest.approx(n, rel=1e-12)


def test_paper_rigid_inertia_halves_pitch_frequency():
    """model.md §8.2: J = m L^2/3 (about the end) used about the CG: 18.26 -> 9.13 rad/s."""
    m, k1, k2 = PAPER.vehicle.mass, 35000.0, 32000.0
    paper_rigid = an.paper_rigid_model(PAPER)
    correct_rigid = build_model(with_model(PAPER, type="rigid"))
    assert paper_rigid.params.vehicle.pitch_inertia == pytest.approx(
        3630.84, rel=1e-5
    )  # Table 3 (6 digits)

    def closed_form(J):
        # CG at L/2: K = [[k1+k2, (k2-k1) L/2], [., (k1+k2) L^2/4]], M = diag(m, J)
        a, b, d = k1 + k2, (k2 - k1) * L / 2, (k1 + k2) * L**2 / 4
        p, q = a / m + d / J, (a * d - b * b) / (m * J)
        r = math.sqrt(p * p / 4 - q)
        return np.sqrt([p / 2 - r, p / 2 + r])

    f_paper = an.natural_frequencies(paper_rigid, "system")
    f_right = an.natural_frequencies(correct_rigid, "system")
    np.testing.assert_allclose(f_paper, closed_form(m * L**2 / 3), rtol=1e-10)
    np.testing.assert_allclose(f_right, closed_form(m * L**2 / 12), rtol=1e-10)
    # model.md quotes the pitch branch as 18.26 -> 9.13 rad/s: the UNCOUPLED pitch frequency
    # sqrt(k_theta / J) (2 decimals). With k1 != k2 the coupled pair for J = m L^2/3 is
    # (9.09, 10.59): the lowered pitch mode now sits below the bounce mode.
    k_theta = (k1 + k2) * L**2 / 4
    assert math.sqrt(k_theta / (m * L**2 / 12)) == pytest.approx(18.26, abs=0.01)
    assert math.sqrt(k_theta / (m * L**2 / 3)) == pytest.approx(9.13, abs=0.005)
    assert f_right[1] == pytest.approx(18.27, abs=0.01)
    assert f_paper[0] == pytest.approx(9.09, abs=0.01)
    assert f_paper[0] < math.sqrt((k1 + k2) / m) < f_paper[1]


# ---------------------------------------------------------------------------
# FRF: static limit, linearity, closed forms, FEM


def test_frf_static_limit(flex):
    """W -> 0: the body follows the road rigidly, the beam is not bent."""
    S, outs = flex.system, flex.outputs
    for w in (0.0, 1e-5):
        both = an.frf(S, outs, [w], input="both")
        front = an.frf(S, outs, [w], input="front")
        rear = an.frf(S, outs, [w], input="rear")
        # Any static road is followed by a rigid motion with unstretched springs and dampers,
        # so the deviation is O(w^2 m / k) ~ 1e-12 at w = 1e-5 (no O(w) damper term).
        tol = 1e-8
        assert both["bounce"][0] == pytest.approx(1.0, abs=tol)
        assert both["pitch"][0] == pytest.approx(0.0, abs=tol)
        assert front["bounce"][0] == pytest.approx(0.5, abs=tol)
        assert front["pitch"][0] == pytest.approx(-1.0 / L, abs=tol)
        assert rear["pitch"][0] == pytest.approx(1.0 / L, abs=tol)
        for name in outs.names:
            if name.startswith(("deflection", "eta_", "susp_defl")):
                assert abs(both[name][0]) < tol and abs(front[name][0]) < tol, name
    # deflection vanishes like w^2 (inertial loading), not like w
    w = np.array([1e-3, 2e-3])
    d = an.frf(S, outs, w, input="front")["deflection_mid"]
    assert abs(d[1]) / abs(d[0]) == pytest.approx(4.0, rel=1e-3)


def test_both_with_delay_is_front_plus_delayed_rear(flex):
    S, outs = flex.system, flex.outputs
    w = np.linspace(0.0, 300.0, 61)
    speed = 7.3
    tau = flex.wheelbase / speed
    both = an.frf(S, outs, w, input="both", wheelbase_m=flex.wheelbase, speed_mps=speed)
    front = an.frf(S, outs, w, input="front").H
    rear = an.frf(S, outs, w, input="rear").H
    assert both.delay_s == pytest.approx(tau)
    expected = front + rear * np.exp(-1j * w * tau)[:, None]
    np.testing.assert_allclose(both.H, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    # no speed: both wheels in phase
    np.testing.assert_allclose(
        an.frf(S, outs, w, input="both").H,
        front + rear,
        rtol=1e-12,
        atol=1e-12 * np.abs(front + rear).max(),
    )


def test_frf_equals_rigid_closed_form():
    """Rigid 2-DOF, general CG and inertia: Cramer's rule on the 2x2 dynamic stiffness."""
    p = dataclasses.replace(
        PAPER,
        vehicle=dataclasses.replace(PAPER.vehicle, pitch_inertia=777.0, cg_position=0.45 * L),
        model=ModelOptions(type="rigid"),
    )
    model = build_model(p)
    m, J, l1 = p.vehicle.mass, 777.0, 0.45 * L
    l2 = L - l1
    k1, k2, c1, c2 = 35000.0, 32000.0, 2570.0, 2480.0
    w = np.linspace(0.0, 60.0, 241)
    s = 1j * w
    f1, f2 = k1 + c1 * s, k2 + c2 * s  # complex corner impedances
    # z + x theta at the corners: front z - l1 th, rear z + l2 th
    a11 = m * s**2 + f1 + f2
    a12 = f2 * l2 - f1 * l1
    a22 = J * s**2 + f1 * l1**2 + f2 * l2**2
    det = a11 * a22 - a12**2
    # right-hand side for a front road: [f1, -f1 l1]; rear: [f2, f2 l2]
    z_f, th_f = (f1 * a22 + f1 * l1 * a12) / det, (-a11 * f1 * l1 - a12 * f1) / det
    z_r, th_r = (f2 * a22 - f2 * l2 * a12) / det, (a11 * f2 * l2 - a12 * f2) / det
    front = an.frf(model.system, model.outputs, w, input="front")
    rear = an.frf(model.system, model.outputs, w, input="rear")
    np.testing.assert_allclose(front["pitch"], th_f, rtol=1e-10)
    np.testing.assert_allclose(rear["pitch"], th_r, rtol=1e-10)
    # rigid bounce = CG displacement z_cg (model.py; equals (w(0)+w(L))/2 only for l1 = l2)
    b_f, b_r = z_f, z_r
    np.testing.assert_allclose(front["bounce"], b_f, rtol=1e-10)
    np.testing.assert_allclose(rear["bounce"], b_r, rtol=1e-10)
    np.testing.assert_allclose(front["bounce_acceleration"], -(w**2) * b_f, rtol=1e-10, atol=1e-12)


def test_modal_frf_converges_to_fem_frf():
    """Independent discretization: full Hermite FEM beam (fem.fem_system, 60 elements) vs
    the coupled modal model; the modal truncation error must shrink as modes are added."""
    from flexride_ros.solver.fem import fem_output_map, fem_system

    v, s = PAPER.vehicle, PAPER.suspension
    Sf, Of = fem_system(v, s, 60), fem_output_map(v, 60)
    w = np.array([1.0, 5.0, 10.5, 18.0, 60.0, 200.0, 243.9, 300.0])
    names = ("bounce", "pitch", "deflection_mid")
    for inp in ("front", "rear"):
        Hf = an.frf(Sf, Of, w, input=inp)
        errs = []
        for n in (4, 8, 16):
            m = build_model(with_model(PAPER, flexible_modes=n))
            Hm = an.frf(m.system, m.outputs, w, input=inp)
            errs.append(max((np.abs(Hm[k] - Hf[k]) / np.abs(Hf[k])).max() for k in names))
        # truncation error decays ~ n^-2..-3 (observed 1.6e-2, 3.2e-3, 5e-4 up to 300 rad/s);
        # the 60-element FEM itself is good to ~1e-4 there.
        assert errs[1] < errs[0] / 2.5 and errs[2] < errs[1] / 2.5, errs
        assert errs[2] < 1e-3, errs


# ---------------------------------------------------------------------------
# impulse response vs FRF (Fourier transform) and exactness of the delayed impulse


def _impulse_spectrum(res: an.ImpulseResult, j: int):
    """Trapezoid-rule Fourier transform of the sampled regular part plus the Dirac terms.
    The jump at t = 0 gets half weight."""
    N = len(res.t)
    Y = np.fft.rfft(res.y, axis=0) * res.dt - 0.5 * res.dt * res.y[0]
    w = 2 * np.pi * np.fft.rfftfreq(N, res.dt)
    Y = Y + res.direct[:, j] + 1j * w[:, None] * res.direct_derivative[:, j]
    return w, Y


@pytest.mark.parametrize("inp, j", [("front", 0), ("rear", 1)])
def test_frf_equals_fourier_transform_of_impulse_response(flex, inp, j):
    dt, T = 5e-4, 10.0
    res = an.impulse_response(flex.system, flex.outputs, T, dt, input=inp)
    # the record must have decayed (slowest pole ~ -4 1/s: exp(-40) after 10 s)
    assert np.all(np.abs(res.y[-1]) <= 1e-12 * np.abs(res.y).max(axis=0) + 1e-300)
    w, Y = _impulse_spectrum(res, j)
    H = an.frf(flex.system, flex.outputs, w, input=inp).H
    band = (w > 0.5) & (w < 300.0)
    # Aliasing of the trapezoid rule (Poisson summation): a jump J0 of the regular part at
    # t = 0 aliases as ~ (pi^2/3) J0 w / W^2 and a jump J1 of its slope as ~ (pi^2/3) J1 / W^2
    # (W = 2 pi / dt); relative to a |H| ~ J0 / w this is (pi^2/3) (w / W)^2 <= 2e-3 at
    # 300 rad/s, larger only near anti-resonances (small |H|).
    # Required: within 1 % + twice that aliasing bound (matters only at anti-resonances).
    Om = 2 * np.pi / dt
    J0 = np.abs(res.y[0])
    J1 = np.abs(res.y[1] - res.y[0]) / dt
    wb = w[band, None]
    alias = 2 * (np.pi**2 / 3) * (J0 * wb + J1) / Om**2
    err = np.abs(Y[band] - H[band])
    bad = err > 1e-2 * np.abs(H[band]) + alias
    assert not bad.any(), [res.output_names[k] for k in np.unique(np.nonzero(bad)[1])]
    # Exactness (stronger): by Poisson summation the trapezoid sum of the exact samples equals
    # the aliased sum  sum_n H_reg(w + n W)  of the regular part H_reg = H - D - j w Dd, at
    # every frequency up to Nyquist. Truncating at |n| <= 200 leaves a tail
    # ~ J0 2 w / (W^2 M) <= 3e-5 of the peak (observed); tolerance 1e-4 of each output's peak.
    N = len(res.t)
    sel = np.arange(1, N // 2, 37)
    wk = w[sel]
    n = np.arange(-200, 201)
    wa = (wk[:, None] + n[None, :] * Om).ravel()
    Ha = an.frf(flex.system, flex.outputs, np.abs(wa), input=inp).H
    Ha = np.where(wa[:, None] < 0, Ha.conj(), Ha)  # H(-w) = conj(H(w))
    Ha = Ha - res.direct[:, j] - 1j * wa[:, None] * res.direct_derivative[:, j]
    alias_sum = Ha.reshape(len(wk), len(n), -1).sum(axis=1)
    Yreg = Y[sel] - res.direct[:, j] - 1j * wk[:, None] * res.direct_derivative[:, j]
    peak = np.abs(alias_sum).max(axis=0)
    live = peak > 0
    assert np.all(np.abs(Yreg - alias_sum)[:, live] <= 1e-4 * peak[live])


def test_delayed_impulse_is_exact_off_grid(flex):
    """'both': y = h_front(t) + h_rear(t - tau), checked with a direct expm at a few times."""
    S, outs = flex.system, flex.outputs
    dt, speed = 1e-3, 9.7  # tau = 0.43814.. s, not on the grid
    res = an.impulse_response(
        S, outs, 1.0, dt, input="both", wheelbase_m=flex.wheelbase, speed_mps=speed
    )
    front = an.impulse_response(S, outs, 1.0, dt, input="front")
    tau = flex.wheelbase / speed
    A, B0, B1 = continuous_state_space(S)
    dm = discretize(S, outs, dt)
    for k in (439, 500, 777, 1000):
        h_rear = dm.Cz @ scipy.linalg.expm(A * (k * dt - tau)) @ (B0 + A @ B1)[:, 1]
        np.testing.assert_allclose(
            res.y[k] - front.y[k], h_rear, rtol=1e-9, atol=1e-9 * np.abs(h_rear).max()
        )
    np.testing.assert_array_equal(res.y[:438], front.y[:438])  # before the rear impulse


# ---------------------------------------------------------------------------
# sine response (time stepping) vs FRF


@pytest.mark.parametrize(
    "w, dt, T", [(1.0, 2e-3, 40.0), (10.5, 1e-3, 10.0), (18.3, 1e-3, 10.0), (243.9, 1e-4, 4.0)]
)
def test_sine_response_steady_state_equals_frf(flex, w, dt, T):
    S, outs = flex.system, flex.outputs
    res = an.sine_response(S, outs, 0.02, w, T, dt, input="front", n_periods=3)
    H = an.frf(S, outs, [w], input="front").H[0]
    dm = discretize(S, outs, dt)
    for k, name in enumerate(outs.names):
        if abs(H[k]) < 1e-9 * np.abs(H).max():
            continue
        # The run is exact for the FOH (piecewise linear) road, whose fundamental has gain
        # 1 - (w dt)^2 / 12 (<= 1.3e-4 here); transients have decayed (slowest pole ~ -4 1/s):
        # 2e-3 relative. Two feed-through effects are not relative to |H| (they can dominate
        # outputs that nearly cancel, e.g. accelerations and eta velocities at low w):
        # * the sampled u_k enters through Ds (= D + Cz B1) unfiltered while the state sees
        #   the FOH fundamental: error (w dt)^2 / 12 |Ds| A;
        # * road-velocity feed-through Dd uses the left slope, lagging u' by w dt / 2 rad:
        #   error (w dt / 2) |Dd| w A (discrete.py convention).
        fdt = (w * dt) ** 2 / 12 * abs(dm.Ds[k, 0]) + (w * dt / 2) * abs(dm.Dd[k, 0]) * w
        tol = 2e-3 * abs(H[k]) + 1.5 * fdt
        assert abs(res.gain[k] - H[k]) <= tol, (name, res.gain[k], H[k])
    assert np.all(res.fit_residual[np.abs(H) > 1e-9 * np.abs(H).max()] < 2e-2)


def test_sine_response_both_with_delay_equals_frf(flex):
    S, outs = flex.system, flex.outputs
    w, speed = 6.0, 3.0
    res = an.sine_response(
        S, outs, 0.01, w, 12.0, 1e-3, input="both", wheelbase_m=flex.wheelbase, speed_mps=speed
    )
    H = an.frf(S, outs, [w], input="both", wheelbase_m=flex.wheelbase, speed_mps=speed)
    for name in ("bounce", "pitch", "deflection_mid", "susp_defl_rear"):
        k = res.index(name)
        assert abs(res.gain[k] - H.H[0, k]) <= 2e-3 * abs(H.H[0, k]), name


def test_fit_sinusoid_recovers_known_sine():
    t = np.linspace(0.0, 3.0, 3001)
    y = np.column_stack([0.3 * np.sin(5.0 * t - 2.0) + 0.1, np.full_like(t, 2.0)])
    amp, ph, off, res = an.fit_sinusoid(t, y, 5.0)
    np.testing.assert_allclose(amp, [0.3, 0.0], atol=1e-12)
    assert ph[0] == pytest.approx(-2.0, abs=1e-12)
    np.testing.assert_allclose(off, [0.1, 2.0], atol=1e-12)
    assert res[0] < 1e-10


# ---------------------------------------------------------------------------
# natural frequencies


def test_natural_frequencies(flex):
    ref = np.array([10.48375, 18.25535, 243.8931, 670.1126])  # model.md §5 table
    ana = an.natural_frequencies(flex, "analytical")
    np.testing.assert_allclose(ana, ref, rtol=1e-6)  # 7 digits quoted
    sysf = an.natural_frequencies(flex, "system")
    # Ritz with the exact bending shapes: the bending frequencies are reproduced exactly,
    # the rigid-like ones are upper bounds (their shapes are not in the span), close.
    np.testing.assert_allclose(sysf[2:], ana[2:], rtol=1e-9)
    assert np.all(sysf[:2] >= ana[:2] * (1 - 1e-12))
    np.testing.assert_allclose(sysf[:2], ana[:2], rtol=1e-3)
    fem = an.natural_frequencies(flex, "fem", elements=100)
    np.testing.assert_allclose(fem, ana, rtol=1e-5)  # model.md §6: ~1e-6


def test_input_validation(flex):
    S, outs = flex.system, flex.outputs
    with pytest.raises(ValueError):
        an.frf(S, outs, [1.0], input="middle")
    with pytest.raises(ValueError):
        an.frf(S, outs, [1.0], input="both", speed_mps=3.0)  # no wheelbase
    with pytest.raises(ValueError):
        an.sine_response(S, outs, 0.01, 1.0, 5.0, 1e-2, n_periods=4)  # window > duration


def test_natural_frequencies_rigid_closed_form_matches_system():
    p = with_model(PAPER, type="rigid")
    model = build_model(p)
    np.testing.assert_allclose(
        an.natural_frequencies(model, "analytical"),
        an.natural_frequencies(model, "system"),
        rtol=1e-10,
    )
    with pytest.raises(ValueError):
        an.natural_frequencies(model, "fem")


def test_actuator_force_frf_matches_time_domain_and_statics():
    """FRF from an actuator force input (per newton): the static limit is K^-1 B_F and
    the steady-state amplitude of a simulated force sine matches |H| (exact FOH run)."""
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping

    md = build_model(
        params_from_mapping({"actuators.enabled": True, "model.structural_damping": 0.02})
    )
    sys_, out = md.system, md.outputs
    assert sys_.input_names == ("front", "rear", "force_front", "force_rear")
    # statics: a constant 1 N at the front
    q_static = np.linalg.solve(sys_.K, sys_.K_in[:, 2])
    H0 = an.frf(sys_, out, [1e-6], input="force_front")
    np.testing.assert_allclose(
        H0["bounce"].real, (out.Cq @ q_static)[out.index("bounce")], rtol=1e-6
    )
    # dynamics: 200 N at 7 rad/s and 250 rad/s (near the first bending mode)
    dt = 2e-4
    for omega, amp in ((7.0, 200.0), (250.0, 200.0)):
        periods = 60 if omega > 100 else 12
        t = np.arange(0.0, periods * 2 * np.pi / omega + 12.0, dt)
        u = np.zeros((len(t), 4))
        u[:, 2] = amp * np.sin(omega * t)
        y = simulate_batch(discretize(sys_, out, dt), u)["bounce"]
        last = t > t[-1] - 4 * 2 * np.pi / omega  # whole periods at the end
        a, b = np.linalg.lstsq(
            np.column_stack(
                [np.sin(omega * t[last]), np.cos(omega * t[last]), np.ones(last.sum())]
            ),
            y[last],
            rcond=None,
        )[0][:2]
        H = an.frf(sys_, out, [omega], input="force_front")["bounce"][0]
        assert abs(np.hypot(a, b) / amp - abs(H)) <= 0.01 * abs(H), (
            omega,
            np.hypot(a, b) / amp,
            abs(H),
        )
    # the road FRF of a 4-input model equals the 2-input model's (forces held at zero)
    plain = build_model(params_from_mapping({"model.structural_damping": 0.02}))
    w = np.array([3.0, 30.0, 300.0])
    np.testing.assert_allclose(
        an.frf(sys_, out, w, input="front")["bounce"],
        an.frf(plain.system, plain.outputs, w, input="front")["bounce"],
        rtol=1e-9,
    )
