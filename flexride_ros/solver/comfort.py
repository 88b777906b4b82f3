"""Ride comfort per ISO 2631-1:1997: the vibration metrics of a weighted acceleration.

The frequency weightings (Wk, Wd, We, Wf), their digital filters and the lowest meterable
sample rate are in :mod:`flexride_ros.solver.weighting` (re-exported here).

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

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .weighting import (
    EVALUATION_BAND_HZ,
    WEIGHTING_TOLERANCE,
    WEIGHTINGS,
    WeightingParameters,
    apply_weighting,
    check_rate_hz,
    check_signal,
    design_sos,
    low_rate_reason,
    min_rate_hz,
    weighting_error,
    weighting_filter,
    weighting_names,
    weighting_parameters,
    weighting_response,
)

__all__ = [
    "ComfortMetrics",
    "comfort_metrics",
    "running_rms",
    "RunningComfort",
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
]

RunningMode = Literal["linear", "exponential"]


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
        return {
            "a_w": self.a_w,
            "vdv": self.vdv,
            "mtvv": self.mtvv,
            "crest_factor": self.crest_factor,
        }


def _check_running(running: str, integration_s: float) -> tuple[str, float]:
    if running not in ("linear", "exponential"):
        raise ValueError(f"running: expected 'linear' or 'exponential', got {running!r}")
    tau = float(integration_s)
    if not math.isfinite(tau) or tau <= 0.0:
        raise ValueError(f"integration_s: must be finite and > 0 s, got {integration_s!r}")
    return running, tau


def _window_samples(tau: float, fs: float) -> int:
    return max(1, int(round(tau * fs)))


def running_rms(
    a_w, fs_hz: float, integration_s: float = 1.0, running: RunningMode = "linear"
) -> np.ndarray:
    """Running r.m.s. (ISO 2631-1 6.3.1) of an already weighted signal, per sample (u).

    ``"linear"``: moving window of ``round(integration_s * fs_hz)`` samples, the signal
    being zero before its first sample.  ``"exponential"``: first-order smoothing of
    ``a_w^2`` with time constant ``integration_s``, starting from 0.
    """
    import scipy.signal

    x = check_signal(a_w, "a_w")
    fs = check_rate_hz(fs_hz)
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


def _metrics_from(
    xw: np.ndarray, rr: np.ndarray, fs: float, weighting, tau, running, offset: int
) -> ComfortMetrics:
    n = xw.size
    t_total = n / fs
    a_w = math.sqrt(float(np.mean(xw * xw)))
    vdv = float(np.sum(xw**4) / fs) ** 0.25
    i_max = int(np.argmax(rr))
    peak = float(np.max(np.abs(xw)))
    crest = peak / a_w if a_w > 0.0 else math.nan
    mtvv = float(rr[i_max])
    return ComfortMetrics(
        weighting=weighting,
        fs_hz=fs,
        duration_s=t_total,
        n_samples=n,
        a_w=a_w,
        vdv=vdv,
        mtvv=mtvv,
        mtvv_time_s=(offset + i_max) / fs,
        peak=peak,
        crest_factor=crest,
        mtvv_ratio=mtvv / a_w if a_w > 0.0 else math.nan,
        vdv_ratio=vdv / (a_w * t_total**0.25) if a_w > 0.0 else math.nan,
        integration_s=tau,
        running=running,
    )


def comfort_metrics(
    accel,
    fs_hz: float,
    weighting: str | None = "Wk",
    *,
    integration_s: float = 1.0,
    running: RunningMode = "linear",
    discard_s: float = 0.0,
) -> ComfortMetrics:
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
    import scipy.signal

    x = check_signal(accel)
    fs = check_rate_hz(fs_hz)
    running, tau = _check_running(running, integration_s)
    name = None if weighting is None else weighting_parameters(weighting).name
    d = float(discard_s)
    if not math.isfinite(d) or d < 0.0:
        raise ValueError(f"discard_s: must be finite and >= 0 s, got {discard_s!r}")
    start = int(round(d * fs))
    if start >= x.size:
        raise ValueError(
            f"discard_s: {discard_s} s leaves no samples of the {x.size / fs} s signal"
        )
    reason = None if name is None else low_rate_reason(name, fs)
    if reason is not None:
        raise ValueError(f"fs_hz: {reason}")
    xw = x if name is None else scipy.signal.sosfilt(design_sos(name, fs), x)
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

    @classmethod
    def if_meterable(
        cls, fs_hz: float, weighting: str = "Wk", **kwargs
    ) -> "RunningComfort | None":
        """A meter at ``fs_hz``, or None (silently) where the rate is too low for ``weighting``
        (:func:`~flexride_ros.solver.weighting.low_rate_reason`): for viewers that leave the
        comfort series out rather than show non-values."""
        if low_rate_reason(weighting_parameters(weighting).name, check_rate_hz(fs_hz)) is not None:
            return None
        return cls(fs_hz, weighting, **kwargs)

    def __init__(
        self,
        fs_hz: float,
        weighting: str | None = "Wk",
        *,
        integration_s: float = 1.0,
        running: RunningMode = "linear",
        discard_s: float = 0.0,
    ) -> None:
        self.fs_hz = check_rate_hz(fs_hz)
        self.weighting = None if weighting is None else weighting_parameters(weighting).name
        self.running, self.integration_s = _check_running(running, integration_s)
        d = float(discard_s)
        if not math.isfinite(d) or d < 0.0:
            raise ValueError(f"discard_s: must be finite and >= 0 s, got {discard_s!r}")
        self.discard_samples = int(round(d * self.fs_hz))
        self.disabled_reason: str | None = (
            None if self.weighting is None else low_rate_reason(self.weighting, self.fs_hz)
        )
        self.enabled = self.disabled_reason is None
        if not self.enabled:
            warnings.warn(
                f"comfort meter disabled: {self.disabled_reason}", RuntimeWarning, stacklevel=2
            )
        self._sos = (
            None
            if self.weighting is None or not self.enabled
            else design_sos(self.weighting, self.fs_hz)
        )
        # Per-section coefficients as plain floats for the scalar path.
        self._coef: tuple[tuple[float, float, float, float, float], ...] = (
            ()
            if self._sos is None
            else tuple(
                (float(b0 / a0), float(b1 / a0), float(b2 / a0), float(a1 / a0), float(a2 / a0))
                for b0, b1, b2, a0, a1, a2 in self._sos
            )
        )
        self._n_win = _window_samples(self.integration_s, self.fs_hz)
        self._alpha = math.exp(-1.0 / (self.integration_s * self.fs_hz))
        self.reset()

    def reset(self) -> None:
        """Forget all input (filter at rest, metrics zero)."""
        self._zi: list[list[float]] = [[0.0, 0.0] for _ in self._coef]
        self._ring: list[float] = [0.0] * self._n_win  # last a_w^2 values (linear mode)
        self._head = 0  # index of the oldest entry
        self._win_sum = 0.0
        self._since_resum = 0
        self._ms = 0.0  # exponential mean square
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
            if self._since_resum >= self._n_win:  # bound the running-sum drift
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
        import scipy.signal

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
            old = np.array(self._ring[h:] + self._ring[:h])  # oldest -> newest
            full = np.concatenate((old, sq))
            c = np.concatenate(([0.0], np.cumsum(full)))
            ms = (c[nw + 1 :] - c[1 : n + 1]) / nw  # windows ending at each new sample
            tail = full[-nw:]
            self._ring = tail.tolist()
            self._head = 0
            self._win_sum = math.fsum(self._ring)
            self._since_resum = 0
        else:
            ms, zf = scipy.signal.lfilter(
                [1.0 - self._alpha], [1.0, -self._alpha], sq, zi=[self._alpha * self._ms]
            )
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
            arr = check_signal(arr, "x")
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
            weighting=self.weighting,
            fs_hz=self.fs_hz,
            duration_s=t,
            n_samples=self._n_eval,
            a_w=a,
            vdv=self.vdv,
            mtvv=self.mtvv,
            mtvv_time_s=self._value(self._mtvv_index / self.fs_hz),
            peak=self.peak,
            crest_factor=self.crest_factor,
            mtvv_ratio=self._mtvv / a if a > 0.0 else nan,
            vdv_ratio=self.vdv / (a * t**0.25) if a > 0.0 else nan,
            integration_s=self.integration_s,
            running=self.running,
        )
