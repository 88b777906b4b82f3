"""Spectral random-road response (solver/spectral.py) against independent computations.

1. Direct numeric integration: ``scipy.integrate.quad`` of ``|H_f + H_r e^{-jw tau}|^2 G_d(f/V)/V``
   evaluated pointwise with ``analysis.frf`` (adaptive, tolerance 1e-10), for a few outputs.
2. Time domain, full period: the ISO 8608 generator's road is a sum of harmonics at
   ``n_k = k / length`` with DETERMINISTIC amplitudes ``sqrt(2 G_d(n_k) dn)`` and random phases,
   periodic in x. Over exactly one period in steady state the mean square of a linear output is
   therefore the seed-independent sum ``sum_k |H(f_k)|^2 G_d(n_k) dn`` (orthogonality of the
   harmonics). The test checks the simulated mean square against that sum (computed here from
   frf at the harmonics), and the sum against the spectral integral (their difference is the
   generator's Riemann-sum bias, dominated by the first bin: ~ dn / (2 n_min) for a n^-2 PSD).
3. Time domain, statistical: seeded roads, windows of T s (20 % of the road period), several
   seeds. For a stationary Gaussian process the relative standard error of the RMS estimated over
   T seconds is ``0.5 sqrt(int S^2 df / T) / int S df`` (var of the mean square = int S^2 df / T
   for a one-sided PSD S, T >> correlation time). The mean over seeds must lie within 3 of those
   standard errors of the mean plus the deterministic biases (FOH, first bin), and within 3 %;
   the scatter across seeds must not exceed the estimate. Broad-band outputs (a_w, bending,
   tyre loads) run in the fast suite; the narrow-band bounce / pitch / suspension travel need
   16 x 400 s and are marked slow.

Time-domain runs use ``rate = V / dx`` so that every simulation sample is a road sample and the
FOH road equals the generator's linear interpolation; at 4 kHz the hold's attenuation
``sinc^2(f / rate)`` is below 1.7 % in power at the band top (200 Hz) and far less where the
outputs checked have their power.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.integrate

from flexride_ros.config import load_preset
from flexride_ros.solver import (
    build_model,
    comfort_metrics,
    discretize,
    frf,
    iso8608_psd,
    make_road_source,
    params_from_mapping,
    simulate_batch,
)
from flexride_ros.solver.params import params_to_flat
from flexride_ros.solver.spectral import SpectralResult, spectral_response, spectral_responses

WHEELS = {
    "wheels.front.mass": 45.0,
    "wheels.front.tyre_stiffness": 2.0e5,
    "wheels.front.tyre_damping": 150.0,
    "wheels.rear.mass": 38.0,
    "wheels.rear.tyre_stiffness": 1.8e5,
    "wheels.rear.tyre_damping": 120.0,
}


def random_asymmetric_params(seed: int = 7):
    """A random vehicle, front and rear different, offset attachments (general FEM chassis
    path)."""
    rng = np.random.default_rng(seed)
    L = float(rng.uniform(3.5, 5.0))
    return params_from_mapping(
        {
            "vehicle.mass": float(rng.uniform(400, 900)),
            "vehicle.length": L,
            "vehicle.area_moment": float(rng.uniform(1.5e-5, 4e-5)),
            "suspension.front.stiffness": float(rng.uniform(2e4, 5e4)),
            "suspension.rear.stiffness": float(rng.uniform(2e4, 5e4)),
            "suspension.front.damping": float(rng.uniform(1500, 3500)),
            "suspension.rear.damping": float(rng.uniform(1500, 3500)),
            "suspension.front.position": float(rng.uniform(0.2, 0.6)),
            "suspension.rear.position": float(rng.uniform(0.3, 0.8)),
            "model.structural_damping": 0.02,
            # 4 bending modes: from 6 on, the augmented general-chassis basis of this vehicle gives
            # a mass matrix of condition 6e12 .. 3e15 (build_model refuses it; reported to the
            # solver)
            "model.flexible_modes": 4,
            "wheels.front.mass": float(rng.uniform(30, 50)),
            "wheels.front.tyre_stiffness": 1.9e5,
            "wheels.rear.mass": float(rng.uniform(30, 50)),
            "wheels.rear.tyre_stiffness": 2.1e5,
        }
    )


MODELS = {
    "paper": lambda: build_model(load_preset("paper")),
    "wheels": lambda: build_model(params_from_mapping(WHEELS)),
    "asymmetric": lambda: build_model(random_asymmetric_params()),
}


@pytest.fixture(scope="module", params=list(MODELS))
def model(request):
    return MODELS[request.param]()


#: Time-domain checks of the harmonic sum and of every output run at 2-4 kHz with 4 bending modes
#: (<= 0.4 kHz, below Nyquist). A 16-mode model has modes up to ~8 kHz, which the road's
#: sample-to-sample kinks excite: their sampled accelerations alias into the Wk band (instantaneous
#: samples: a_w +28 % at 4 kHz); its step-mean accelerations are checked at the end of this file.
TD_MODES = 4


def _with_modes(params, n):
    from dataclasses import replace

    from flexride_ros.solver.params import params_to_flat

    return params_from_mapping(
        {**params_to_flat(replace(params, model=replace(params.model, flexible_modes=n)))}
    )


@pytest.fixture(scope="module", params=list(MODELS))
def td_model(request):
    params = {
        "paper": lambda: load_preset("paper"),
        "wheels": lambda: params_from_mapping(WHEELS),
        "asymmetric": random_asymmetric_params,
    }[request.param]()
    m = build_model(_with_modes(params, TD_MODES))
    f_max = max(
        p.imag
        for p in np.linalg.eigvals(
            np.block(
                [
                    [np.zeros((m.system.n_dof,) * 2), np.eye(m.system.n_dof)],
                    [
                        -np.linalg.solve(m.system.M, m.system.K),
                        -np.linalg.solve(m.system.M, m.system.C),
                    ],
                ]
            )
        )
    ) / (2 * np.pi)
    assert f_max < 1000.0, f_max  # below the 2 kHz runs' Nyquist
    return m


def _psd_point(model, name, V, road_class="C"):
    j = model.outputs.names.index(name)

    def g(f):
        H = frf(model, [2 * np.pi * f], input="both", wheelbase_m=model.wheelbase, speed_mps=V).H[
            0, j
        ]
        return abs(H) ** 2 * float(iso8608_psd(f / V, road_class)) / V

    return g


# ------------------------------------------------------------------------- numeric integration


@pytest.mark.parametrize("V", [8.0, 25.0])
def test_rms_equals_adaptive_quadrature(model, V):
    res = spectral_response(model, "C", V)
    poles = np.linalg.eigvals(
        np.block(
            [
                [np.zeros((model.system.n_dof,) * 2), np.eye(model.system.n_dof)],
                [
                    -np.linalg.solve(model.system.M, model.system.K),
                    -np.linalg.solve(model.system.M, model.system.C),
                ],
            ]
        )
    )
    lo, hi = 0.01 * V, 10.0 * V
    pts = sorted({p.imag / (2 * np.pi) for p in poles if lo < p.imag / (2 * np.pi) < hi})
    names = ["bounce", "accel_cg", "susp_defl_rear"] + [
        n for n in model.outputs.names if n.startswith("tyre_load")
    ]
    for name in names:
        q, err = scipy.integrate.quad(
            _psd_point(model, name, V),
            lo,
            hi,
            points=pts or None,
            limit=4000,
            epsabs=0.0,
            epsrel=1e-10,
        )
        assert err < 1e-8 * q
        # the grid's trapezoid error is < 5e-4 of the mean square (measured <= 2e-4 on these
        # cases); the coarse-grid estimate is of that order (an indication, not a bound)
        assert res.rms[name] ** 2 == pytest.approx(q, rel=5e-4), name
        assert res.rel_error[name] < 2e-3, name
    # Wk-weighted a_w against quad of |W|^2 S_acc
    from flexride_ros.solver import weighting_response

    g = _psd_point(model, "accel_cg", V)
    q, _ = scipy.integrate.quad(
        lambda f: g(f) * abs(weighting_response("Wk", f)) ** 2,
        lo,
        hi,
        points=pts or None,
        limit=4000,
        epsabs=0.0,
        epsrel=1e-10,
    )
    assert res.a_w**2 == pytest.approx(q, rel=5e-4)
    assert res.weighted_rms["Wk"] == res.a_w


def test_wheelbase_delay_matters_and_road_scaling():
    """The cross-spectrum changes the pitch response; the mean square scales with the class
    (x4 per class)."""
    m = MODELS["paper"]()
    a, b = spectral_response(m, "B", 20.0), spectral_response(m, "C", 20.0)
    for n in ("bounce", "pitch", "accel_cg"):
        assert b.rms[n] ** 2 == pytest.approx(4 * a.rms[n] ** 2, rel=1e-12)
    # without the delay (tau -> 0, pure bounce) the pitch would vanish for this near-symmetric car
    psd = spectral_response(m, road_psd=lambda n: iso8608_psd(n, "C"), speed_mps=20.0)
    assert psd.rms == b.rms and psd.road_class is None


def test_result_api_and_json():
    import json

    m = MODELS["wheels"]()
    res = spectral_response(m, "D", 15.0, outputs=["bounce", "tyre_load_front"])
    assert isinstance(res, SpectralResult)
    assert res.names == ("bounce", "tyre_load_front") and res.psd.shape == (res.freq_hz.size, 2)
    assert np.all(np.diff(res.freq_hz) > 0) and res.band_hz == pytest.approx((0.15, 150.0))
    d = json.loads(json.dumps(res.to_dict()))
    assert d["a_w"] == res.a_w and set(d["rms"]) == {"bounce", "tyre_load_front"}
    assert set(res.weighted_rms) == {"Wk", "Wd", "Wf", "We"}
    np.testing.assert_array_equal(res["bounce"], res.psd[:, 0])


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"speed_mps": -1.0}, "speed_mps"),
        ({"speed_mps": math.nan}, "speed_mps"),
        ({"road_class": "Z"}, "road_class"),
        ({"n_min": 1.0, "n_max": 0.5}, "n_min"),
        ({"outputs": ["nope"]}, "outputs"),
        ({"weighting": "Wx"}, "weighting"),
        ({"road_psd": lambda n: -n}, "road_psd"),
        ({"n_freq": 3}, "n_freq"),
    ],
)
def test_bad_input_names_the_parameter(kwargs, word):
    with pytest.raises(ValueError, match=word):
        spectral_response(MODELS["paper"](), **kwargs)


# ------------------------------------------------------------------------- time domain


def _simulate_road(model, V, rate, length, seed, t_start, n):
    dm = discretize(model, 1.0 / rate)
    src = make_road_source(
        "iso8608",
        road_class="C",
        seed=seed,
        length=length,
        dx=V / rate,
        speed=V,
        wheelbase=model.wheelbase,
    )
    front, rear = src.sample(t_start + np.arange(n) / rate)
    return simulate_batch(dm, np.column_stack([front, rear]))


FULL_PERIOD_OUTPUTS = ("bounce", "pitch", "susp_defl_front", "susp_defl_rear", "deflection_mid")


def test_full_period_time_domain_equals_harmonic_sum_and_spectral(td_model):
    model = td_model
    V, rate, length = 20.0, 4000.0, 2000.0
    period = int(round(length / V * rate))
    warm = int(30 * rate)
    res = _simulate_road(model, V, rate, length, seed=3, t_start=0.0, n=warm + period)
    sp = spectral_response(model, "C", V)
    dn = 1.0 / length
    k = np.arange(int(round(0.01 * length)), int(round(10.0 * length)) + 1)
    n_k = k * dn
    H = frf(model, 2 * np.pi * V * n_k, input="both", wheelbase_m=model.wheelbase, speed_mps=V).H
    names = FULL_PERIOD_OUTPUTS + tuple(
        n for n in model.outputs.names if n.startswith("tyre_load")
    )
    for name in names:
        j = model.outputs.names.index(name)
        y = res.outputs[warm:, j]
        ms_time = float(np.mean((y - y.mean()) ** 2))
        ms_sum = float(np.sum(np.abs(H[:, j]) ** 2 * iso8608_psd(n_k, "C") * dn))
        # FOH at 4 kHz and the decayed start transient: < 0.3 % of the mean square (measured
        # < 0.06 %); an output with a road-velocity feed-through (tyre damping) samples the held
        # left difference (u_k - u_{k-1}) / dt instead of u'(t_k): < 1 % (measured 0.44 %)
        feed = bool(np.any(model.outputs.Ddu[j] != 0))
        assert ms_time == pytest.approx(ms_sum, rel=1e-2 if feed else 3e-3), name
        # generator's Riemann bias: first bin counted whole, ~ dn/(2 n_min) = 2.5 % for n^-2;
        # plus 1 %
        assert ms_sum == pytest.approx(sp.rms[name] ** 2, rel=0.035), name
    # a_w: the Wk filter of flexride comfort on accel_cg over the same period
    acc = res.outputs[:, model.outputs.names.index("accel_cg")]
    cm = comfort_metrics(acc[warm - int(20 * rate) :], rate, "Wk", discard_s=20.0)
    assert cm.a_w == pytest.approx(sp.a_w, rel=0.01)


def _seeded_check(model, names, n_seeds, T, rate=2000.0, length=10_000.0):
    """Mean RMS over ``n_seeds`` windows of T s on 10 km seeded roads vs spectral (module
    docstring, 3.).

    Allowance for the deterministic time-domain biases: the FOH hold at 2 kHz on a_w (paper car
    -0.57 %, measured over a full period: 0.8 %) and, for every output, the generator's first bin
    (10 km road: 0.13 % of the RMS for a n^-2 PSD: 0.2 %).
    """
    from flexride_ros.solver import weighting_response

    V = 20.0
    n, warm = int(T * rate), int(20 * rate)
    sp = spectral_response(model, "C", V)
    dm = discretize(model, 1.0 / rate)
    cols = [n_ for n_ in names if n_ != "a_w"] + ["accel_cg"]
    est = {name: [] for name in names}
    for seed in range(n_seeds):
        src = make_road_source(
            "iso8608",
            road_class="C",
            seed=seed,
            length=length,
            dx=V / rate,
            speed=V,
            wheelbase=model.wheelbase,
        )
        front, rear = src.sample(0.37 * length / V * (seed % 3) + np.arange(warm + n) / rate)
        res = simulate_batch(dm, np.column_stack([front, rear]), names=cols)
        for name in names:
            if name == "a_w":
                est[name].append(
                    comfort_metrics(res["accel_cg"], rate, "Wk", discard_s=warm / rate).a_w
                )
            else:
                est[name].append(math.sqrt(float(np.mean(res[name][warm:] ** 2))))
    for name, values in est.items():
        S = (
            sp["accel_cg"] * np.abs(weighting_response("Wk", sp.freq_hz)) ** 2
            if name == "a_w"
            else sp[name]
        )
        ms = scipy.integrate.trapezoid(S, sp.freq_hz)
        se_one = 0.5 * math.sqrt(scipy.integrate.trapezoid(S**2, sp.freq_hz) / T) / ms
        se_mean = se_one / math.sqrt(n_seeds)
        ref = sp.a_w if name == "a_w" else sp.rms[name]
        rel = np.mean(values) / ref - 1
        bias = 0.008 if name == "a_w" else 0.002
        assert 3 * se_mean + bias < 0.03, (name, se_mean)  # the check is sharp enough for 3 %
        assert abs(rel) < 3 * se_mean + bias, (name, rel, se_mean)
        # the scatter across seeds does not exceed the estimate (sd of n_seeds - 1 dof: < 1.8 se
        # with probability > 0.999). It may be smaller: a window of 20 % of the road period sees a
        # good part of the period's harmonics, whose mean square over the whole period is
        # seed-independent.
        sd = np.std(values, ddof=1) / ref
        assert sd < 1.8 * se_one, (name, sd, se_one)


def test_seeded_roads_statistical_agreement(td_model):
    model = td_model
    """Broad-band outputs and a_w: 8 seeds x 100 s (relative standard error of the mean
    <= 0.6 %)."""
    names = ["a_w", "deflection_mid"] + [
        n_ for n_ in model.outputs.names if n_.startswith("tyre_load")
    ]
    _seeded_check(model, names, n_seeds=8, T=100.0)


@pytest.mark.slow
def test_seeded_roads_statistical_agreement_bounce_pitch(td_model):
    model = td_model
    """Narrow-band outputs (bounce: about 7 % standard error per 100 s): 16 seeds x 400 s."""
    _seeded_check(
        model,
        ["bounce", "pitch", "susp_defl_front", "susp_defl_rear"],
        n_seeds=16,
        T=400.0,
        length=40_000.0,
    )


# ------------------------------------------ accelerations of the default (automatic-count) model
# Step-mean accelerations (model.acceleration_output: mean, set here; the default is the
# sharpened triangle, tests/test_accel_triangle.py): an integrate-and-dump anti-alias against the
# kHz bending modes (solver/discrete.py; docs/measurements.md, "Acceleration outputs:
# instantaneous samples vs step means", python -m bench.aliasing). 4 seeds x 100 s: standard
# error of the mean 0.72 % of a_w.


def _step_mean(params):
    return dataclasses.replace(
        params, model=dataclasses.replace(params.model, acceleration_output="mean")
    )


@pytest.fixture(scope="module")
def default_models():
    """The default vehicles (paper preset, with wheels) with step-mean accelerations."""
    return {
        "paper": build_model(_step_mean(load_preset("paper"))),
        "wheels": build_model(_step_mean(params_from_mapping(WHEELS))),
    }


@pytest.mark.parametrize("vehicle, rate", [("paper", 4000.0), ("wheels", 1000.0)])
def test_default_model_mean_acceleration_a_w_equals_spectral(default_models, vehicle, rate):
    """Within 3 standard errors plus the FOH allowance of _seeded_check; with instantaneous samples
    the paper car is at +28 % at 4 kHz (bench.aliasing), far outside."""
    model = default_models[vehicle]
    assert (
        model.params.model.acceleration_output == "mean" and model.params.model.flexible_modes >= 8
    )
    _seeded_check(model, ["a_w"], n_seeds=4, T=100.0, rate=rate)


def test_default_model_mean_acceleration_a_w_at_1khz_is_the_predicted_alias(default_models):
    """The paper car at 1 kHz keeps a residual: its bending mode at 959.6 Hz folds onto 40.4 Hz,
    where the first bending mode (38.8 Hz) carries over half of the Wk mean square without tyres,
    and the step mean's |sinc(0.96)| = 0.042 does not cancel a resonance of Q ~ 185. The time
    domain must equal the exact expectation of the sampled pipeline (discrete transfer function x
    digital Wk, bench.aliasing) within 3 standard errors, and that expectation lies closer to
    spectral than the instantaneous samples' (their alias can fall either side: +7 % with 16 modes,
    -17 % with the automatic 8)."""
    from bench.aliasing import expected_a_w, relative_standard_error, time_domain_a_w

    model = default_models["paper"]
    T, n = 100.0, 4
    expected = expected_a_w(model, 1000.0, "mean")
    td = np.mean([time_domain_a_w(model, 1000.0, "mean", seed, T) for seed in range(n)])
    se = relative_standard_error(model, T) / math.sqrt(n)
    assert abs(td / expected - 1) < 3 * se, (td, expected, se)
    spectral = spectral_response(model, "C", 20.0).a_w
    instant = expected_a_w(model, 1000.0, "instant")
    assert abs(expected / spectral - 1) < 0.5 * abs(instant / spectral - 1)
    assert (
        abs(expected / spectral - 1) < 0.035
    )  # +2.2 % (docs/measurements.md, "Acceleration outputs: instantaneous samples vs step means")


# ------------------------------------------------------------------------- CLI


def _flexride(*args):
    import subprocess
    import sys

    return subprocess.run(
        [
            sys.executable,
            "-W",
            "ignore::RuntimeWarning",
            "-m",
            "flexride_ros.cli",
            *map(str, args),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_cli_json_and_table():
    import json

    res = _flexride(
        "spectral", "--preset", "paper", "--road-class", "D", "--speed", "12", "--json"
    )
    assert res.returncode == 0, res.stderr
    d = json.loads(res.stdout)
    ref = spectral_response(MODELS["paper"](), "D", 12.0)
    assert d["a_w"] == pytest.approx(ref.a_w, rel=1e-12)
    assert d["rms"] == pytest.approx(ref.rms, rel=1e-12)
    res = _flexride("spectral", "--road-class", "c", "--outputs", "bounce,pitch")
    assert res.returncode == 0 and "a_w (Wk, accel_cg)" in res.stdout and "pitch" in res.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--speed", "nan"], "--speed"),
        (["--speed", "-3"], "--speed"),
        (["--road-class", "Q"], "--road-class"),
        (["--outputs", "nope"], "--outputs"),
        (["--n-min", "2", "--n-max", "1"], "--n-min"),
        (["--weighting", "Wz"], "--weighting"),
        (["--flexible-modes", "-1"], "flexible"),
    ],
)
def test_cli_bad_input_one_line_exit_2(args, needle):
    res = _flexride("spectral", *args)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1 and needle in lines[0], res.stderr
    assert "Traceback" not in res.stderr and res.stdout == ""


# ---------------------------------------------------------------------------- several roads


@pytest.mark.parametrize("preset", ["paper", "rig", "paper_rigid"])
def test_spectral_responses_equal_spectral_response_road_by_road(preset, monkeypatch):
    """One modal decomposition for every road gives spectral_response's numbers (1e-9), and
    the solve it falls back to gives them exactly."""
    import flexride_ros.solver.spectral as spectral

    flat = params_to_flat(load_preset(preset))
    flat.update({"wheels.front.mass": 35.0, "wheels.front.tyre_stiffness": 1.8e5})
    if not flat["suspension.front.damping"]:  # the undamped rig has no finite random response
        flat["suspension.front.damping"] = flat["suspension.rear.damping"] = 900.0
    model = build_model(params_from_mapping(flat, source="test"))
    roads = [("C", 15.0), ("B", 25.0), ("D", 7.0)]
    for use_modes in (True, False):
        if not use_modes:
            monkeypatch.setattr(spectral, "MODAL_COND_LIMIT", 0.0)
        got = spectral.spectral_responses(model, roads)
        for (cls, speed), res in zip(roads, got):
            ref = spectral.spectral_response(model, cls, speed)
            assert res.names == ref.names and res.road_class == ref.road_class
            np.testing.assert_array_equal(res.freq_hz.shape, ref.freq_hz.shape)
            tol = 1e-9 if use_modes else 0.0
            assert res.a_w == pytest.approx(ref.a_w, rel=tol, abs=0)
            assert res.weighted_rms == pytest.approx(ref.weighted_rms, rel=tol, abs=0)
            for name, value in ref.rms.items():
                # outputs zero to rounding (deflection at an attachment) only absolutely
                unit = ref.units[ref.index(name)]
                big = max(v for k, v in ref.rms.items() if ref.units[ref.index(k)] == unit)
                assert res.rms[name] == pytest.approx(value, rel=tol, abs=1e-9 * big)


def test_spectral_responses_checks_every_road_first():
    model = build_model(load_preset("paper"))
    with pytest.raises(ValueError, match="speed_mps"):
        spectral_responses(model, [("C", 20.0), ("C", -1.0)])
    with pytest.raises(ValueError, match="road_class"):
        spectral_responses(model, [("C", 20.0), ("Z", 20.0)])
