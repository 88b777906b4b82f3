"""Tests of flexride_ros.solver.comfort (ISO 2631-1 weightings and metrics).

Every numerical claim is checked against an independent computation: the ISO 2631-1
weighting tables (data from the standard), the transfer function rebuilt here from
polynomials with scipy.signal.freqs, closed forms for sines, brute-force sums.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as sg
from hypothesis import given, settings
from hypothesis import strategies as st

from flexride_ros.solver import comfort as cf

NAMES = ("Wk", "Wd", "We", "Wf")
F_BAND = np.logspace(np.log10(0.5), np.log10(80.0), 600)  # 0.5-80 Hz, dense log grid


# --------------------------------------------------------------------------- analytic
def _poly_response(name: str, f: np.ndarray) -> np.ndarray:
    """ISO 2631-1 Annex A transfer function, rebuilt independently as polynomial
    products in s and evaluated with scipy.signal.freqs.  Parameters typed in again
    from the ISO 8041 table (Larson Davis HVM200 manual, Table 3.1)."""
    table = {  # f1, f2, f3, f4, Q4, f5, Q5, f6, Q6, K
        "Wk": (0.4, 100, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, 1),
        "Wd": (0.4, 100, 2, 2, 0.63, None, None, None, None, 1),
        "We": (0.4, 100, 1, 1, 0.63, None, None, None, None, 1),
        "Wf": (0.08, 0.63, None, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80, 1),
    }
    f1, f2, f3, f4, q4, f5, q5, f6, q6, k = table[name]
    w = [2 * np.pi * v if v is not None else None for v in (f1, f2, f3, f4, f5, f6)]
    w1, w2, w3, w4, w5, w6 = w
    q = np.sqrt(0.5)
    num = np.polymul([1, 0, 0], [w2**2])
    den = np.polymul([1, w1 / q, w1**2], [1, w2 / q, w2**2])
    num = np.polymul(num, [1 / w3, 1] if w3 is not None else [1])
    den = np.polymul(den, [1 / w4**2, 1 / (q4 * w4), 1])
    if w5 is not None:
        num = np.polymul(num, np.array([1 / w5**2, 1 / (q5 * w5), 1]) * w5**2 / w6**2)
        den = np.polymul(den, [1 / w6**2, 1 / (q6 * w6), 1])
    _, h = sg.freqs(k * num, den, worN=2 * np.pi * f)
    return h


@pytest.mark.parametrize("name", NAMES)
def test_analytic_response_matches_independent_polynomial_form(name):
    f = np.logspace(-2, np.log10(400.0), 300)
    h = cf.weighting_response(name, f)
    # Same formula, different arithmetic (factored vs expanded polynomials): agreement to
    # rounding, 1e-9 relative is ~1e6 eps and far below any table tolerance.
    np.testing.assert_allclose(h, _poly_response(name, f), rtol=1e-9)
    assert isinstance(cf.weighting_response(name, 4.0), complex)


# ISO 2631-1:1997 Table 3 (principal weightings Wk, Wd, Wf) and Table 4 (additional
# weighting We), weighting factors x 1000 at the nominal one-third-octave band centre
# frequencies.  Values as transcribed in public code found with the search tool
# (repository file "ISO2631Analyzer", comment "Exact frequency weightings from ISO
# 2631-1 Tables 3 and 4"); the Wk and Wd rows 0.5-80 Hz agree with a second, independent
# transcription (a C# meter: wk = {418, 459, ..., 132}, wd = {853, 944, ..., 21.1}).
# Kept as strings: the number of decimals gives the table's rounding.
_F_TAB = (
    0.1,
    0.125,
    0.16,
    0.2,
    0.25,
    0.315,
    0.4,
    0.5,
    0.63,
    0.8,
    1.0,
    1.25,
    1.6,
    2.0,
    2.5,
    3.15,
    4.0,
    5.0,
    6.3,
    8.0,
    10.0,
    12.5,
    16.0,
    20.0,
    25.0,
    31.5,
    40.0,
    50.0,
    63.0,
    80.0,
)
ISO_TABLE = {
    "Wk": (
        _F_TAB,
        "31.2 48.6 79.0 121 182 263 352 418 459 477 482 484 494 531 631 804 967 "
        "1039 1054 1036 988 902 768 636 513 405 314 246 186 132",
    ),
    "Wd": (
        _F_TAB,
        "62.4 97.3 158 243 365 530 713 853 944 992 1011 1008 968 890 776 642 512 "
        "409 323 253 212 161 125 100 80.0 63.2 49.4 38.8 29.5 21.1",
    ),
    "We": (
        _F_TAB,
        "62.5 97.5 159 245 368 536 723 862 939 941 880 772 632 512 409 323 253 "
        "202 160 125 100 80.1 62.5 50.0 39.9 31.6 24.7 19.4 14.8 10.5",
    ),
    "Wf": (
        (
            0.02,
            0.025,
            0.0315,
            0.04,
            0.05,
            0.063,
            0.08,
            0.1,
            0.125,
            0.16,
            0.2,
            0.25,
            0.315,
            0.4,
            0.5,
            0.63,
            0.8,
            1.0,
            1.25,
            1.6,
            2.0,
            2.5,
            3.15,
            4.0,
        ),
        "24.2 37.7 59.7 97.1 157 267 461 695 895 1006 992 854 619 384 224 116 53.0 "
        "23.5 9.98 3.77 1.55 0.64 0.25 0.097",
    ),
}
# Wd at 10 Hz: both transcriptions read 212, but the standard's own Annex A transfer
# function gives 201.7 and the log-log mean of its neighbours sqrt(253*161) = 201.8
# (Wd ~ 1/f there); every other entry agrees to its rounding.  Treated as a misprint.
MISPRINTS = {("Wd", 10.0): 212.0}


def _table(name):
    freqs, text = ISO_TABLE[name]
    vals = text.split()
    assert len(vals) == len(freqs)
    for f, v in zip(freqs, vals):
        decimals = len(v.split(".")[1]) if "." in v else 0
        yield f, float(v), 0.5 * 10.0 ** (-decimals)


@pytest.mark.parametrize("name", NAMES)
def test_weightings_match_iso_2631_table(name):
    """|W(f)| x 1000 at the table frequencies within the table's rounding (half a unit
    of the last printed digit) plus 0.1 % (3-significant-figure filter parameters such
    as Q4 = 0.63; the worst observed excess is < 0.3 units)."""
    checked = 0
    fs = 1000.0
    sos = cf.weighting_filter(name, fs)
    for f, v, half_unit in _table(name):
        analytic = 1000.0 * abs(cf.weighting_response(name, f))
        if (name, f) in MISPRINTS:
            assert abs(analytic - v) / v > 0.04  # clearly off ...
            lo, hi = [v2 for f2, v2, _ in _table(name) if f2 in (8.0, 12.5)]
            assert analytic == pytest.approx(math.sqrt(lo * hi), rel=0.005)  # ... smooth
            continue
        tol = half_unit + 1e-3 * v
        assert abs(analytic - v) <= tol, (name, f, analytic, v)
        if 0.5 <= f <= 80.0:  # the digital filter too (its own error < 0.05 %)
            _, h = sg.sosfreqz(sos, worN=[f], fs=fs)
            assert abs(1000.0 * abs(h[0]) - v) <= tol + 5e-4 * v, (name, f)
        checked += 1
    assert checked >= 23


# --------------------------------------------------------------------------- digital
@pytest.mark.parametrize("name", NAMES)
def test_filter_magnitude_within_2_percent_at_1khz(name):
    """The issue's requirement: |H(e^jw)| within 2 % of |W(jw)| from 0.5 to 80 Hz at
    fs = 1 kHz."""
    sos = cf.weighting_filter(name, 1000.0)
    _, h = sg.sosfreqz(sos, worN=F_BAND, fs=1000.0)
    err = np.abs(h) / np.abs(_poly_response(name, F_BAND)) - 1.0
    assert np.max(np.abs(err)) < 0.02


@pytest.mark.parametrize(
    "fs, bound", [(500.0, 0.01), (1000.0, 1e-3), (2000.0, 1e-4), (10000.0, 1e-5), (48000.0, 1e-5)]
)
@pytest.mark.parametrize("name", NAMES)
def test_filter_design_accuracy_over_sample_rates(name, fs, bound):
    """Documented accuracy of the design (impulse-invariant roll-off, aliasing
    ~ (f/(fs-f))^3): measured 0.87 % at 500 Hz, 0.048 % at 1 kHz, 0.003 % at 2 kHz; at
    high rates the bound checks the numerics (poles close to z = 1)."""
    sos = cf.weighting_filter(name, fs)
    _, h = sg.sosfreqz(sos, worN=F_BAND, fs=fs)
    err = np.abs(h) / np.abs(_poly_response(name, F_BAND)) - 1.0
    assert np.max(np.abs(err)) < bound
    # stable and exactly zero gain at DC (gravity offsets are removed)
    assert np.all(np.abs(np.roots(sos[0, 3:])) < 1.0)
    for sec in sos:
        assert np.all(np.abs(np.roots(sec[3:])) < 1.0)
    _, h0 = sg.sosfreqz(sos, worN=[0.0], fs=fs)
    assert abs(h0[0]) < 1e-12


def test_plain_bilinear_would_fail_wf_so_the_design_matters():
    """Justifies the design choice: a bilinear design of the same factors, each
    prewarped at its corner, misses 2 % for Wf at 80 Hz (frequency warping 2.1 % and a
    f^-4 slope), while the shipped filter does not."""

    def w(f):
        return 2 * np.pi * f

    sections = []
    for z, p, k, fc in [
        ([0, 0], np.roots([1, w(0.08) * 2**0.5, w(0.08) ** 2]), 1, 0.08),
        ([], np.roots([1, w(0.63) * 2**0.5, w(0.63) ** 2]), w(0.63) ** 2, 0.63),
        ([], np.roots([1, w(0.25) / 0.86, w(0.25) ** 2]), w(0.25) ** 2, 0.25),
        (
            np.roots([1, w(0.0625) / 0.8, w(0.0625) ** 2]),
            np.roots([1, w(0.1) / 0.8, w(0.1) ** 2]),
            1,
            0.08,
        ),
    ]:
        a = 2000.0 * np.tan(np.pi * fc / 1000.0) / w(fc)
        sections.append(
            sg.zpk2sos(
                *sg.bilinear_zpk(
                    np.asarray(z) * a, np.asarray(p) * a, k * a ** (len(p) - len(z)), 1000.0
                )
            )
        )
    _, hb = sg.sosfreqz(np.vstack(sections), worN=[80.0], fs=1000.0)
    _, hd = sg.sosfreqz(cf.weighting_filter("Wf", 1000.0), worN=[80.0], fs=1000.0)
    ref = abs(_poly_response("Wf", np.array([80.0]))[0])
    assert abs(abs(hb[0]) / ref - 1) > 0.05
    assert abs(abs(hd[0]) / ref - 1) < 1e-3


# --------------------------------------------------------------------------- metrics
SINE_CASES = [(n, f) for n in ("Wk", "Wd", "We") for f in (0.5, 1, 2, 4, 8, 16, 31.5, 63, 80)]
SINE_CASES += [("Wf", f) for f in (0.1, 0.2, 0.5, 1.0, 2.0)]


@pytest.mark.parametrize("name, f", SINE_CASES)
def test_aw_and_vdv_of_unit_rms_sine_equal_weighting_magnitude(name, f):
    """a_w of a 1 m/s^2 r.m.s. sine = |W(f)|; VDV = |W(f)| sqrt(2) (3T/8)^(1/4).

    The start-up transient is discarded: the slowest pole decays with time constant
    0.56 s (Wk/Wd/We high pass 0.4 Hz) or 2.8 s (Wf, 0.08 Hz), so 15 s / 60 s leave a
    residue < 1e-9.  The evaluated span holds an integer number of periods, so the
    sampled mean of sin^2 (and sin^4) is exactly 1/2 (3/8).  Tolerance 0.2 %: the
    filter's magnitude error is < 0.05 % (test above) at 1 kHz."""
    fs = 1000.0
    settle, span = (60.0, 40.0) if name == "Wf" else (15.0, 20.0)
    t = np.arange(int(round((settle + span) * fs))) / fs
    x = math.sqrt(2.0) * np.sin(2 * np.pi * f * t)
    m = cf.comfort_metrics(x, fs, name, discard_s=settle)
    gain = abs(cf.weighting_response(name, f))
    assert m.duration_s == pytest.approx(span)
    assert m.a_w == pytest.approx(gain, rel=2e-3)
    assert m.vdv == pytest.approx(gain * math.sqrt(2.0) * (3 * span / 8) ** 0.25, rel=2e-3)
    # and tightly against the digital filter's own gain (only transient + rounding left)
    _, hd = sg.sosfreqz(cf.weighting_filter(name, fs), worN=[f], fs=fs)
    assert m.a_w == pytest.approx(abs(hd[0]), rel=1e-6)
    # steady sine: every 1 s window (integer number of periods for f*1 s integer) has
    # the same r.m.s., so MTVV = a_w; crest factor of a sine is sqrt(2) (+ sampling)
    if float(f).is_integer():
        assert m.mtvv == pytest.approx(m.a_w, rel=1e-6)
    assert m.crest_factor == pytest.approx(math.sqrt(2.0), rel=2e-3)


