"""The ISO 8608 road without end (solver/iso8608_stream.py) against ISO 8608 and itself.

Independent computations: the ISO integral over each octave by ``scipy.integrate.quad``; the
filter's response by ``scipy.signal.freqz`` of its taps; the PSD of generated samples by a
periodogram here. For Gaussian noise the periodogram bins are independent exponential
variables, so the mean over the K bins of a band has a relative standard deviation of
1 / sqrt(K): each statistical check allows 3.5 of those plus the design tolerance, and first
checks that this bound is below the 3 % the road must meet (the seeds are fixed: a check
that passes always passes).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from flexride_ros.solver.iso8608_stream import DESIGN_TOLERANCE, Iso8608Stream
from flexride_ros.solver.road import make_road_source
from flexride_ros.solver.road_profiles import ISO8608_GD0

TOLERANCE = 0.03


def iso(lo: float, hi: float, cls: str = "C") -> float:
    return scipy.integrate.quad(lambda n: ISO8608_GD0[cls] * (n / 0.1) ** -2, lo, hi)[0]


def octaves(lo: float, top: float):
    while lo < top * (1 - 1e-12):
        yield lo, min(2 * lo, top)
        lo *= 2


def band_ratios(y, spacing, lo, top, cls="C", gain=None):
    """(lo, hi, measured / ISO, 1 / sqrt(K)) per octave of a sampled road (``spacing`` in m
    between samples): the one-sided periodogram summed over the octave's bins, against the
    ISO integral (weighted by ``gain(n)``, the power response of a filter applied first)."""
    n = np.fft.rfftfreq(y.size, d=spacing)
    power = 2 * np.abs(np.fft.rfft(y)) ** 2 / y.size**2  # mean square per bin
    g = (lambda v: 1.0) if gain is None else gain
    for a, b in octaves(lo, top):
        band = (n >= a) & (n < b)
        k = int(band.sum())
        ref = scipy.integrate.quad(lambda v: g(v) * ISO8608_GD0[cls] * (v / 0.1) ** -2, a, b)[0]
        yield a, b, power[band].sum() / ref, 1 / math.sqrt(k)


def test_design_psd_is_iso_in_every_octave_of_the_band():
    cls = "C"
    road = Iso8608Stream(cls, seed=0)
    for a, b in octaves(0.01, 10.0):
        n = np.geomspace(a, b, 40)
        _, H = scipy.signal.freqz(road.taps, worN=2 * np.pi * n * road.dx)
        design = 2 * road.dx * np.abs(H) ** 2
        ratio = scipy.integrate.trapezoid(design, n) / iso(a, b, cls)
        assert ratio == pytest.approx(1.0, abs=DESIGN_TOLERANCE), (a, b)
        np.testing.assert_allclose(road.design_psd(n[::10]), design[::10], rtol=1e-9)
    # the other classes: the same filter scaled by sqrt(Gd(n0)) (their PSDs are the same shape)
    for other in "AH":
        scale = math.sqrt(ISO8608_GD0[other] / ISO8608_GD0[cls])
        np.testing.assert_allclose(Iso8608Stream(other).taps, scale * road.taps, rtol=1e-12)
    # and nothing outside the band: the content below n_min and above n_max is small
    n_out = np.array([0.002, 0.004, 13.0, 20.0])
    _, H = scipy.signal.freqz(road.taps, worN=2 * np.pi * n_out * road.dx)
    assert np.all(2 * road.dx * np.abs(H) ** 2 < 0.05 * ISO8608_GD0[cls] * (n_out / 0.1) ** -2)


def test_generated_road_follows_iso_from_0_8_c_per_m_to_the_top():
    road = Iso8608Stream("C", seed=7)
    z = road.grid(-5 * road.block, 40 * road.block)  # 65 km, across block 0
    for a, b, ratio, sigma in band_ratios(z, road.dx, 0.8, 10.0):
        bound = DESIGN_TOLERANCE + 3.5 * sigma
        assert bound < TOLERANCE, (a, b, sigma)
        assert ratio == pytest.approx(1.0, abs=bound), (a, b, ratio, sigma)


@pytest.mark.slow
def test_generated_road_follows_iso_from_0_05_c_per_m():
    # octaves 0.05-0.8 c/m over 600 km, as means of 32 grid samples (a box of 0.2 m: its
    # power response sinc^2(0.2 n) is in the reference; it also removes what would fold)
    road = Iso8608Stream("C", seed=8)
    m = 32
    parts = [
        road.grid(b * road.block, road.block).reshape(-1, m).mean(axis=1) for b in range(-180, 190)
    ]
    z = np.concatenate(parts)
    box = m * road.dx
    for a, b, ratio, sigma in band_ratios(z, box, 0.05, 0.8, gain=lambda v: np.sinc(v * box) ** 2):
        bound = DESIGN_TOLERANCE + 0.001 + 3.5 * sigma
        assert bound < TOLERANCE, (a, b, sigma)
        assert ratio == pytest.approx(1.0, abs=bound), (a, b, ratio, sigma)


@pytest.mark.parametrize("speed, rate", [(10.0, 1000.0), (25.0, 4000.0)])
def test_the_road_at_the_step_rate_follows_iso(speed, rate):
    """Front and rear samples at each step of a vehicle (positions off the grid: linear
    interpolation keeps >= 98.7 % at the band's top), octaves from 0.8 c/m up to 10 c/m (the
    lower ones: the slow test on the grid)."""
    src = make_road_source("iso8608", road_class="C", seed=9, speed=speed, wheelbase=3.1)
    assert src.duration_s is None
    t = np.arange(int(60_000.0 / speed * rate)) / rate  # 60 km
    front, rear = src.sample(t)
    for y in (front, rear):
        for a, b, ratio, sigma in band_ratios(y, speed / rate, 0.8, 10.0):
            bound = DESIGN_TOLERANCE + 0.013 * (b >= 6.4) + 3.5 * sigma
            assert bound < TOLERANCE, (a, b, sigma)
            assert ratio == pytest.approx(1.0, abs=bound), (a, b, ratio, sigma)


def test_same_road_whatever_the_requests_and_no_period():
    a = Iso8608Stream("C", seed=3)
    b = Iso8608Stream("C", seed=3)
    x = np.linspace(-120.0, 9000.0, 300_001)
    whole = a(x)
    pieces = np.concatenate([b(c) for c in np.array_split(x[::-1], 41)])[::-1]
    np.testing.assert_array_equal(whole, pieces)  # any order, any size
    np.testing.assert_array_equal(a(x[:1000]), Iso8608Stream("C", seed=3)(x[:1000]))
    other = Iso8608Stream("C", seed=4)(x)
    assert abs(np.corrcoef(whole, other)[0, 1]) < 0.2
    # no period: far along the road it is uncorrelated with its start at every block shift
    z0 = a.grid(0, a.block)
    for shift in (1, 2, 7, 1000):
        z1 = a.grid(shift * a.block, a.block)
        assert abs(np.corrcoef(z0, z1)[0, 1]) < 0.2, shift
    # the grid samples are the profile at the grid positions
    i = np.arange(-3, 5000, 97)
    np.testing.assert_allclose(a(i * a.dx), a.grid(-3, 5003)[i + 3], rtol=0, atol=1e-15)


def test_bad_settings_name_the_setting():
    for kwargs, word in [
        (dict(road_class="Z"), "road.road_class"),
        (dict(n_min=2.0, n_max=1.0), "road.n_min"),
        (dict(n_min=1e-7), "road.n_min"),
        (dict(seed=-1), "road.seed"),
    ]:
        with pytest.raises(ValueError, match=word.replace(".", r"\.")):
            Iso8608Stream(**kwargs)


def test_a_rate_that_cannot_carry_the_band_is_named():
    from flexride_ros.solver.road import band_note

    for length in (None, 2000.0):
        extra = {} if length is None else {"length": length}
        src = make_road_source("iso8608", speed=40.0, wheelbase=3.0, **extra)
        assert band_note(src, 1000.0) is None  # 400 Hz < 500 Hz
        note = band_note(src, 500.0)  # 400 Hz >= 250 Hz
        assert "400 Hz" in note and "250 Hz" in note and "road.n_max to 6.25" in note
    assert band_note(make_road_source("bump", speed=40.0, wheelbase=3.0), 10.0) is None
