"""ISO 2631-1:1997 frequency weightings: analytical curves and digital filters (ROS-free).

Weightings
----------
The frequency weightings are the analytical transfer functions of ISO 2631-1 Annex A
(restated with exact parameters in ISO 8041).  Each weighting is the
product of four factors in the Laplace variable ``s = j 2 pi f``::

    band-limiting high pass  Hh(s) = s^2 / (s^2 + w1 s / Q1 + w1^2)
    band-limiting low pass   Hl(s) = w2^2 / (s^2 + w2 s / Q2 + w2^2)
    a-v transition           Ht(s) = (1 + s / w3) / (1 + s / (Q4 w4) + s^2 / w4^2)
    upward step              Hs(s) = (w5 / w6)^2 (1 + s/(Q5 w5) + s^2/w5^2)
                                                  / (1 + s/(Q6 w6) + s^2/w6^2)
    W(s) = K Hh Hl Ht Hs,  wi = 2 pi fi,  Q1 = Q2 = 1/sqrt(2) (Butterworth)

An infinite ``f3`` drops the ``s / w3`` term, infinite ``f5 = f6`` makes ``Hs = 1``.
The parameters (Hz) are the exact values tabulated in ISO 8041, as reproduced in the
Larson Davis HVM200 Reference Manual, Table 3.1 "Parameters and transfer functions of the
frequency weightings (source: ISO 8041)":

    ====  =====  ===  ====  ====  ====  ======  ====  =====  ====  ===
    name  f1     f2   f3    f4    Q4    f5      Q5    f6     Q6    K
    ====  =====  ===  ====  ====  ====  ======  ====  =====  ====  ===
    Wk    0.4    100  12.5  12.5  0.63  2.37    0.91  3.35   0.91  1
    Wd    0.4    100  2     2     0.63  inf     -     inf    -     1
    We    0.4    100  1     1     0.63  inf     -     inf    -     1
    Wf    0.08   0.63 inf   0.25  0.86  0.0625  0.80  0.10   0.80  1
    ====  =====  ===  ====  ====  ====  ======  ====  =====  ====  ===

* ``Wk``: vertical (z) acceleration, seat surface / standing / recumbent (m/s^2).
* ``Wd``: horizontal (x, y) acceleration (m/s^2).
* ``We``: **rotational** acceleration (roll, pitch, yaw) in **rad/s^2**; the weighted
  value is then in rad/s^2.  For the half car it applies to the body pitch
  acceleration.  ISO 2631-1 multiplies rotational values by axis factors ``k`` in m/rad
  before combining them with translational ones; those factors are *not* applied here.
* ``Wf``: motion sickness, vertical acceleration (m/s^2), meaningful 0.1-0.5 Hz.

None of the ISO 2631-1 axis multiplying factors ``k`` (e.g. 1.4 for horizontal health
evaluation) are applied; ``K`` above is the weighting's own gain (1 for all four).

Digital filters
---------------
``weighting_filter(name, fs_hz)`` returns second-order sections designed with
``scipy.signal``:

* ``Hh`` and ``Hs``: bilinear transform (``scipy.signal.bilinear_zpk``) with the
  analog prototype prewarped at the section's own corner (``f1``, resp.
  ``sqrt(f5 f6)``).  These factors are flat (1) at high frequency, and at low frequency
  the bilinear warping error is ``(pi f / fs)^2 / 3`` (3e-5 at 3 Hz, 1 kHz), so they are
  essentially exact.
* ``Hl * Ht`` (the roll-off part): impulse invariance
  (``scipy.signal.cont2discrete(..., method="impulse")``).  A bilinear design of this
  part fails the 2 % goal near 80 Hz at 1 kHz (the frequency warping
  ``tan(pi f/fs)/(pi f/fs) - 1`` is 2.1 % at 80 Hz and the weightings fall as f^-1..f^-4
  there: 1.4 % error for Wk/Wd/We, 8.2 % for Wf).  Impulse invariance has no warping;
  its only error is aliasing, which is small because ``Hl Ht`` falls at least as
  ``f^-3`` above 100 Hz (aliased energy from ``fs - f`` is ~(f / (fs - f))^3).  At
  fs = 1 kHz the magnitude error of the whole weighting is < 0.05 % from 0.5 to 80 Hz
  (tested; < 2 % is the requirement).  The discrete zeros are taken from the
  Rosenbrock pencil of the discrete state-space model (numerically robust for poles
  close to z = 1) and the DC gain is matched to the state-space model.

Accuracy degrades when the band of interest approaches the Nyquist frequency; the
design exists for any ``fs_hz`` above twice the prewarp frequencies, but the 0.5-80 Hz
accuracy claim holds for ``fs_hz >= 1000``.

Low sample rates
----------------
ISO 2631-1 defines the weighted value over the weighting's frequency range
(:data:`EVALUATION_BAND_HZ`: 0.5-80 Hz for health, comfort and perception, Wk/Wd/We;
0.1-0.5 Hz for motion sickness, Wf).  A signal sampled at ``fs_hz`` carries nothing above
``fs_hz / 2``, and the digital weighting must follow the standard's curve over the whole
range, so :func:`weighting_error` measures the filter against :func:`weighting_response`
on that range and a rate is meterable only when the error is within
:data:`WEIGHTING_TOLERANCE` (2 %).  Below it (Wk: below about 413 Hz, see
:func:`min_rate_hz`) a value would leave out or misweight part of the band (the bending
modes sit in its upper part), so it would not be an ISO 2631-1 value:
:func:`comfort_metrics` refuses such a rate (ValueError naming ``fs_hz``), and
:class:`RunningComfort` is built *disabled* (values NaN, one RuntimeWarning naming the
rate and the reason) so that a node running at a low rate keeps running.

The metrics computed from the weighted signal are in :mod:`flexride_ros.solver.comfort`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "WeightingParameters",
    "WEIGHTINGS",
    "weighting_names",
    "weighting_parameters",
    "weighting_response",
    "weighting_filter",
    "apply_weighting",
    "EVALUATION_BAND_HZ",
    "WEIGHTING_TOLERANCE",
    "weighting_error",
    "min_rate_hz",
    "low_rate_reason",
    "check_rate_hz",
    "check_signal",
    "design_sos",
]

_BUTTERWORTH_Q = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class WeightingParameters:
    """Parameters of one ISO 2631-1 / ISO 8041 frequency weighting.

    Frequencies in Hz (``math.inf`` where a factor is absent), quality factors and the
    gain ``k`` dimensionless.  ``quantity`` names what the weighting applies to.
    """

    name: str
    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float
    q5: float
    f6: float
    q6: float
    k: float
    quantity: str
    unit: str
    q1: float = _BUTTERWORTH_Q
    q2: float = _BUTTERWORTH_Q


_INF = math.inf
# ISO 8041 parameter table (see the module docstring for the source).
WEIGHTINGS: dict[str, WeightingParameters] = {
    "Wk": WeightingParameters(
        "Wk",
        0.4,
        100.0,
        12.5,
        12.5,
        0.63,
        2.37,
        0.91,
        3.35,
        0.91,
        1.0,
        "vertical (z) acceleration",
        "m/s^2",
    ),
    "Wd": WeightingParameters(
        "Wd",
        0.4,
        100.0,
        2.0,
        2.0,
        0.63,
        _INF,
        1.0,
        _INF,
        1.0,
        1.0,
        "horizontal (x, y) acceleration",
        "m/s^2",
    ),
    "We": WeightingParameters(
        "We",
        0.4,
        100.0,
        1.0,
        1.0,
        0.63,
        _INF,
        1.0,
        _INF,
        1.0,
        1.0,
        "rotational (roll, pitch, yaw) acceleration",
        "rad/s^2",
    ),
    "Wf": WeightingParameters(
        "Wf",
        0.08,
        0.63,
        _INF,
        0.25,
        0.86,
        0.0625,
        0.80,
        0.10,
        0.80,
        1.0,
        "vertical acceleration, motion sickness",
        "m/s^2",
    ),
}


def weighting_names() -> tuple[str, ...]:
    """Names of the supported weightings (``"Wk"``, ``"Wd"``, ``"We"``, ``"Wf"``)."""
    return tuple(WEIGHTINGS)


def weighting_parameters(weighting: str) -> WeightingParameters:
    """Parameters of ``weighting`` (case-insensitive name, e.g. ``"Wk"`` or ``"wk"``).

    Raises ValueError naming the ``weighting`` parameter for an unknown name.
    """
    if isinstance(weighting, str):
        for key, value in WEIGHTINGS.items():
            if key.lower() == weighting.strip().lower():
                return value
    raise ValueError(
        f"weighting: unknown frequency weighting {weighting!r}; "
        f"expected one of {', '.join(WEIGHTINGS)}"
    )


def check_rate_hz(fs_hz: float) -> float:
    try:
        fs = float(fs_hz)
    except (TypeError, ValueError):
        raise ValueError(f"fs_hz: sample rate must be a positive number, got {fs_hz!r}") from None
    if not math.isfinite(fs) or fs <= 0.0:
        raise ValueError(f"fs_hz: sample rate must be finite and > 0 Hz, got {fs_hz!r}")
    return fs


# --------------------------------------------------------------------------- analog
def _w(f_hz: float) -> float:
    return 2.0 * math.pi * f_hz


def _analog_factors(p: WeightingParameters):
    """Analog zpk (rad/s) of the four factors: (hh, lowpass group hl*ht, hs or None)."""
    w1, w2, w4 = _w(p.f1), _w(p.f2), _w(p.f4)
    hh = (np.array([0.0, 0.0]), np.roots([1.0, w1 / p.q1, w1 * w1]), 1.0)
    lp_poles = np.r_[np.roots([1.0, w2 / p.q2, w2 * w2]), np.roots([1.0, w4 / p.q4, w4 * w4])]
    if math.isinf(p.f3):
        # Ht = w4^2 / (s^2 + w4 s/Q4 + w4^2)
        lp = (np.array([]), lp_poles, w2 * w2 * w4 * w4)
    else:
        # Ht = (w4^2 / w3) (s + w3) / (s^2 + w4 s/Q4 + w4^2)
        w3 = _w(p.f3)
        lp = (np.array([-w3]), lp_poles, w2 * w2 * w4 * w4 / w3)
    hs = None
    if not (math.isinf(p.f5) and math.isinf(p.f6)):
        w5, w6 = _w(p.f5), _w(p.f6)
        # Hs = (s^2 + w5 s/Q5 + w5^2) / (s^2 + w6 s/Q6 + w6^2): gain (w5/w6)^2 at DC, 1 at inf
        hs = (np.roots([1.0, w5 / p.q5, w5 * w5]), np.roots([1.0, w6 / p.q6, w6 * w6]), 1.0)
    return hh, lp, hs


def weighting_response(weighting: str, f_hz: float | Sequence[float] | np.ndarray):
    """Analytical complex frequency response ``W(j 2 pi f)`` of an ISO 2631-1 weighting.

    Parameters
    ----------
    weighting : ``"Wk"``, ``"Wd"``, ``"We"`` or ``"Wf"``.
    f_hz : frequency or array of frequencies in Hz.

    Returns
    -------
    complex (for a scalar ``f_hz``) or complex ndarray of the same shape; dimensionless
    (weighted acceleration per unit acceleration, or per rad/s^2 for ``We``).
    """
    p = weighting_parameters(weighting)
    f = np.asarray(f_hz, dtype=float)
    if not np.all(np.isfinite(f)):
        raise ValueError("f_hz: frequencies must be finite")
    s = 1j * 2.0 * np.pi * f
    w1, w2, w4 = _w(p.f1), _w(p.f2), _w(p.f4)
    h = p.k * s**2 / (s**2 + s * w1 / p.q1 + w1**2)
    h = h * w2**2 / (s**2 + s * w2 / p.q2 + w2**2)
    num_t = 1.0 if math.isinf(p.f3) else 1.0 + s / _w(p.f3)
    h = h * num_t / (1.0 + s / (p.q4 * w4) + (s / w4) ** 2)
    if not (math.isinf(p.f5) and math.isinf(p.f6)):
        w5, w6 = _w(p.f5), _w(p.f6)
        h = (
            h
            * (w5 / w6) ** 2
            * (1.0 + s / (p.q5 * w5) + (s / w5) ** 2)
            / (1.0 + s / (p.q6 * w6) + (s / w6) ** 2)
        )
    return complex(h) if h.ndim == 0 else h


# --------------------------------------------------------------------------- digital
def _bilinear_prewarped(zpk, f_warp_hz: float, fs: float):
    """Bilinear transform of an analog zpk, prewarped so ``f_warp_hz`` maps exactly."""
    import scipy.signal

    z, p, k = zpk
    if f_warp_hz >= fs / 2.0:
        raise ValueError(
            f"fs_hz: sample rate {fs} Hz is too low; the Nyquist frequency must exceed "
            f"{f_warp_hz:g} Hz for this weighting"
        )
    # Scaling s -> a s of the prototype: analog frequency 2 pi f_warp lands where the
    # bilinear map sends the digital frequency f_warp.
    a = 2.0 * fs * math.tan(math.pi * f_warp_hz / fs) / _w(f_warp_hz)
    z = np.asarray(z, dtype=complex) * a
    p = np.asarray(p, dtype=complex) * a
    k = k * a ** (len(p) - len(z))
    return scipy.signal.bilinear_zpk(z, p, k, fs)


def _impulse_invariant(zpk, fs: float):
    """Impulse-invariant discretisation (h_d[n] = T h(nT)) of a strictly proper zpk."""
    import scipy.linalg
    import scipy.signal

    z, p, k = zpk
    a, b, c, d = scipy.signal.zpk2ss(z, p, k)
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, c, d), 1.0 / fs, method="impulse")
    n = ad.shape[0]
    # Transmission zeros: finite generalised eigenvalues of the Rosenbrock pencil.
    pencil_a = np.block([[ad, bd], [cd, dd]])
    pencil_b = np.zeros_like(pencil_a)
    pencil_b[:n, :n] = np.eye(n)
    ev = scipy.linalg.eigvals(pencil_a, pencil_b)
    zd = ev[np.isfinite(ev)]
    zd = np.where(np.abs(zd.imag) < 1e-12 * np.maximum(1.0, np.abs(zd)), zd.real, zd)
    pd = np.exp(np.asarray(p, dtype=complex) / fs)
    # Gain: match the state-space DC gain C (I - Ad)^-1 Bd + Dd.
    dc = (cd @ np.linalg.solve(np.eye(n) - ad, bd) + dd).item()
    kd = float(np.real(dc * np.prod(1.0 - pd) / np.prod(1.0 - zd)))
    return zd, pd, kd


@functools.lru_cache(maxsize=64)
def design_sos(name: str, fs: float) -> np.ndarray:
    import scipy.signal

    p = WEIGHTINGS[name]
    hh, lp, hs = _analog_factors(p)
    sections = [scipy.signal.zpk2sos(*_bilinear_prewarped(hh, p.f1, fs))]
    if hs is not None:
        sections.append(scipy.signal.zpk2sos(*_bilinear_prewarped(hs, math.sqrt(p.f5 * p.f6), fs)))
    sections.append(scipy.signal.zpk2sos(*_impulse_invariant(lp, fs)))
    sos = np.vstack(sections)
    sos[0, :3] *= p.k
    return sos  # cached: callers must not modify it (weighting_filter returns a copy)


#: ISO 2631-1 frequency range (Hz) over which each weighting's value is defined: 0.5-80 Hz
#: for health, comfort and perception (Wk, Wd, We), 0.1-0.5 Hz for motion sickness (Wf).
EVALUATION_BAND_HZ: dict[str, tuple[float, float]] = {
    "Wk": (0.5, 80.0),
    "Wd": (0.5, 80.0),
    "We": (0.5, 80.0),
    "Wf": (0.1, 0.5),
}
#: Largest relative magnitude error of the digital weighting over its band for a meterable rate.
WEIGHTING_TOLERANCE = 0.02
_ERROR_GRID_POINTS = 400  # log-spaced frequencies over the band for weighting_error


@functools.lru_cache(maxsize=256)
def _weighting_error(name: str, fs: float) -> float:
    import scipy.signal

    lo, hi = EVALUATION_BAND_HZ[name]
    if fs / 2.0 <= hi:
        return math.inf
    try:
        sos = design_sos(name, fs)
    except ValueError:  # no design at this rate (Nyquist below a prewarp frequency)
        return math.inf
    f = np.geomspace(lo, hi, _ERROR_GRID_POINTS)
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=fs)
    return float(np.max(np.abs(np.abs(h) / np.abs(weighting_response(name, f)) - 1.0)))


def weighting_error(weighting: str, fs_hz: float) -> float:
    """Largest relative magnitude error ``| |H(f)| / |W(f)| - 1 |`` of the digital weighting
    at ``fs_hz`` against the analytical :func:`weighting_response`, over the weighting's
    :data:`EVALUATION_BAND_HZ` (400 log-spaced frequencies); ``inf`` when the band does not
    fit below the Nyquist frequency or no filter can be designed at that rate."""
    return _weighting_error(weighting_parameters(weighting).name, check_rate_hz(fs_hz))


@functools.lru_cache(maxsize=8)
def _min_rate_hz(name: str) -> float:
    # bisection on whole hertz between a failing and a passing rate (the error falls
    # with the rate above the band's top: aliasing ~ (f / (fs - f))^3)
    lo, hi = 2.0 * EVALUATION_BAND_HZ[name][1], 1.0e5
    while hi - lo > 1.0:
        mid = math.floor((lo + hi) / 2.0)
        if _weighting_error(name, float(mid)) <= WEIGHTING_TOLERANCE:
            hi = float(mid)
        else:
            lo = float(mid)
    return hi


def min_rate_hz(weighting: str) -> float:
    """Lowest whole-hertz sample rate at which ``weighting`` is within
    :data:`WEIGHTING_TOLERANCE` over its band (Wk about 413 Hz, Wf about 3 Hz)."""
    return _min_rate_hz(weighting_parameters(weighting).name)


def low_rate_reason(weighting: str, fs_hz: float) -> str | None:
    """Why ``weighting`` cannot be metered at ``fs_hz`` (one line naming the rate and the
    lowest rate that works), or None when it can (see "Low sample rates" in the module
    docstring)."""
    name = weighting_parameters(weighting).name
    fs = check_rate_hz(fs_hz)
    err = _weighting_error(name, fs)
    if err <= WEIGHTING_TOLERANCE:
        return None
    lo, hi = EVALUATION_BAND_HZ[name]
    band = f"ISO 2631-1 defines {name} over {lo:g}-{hi:g} Hz"
    if fs / 2.0 <= lo:
        why = f"all of it lies above the Nyquist frequency {fs / 2.0:g} Hz"
    elif fs / 2.0 <= hi:
        why = f"the part above the Nyquist frequency {fs / 2.0:g} Hz is lost"
    elif math.isinf(err):
        why = f"no {name} filter can be designed at this rate"
    else:
        why = (
            f"the digital {name} filter deviates up to {100.0 * err:.3g} % from the "
            f"standard's curve there (tolerance {100.0 * WEIGHTING_TOLERANCE:g} %)"
        )
    return (
        f"sample rate {fs:g} Hz is too low for {name} comfort metrics: {band} and "
        f"{why}; {name} needs at least {_min_rate_hz(name):g} Hz"
    )


def weighting_filter(weighting: str, fs_hz: float) -> np.ndarray:
    """Digital ISO 2631-1 weighting filter at sample rate ``fs_hz`` (Hz).

    Returns second-order sections, shape ``(n_sections, 6)``, for
    ``scipy.signal.sosfilt`` / ``sosfreqz``.  Design: see the module docstring
    (bilinear with prewarping for the high-pass and upward-step factors, impulse
    invariance for the roll-off); magnitude within 0.05 % of
    :func:`weighting_response` from 0.5 to 80 Hz at 1 kHz.
    """
    p = weighting_parameters(weighting)
    fs = check_rate_hz(fs_hz)
    return design_sos(p.name, fs).copy()


def check_signal(accel, name: str = "accel") -> np.ndarray:
    x = np.asarray(accel, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array of samples, got shape {x.shape}")
    if x.size == 0:
        raise ValueError(f"{name}: empty signal")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: samples must be finite (no NaN / inf)")
    return x


def apply_weighting(accel, fs_hz: float, weighting: str) -> np.ndarray:
    """Weighted signal ``a_w(t)`` (same unit as ``accel``), filter starting at rest."""
    import scipy.signal

    x = check_signal(accel)
    return scipy.signal.sosfilt(weighting_filter(weighting, fs_hz), x)