def test_vdv_closed_form_of_unweighted_sine():
    """Derivation: sin^4 = 3/8 - cos(2 th)/2 + cos(4 th)/8, so int_0^T (A sin wt)^4 dt =
    A^4 3T/8 for T a whole number of half periods; VDV = A (3T/8)^(1/4).  The cosine
    sums vanish exactly over whole periods of the sampled sine."""
    fs, amp, f, span = 1000.0, 2.5, 3.0, 7.0
    t = np.arange(int(span * fs)) / fs
    m = cf.comfort_metrics(amp * np.sin(2 * np.pi * f * t), fs, None)
    assert m.vdv == pytest.approx(amp * (3 * span / 8) ** 0.25, rel=1e-12)
    assert m.a_w == pytest.approx(amp / math.sqrt(2.0), rel=1e-12)
    # fs/f = 1000/3: the samples miss the crest by < pi f/fs rad -> peak within 1 - cos
    assert m.peak == pytest.approx(amp, rel=(np.pi * f / fs) ** 2)
    assert m.vdv_ratio == pytest.approx((3 / 8) ** 0.25 * math.sqrt(2.0), rel=1e-12)


def test_crest_factor_and_mtvv_of_a_burst():
    """0.2 m/s^2 r.m.s. background with a 1 s burst of 2 m/s^2 r.m.s.: linear 1 s
    running r.m.s. peaks exactly over the burst, MTVV = 2; peak = 2 sqrt(2) (10 Hz at
    1 kHz samples the crest); a_w from the energy sum."""
    fs = 1000.0
    t = np.arange(int(10 * fs)) / fs
    amp = np.where((t >= 4.0) & (t < 5.0), 2.0, 0.2) * math.sqrt(2.0)
    x = amp * np.sin(2 * np.pi * 10.0 * t)
    m = cf.comfort_metrics(x, fs, None)
    assert m.mtvv == pytest.approx(2.0, rel=1e-12)
    assert 4.999 <= m.mtvv_time_s <= 5.0
    assert m.peak == pytest.approx(2.0 * math.sqrt(2.0), rel=1e-12)
    a_w = math.sqrt((9 * 0.2**2 + 1 * 2.0**2) / 10)
    assert m.a_w == pytest.approx(a_w, rel=1e-12)
    assert m.crest_factor == pytest.approx(2.0 * math.sqrt(2.0) / a_w, rel=1e-12)
    assert m.mtvv_ratio == pytest.approx(2.0 / a_w, rel=1e-12)


