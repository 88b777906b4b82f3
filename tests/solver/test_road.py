"""Tests of flexride_ros.solver.road: ISO 8608 statistics, profiles, sources, factory."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.integrate
import scipy.interpolate
import scipy.signal

from flexride_ros.solver import road
from flexride_ros.solver.road import (
    Chirp,
    HalfSineBump,
    Iso8608Profile,
    Pothole,
    RoadConfigError,
    RoadSource,
    SampledProfile,
    Sine,
    SmoothedStep,
    SpatialSource,
    TableSource,
    make_road_source,
)

CLASSES = "ABCDEFGH"
# ISO 8608 geometric means, written out independently of the module's 16e-6 * 4**i.
GD0_TABLE = dict(zip(CLASSES, np.array([16, 64, 256, 1024, 4096, 16384, 65536, 262144]) * 1e-6))


# ------------------------------------------------------------------ ISO 8608


def test_iso_class_table_and_psd_formula():
    for c in CLASSES:
        assert road.ISO8608_GD0[c] == pytest.approx(GD0_TABLE[c], rel=1e-15)
        # Gd(n) = Gd(n0) (n/n0)^-2 at n0 = 0.1 cycles/m: a decade up is 100x lower.
        assert road.iso8608_psd(0.1, c) == pytest.approx(GD0_TABLE[c], rel=1e-15)
        assert road.iso8608_psd(1.0, c) == pytest.approx(GD0_TABLE[c] / 100, rel=1e-12)
    with pytest.raises(RoadConfigError, match="road.road_class"):
        road.iso8608_psd(0.1, "Z")


@pytest.mark.parametrize("cls", list(CLASSES))
def test_iso_welch_psd_level_and_slope(cls):
    # 10 km at 5 cm: Welch with 8192-point segments gives df = 2.4e-3 cycles/m and ~48
    # averaged segments; a band of ~18 bins around n0 brings the estimator's scatter to
    # a few %, far inside the +-15 % tolerance, while a wrong scale (x2 for a one/two-
    # sided mix-up, x4 for the next class) is far outside it.
    dx = 0.05
    seed = 100 + CLASSES.index(cls)  # a different realisation per class
    z = Iso8608Profile(cls, length=10_000.0, dx=dx, seed=seed).z
    f, pxx = scipy.signal.welch(z, fs=1.0 / dx, nperseg=8192)
    band = (f >= 0.08) & (f <= 0.125)
    assert band.sum() >= 15
    ratio = np.mean(pxx[band] / (GD0_TABLE[cls] * (f[band] / 0.1) ** -2))
    assert ratio == pytest.approx(1.0, abs=0.15)
    fit = (f >= 0.05) & (f <= 2.0)
    slope = np.polyfit(np.log(f[fit]), np.log(pxx[fit]), 1)[0]
    assert slope == pytest.approx(-2.0, abs=0.15)


def test_iso_grid_holds_the_harmonic_sum_between_the_samples():
    # the evaluation grid (dx / refine) carries the road's harmonics: computed here directly,
    # as sum_k A_k cos(2 pi n_k x + phi_k) from the rfft of the dx samples, at grid points
    # between the samples; and p(x) at the samples returns them
    p = Iso8608Profile("C", length=200.0, dx=0.05, seed=5)
    assert p.refine == 8 and p.grid_dx == pytest.approx(0.05 / 8)
    c = np.fft.rfft(p.z) / p.z.size
    n = np.arange(c.size) / 200.0
    x = (np.arange(40) * 37 + 3) * p.grid_dx  # off the dx samples
    direct = 2 * np.real(np.exp(2j * np.pi * np.outer(x, n)) @ c)
    np.testing.assert_allclose(p(x), direct, rtol=0, atol=1e-12 * np.abs(p.z).max())
    # at the samples: the samples, to rounding of the positions j dx
    np.testing.assert_allclose(p(np.arange(50) * 0.05), p.z[:50], rtol=0, atol=1e-15)


@pytest.mark.parametrize("speed", [10.0, 25.0])
@pytest.mark.parametrize("rate", [1000.0, 4000.0])
def test_iso_road_at_the_step_rate_follows_iso_in_every_octave(speed, rate):
    """The road a vehicle samples, front and rear, at each step (the default dx 0.05 m),
    against ISO 8608 per octave band from 0.05 c/m up to n_max = 10 c/m: within 3 %.

    The estimate has no variance: the road's harmonics have deterministic amplitudes and
    one full period (length / speed s, an integer number of steps) puts each harmonic
    n_k = k / length on its own DFT bin f = speed n_k, so the periodogram gives each
    harmonic's power exactly (no leakage, no statistics). What remains is the generator's
    and the sampling's own error, and the Riemann sum of the harmonics against the ISO
    integral over the octave (at most dn / lo = 1 % for the lowest octave, dn = 1 / length).
    Before the road was evaluated on its fine grid, linear interpolation of the 0.05 m
    samples left 0.92 of ISO over 1.6-3.2 c/m and 0.72 over 3.2-6.4 c/m.
    """
    length, wheelbase = 2000.0, 4.25
    src = make_road_source(
        "iso8608", road_class="C", seed=11, length=length, speed=speed, wheelbase=wheelbase
    )
    n_steps = round(length / speed * rate)
    assert n_steps == pytest.approx(length / speed * rate, abs=1e-9)
    front, rear = src.sample(np.arange(n_steps) / rate)
    n = np.fft.rfftfreq(n_steps, d=1.0 / rate) / speed  # cycles/m
    dn = 1.0 / length
    lo = 0.05
    while lo < 10.0:
        hi = min(2 * lo, 10.0)
        band = (n >= lo) & (n < hi)
        iso = scipy.integrate.quad(lambda v: GD0_TABLE["C"] * (v / 0.1) ** -2, lo, hi)[0]
        for name, y in (("front", front), ("rear", rear)):
            power = 2 * np.abs(np.fft.rfft(y) / n_steps) ** 2  # one-sided mean square per bin
            measured = power[band].sum()
            assert measured == pytest.approx(iso, rel=0.03), (name, lo, hi, measured / iso)
        lo = hi
    assert dn / 0.05 <= 0.01


def test_iso_variance_equals_psd_integral():
    # Var z = int_{n1}^{n2} Gd0 (n/n0)^-2 dn = Gd0 n0^2 (1/n1 - 1/n2); the harmonic sum is a
    # Riemann sum of it with dn = 1/length = 1e-4, accurate to ~dn/n1 = 1 %.
    n1, n2, gd0 = 0.01, 10.0, GD0_TABLE["D"]
    z = Iso8608Profile("D", length=10_000.0, dx=0.05, n_min=n1, n_max=n2, seed=3).z
    expected = gd0 * 0.1**2 * (1 / n1 - 1 / n2)
    assert np.var(z) == pytest.approx(expected, rel=0.03)


def test_iso_band_limits_are_respected():
    p = Iso8608Profile("C", length=2000.0, dx=0.1, n_min=0.05, n_max=1.0, seed=7)
    spec = np.abs(np.fft.rfft(p.z)) ** 2
    n = np.fft.rfftfreq(p.z.size, d=0.1)
    inside = (n >= 0.05) & (n <= 1.0)
    assert spec[~inside].max() < 1e-20 * spec[inside].max()
    # Every in-band harmonic is present (deterministic amplitudes).
    assert spec[inside].min() > 0


def test_iso_seeded_reproducible_and_seeds_differ():
    a = Iso8608Profile("B", length=1000.0, seed=42).z
    b = Iso8608Profile("B", length=1000.0, seed=42).z
    c = Iso8608Profile("B", length=1000.0, seed=43).z
    np.testing.assert_array_equal(a, b)
    assert np.corrcoef(a, c)[0, 1] < 0.5  # independent phases: essentially uncorrelated
    assert np.max(np.abs(a - c)) > 0.1 * np.std(a)


def test_iso_periodic_wrap_and_unbounded_source():
    p = Iso8608Profile("C", length=500.0, dx=0.05, seed=1)
    x = np.linspace(-30.0, 30.0, 1001) + 0.0123
    np.testing.assert_allclose(p(x + 500.0), p(x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(p(x - 1000.0), p(x), rtol=0, atol=1e-12)
    # On the grid the profile returns the samples themselves.
    np.testing.assert_array_equal(p(np.arange(10) * 0.05), p.z[:10])
    src = make_road_source(
        "iso8608", speed=20.0, wheelbase=4.25, length=500.0, road_class="C", seed=1
    )
    assert src.duration_s is None
    t = np.array([0.0, 10.0, 25.0 + 1 / 3])  # 25.33 s at 20 m/s is past one period
    f, r = src.sample(t)
    np.testing.assert_allclose(f, p(20.0 * t), atol=1e-12)
    np.testing.assert_allclose(r, p(20.0 * t - 4.25), atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, setting",
    [
        (dict(n_max=11.0, dx=0.05), "road.n_max"),
        (dict(length=0.05, dx=0.01), r"road\.length \(0\.05 m\) must be > 1/road\.n_max"),
        (dict(n_min=2.0, n_max=1.0), "road.n_min"),
        (dict(road_class="I"), "road.road_class"),
        (dict(dx=0.0), "road.dx"),
    ],
)
def test_iso_invalid_settings(kwargs, setting):
    with pytest.raises(RoadConfigError, match=setting):
        Iso8608Profile(**{"length": 1000.0, **kwargs})


# ------------------------------------------------------------------ deterministic profiles


def test_half_sine_bump_values():
    b = HalfSineBump(height=0.05, length=0.5, start=2.0)
    x = np.array([1.0, 2.0, 2.125, 2.25, 2.5, 3.0])
    expected = [0.0, 0.0, 0.05 * np.sqrt(0.5), 0.05, 0.0, 0.0]
    np.testing.assert_allclose(b(x), expected, atol=1e-15)


def test_pothole_shapes():
    rounded = Pothole(depth=0.04, length=1.0, start=0.0)
    half = Pothole(depth=0.04, length=1.0, start=0.0, shape="half_sine")
    x = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(rounded(x), [0, 0, -0.02, -0.04, 0, 0], atol=1e-15)
    np.testing.assert_allclose(half(x), [0, 0, -0.04 * np.sqrt(0.5), -0.04, 0, 0], atol=1e-15)
    # Rounded: zero slope at the edges (finite difference ~ h * curvature).
    h = 1e-6
    assert abs(rounded(h) - rounded(0.0)) / h < 1e-4
    with pytest.raises(RoadConfigError, match="road.depth"):
        Pothole(depth=-0.01)
    with pytest.raises(RoadConfigError, match="road.shape"):
        Pothole(shape="square")


def test_smoothed_step():
    s = SmoothedStep(height=0.1, ramp_length=2.0, start=1.0)
    x = np.array([0.0, 1.0, 1.5, 2.0, 3.0, 10.0])
    expected = 0.1 * np.array([0, 0, (1 - np.cos(np.pi / 4)) / 2, 0.5, 1, 1])
    np.testing.assert_allclose(s(x), expected, atol=1e-15)


def test_sine_profile_and_hold_before_start():
    s = Sine(amplitude=0.02, period=4.0, phase=0.3, start=1.0)
    x = np.linspace(1.0, 20.0, 77)
    np.testing.assert_allclose(s(x), 0.02 * np.sin(2 * np.pi * (x - 1.0) / 4.0 + 0.3), atol=1e-15)
    np.testing.assert_allclose(s(np.array([-5.0, 0.5])), 0.02 * np.sin(0.3), atol=1e-15)


@pytest.mark.parametrize("method", ["linear", "log"])
def test_chirp_phase_matches_closed_form(method):
    a, f0, f1, T, start = 0.01, 0.2, 3.0, 50.0, 5.0
    c = Chirp(a, f0, f1, T, method=method, start=start)
    s = np.linspace(0.0, T, 2001)
    if method == "linear":
        phase = 2 * np.pi * (f0 * s + (f1 - f0) * s**2 / (2 * T))
    else:
        k = f1 / f0
        phase = 2 * np.pi * f0 * T / np.log(k) * (k ** (s / T) - 1)
    # phase reaches ~2 pi * 80; rounding in the phase ~1e-13 rad.
    np.testing.assert_allclose(c(start + s), a * np.sin(phase), atol=a * 1e-9)
    # held outside the sweep
    assert c(start - 3.0) == pytest.approx(0.0, abs=1e-15)
    assert c(start + T + 7.0) == pytest.approx(float(c(start + T)), abs=1e-15)
    assert c.s_end == start + T


def test_sampled_profile_interpolation_and_hold():
    xs = np.array([0.0, 0.3, 1.1, 2.0])
    zs = np.array([0.01, -0.02, 0.05, 0.0])
    p = SampledProfile(xs, zs)
    np.testing.assert_allclose(p([0.15, 0.7]), [(0.01 - 0.02) / 2, (-0.02 + 0.05) / 2], atol=1e-15)
    np.testing.assert_array_equal(p([-1.0, 5.0]), [0.01, 0.0])
    with pytest.raises(ValueError, match="strictly increasing"):
        SampledProfile([0.0, 0.0, 1.0], [0, 0, 0])


# ----------------------------------------------------------------- sources: time mapping and delay


def test_spatial_source_time_mapping_and_exact_delay_analytic():
    V, W, x0 = 13.7, 4.25, -2.0
    prof = Sine(amplitude=0.01, period=3.3, phase=0.0, start=-100.0)
    src = SpatialSource(prof, speed_mps=V, wheelbase_m=W, x0=x0)
    t = np.linspace(0.0, 5.0, 5001)
    front, rear = src.sample(t)
    z = lambda x: 0.01 * np.sin(2 * np.pi * (x + 100.0) / 3.3)  # noqa: E731 (independent formula)
    np.testing.assert_allclose(front, z(x0 + V * t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rear, z(x0 + V * t - W), rtol=0, atol=1e-12)
    f_delayed, _ = src.sample(t - W / V)
    np.testing.assert_allclose(rear, f_delayed, rtol=0, atol=1e-12)
    assert src.duration_s is None


def test_spatial_source_exact_delay_sampled_profile_and_hold():
    rng = np.random.default_rng(5)
    xs = np.cumsum(rng.uniform(0.05, 0.3, 400))  # non-uniform grid starting past 0
    zs = rng.normal(0.0, 0.01, xs.size)
    V, W = 8.0, 2.5
    src = SpatialSource(SampledProfile(xs, zs), V, W)
    t = np.linspace(0.0, src.duration_s + 1.0, 3001)
    front, rear = src.sample(t)
    ref = scipy.interpolate.interp1d(xs, zs, bounds_error=False, fill_value=(zs[0], zs[-1]))
    np.testing.assert_allclose(front, ref(V * t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rear, ref(V * t - W), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rear, src.sample(t - W / V)[0], rtol=0, atol=1e-12)
    # Before the profile starts the first value is held (rear at x = -W at t = 0).
    assert rear[0] == zs[0]
    # Duration: rear reaches the last sample.
    assert src.duration_s == pytest.approx((xs[-1] + W) / V, rel=1e-15)


def test_bump_source_rear_sees_same_bump_later():
    V, W = 10.0, 4.25
    src = make_road_source("bump", speed=V, wheelbase=W, height=0.05, length=0.5, start=1.0)
    # Front is at the bump crest when x = 1.25 -> t = 0.125; rear crest at t = 0.125 + 0.425.
    f, r = src.sample(np.array([0.125, 0.55]))
    assert f[0] == pytest.approx(0.05, abs=1e-15)
    assert r[1] == pytest.approx(0.05, abs=1e-12)
    assert r[0] == 0.0 and f[1] == 0.0


def test_time_source_sine_and_delay():
    a, fr, ph, d = 0.01, 1.57 / (2 * np.pi), 0.2, 0.3
    src = make_road_source("sine", amplitude=a, frequency=fr, phase=ph, rear_delay=d)
    t = np.linspace(0.0, 10.0, 1001)
    front, rear = src.sample(t)
    np.testing.assert_allclose(front, a * np.sin(2 * np.pi * fr * t + ph), atol=1e-15)
    late = t >= d
    np.testing.assert_allclose(
        rear[late], a * np.sin(2 * np.pi * fr * (t[late] - d) + ph), atol=1e-15
    )
    np.testing.assert_allclose(rear[~late], a * np.sin(ph), atol=1e-15)  # held first value
    assert src.duration_s is None
    # default: in phase
    f2, r2 = make_road_source("sine", frequency=2.0).sample(t)
    np.testing.assert_array_equal(f2, r2)


def test_time_chirp_source():
    src = make_road_source(
        "chirp", domain="time", f_start=0.5, f_end=5.0, sweep=10.0, method="log", amplitude=0.02
    )
    assert src.duration_s == pytest.approx(10.0)
    t = np.linspace(0, 10, 101)
    k = 10.0
    phase = 2 * np.pi * 0.5 * 10.0 / np.log(k) * (k ** (t / 10.0) - 1)
    np.testing.assert_allclose(src.sample(t)[0], 0.02 * np.sin(phase), atol=1e-11)


def test_table_source_interpolation_relative_time_and_hold():
    time = np.array([2.0, 2.5, 4.0])
    front = np.array([0.0, 0.1, -0.2])
    rear = np.array([1.0, 2.0, 3.0])
    src = TableSource(time, front, rear)
    assert src.duration_s == pytest.approx(2.0)
    f, r = src.sample(np.array([-1.0, 0.0, 0.25, 1.25, 2.0, 9.0]))
    np.testing.assert_allclose(f, [0.0, 0.0, 0.05, 0.1 + (-0.3) * 0.5, -0.2, -0.2], atol=1e-15)
    np.testing.assert_allclose(r, [1.0, 1.0, 1.5, 2.5, 3.0, 3.0], atol=1e-15)
    with pytest.raises(RoadConfigError, match="strictly increasing"):
        TableSource([0, 1, 1], [0, 0, 0], [0, 0, 0])


def test_sources_are_vectorized_over_any_shape_and_satisfy_protocol():
    sources = [
        make_road_source("bump", speed=10.0, wheelbase=4.0),
        make_road_source("sine", wavelength=5.0, speed=10.0, wheelbase=4.0),
        make_road_source("pothole", speed=5.0, wheelbase=1.0),
        make_road_source("step", speed=5.0, wheelbase=1.0),
        make_road_source("chirp", speed=5.0, wheelbase=1.0),
        make_road_source("table", time=[0, 1], front=[0, 1], rear=[1, 0]),
        make_road_source("iso8608", speed=5.0, wheelbase=1.0, length=200.0, n_min=0.05),
    ]
    t = np.linspace(0, 3, 12).reshape(3, 4)
    for src in sources:
        assert isinstance(src, RoadSource)
        f, r = src.sample(t)
        assert f.shape == r.shape == (3, 4)
        # Scalar-by-scalar equals vectorized.
        f1 = np.array([src.sample(np.array([v]))[0][0] for v in t.ravel()]).reshape(3, 4)
        np.testing.assert_array_equal(f, f1)


# ------------------------------------------------------------------ factory validation


@pytest.mark.parametrize(
    "kind, settings, fragment",
    [
        ("bump", dict(speed=0.0, wheelbase=4.0), "road.speed must be > 0"),
        ("bump", dict(speed=-3.0, wheelbase=4.0), "road.speed must be > 0"),
        ("bump", dict(wheelbase=4.0), "road.speed is required"),
        ("bump", dict(speed=10.0), "road.wheelbase is required"),
        ("bump", dict(speed=10.0, wheelbase=-1.0), "road.wheelbase must be >= 0"),
        ("bump", dict(speed="fast", wheelbase=4.0), "road.speed must be a number"),
        ("bump", dict(speed=float("nan"), wheelbase=4.0), "road.speed must be finite"),
        ("bump", dict(speed=10.0, wheelbase=4.0, length=0.0), "road.length must be > 0"),
        ("bump", dict(speed=10.0, wheelbase=4.0, hieght=0.1), "road.hieght is not a setting"),
        ("bump", dict(speed=10.0, wheelbase=4.0, duration=0.0), "road.duration must be > 0"),
        ("sine", dict(speed=10.0, wheelbase=4.0), "exactly one of road.wavelength"),
        (
            "sine",
            dict(wavelength=2.0, frequency=1.0, speed=10.0, wheelbase=4.0),
            "exactly one of road.wavelength",
        ),
        ("sine", dict(frequency=-1.0), "road.frequency must be > 0"),
        ("sine", dict(frequency=1.0, rear_delay=-0.1), "road.rear_delay must be >= 0"),
        ("chirp", dict(domain="time", method="cubic"), "road.method"),
        ("chirp", dict(domain="sky"), "road.domain"),
        ("chirp", dict(domain="time", method="log", f_start=0.0), "road.f_start"),
        ("iso8608", dict(speed=10.0, wheelbase=4.0, road_class="X"), "road.road_class"),
        ("iso8608", dict(speed=10.0, wheelbase=4.0, seed=-1), "road.seed"),
        ("iso8608", dict(speed=10.0, wheelbase=4.0, seed=1.5), "road.seed"),
        ("table", dict(time=[0, 1]), "road.front is required"),
        ("csv", dict(), "road.path is required"),
        ("csv", dict(path="road.npz"), "road.path"),
        ("gravel", dict(), "road.kind must be one of"),
    ],
)
def test_factory_errors_name_the_setting(kind, settings, fragment):
    with pytest.raises(RoadConfigError, match=fragment.replace(".", r"\.")) as info:
        make_road_source(kind, **settings)
    assert "\n" not in str(info.value)


def test_factory_non_strict_ignores_other_kinds_settings_and_none():
    src = make_road_source(
        "bump", strict=False, speed=10.0, wheelbase=4.0, wavelength=3.0, path=None
    )
    assert isinstance(src, SpatialSource)
    # None means "not set" even in strict mode.
    make_road_source("bump", speed=10.0, wheelbase=4.0, height=None)


def test_factory_duration_override_and_defaults():
    src = make_road_source("bump", speed=10.0, wheelbase=4.0, duration=3.0)
    assert src.duration_s == 3.0
    src = make_road_source("chirp", speed=10.0, wheelbase=4.0, sweep=100.0, start=0.0)
    assert src.duration_s == pytest.approx((100.0 + 4.0) / 10.0)


def test_factory_csv_profile_and_time_table(tmp_path):
    prof = tmp_path / "profile.csv"
    prof.write_text("# x,z profile\nx,z\n0,0\n1,0.01\n3,0\n")
    src = make_road_source("csv", path=str(prof), speed=2.0, wheelbase=1.0)
    assert isinstance(src, SpatialSource)
    f, r = src.sample(np.array([0.25, 1.0]))
    np.testing.assert_allclose(f, [0.005, 0.005], atol=1e-15)  # x = 0.5 and x = 2
    np.testing.assert_allclose(r, [0.0, 0.01], atol=1e-15)  # x = -0.5 (held) and x = 1
    table = tmp_path / "table.csv"
    table.write_text("time,front,rear\n0,0,0\n1,0.1,0.2\n")
    src = make_road_source("csv", path=str(table))
    assert isinstance(src, TableSource)
    np.testing.assert_allclose(src.sample(np.array([0.5])), [[0.05], [0.1]], atol=1e-15)


def test_solver_road_modules_import_no_ros_and_no_mcap():
    code = (
        "import sys, flexride_ros.solver.road, flexride_ros.solver.roadio\n"
        "bad = [m for m in sys.modules "
        "if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'mcap', 'mcap_ros2')]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


@pytest.mark.parametrize("length", [10.0, 2e5])
def test_iso_documented_length_range_works(length):
    """road.iso8608.length is documented [10, 2e5] m (dx 0.05 m, evaluated on a grid of
    dx / 8 for n_max 10 cycles/m: 2e5 m is 3.2e7 points, under MAX_ISO_SAMPLES): both ends
    work. Below 1/n_min = 100 m it was refused naming road.n_min, no node parameter. A road
    repeating after 10 m starts at its lowest harmonic 1/length."""
    src = make_road_source(
        "iso8608", speed=20.0, wheelbase=4.25, length=length, road_class="C", seed=1
    )
    p = src.profile
    assert p.period == pytest.approx(length, rel=1e-12)
    f, _ = src.sample(np.array([0.0, 0.5 * length / 20.0]))
    assert np.all(np.isfinite(f)) and p.z.std() > 1e-3
    spec = np.abs(np.fft.rfft(p.z))
    assert (
        spec[1] > 0 and spec[0] < 1e-6 * spec.max()
    )  # the lowest harmonic 1/length is there, no mean
