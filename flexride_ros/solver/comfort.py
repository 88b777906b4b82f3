"""Ride comfort per ISO 2631-1:1997: frequency weightings and vibration metrics.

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
Larson Davis HVM200 Reference Manual, Table 3.1 "Parameters and transfer functions of the frequency weightings
(source: ISO 8041)":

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

Metrics (ISO 2631-1 clause 6)
-----------------------------
With ``a_w(t)`` the weighted signal and ``T`` its duration:

* ``a_w``  weighted r.m.s.  ``sqrt(1/T int a_w^2 dt)``            (eq. 1)
* running r.m.s. (clause 6.3.1), integration time ``tau`` (1 s):
  - ``"linear"`` (default, eq. 3): ``sqrt(1/tau int_{t0-tau}^{t0} a_w^2 dt)``,
    a rectangular moving window of ``round(tau fs)`` samples; the signal is taken as
    zero before its start, so the first ``tau`` seconds ramp up like a meter.
  - ``"exponential"`` (eq. 2): ``sqrt(1/tau int_{-inf}^{t0} a_w^2 e^{(t-t0)/tau} dt)``,
    discretised exactly for a piecewise-constant ``a_w^2``:
    ``m[n] = alpha m[n-1] + (1 - alpha) a_w^2[n]``, ``alpha = exp(-1/(tau fs))``.
* ``MTVV`` maximum of the running r.m.s.                           (eq. 4)
* ``VDV``  ``(int a_w^4 dt)^(1/4)`` in m/s^1.75                      (eq. 5)
* crest factor ``max |a_w(t)| / a_w``                                (clause 6.2.1)

Integrals are rectangle sums with ``dt = 1 / fs``.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.signal

__all__ = [
    "WeightingParameters",
    "WEIGHTINGS",
    "weighting_names",
    "weighting_parameters",
    "weighting_response",
    "weighting_filter",
    "apply_weighting",
    "ComfortMetrics",
    "comfort_metrics",
    "running_rms",
    "RunningComfort",
    "EVALUATION_BAND_HZ",
    "WEIGHTING_TOLERANCE",
    "weighting_error",
    "min_rate_hz",
    "low_rate_reason",
]

_BUTTERWORTH_Q = 1.0 / math.sqrt(2.0)
RunningMode = Literal["linear", "exponential"]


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
    "Wk": WeightingParameters("Wk", 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91,
                              1.0, "vertical (z) acceleration", "m/s^2"),
    "Wd": WeightingParameters("Wd", 0.4, 100.0, 2.0, 2.0, 0.63, _INF, 1.0, _INF, 1.0,
                              1.0, "horizontal (x, y) acceleration", "m/s^2"),
    "We": WeightingParameters("We", 0.4, 100.0, 1.0, 1.0, 0.63, _INF, 1.0, _INF, 1.0,
                              1.0, "rotational (roll, pitch, yaw) acceleration", "rad/s^2"),
    "Wf": WeightingParameters("Wf", 0.08, 0.63, _INF, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80,
                              1.0, "vertical acceleration, motion sickness", "m/s^2"),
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


def _check_fs(fs_hz: float) -> float:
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
        h = h * (w5 / w6) ** 2 * (1.0 + s / (p.q5 * w5) + (s / w5) ** 2) / (
            1.0 + s / (p.q6 * w6) + (s / w6) ** 2)
    return complex(h) if h.ndim == 0 else h


# --------------------------------------------------------------------------- digital
def _bilinear_prewarped(zpk, f_warp_hz: float, fs: float):
    """Bilinear transform of an analog zpk, prewarped so ``f_warp_hz`` maps exactly."""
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
def _design(name: str, fs: float) -> np.ndarray:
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
    "Wk": (0.5, 80.0), "Wd": (0.5, 80.0), "We": (0.5, 80.0), "Wf": (0.1, 0.5)}
#: Largest relative magnitude error of the digital weighting over its band for a meterable rate.
WEIGHTING_TOLERANCE = 0.02
_ERROR_GRID_POINTS = 400      # log-spaced frequencies over the band for weighting_error


@functools.lru_cache(maxsize=256)
def _weighting_error(name: str, fs: float) -> float:
    lo, hi = EVALUATION_BAND_HZ[name]
    if fs / 2.0 <= hi:
        return math.inf
    try:
        sos = _design(name, fs)
    except ValueError:          # no design at this rate (Nyquist below a prewarp frequency)
        return math.inf
    f = np.geomspace(lo, hi, _ERROR_GRID_POINTS)
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=fs)
    return float(np.max(np.abs(np.abs(h) / np.abs(weighting_response(name, f)) - 1.0)))


def weighting_error(weighting: str, fs_hz: float) -> float:
    """Largest relative magnitude error ``| |H(f)| / |W(f)| - 1 |`` of the digital weighting
    at ``fs_hz`` against the analytical :func:`weighting_response`, over the weighting's
    :data:`EVALUATION_BAND_HZ` (400 log-spaced frequencies); ``inf`` when the band does not
    fit below the Nyquist frequency or no filter can be designed at that rate."""
    return _weighting_error(weighting_parameters(weighting).name, _check_fs(fs_hz))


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
    fs = _check_fs(fs_hz)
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
        why = (f"the digital {name} filter deviates up to {100.0 * err:.3g} % from the "
               f"standard's curve there (tolerance {100.0 * WEIGHTING_TOLERANCE:g} %)")
    return (f"sample rate {fs:g} Hz is too low for {name} comfort metrics: {band} and "
            f"{why}; {name} needs at least {_min_rate_hz(name):g} Hz")


def weighting_filter(weighting: str, fs_hz: float) -> np.ndarray:
    """Digital ISO 2631-1 weighting filter at sample rate ``fs_hz`` (Hz).

    Returns second-order sections, shape ``(n_sections, 6)``, for
    ``scipy.signal.sosfilt`` / ``sosfreqz``.  Design: see the module docstring
    (bilinear with prewarping for the high-pass and upward-step factors, impulse
    invariance for the roll-off); magnitude within 0.05 % of
    :func:`weighting_response` from 0.5 to 80 Hz at 1 kHz.
    """
    p = weighting_parameters(weighting)
    fs = _check_fs(fs_hz)
    return _design(p.name, fs).copy()


def _check_signal(accel, name: str = "accel") -> np.ndarray:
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
    x = _check_signal(accel)
    return scipy.signal.sosfilt(weighting_filter(weighting, fs_hz), x)


# --------------------------------------------------------------------------- metrics
@dataclass(frozen=True)
class ComfortMetrics:
    """ISO 2631-1 basic and additional evaluation values of one signal.

    Units: ``u`` is the input unit (m/s^2 for Wk/Wd/Wf, rad/s^2 for We).

    Attributes
    ----------
    weighting : weighting name, or ``None`` if the input was used unweighted.
    fs_hz : sample rate (Hz).
    duration_s : evaluated duration ``T`` (s) (after ``discard_s``).
    n_samples : number of evaluated samples.
    a_w : weighted r.m.s. (u).
    vdv : vibration dose value (u s^0.25, i.e. m/s^1.75).
    mtvv : maximum transient vibration value, max of the running r.m.s. (u).
    mtvv_time_s : time (s, from the start of the input) where the MTVV occurs.
    peak : max |a_w(t)| (u).
    crest_factor : ``peak / a_w`` (nan if ``a_w == 0``).
    mtvv_ratio : ``mtvv / a_w`` (ISO 2631-1 6.3.3: additional methods above 1.5).
    vdv_ratio : ``vdv / (a_w T^0.25)`` (ISO 2631-1 6.3.3: above 1.75).
    integration_s : running r.m.s. integration time (s).
    running : ``"linear"`` or ``"exponential"`` running r.m.s.
    """

    weighting: str | None
    fs_hz: float
    duration_s: float
    n_samples: int
    a_w: float
    vdv: float
    mtvv: float
    mtvv_time_s: float
    peak: float
    crest_factor: float
    mtvv_ratio: float
    vdv_ratio: float
    integration_s: float
    running: str

    def as_dict(self) -> dict[str, float]:
        """The four headline numbers, ``{"a_w", "vdv", "mtvv", "crest_factor"}``."""
        return {"a_w": self.a_w, "vdv": self.vdv, "mtvv": self.mtvv,
                "crest_factor": self.crest_factor}


def _check_running(running: str, integration_s: float) -> tuple[str, float]:
    if running not in ("linear", "exponential"):
        raise ValueError(f"running: expected 'linear' or 'exponential', got {running!r}")
    tau = float(integration_s)
    if not math.isfinite(tau) or tau <= 0.0:
        raise ValueError(f"integration_s: must be finite and > 0 s, got {integration_s!r}")
    return running, tau


def _window_samples(tau: float, fs: float) -> int:
    return max(1, int(round(tau * fs)))


def running_rms(a_w, fs_hz: float, integration_s: float = 1.0,
                running: RunningMode = "linear") -> np.ndarray:
    """Running r.m.s. (ISO 2631-1 6.3.1) of an already weighted signal, per sample (u).

    ``"linear"``: moving window of ``round(integration_s * fs_hz)`` samples, the signal
    being zero before its first sample.  ``"exponential"``: first-order smoothing of
    ``a_w^2`` with time constant ``integration_s``, starting from 0.
    """
    x = _check_signal(a_w, "a_w")
    fs = _check_fs(fs_hz)
    running, tau = _check_running(running, integration_s)
    sq = x * x
    if running == "linear":
        n = _window_samples(tau, fs)
        c = np.concatenate(([0.0], np.cumsum(sq)))
        lo = np.maximum(np.arange(1, x.size + 1) - n, 0)
        ms = (c[1:] - c[lo]) / n
    else:
        alpha = math.exp(-1.0 / (tau * fs))
        ms = scipy.signal.lfilter([1.0 - alpha], [1.0, -alpha], sq)
    return np.sqrt(np.maximum(ms, 0.0))


def _metrics_from(xw: np.ndarray, rr: np.ndarray, fs: float, weighting, tau, running,
                  offset: int) -> ComfortMetrics:
    n = xw.size
    t_total = n / fs
    a_w = math.sqrt(float(np.mean(xw * xw)))
    vdv = float(np.sum(xw**4) / fs) ** 0.25
    i_max = int(np.argmax(rr))
    peak = float(np.max(np.abs(xw)))
    crest = peak / a_w if a_w > 0.0 else math.nan
    mtvv = float(rr[i_max])
    return ComfortMetrics(
        weighting=weighting, fs_hz=fs, duration_s=t_total, n_samples=n, a_w=a_w, vdv=vdv,
        mtvv=mtvv, mtvv_time_s=(offset + i_max) / fs, peak=peak, crest_factor=crest,
        mtvv_ratio=mtvv / a_w if a_w > 0.0 else math.nan,
        vdv_ratio=vdv / (a_w * t_total**0.25) if a_w > 0.0 else math.nan,
        integration_s=tau, running=running)


def comfort_metrics(accel, fs_hz: float, weighting: str | None = "Wk", *,
                    integration_s: float = 1.0, running: RunningMode = "linear",
                    discard_s: float = 0.0) -> ComfortMetrics:
    """ISO 2631-1 comfort metrics of an acceleration time history.

    Parameters
    ----------
    accel : 1-D samples, m/s^2 (rad/s^2 for ``We``), uniformly sampled.
    fs_hz : sample rate (Hz), > 0.
    weighting : ``"Wk"``, ``"Wd"``, ``"We"``, ``"Wf"``, or ``None`` for a signal that is
        already weighted (metrics of ``accel`` itself).
    integration_s : running r.m.s. integration time ``tau`` (s); 1 s for MTVV.
    running : ``"linear"`` (default) or ``"exponential"`` running r.m.s.
    discard_s : the weighting filter runs over the whole input, but the first
        ``discard_s`` seconds (filter start-up transient) are left out of every metric;
        the running r.m.s. window is still fed with them.

    Returns
    -------
    ComfortMetrics (``a_w``, ``vdv``, ``mtvv``, ``crest_factor``, ...).

    Raises ValueError naming ``fs_hz`` when ``weighting`` cannot be metered at ``fs_hz``
    (:func:`low_rate_reason`: the band does not fit, or the filter misses the tolerance).
    """
    x = _check_signal(accel)
    fs = _check_fs(fs_hz)
    running, tau = _check_running(running, integration_s)
    name = None if weighting is None else weighting_parameters(weighting).name
    d = float(discard_s)
    if not math.isfinite(d) or d < 0.0:
        raise ValueError(f"discard_s: must be finite and >= 0 s, got {discard_s!r}")
    start = int(round(d * fs))
    if start >= x.size:
        raise ValueError(f"discard_s: {discard_s} s leaves no samples of the {x.size / fs} s signal")
    reason = None if name is None else low_rate_reason(name, fs)
    if reason is not None:
        raise ValueError(f"fs_hz: {reason}")
    xw = x if name is None else scipy.signal.sosfilt(_design(name, fs), x)
    rr = running_rms(xw, fs, tau, running)
    return _metrics_from(xw[start:], rr[start:], fs, name, tau, running, start)


# --------------------------------------------------------------------------- streaming
class RunningComfort:
    """Online ISO 2631-1 comfort meter, fed one sample or one block at a time.

    ``update(x)`` takes a float (per-sample path: a pure-Python direct-form II
    transposed loop over the precomputed sections, no numpy and no array allocation)
    or a 1-D block (``scipy.signal.sosfilt`` with carried ``zi`` state).  Both paths
    share one state, so they can be mixed; the result equals :func:`comfort_metrics`
    on the concatenated input (up to rounding).  Cost at 1 kHz (Wk): ~1.3 us per
    scalar sample; a block costs ~60-130 us plus ~0.1 us/sample (the 1 s window is
    copied), so use blocks for bulk data and scalars per simulation step.

    Current values (input unit ``u``): ``a_w``, ``vdv``, ``mtvv``, ``running_rms``,
    ``peak``, ``crest_factor``, ``weighted`` (last weighted sample); ``metrics()``
    returns a :class:`ComfortMetrics` snapshot.  Before the first evaluated sample
    (all discarded or none fed) the values are 0 and ``crest_factor`` nan.

    At a rate where ``weighting`` cannot be metered (:func:`low_rate_reason`) the meter is
    built disabled instead of failing: ``enabled`` is False, ``disabled_reason`` holds the
    one-line reason, one RuntimeWarning carries it, ``update`` still checks its input and
    counts samples, and every value is NaN (no number rather than a wrong one).
    """

    def __init__(self, fs_hz: float, weighting: str | None = "Wk", *,
                 integration_s: float = 1.0, running: RunningMode = "linear",
                 discard_s: float = 0.0) -> None:
        self.fs_hz = _check_fs(fs_hz)
        self.weighting = None if weighting is None else weighting_parameters(weighting).name
        self.running, self.integration_s = _check_running(running, integration_s)
        d = float(discard_s)
        if not math.isfinite(d) or d < 0.0:
            raise ValueError(f"discard_s: must be finite and >= 0 s, got {discard_s!r}")
        self.discard_samples = int(round(d * self.fs_hz))
        self.disabled_reason: str | None = (None if self.weighting is None
                                            else low_rate_reason(self.weighting, self.fs_hz))
        self.enabled = self.disabled_reason is None
        if not self.enabled:
            warnings.warn(f"comfort meter disabled: {self.disabled_reason}", RuntimeWarning,
                          stacklevel=2)
        self._sos = (None if self.weighting is None or not self.enabled
                     else _design(self.weighting, self.fs_hz))
        # Per-section coefficients as plain floats for the scalar path.
        self._coef: tuple[tuple[float, float, float, float, float], ...] = () if self._sos is None else tuple(
            (float(b0 / a0), float(b1 / a0), float(b2 / a0), float(a1 / a0), float(a2 / a0))
            for b0, b1, b2, a0, a1, a2 in self._sos)
        self._n_win = _window_samples(self.integration_s, self.fs_hz)
        self._alpha = math.exp(-1.0 / (self.integration_s * self.fs_hz))
        self.reset()

    def reset(self) -> None:
        """Forget all input (filter at rest, metrics zero)."""
        self._zi: list[list[float]] = [[0.0, 0.0] for _ in self._coef]
        self._ring: list[float] = [0.0] * self._n_win   # last a_w^2 values (linear mode)
        self._head = 0                                    # index of the oldest entry
        self._win_sum = 0.0
        self._since_resum = 0
        self._ms = 0.0                                    # exponential mean square
        self._n_seen = 0
        self._n_eval = 0
        self._sum2 = 0.0
        self._sum4 = 0.0
        self._peak = 0.0
        self._mtvv = 0.0
        self._mtvv_index = 0
        self._rr = 0.0
        self._last = 0.0

    # -- per-sample path -------------------------------------------------------------
    def _step(self, x: float) -> None:
        y = x
        zi = self._zi
        for i, (b0, b1, b2, a1, a2) in enumerate(self._coef):
            z = zi[i]
            out = b0 * y + z[0]
            z[0] = b1 * y - a1 * out + z[1]
            z[1] = b2 * y - a2 * out
            y = out
        sq = y * y
        if self.running == "linear":
            h = self._head
            self._win_sum += sq - self._ring[h]
            self._ring[h] = sq
            self._head = h + 1 if h + 1 < self._n_win else 0
            self._since_resum += 1
            if self._since_resum >= self._n_win:      # bound the running-sum drift
                self._win_sum = math.fsum(self._ring)
                self._since_resum = 0
            ms = self._win_sum / self._n_win
        else:
            ms = self._alpha * self._ms + (1.0 - self._alpha) * sq
            self._ms = ms
        rr = math.sqrt(ms) if ms > 0.0 else 0.0
        self._rr = rr
        self._last = y
        idx = self._n_seen
        self._n_seen = idx + 1
        if idx >= self.discard_samples:
            self._n_eval += 1
            self._sum2 += sq
            self._sum4 += sq * sq
            ay = abs(y)
            if ay > self._peak:
                self._peak = ay
            if rr > self._mtvv:
                self._mtvv = rr
                self._mtvv_index = idx

    # -- block path ------------------------------------------------------------------
    def _block(self, x: np.ndarray) -> None:
        if self._sos is None:
            y = x.copy()
        else:
            zi = np.array(self._zi, dtype=float)
            y, zf = scipy.signal.sosfilt(self._sos, x, zi=zi)
            self._zi = [[float(a), float(b)] for a, b in zf]
        sq = y * y
        n = x.size
        if self.running == "linear":
            nw = self._n_win
            h = self._head
            old = np.array(self._ring[h:] + self._ring[:h])           # oldest -> newest
            full = np.concatenate((old, sq))
            c = np.concatenate(([0.0], np.cumsum(full)))
            ms = (c[nw + 1:] - c[1:n + 1]) / nw                      # windows ending at each new sample
            tail = full[-nw:]
            self._ring = tail.tolist()
            self._head = 0
            self._win_sum = math.fsum(self._ring)
            self._since_resum = 0
        else:
            ms, zf = scipy.signal.lfilter([1.0 - self._alpha], [1.0, -self._alpha], sq,
                                          zi=[self._alpha * self._ms])
            self._ms = float(ms[-1])
        rr = np.sqrt(np.maximum(ms, 0.0))
        first = self._n_seen
        self._n_seen += n
        self._rr = float(rr[-1])
        self._last = float(y[-1])
        k0 = max(0, self.discard_samples - first)
        if k0 < n:
            ye, se, re = y[k0:], sq[k0:], rr[k0:]
            self._n_eval += ye.size
            self._sum2 += float(np.sum(se))
            self._sum4 += float(np.sum(se * se))
            self._peak = max(self._peak, float(np.max(np.abs(ye))))
            i = int(np.argmax(re))
            if re[i] > self._mtvv:
                self._mtvv = float(re[i])
                self._mtvv_index = first + k0 + i

    def update(self, x) -> float:
        """Feed one sample (float) or a 1-D block; returns the current running r.m.s."""
        if isinstance(x, float | int) and not isinstance(x, bool):
            xf = float(x)
            if not math.isfinite(xf):
                raise ValueError("x: sample must be finite")
            if not self.enabled:
                self._n_seen += 1
                return math.nan
            self._step(xf)
        else:
            arr = np.asarray(x, dtype=float)
            if arr.ndim == 0:
                return self.update(float(arr))
            arr = _check_signal(arr, "x")
            if not self.enabled:
                self._n_seen += arr.size
                return math.nan
            self._block(arr)
        return self._rr

    # -- current values --------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Samples fed so far (including discarded ones)."""
        return self._n_seen

    @property
    def duration_s(self) -> float:
        """Evaluated duration (s), i.e. after ``discard_s`` (0 while disabled)."""
        return self._n_eval / self.fs_hz

    def _value(self, v: float) -> float:
        return v if self.enabled else math.nan

    @property
    def a_w(self) -> float:
        """Weighted r.m.s. so far (u)."""
        return self._value(math.sqrt(self._sum2 / self._n_eval) if self._n_eval else 0.0)

    @property
    def vdv(self) -> float:
        """Vibration dose value so far (u s^0.25, m/s^1.75)."""
        return self._value((self._sum4 / self.fs_hz) ** 0.25)

    @property
    def mtvv(self) -> float:
        """Maximum of the running r.m.s. so far (u)."""
        return self._value(self._mtvv)

    @property
    def running_rms(self) -> float:
        """Current running r.m.s. (u)."""
        return self._value(self._rr)

    @property
    def weighted(self) -> float:
        """Last weighted sample a_w(t) (u)."""
        return self._value(self._last)

    @property
    def peak(self) -> float:
        """Max |a_w(t)| so far (u)."""
        return self._value(self._peak)

    @property
    def crest_factor(self) -> float:
        """``peak / a_w`` (nan while ``a_w == 0``)."""
        a = self.a_w
        return self._peak / a if a > 0.0 else math.nan

    def metrics(self) -> ComfortMetrics:
        """Snapshot of the current values as :class:`ComfortMetrics`."""
        a, t = self.a_w, self.duration_s
        nan = math.nan
        return ComfortMetrics(
            weighting=self.weighting, fs_hz=self.fs_hz, duration_s=t, n_samples=self._n_eval,
            a_w=a, vdv=self.vdv, mtvv=self.mtvv,
            mtvv_time_s=self._value(self._mtvv_index / self.fs_hz),
            peak=self.peak, crest_factor=self.crest_factor,
            mtvv_ratio=self._mtvv / a if a > 0.0 else nan,
            vdv_ratio=self.vdv / (a * t**0.25) if a > 0.0 else nan,
            integration_s=self.integration_s, running=self.running)