def test_running_rms_linear_is_a_one_second_moving_window():
    fs = 200.0
    x = np.random.default_rng(3).normal(size=1234)
    n = int(fs)
    brute = np.sqrt(np.convolve(x**2, np.ones(n))[: x.size] / n)  # zero before start
    np.testing.assert_allclose(cf.running_rms(x, fs), brute, rtol=1e-9, atol=1e-12)


def test_running_rms_exponential_closed_form():
    """For a_w^2 = c switched on at t = 0 the exponential running mean square is
    c (1 - exp(-t/tau)); the discretisation is exact at t = (n+1)/fs."""
    fs, tau, c = 500.0, 1.0, 4.0
    x = np.full(3000, math.sqrt(c))
    t = (np.arange(x.size) + 1) / fs
    rr = cf.running_rms(x, fs, tau, "exponential")
    np.testing.assert_allclose(rr, np.sqrt(c * (1 - np.exp(-t / tau))), rtol=1e-12)
    m = cf.comfort_metrics(x, fs, None, running="exponential")
    assert m.mtvv == pytest.approx(math.sqrt(c * (1 - math.exp(-6.0))), rel=1e-12)


# --------------------------------------------------------------------------- streaming
def _feed_mixed(rc: cf.RunningComfort, x: np.ndarray, rng) -> None:
    i = 0
    while i < x.size:
        if rng.random() < 0.3:
            for v in x[i : i + 50]:
                rc.update(float(v))
            i += 50
        else:
            n = int(rng.integers(1, 3000))
            rc.update(x[i : i + n])
            i += n


