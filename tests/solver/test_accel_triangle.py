"""Sharpened-triangle acceleration outputs (``model.acceleration_output: triangle``,
solver/discrete.py).

Definition under test: an output row with an acceleration term ``Ca q''`` reports at ``t_k``
its other terms (sample values) plus

    (-a h_k + (1+4a) h_{k-1} - (2+6a) h_{k-2} + (1+4a) h_{k-3} - a h_{k-4}) / dt^2,  a = 1/6,

on the displacement samples ``h = Ca q``; before ``t_0`` the history continues the initial state
with zero acceleration, ``h_{-j} = h_0 - j dt Ca q'_0``; row 0 is the instantaneous value with
zero road velocity.

Independent references:

1. the definition evaluated here from an ``instant`` run of the same system with two extra
   output rows per acceleration row (``Ca q`` of the row, and the row without its ``Ca`` term):
   the instant run shares only the exact state recursion with the triangle rows;
2. the Stepper, ``simulate_batch`` (every method) and chunked runs against each other (the
   parametrized agreement tests of test_stepper_batch.py, test_streaming.py and
   test_accel_output.py cover the triangle too; here: chunks shorter than the history, the
   carried history, the restarts of the history);
3. the expected a_w of the sampled pipeline in the frequency domain (bench.aliasing) against the
   continuous spectral a_w, and the triangle rows' response against the lead's construction
   (the bare triangle of the step-mean model times the 3-tap FIR);
4. seeded time-domain runs against spectral (slow).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import WHEELS, random_system, two_mass_system

from flexride_ros.config import load_preset
from flexride_ros.solver import build_model, discretize, params_from_mapping, simulate_batch
from flexride_ros.solver.discrete import TRIANGLE_TAPS
from flexride_ros.solver.stepper import Stepper
from flexride_ros.solver.streaming import iter_simulate, simulate_chunked
from flexride_ros.solver.system import OutputMap, model_parts

A = 1.0 / 6.0
TAPS = (-A, 1 + 4 * A, -(2 + 6 * A), 1 + 4 * A, -A)  # h_k, h_{k-1}, ..., h_{k-4}


def _rough_road(N, m, seed, scale=1e-3):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(N, m)), axis=0) * scale


def _with_displacement_rows(o: OutputMap):
    """``o`` plus, per acceleration row i, ``h:i`` (Cq = Ca[i]) and ``rest:i`` (row i without
    its Ca term); returns the map and the acceleration rows."""
    acc = [i for i in range(len(o.names)) if np.any(o.Ca[i] != 0.0)]
    zq, zu = np.zeros_like(o.Cq[:1]), np.zeros_like(o.Du[:1])
    extra = {"Cq": [], "Cv": [], "Ca": [], "Du": [], "Ddu": []}
    names = list(o.names)
    for i in acc:
        names += [f"h:{o.names[i]}", f"rest:{o.names[i]}"]
        extra["Cq"] += [o.Ca[i : i + 1], o.Cq[i : i + 1]]
        extra["Cv"] += [zq, o.Cv[i : i + 1]]
        extra["Ca"] += [zq, zq]
        extra["Du"] += [zu, o.Du[i : i + 1]]
        extra["Ddu"] += [zu, o.Ddu[i : i + 1]]
    mats = {k: np.vstack([getattr(o, k)] + v) for k, v in extra.items()}
    units = tuple(o.units) + ("-",) * (2 * len(acc))
    return OutputMap(tuple(names), units=units, **mats), acc


def _definition(s, o, u, dt, z0, held_start=False):
    """Triangle outputs of the rows of ``o`` from an instant run (module docstring, 1.);
    ``held_start``: with ``h_{-j} = h_0`` instead of the rule, to show that the rule is seen."""
    ox, acc = _with_displacement_rows(o)
    dm_i = discretize(s, ox, dt, acceleration_output="instant")
    Yi = simulate_batch(dm_i, u, z0).outputs
    ref = Yi[:, : len(o.names)].copy()
    n = s.n_dof
    lag = np.arange(3, 0, -1.0)  # h_{-3}, h_{-2}, h_{-1}
    for i in acc:
        h = Yi[:, ox.index(f"h:{o.names[i]}")]
        rest = Yi[:, ox.index(f"rest:{o.names[i]}")]
        v0 = 0.0 if held_start else o.Ca[i] @ z0[n:]  # the velocity of h at t_0
        hp = np.concatenate([h[0] - lag * dt * v0, h])  # hp[k + 3] = h_k
        N = len(h)
        tri = sum(TAPS[j] * hp[4 - j : N + 3 - j] for j in range(5)) / dt**2  # k = 1 .. N-1
        ref[1:, i] = rest[1:] + tri
    return ref, acc, Yi, ox


CASES = {
    # (system, outputs), dt, initial state (None: static)
    "two_mass": lambda: (two_mass_system(), 2e-3, None),
    # 7 rows on 3 DOF: the history holds q itself (Ch = Ca); a moving start
    "random_q_history": lambda: (random_system(11), 4e-3, 1e-3 * np.linspace(-1, 1, 6)),
    # 3 acceleration rows on 4 DOF: the history holds Ca q (Ch = I); a moving start
    "random_ca_history": lambda: (_three_acceleration_rows(32), 5e-3, "random"),
    "paper_1khz": lambda: (model_parts(build_model(load_preset("paper"))), 1e-3, None),
}


def _three_acceleration_rows(seed):
    s, o = random_system(seed, n=4, ny=8)
    Ca = o.Ca.copy()
    Ca[3:] = 0.0  # rows 3.. have no acceleration term: sample values in every convention
    return s, OutputMap(o.names, o.Cq, o.Cv, Ca, o.Du, o.Ddu, o.units)


@pytest.mark.parametrize("case", list(CASES))
def test_triangle_rows_equal_the_five_tap_kernel_on_instant_displacements(case):
    (s, o), dt, z0 = CASES[case]()
    N = 600
    u = _rough_road(N, s.n_inputs, 4, scale=1e-2 if case != "paper_1khz" else 1e-4)
    dm = discretize(s, o, dt, acceleration_output="triangle")
    assert dm.acceleration_output == "triangle" and dm.triangle_rows and not dm.mean_rows
    assert TRIANGLE_TAPS == pytest.approx(TAPS, rel=1e-15)
    if isinstance(z0, str):
        z0 = np.random.default_rng(3).normal(size=2 * s.n_dof) * 1e-3
    z0 = dm.static_state(u[0]) if z0 is None else z0
    ref, acc, Yi, ox = _definition(s, o, u, dt, z0)
    assert list(dm.triangle_rows) == acc
    # Tolerance: both sides take h from the same exact recursion through different products,
    # each rounding at a few eps of |h|; the kernel's weights (sum of |w| = 20/3) over dt^2 turn
    # that into ~10 eps max|h| / dt^2, checked here to stay 10x below the 1e-10 of each
    # column's peak used below.
    peak = np.abs(ref).max(axis=0)
    peak[peak == 0.0] = 1.0  # a column that stays 0 (e.g. a deflection at a support)
    h_max = max(np.abs(Yi[:, ox.index(f"h:{o.names[i]}")]).max() for i in acc)
    assert 10 * np.finfo(float).eps * h_max / dt**2 < 1e-11 * peak[acc].min()
    st = Stepper(dm, u0=u[0], z0=z0)
    Y = np.array([st.outputs.copy()] + [st.step_inputs(u[k]).copy() for k in range(1, N)])
    batch = simulate_batch(dm, u, z0).outputs
    for label, got in [("stepper", Y), ("batch", batch)]:
        err = np.abs(got[:, acc] - ref[:, acc]) / peak[acc]
        assert np.all(err <= 1e-10), (label, err.max(axis=0))
    # the other rows are the sample values of every convention: the same GEMM columns
    other = [j for j in range(len(o.names)) if j not in acc]
    instant = simulate_batch(discretize(s, o, dt, acceleration_output="instant"), u, z0).outputs
    np.testing.assert_array_equal(batch[:, other], instant[:, other])
    np.testing.assert_array_equal(batch[0], instant[0])  # row 0: instantaneous
    # the test can fail: the step mean is far from the triangle on these roads, and so is a
    # start that holds h_0 still (h_{-j} = h_0) wherever the start moves
    mean = simulate_batch(discretize(s, o, dt, acceleration_output="mean"), u, z0).outputs
    assert np.max(np.abs(mean[:, acc] - ref[:, acc]) / peak[acc]) > 1e-3
    if np.any(o.Ca[acc] @ z0[s.n_dof :] != 0.0):
        held, *_ = _definition(s, o, u, dt, z0, held_start=True)
        assert np.max(np.abs(held[1:4, acc] - Y[1:4, acc]) / peak[acc]) > 1e-6


# ---- Stepper, batch and chunks: the history across boundaries and restarts -------------------


def _analytical_model():
    # the analytical basis: the models whose solver rounding is below 1e-10 (test_stepper_batch.py)
    return build_model(
        params_from_mapping({"model.flexible_modes": 4, "model.basis": "analytical", **WHEELS})
    )


def _stepper_outputs(dm, u, z0=None):
    st = Stepper(dm, u0=u[0], z0=z0)
    return np.array([st.outputs.copy()] + [st.step_inputs(u[k]).copy() for k in range(1, len(u))])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the 4-mode truncation warning
def test_chunks_shorter_than_the_history_and_the_carried_history():
    dm = _analytical_model().discretize(1e-3)
    assert dm.acceleration_output == "triangle"  # the default
    u = _rough_road(400, 2, 6, scale=1e-4)
    Y = _stepper_outputs(dm, u)
    # scale of a column: its peak, floored at 0.1 of the largest peak of its unit (test_streaming:
    # a restart rounds relative to the state's norm, so a tiny modal coordinate carries the
    # rounding of the large ones)
    peak, units = np.abs(Y).max(axis=0), np.array(dm.output_units)
    scale = np.array([max(p, 0.1 * peak[units == un].max(), 1e-300) for p, un in zip(peak, units)])
    # the same 1e-10 as test_accel_output.py's agreement test (analytical basis, 1 kHz): the
    # chunk restarts round the state at ~cond(V) eps, which the relative history carries as a
    # common offset of h that the kernel ignores
    for chunk in (1, 2, 3, 5, 16, 399):
        got = simulate_chunked(dm, u, chunk).outputs
        assert np.all(np.abs(got - Y) <= 1e-10 * scale), chunk
    # a run continued from a BatchResult's final state and history equals the one-shot run
    first = simulate_batch(dm, u[:151])
    assert first.final_history.shape == (3, dm.history_size)
    rest = simulate_batch(dm, u[150:], z0=first.final_state, history=first.final_history)
    assert np.all(np.abs(rest.outputs[1:] - Y[151:]) <= 1e-10 * scale)
    # without the carried history the continued run restarts the kernel: visibly different
    fresh = simulate_batch(dm, u[150:], z0=first.final_state)
    rows = list(dm.triangle_rows)
    assert np.max(np.abs(fresh.outputs[1:4, rows] - Y[151:154, rows]) / scale[rows]) > 1e-3
    # chunks with only non-triangle outputs carry no history
    parts = list(iter_simulate(dm, u, 100, names=["bounce"]))
    assert all(p.final_history is None for p in parts)
    np.testing.assert_allclose(
        np.concatenate([p.outputs[:, 0] for p in parts]),
        Y[:, dm.index("bounce")],
        rtol=0,
        # the chunks restart from the carried state: rounding of the fast modes, as above
        atol=1e-10 * scale[dm.index("bounce")],
    )
    with pytest.raises(ValueError, match="history"):
        simulate_batch(dm, u, history=np.zeros((2, dm.history_size)))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_set_model_and_state_restart_the_history():
    """After ``set_model`` or the ``state`` setter the stepper equals a fresh one from the same
    physical state and input: the history restarts with zero acceleration before now."""
    rm = _analytical_model()
    dm, dm2 = rm.discretize(1e-3), rm.discretize(2e-3)
    u = _rough_road(200, 2, 7, scale=1e-4)
    st = Stepper(dm, u0=u[0])
    for k in range(1, 100):
        st.step(*u[k])
    z = st.state
    st.set_model(dm2)
    ref = Stepper(dm2, u0=u[99], z0=z)
    np.testing.assert_array_equal(st.outputs, ref.outputs)
    for k in range(100, 150):
        np.testing.assert_allclose(st.step(*u[k]), ref.step(*u[k]), rtol=1e-13, atol=1e-13)
    st.state = z
    ref = Stepper(dm2, u0=u[149], z0=z)
    for k in range(150, 200):
        np.testing.assert_allclose(st.step(*u[k]), ref.step(*u[k]), rtol=1e-13, atol=1e-13)


def test_reference_step_needs_the_history():
    s, o = two_mass_system()
    dm = discretize(s, o, 1e-3, acceleration_output="triangle")
    z = dm.static_state([0.01, 0.0])
    zt = dm.to_shifted(z, [0.01, 0.0])
    with pytest.raises(ValueError, match="history"):
        dm.output_after_step(zt, [0.01, 0.0], zt, [0.01, 0.0])
    np.testing.assert_allclose(
        dm.start_history(z, [0.01, 0.0]), np.tile(z[:2], (4, 1)), rtol=0, atol=1e-18
    )  # at rest: the history is the held displacement


# ---- expected a_w of the sampled pipeline (frequency domain, bench.aliasing) -----------------


@pytest.fixture(scope="module")
def vehicles():
    from bench.aliasing import vehicles as bench_vehicles

    return {k: build_model(v) for k, v in bench_vehicles().items()}


@pytest.fixture(scope="module")
def spectral_a_w(vehicles):
    from flexride_ros.solver.spectral import spectral_response

    return {k: spectral_response(m, "C", 20.0).a_w for k, m in vehicles.items()}


@pytest.mark.parametrize("vehicle", ["paper", "wheels"])
@pytest.mark.parametrize("rate", [500.0, 1000.0, 4000.0])
def test_expected_a_w_of_the_triangle_within_1_5_percent(vehicles, spectral_a_w, vehicle, rate):
    """The exact ensemble a_w of the sampled pipeline (discrete transfer function x digital Wk x
    road PSD, no statistics; the trapezoid over 1e5 frequencies is converged far below 0.01 %)
    against the continuous spectral a_w (docs/measurements.md, "A sharpened triangle
    (`triangle`): the default"; paper -1.44 %, -0.62 %, +0.00 %, wheels within 0.2 %)."""
    from bench.aliasing import expected_a_w

    rel = expected_a_w(vehicles[vehicle], rate, "triangle") / spectral_a_w[vehicle] - 1
    assert abs(rel) < 0.015, rel
    if vehicle == "paper" and rate == 1000.0:
        # the check can fail: the step mean keeps the 959.6 Hz mode's alias (+2.2 %)
        assert expected_a_w(vehicles[vehicle], rate, "mean") / spectral_a_w[vehicle] - 1 > 0.015


def test_triangle_rows_are_the_bare_triangle_times_the_fir(vehicles):
    """The triangle rows' discrete response equals the bare triangle of the step-mean model (the
    second difference of the displacement samples, delay dt) times ``-a + (1 + 2a)/z - a/z^2``:
    the kernel as constructed from its two parts. ``accel_cg`` has no other term, so the two
    responses are the same function; they differ only by rounding (1e-9 of the peak: the
    responses divide displacements by dt^2, ~1e6 at 1 kHz)."""
    from bench.aliasing import discrete_frequency_response

    model = vehicles["paper"]
    f = np.linspace(0.1, 499.0, 2001)
    dm_t = discretize(model, 1e-3, acceleration_output="triangle")
    dm_m = discretize(model, 1e-3, acceleration_output="mean")
    row = dm_t.index("accel_cg")
    assert not np.any(dm_t.Sz[row]) and not np.any(dm_t.Su[row]) and not np.any(dm_t.Sdu[row])
    H_t = discrete_frequency_response(dm_t, f, row)
    z = np.exp(2j * np.pi * f * 1e-3)
    H_b = (
        discrete_frequency_response(dm_m, f, row, triangle=True)
        * (-A + (1 + 2 * A) / z - A / z**2)[:, None]
    )
    np.testing.assert_allclose(H_t, H_b, rtol=0, atol=1e-9 * np.abs(H_b).max())
    # and the sharpening is there: the bare triangle alone differs by its O((f dt)^2) loss
    H_bare = discrete_frequency_response(dm_m, f, row, triangle=True)
    assert np.max(np.abs(np.abs(H_bare) - np.abs(H_t)) / np.abs(H_b).max()) > 1e-3


# ---- time domain: seeded roads ------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(
    "vehicle, rate, n_seeds, seconds",
    [
        ("paper", 1000.0, 20, 250.0),
        ("paper", 4000.0, 8, 150.0),
        ("wheels", 1000.0, 8, 150.0),
        ("wheels", 4000.0, 8, 150.0),
    ],
)
def test_time_domain_a_w_of_the_triangle_within_1_5_percent(
    vehicles, spectral_a_w, vehicle, rate, n_seeds, seconds
):
    """Seeded ISO 8608 C roads at 20 m/s with ``dx = V / rate`` (every step a road sample, as
    tests/test_spectral.py), ``accel_cg`` through ``flexride comfort``'s Wk: the mean a_w over
    the seeds within 1.5 % of spectral. The bound is the estimate's: 3 standard errors of the
    mean (from the PSD, tests/test_spectral.py) plus the pipeline's exact deviation (expected
    a_w) plus the generator's first-bin bias (10 km road: 0.2 %, _seeded_check); the record
    lengths are chosen so that it stays under 1.5 % (asserted). The mean also equals the
    expected value within 3 standard errors plus that bias."""
    from bench.aliasing import expected_a_w, relative_standard_error, time_domain_a_w

    model, ref = vehicles[vehicle], spectral_a_w[vehicle]
    se = relative_standard_error(model, seconds) / math.sqrt(n_seeds)
    expected = expected_a_w(model, rate, "triangle") / ref - 1
    bound = 3 * se + abs(expected) + 0.002
    assert bound < 0.015, (se, expected)  # the check is sharp enough for 1.5 %
    td = np.mean(
        [time_domain_a_w(model, rate, "triangle", seed, seconds) for seed in range(n_seeds)]
    )
    rel = td / ref - 1
    assert abs(rel) < bound, (rel, bound)
    assert abs(rel - expected) < 3 * se + 0.002, (rel, expected, se)