@pytest.mark.parametrize("running", ["linear", "exponential"])
@pytest.mark.parametrize("name", ["Wk", "We", None])
def test_running_comfort_agrees_with_batch(name, running):
    fs = 1000.0
    rng = np.random.default_rng(7)
    x = rng.normal(size=25_000) * (1 + 3 * (np.arange(25_000) > 12_000))
    batch = cf.comfort_metrics(x, fs, name, running=running, discard_s=2.0)
    rc = cf.RunningComfort(fs, name, running=running, discard_s=2.0)
    _feed_mixed(rc, x, rng)
    live = rc.metrics()
    for field in (
        "a_w",
        "vdv",
        "mtvv",
        "peak",
        "crest_factor",
        "mtvv_ratio",
        "vdv_ratio",
        "duration_s",
        "mtvv_time_s",
    ):
        assert getattr(live, field) == pytest.approx(getattr(batch, field), rel=1e-9), field
    assert live.n_samples == batch.n_samples
    # the last running r.m.s. and weighted sample match the batch signals
    xw = x if name is None else sg.sosfilt(cf.weighting_filter(name, fs), x)
    assert rc.weighted == pytest.approx(xw[-1], rel=1e-9, abs=1e-12)
    assert rc.running_rms == pytest.approx(cf.running_rms(xw, fs, 1.0, running)[-1], rel=1e-9)


@pytest.mark.parametrize("running", ["linear", "exponential"])
def test_running_comfort_scalar_path_equals_batch_sample_by_sample(running):
    fs = 1000.0
    rng = np.random.default_rng(11)
    x = rng.normal(size=3000) * np.where(np.arange(3000) > 1500, 3.0, 1.0)
    ref = sg.sosfilt(cf.weighting_filter("Wd", fs), x)
    ref_rr = cf.running_rms(ref, fs, 1.0, running)
    rc = cf.RunningComfort(fs, "Wd", running=running)
    out, rr = [], []
    for v in x:
        rc.update(float(v))
        out.append(rc.weighted)
        rr.append(rc.running_rms)
    np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(rr, ref_rr, rtol=1e-9, atol=1e-14)
    batch = cf.comfort_metrics(x, fs, "Wd", running=running)
    live = rc.metrics()
    for field in ("a_w", "vdv", "mtvv", "peak", "crest_factor", "mtvv_time_s"):
        assert getattr(live, field) == pytest.approx(getattr(batch, field), rel=1e-9), field
    rc.reset()
    assert rc.n_samples == 0 and rc.a_w == 0.0 and math.isnan(rc.crest_factor)


@settings(max_examples=25, deadline=None)
@given(scale=st.floats(0.01, 100.0), seed=st.integers(0, 2**16))
def test_metrics_scale_linearly_with_amplitude(scale, seed):
    x = np.random.default_rng(seed).normal(size=2000)
    m1 = cf.comfort_metrics(x, 500.0, "Wk")
    m2 = cf.comfort_metrics(scale * x, 500.0, "Wk")
    for field in ("a_w", "vdv", "mtvv", "peak"):
        assert getattr(m2, field) == pytest.approx(scale * getattr(m1, field), rel=1e-9)
    assert m2.crest_factor == pytest.approx(m1.crest_factor, rel=1e-9)


def test_we_documented_as_rotational():
    assert cf.WEIGHTINGS["We"].unit == "rad/s^2"
    from flexride_ros.solver import weighting

    assert "rad/s^2" in weighting.__doc__ and "pitch" in weighting.__doc__


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("fs", [0.0, -1.0, float("nan"), float("inf"), "fast", None])
def test_bad_sample_rate_names_fs_hz(fs):
    x = np.ones(100)
    for call in (
        lambda: cf.weighting_filter("Wk", fs),
        lambda: cf.comfort_metrics(x, fs, "Wk"),
        lambda: cf.RunningComfort(fs, "Wk"),
        lambda: cf.running_rms(x, fs),
    ):
        with pytest.raises(ValueError, match="fs_hz"):
            call()


def test_sample_rate_too_low_for_the_design_names_fs_hz():
    with pytest.raises(ValueError, match="fs_hz"):
        cf.weighting_filter("Wk", 1.0)  # Nyquist 0.5 Hz < prewarp 2.8 Hz


@pytest.mark.parametrize("bad", ["Wz", "", "W k", 3, None])
def test_unknown_weighting_names_weighting(bad):
    calls = [
        lambda: cf.weighting_response(bad, 1.0),
        lambda: cf.weighting_filter(bad, 1000.0),
        lambda: cf.weighting_parameters(bad),
    ]
    if bad is not None:  # None means "already weighted" for the metrics
        calls += [
            lambda: cf.comfort_metrics(np.ones(10), 1000.0, bad),
            lambda: cf.RunningComfort(1000.0, bad),
        ]
    for call in calls:
        with pytest.raises(ValueError, match="weighting"):
            call()


def test_weighting_name_is_case_insensitive():
    assert cf.weighting_parameters("wk").name == "Wk"
    np.testing.assert_array_equal(
        cf.weighting_filter("WE", 1000.0), cf.weighting_filter("We", 1000.0)
    )


@pytest.mark.parametrize("accel", [np.ones((10, 2)), np.array([]), np.array([1.0, np.nan])])
def test_bad_signal_names_accel(accel):
    with pytest.raises(ValueError, match="accel"):
        cf.comfort_metrics(accel, 1000.0, "Wk")


def test_bad_options_name_their_parameter():
    x = np.ones(100)
    with pytest.raises(ValueError, match="integration_s"):
        cf.comfort_metrics(x, 1000.0, "Wk", integration_s=0.0)
    with pytest.raises(ValueError, match="running"):
        cf.comfort_metrics(x, 1000.0, "Wk", running="boxcar")
    with pytest.raises(ValueError, match="discard_s"):
        cf.comfort_metrics(x, 1000.0, "Wk", discard_s=5.0)
    with pytest.raises(ValueError, match="discard_s"):
        cf.RunningComfort(1000.0, "Wk", discard_s=-1.0)
    with pytest.raises(ValueError, match="x"):
        cf.RunningComfort(1000.0, "Wk").update(float("nan"))
    with pytest.raises(ValueError, match="f_hz"):
        cf.weighting_response("Wk", [1.0, np.inf])


def test_scalar_running_window_does_not_drift_after_large_values():
    """The per-sample moving sum is refreshed with math.fsum once per window; without
    that, 1e4 m/s^2 samples leave a rounding residue ~1e8 * 1000 * eps ~ 2e-5 in the
    window sum, a 2 % error on a later 1e-3 m/s^2 r.m.s."""
    rc = cf.RunningComfort(1000.0, None)
    for v in [1e4, -1e4] * 1000 + [1e-3, -1e-3] * 1500:
        rc.update(v)
    assert rc.running_rms == pytest.approx(1e-3, rel=1e-9)


# --------------------------------------------------------------------------- low rates
def _independent_error(name: str, fs: float) -> float:
    """Max relative magnitude error of the shipped filter against the independently
    rebuilt polynomial form, on a denser grid (1000 points) than the module's check."""
    lo, hi = cf.EVALUATION_BAND_HZ[name]
    f = np.geomspace(lo, hi, 1000)
    _, h = sg.sosfreqz(cf.weighting_filter(name, fs), worN=f, fs=fs)
    return float(np.max(np.abs(np.abs(h) / np.abs(_poly_response(name, f)) - 1.0)))


def test_evaluation_bands_are_iso_2631_ranges():
    # ISO 2631-1 clauses 6-9: 0.5-80 Hz for health, comfort and perception, 0.1-0.5 Hz
    # for motion sickness
    assert cf.EVALUATION_BAND_HZ == {
        "Wk": (0.5, 80.0),
        "Wd": (0.5, 80.0),
        "We": (0.5, 80.0),
        "Wf": (0.1, 0.5),
    }


@pytest.mark.parametrize("name", NAMES)
def test_min_rate_is_where_the_filter_meets_the_tolerance(name):
    """At min_rate_hz the filter is within 2 % of the ISO curve over the whole band
    (checked on a finer grid than the module's, against the polynomial form: 0.05 %
    slack for the grid), one hertz lower it is not, and above it the error keeps falling
    (spot checks up to 48 kHz)."""
    fmin = cf.min_rate_hz(name)
    assert cf.EVALUATION_BAND_HZ[name][1] * 2 < fmin < 1000.0
    assert _independent_error(name, fmin) <= cf.WEIGHTING_TOLERANCE + 5e-4
    assert cf.low_rate_reason(name, fmin) is None
    if fmin - 1.0 > 2 * cf.EVALUATION_BAND_HZ[name][1]:
        assert _independent_error(name, fmin - 1.0) > cf.WEIGHTING_TOLERANCE - 5e-4
    assert cf.low_rate_reason(name, fmin - 1.0) is not None
    for fs in (fmin * 1.5, 2 * fmin, 1000.0, 4000.0, 48000.0):
        assert cf.weighting_error(name, fs) <= cf.WEIGHTING_TOLERANCE
        assert _independent_error(name, fs) <= cf.WEIGHTING_TOLERANCE + 5e-4


def test_wk_min_rate_and_an_inaccurate_rate_that_used_to_be_accepted():
    """Wk needs about 413 Hz.  At 100 Hz (Nyquist 50 Hz: the 50-80 Hz part of the band is
    lost) and at 300 Hz (the whole band is below Nyquist but the filter is 8 % off at
    80 Hz) the old meter returned numbers; now the rate is refused."""
    assert 400.0 <= cf.min_rate_hz("Wk") <= 420.0
    assert _independent_error("Wk", 300.0) > 0.05
    assert math.isinf(cf.weighting_error("Wk", 100.0))
    assert cf.weighting_error("Wk", 300.0) == pytest.approx(
        _independent_error("Wk", 300.0), rel=0.05
    )


@pytest.mark.parametrize("fs", [1.0, 2.0, 4.0, 5.0, 10.0, 100.0, 300.0])
def test_comfort_metrics_refuses_a_rate_that_cannot_be_metered(fs):
    x = np.sin(np.arange(200) * 0.3)
    with pytest.raises(
        ValueError,
        match=rf"^fs_hz: sample rate {fs:g} Hz is too low for Wk "
        r".*0\.5-80 Hz.*needs at least 4\d\d Hz$",
    ):
        cf.comfort_metrics(x, fs, "Wk")
    # an already weighted signal has no band to check
    assert cf.comfort_metrics(x, fs, None).a_w == pytest.approx(np.sqrt(np.mean(x * x)))


@pytest.mark.parametrize("fs", [1.0, 2.0, 5.0, 10.0])
def test_running_meter_at_a_low_rate_is_disabled_with_one_warning(fs):
    """What the sim node builds at rate_hz 1..10: no exception, one RuntimeWarning that
    names the rate and the reason, NaN values (no number rather than a wrong one), input
    still checked and counted."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = cf.RunningComfort(fs, "Wk")
    assert len(caught) == 1 and caught[0].category is RuntimeWarning
    msg = str(caught[0].message)
    assert f"{fs:g} Hz" in msg and "0.5-80 Hz" in msg and "Nyquist" in msg, msg
    assert not rc.enabled and rc.disabled_reason in msg
    assert math.isnan(rc.update(0.5)) and math.isnan(rc.update(np.ones(7)))
    assert rc.n_samples == 8
    for v in (rc.a_w, rc.vdv, rc.mtvv, rc.running_rms, rc.peak, rc.weighted, rc.crest_factor):
        assert math.isnan(v)
    m = rc.metrics()
    assert math.isnan(m.a_w) and math.isnan(m.vdv) and math.isnan(m.mtvv)
    with pytest.raises(ValueError, match="x"):
        rc.update(float("inf"))


def test_running_meter_at_a_meterable_rate_warns_nothing():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rc = cf.RunningComfort(cf.min_rate_hz("Wk"), "Wk")
    assert rc.enabled and rc.disabled_reason is None


def test_wf_is_metered_at_a_low_rate_where_its_band_fits():
    """Wf's band (0.1-0.5 Hz) fits below the Nyquist frequency of a 4 Hz signal: a
    0.2 Hz sine of 1 m/s^2 r.m.s. gives a_w = |Wf(0.2 Hz)| within 2 %, batch and running."""
    fs, f = 4.0, 0.2
    assert cf.low_rate_reason("Wf", fs) is None
    t = np.arange(int(400 * fs)) / fs
    x = np.sqrt(2.0) * np.sin(2 * np.pi * f * t)
    w = abs(_poly_response("Wf", np.array([f]))[0])
    m = cf.comfort_metrics(x, fs, "Wf", discard_s=100.0)
    assert m.a_w == pytest.approx(w, rel=0.02)
    rc = cf.RunningComfort(fs, "Wf", discard_s=100.0)
    for v in x:
        rc.update(float(v))
    assert rc.a_w == pytest.approx(m.a_w, rel=1e-9)
