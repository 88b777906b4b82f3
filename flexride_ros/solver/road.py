"""Road inputs: spatial profiles z(x), time signals, and time-domain road sources.

Conventions (SI units):

* A *profile* is a function of one independent variable ``s`` returning the road
  elevation in m (up positive). For a spatial profile ``s = x`` is the distance
  along the road in m; the same classes serve as time signals with ``s = t`` in s
  (then "wavelength" / "period" is in s and frequencies are in Hz).
* Every profile is defined on ``[s_start, s_end]`` (either may be infinite).
  Outside it the value is **held**: ``z(s) = z(s_start)`` for ``s < s_start``
  and ``z(s) = z(s_end)`` for ``s > s_end``. Periodic profiles (ISO 8608 road)
  wrap instead.
* A :class:`RoadSource` maps simulation time t (s, the run starts at t = 0) to
  ``(front, rear)`` road elevations (m) under the front and rear springs.
  A spatial profile driven at speed V puts the front wheel at ``x = x0 + V t``;
  the rear input is exactly the front input delayed by ``wheelbase / V``:
  ``rear(t) = front(t - wheelbase / V)``. At t = 0 the rear therefore sits at
  ``x0 - wheelbase``; if that is before the profile starts the first value is
  held (for the periodic ISO road it is the wrapped road instead).

ISO 8608 random road
--------------------
Displacement PSD in the **spatial-frequency form** (n in cycles/m, n0 = 0.1
cycles/m), not the angular form (Omega in rad/m, Omega0 = 1 rad/m):
``Gd(n) = Gd(n0) (n / n0)^-2`` (waviness w = 2), one-sided, in m^3 =
m^2 / (cycles/m). Gd(n0) is the class's **geometric mean** (A: 16e-6 ...
H: 262144e-6 m^3), not a class bound. The road is a seeded sum of harmonics
at the FFT frequencies ``n_k = k / length`` inside ``[n_min, n_max]`` (k >= 1: a
road shorter than ``1 / n_min`` starts at its lowest harmonic ``1 / length``) with
deterministic amplitudes ``sqrt(2 Gd(n_k) dn)`` and uniform random phases from
``numpy.random.default_rng(seed)``, synthesized by an inverse real FFT on the
grid ``x = j dx``. The result is exactly periodic with period ``length``; a
source built from it wraps periodically, so its duration is unbounded.

This module is part of the pure solver package and never imports ROS.
"""
from __future__ import annotations

import math
import os
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np
import scipy.signal

__all__ = [
    "RoadConfigError",
    "ISO8608_GD0",
    "ISO8608_N0",
    "iso8608_psd",
    "Profile",
    "SampledProfile",
    "Iso8608Profile",
    "HalfSineBump",
    "Pothole",
    "SmoothedStep",
    "Sine",
    "Chirp",
    "RoadSource",
    "SpatialSource",
    "TimeSource",
    "TableSource",
    "make_road_source",
    "ROAD_KINDS",
]

#: ISO 8608 reference spatial frequency, cycles/m.
ISO8608_N0 = 0.1
#: Bounds of every numeric road setting (SI units): beyond them the signals overflow.
MAX_SETTING = 1e12
MIN_POSITIVE = 1e-12
#: Largest ISO 8608 road synthesized (samples, ~0.8 GB of working memory).
MAX_ISO_SAMPLES = 2**25
#: ISO 8608 geometric-mean Gd(n0) per class, m^3.
ISO8608_GD0 = {c: 16e-6 * 4**i for i, c in enumerate("ABCDEFGH")}


class RoadConfigError(ValueError):
    """Invalid road setting; the one-line message names the setting (``road.<name>``)."""


def iso8608_psd(n: np.ndarray | float, road_class: str) -> np.ndarray:
    """ISO 8608 one-sided displacement PSD Gd(n) in m^3 at spatial frequency n (cycles/m)."""
    cls = str(road_class).upper()
    if cls not in ISO8608_GD0:
        raise RoadConfigError(f"road.road_class must be one of A-H, got {road_class!r}")
    n = np.asarray(n, dtype=float)
    return ISO8608_GD0[cls] * (n / ISO8608_N0) ** -2.0


# ------------------------------------------------------------------ profiles


class Profile:
    """Road elevation z(s) in m with hold outside ``[s_start, s_end]``.

    Subclasses implement :meth:`_eval` for s inside the domain (vectorized).
    """

    s_start: float = -math.inf
    s_end: float = math.inf

    def _eval(self, s: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, s: np.ndarray | float) -> np.ndarray:
        """Elevation (m) at s (m or s), vectorized; held outside the domain."""
        s = np.clip(np.asarray(s, dtype=float), self.s_start, self.s_end)
        return self._eval(s)


class SampledProfile(Profile):
    """Piecewise-linear profile through samples ``(s_i, z_i)``.

    Args:
        s: (N,) strictly increasing sample positions (m or s), N >= 2.
        z: (N,) elevations (m).
        periodic: wrap with period ``N * (s[1] - s[0])`` (uniform grid required;
            the segment from the last sample back to the first is linear).
    """

    def __init__(self, s: np.ndarray, z: np.ndarray, periodic: bool = False) -> None:
        s = np.array(s, dtype=float)
        z = np.array(z, dtype=float)
        if s.ndim != 1 or s.shape != z.shape or s.size < 2:
            raise ValueError(f"SampledProfile: need equal 1-D arrays of >= 2 samples, got {s.shape} and {z.shape}")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(z))):
            raise ValueError("SampledProfile: samples must be finite")
        if np.any(np.diff(s) <= 0):
            raise ValueError("SampledProfile: positions must be strictly increasing")
        _check_slopes("road profile", s, {"z": z})
        self.s, self.z, self.periodic = s, z, bool(periodic)
        if periodic:
            step = s[1] - s[0]
            # positions x_j = j dx are rounded to the float grid: their differences scatter by
            # about eps |x_max| (2e-9 dx at 1.2e7 samples), which is no non-uniformity
            rounding = 4 * np.finfo(float).eps * max(abs(s[0]), abs(s[-1]))
            if not np.allclose(np.diff(s), step, rtol=1e-9, atol=rounding):
                raise ValueError("SampledProfile: a periodic profile needs a uniform grid")
            self.period = step * s.size
        else:
            self.s_start, self.s_end = float(s[0]), float(s[-1])
            self.period = None

    def _eval(self, s: np.ndarray) -> np.ndarray:
        # np.interp holds end values, and wraps when given a period.
        return np.interp(s, self.s, self.z, period=self.period)


class Iso8608Profile(SampledProfile):
    """Seeded ISO 8608 random road (see the module docstring), periodic in x.

    Args:
        road_class: "A" .. "H".
        length: m, period of the road. A road repeating after ``length`` holds no wavelength
            above it: the band kept starts at ``max(n_min, 1 / length)`` (the lowest harmonic).
        dx: m, sample spacing; n_max <= 1 / (2 dx).
        n_min, n_max: cycles/m, spatial band kept (0 < n_min < n_max).
        seed: seed for ``numpy.random.default_rng``.
    """

    def __init__(
        self,
        road_class: str = "C",
        length: float = 10_000.0,
        dx: float = 0.05,
        n_min: float = 0.01,
        n_max: float = 10.0,
        seed: int | None = 0,
    ) -> None:
        cls = str(road_class).upper()
        if cls not in ISO8608_GD0:
            raise RoadConfigError(f"road.road_class must be one of A-H, got {road_class!r}")
        _require(dx > 0, "road.dx must be > 0")
        _require(0 < n_min < n_max, "road.n_min and road.n_max must satisfy 0 < n_min < n_max")
        _require(n_max <= 0.5 / dx * (1 + 1e-12), f"road.n_max ({n_max}) must be <= 1/(2 road.dx) = {0.5 / dx:g}")
        _require(length * n_max > 1.0, f"road.length ({length:g} m) must be > 1/road.n_max = {1 / n_max:g} m "
                 "(no harmonic of the road would be inside the band)")
        ratio = length / dx
        _require(math.isfinite(ratio) and ratio <= MAX_ISO_SAMPLES,
                 f"road.length / road.dx ({ratio:g}) must be <= {MAX_ISO_SAMPLES} samples")
        n_samples = int(round(ratio))
        _require(n_samples >= 4, "road.length must be at least 4 road.dx")
        self.road_class, self.seed = cls, seed
        self.n_min, self.n_max = float(n_min), float(n_max)
        self.dx = float(dx)
        dn = 1.0 / (n_samples * dx)
        k = np.arange(n_samples // 2 + 1)
        n = k * dn
        # Nyquist bin excluded: irfft treats it as real and halves its power.
        band = (n >= n_min * (1 - 1e-12)) & (n <= n_max * (1 + 1e-12)) & (k > 0) & (2 * k < n_samples)
        rng = np.random.default_rng(seed)
        phase = rng.uniform(0.0, 2.0 * np.pi, size=k.size)
        amp = np.zeros(k.size)
        amp[band] = np.sqrt(2.0 * iso8608_psd(n[band], cls) * dn)
        # irfft(c)_j = sum_k A_k cos(2 pi k j / N + phi_k) when c_k = N/2 A_k e^{i phi_k}.
        spectrum = 0.5 * n_samples * amp * np.exp(1j * phase)
        z = np.fft.irfft(spectrum, n=n_samples)
        super().__init__(np.arange(n_samples) * dx, z, periodic=True)


class HalfSineBump(Profile):
    """Half-sine bump ``height * sin(pi (s - start) / length)`` on ``[start, start + length]``, 0 elsewhere.

    height m (negative gives a dip), length and start in m (or s).
    """

    def __init__(self, height: float = 0.05, length: float = 0.5, start: float = 1.0) -> None:
        _require(length > 0, "road.length must be > 0")
        self.height, self.length, self.start = float(height), float(length), float(start)

    def _eval(self, s: np.ndarray) -> np.ndarray:
        xi = (s - self.start) / self.length
        inside = (xi >= 0) & (xi <= 1)
        return np.where(inside, self.height * np.sin(np.pi * np.clip(xi, 0, 1)), 0.0)


class Pothole(Profile):
    """Pothole of ``depth`` m (> 0, goes down) and ``length`` m starting at ``start``.

    shape "rounded" (default): raised cosine ``-depth (1 - cos(2 pi xi)) / 2``,
    zero slope at both edges; "half_sine": ``-depth sin(pi xi)`` (sharp edges),
    with ``xi = (s - start) / length`` in [0, 1]; 0 elsewhere.
    """

    SHAPES = ("rounded", "half_sine")

    def __init__(self, depth: float = 0.05, length: float = 0.5, start: float = 1.0, shape: str = "rounded") -> None:
        _require(depth > 0, "road.depth must be > 0 (the pothole goes down by depth)")
        _require(length > 0, "road.length must be > 0")
        _require(shape in self.SHAPES, f"road.shape must be one of {', '.join(self.SHAPES)}, got {shape!r}")
        self.depth, self.length, self.start, self.shape = float(depth), float(length), float(start), shape

    def _eval(self, s: np.ndarray) -> np.ndarray:
        xi = (s - self.start) / self.length
        inside = (xi >= 0) & (xi <= 1)
        xi = np.clip(xi, 0, 1)
        if self.shape == "rounded":
            dip = 0.5 * (1.0 - np.cos(2.0 * np.pi * xi))
        else:
            dip = np.sin(np.pi * xi)
        return np.where(inside, -self.depth * dip, 0.0)


class SmoothedStep(Profile):
    """Step of ``height`` m with a raised-cosine ramp over ``[start, start + ramp_length]``.

    ``z = height (1 - cos(pi xi)) / 2``, ``xi = (s - start) / ramp_length``; 0 before,
    ``height`` after (zero slope at both ends of the ramp).
    """

    def __init__(self, height: float = 0.05, ramp_length: float = 0.5, start: float = 1.0) -> None:
        _require(ramp_length > 0, "road.ramp_length must be > 0")
        self.height, self.ramp_length, self.start = float(height), float(ramp_length), float(start)

    def _eval(self, s: np.ndarray) -> np.ndarray:
        xi = np.clip((s - self.start) / self.ramp_length, 0.0, 1.0)
        return self.height * 0.5 * (1.0 - np.cos(np.pi * xi))


class Sine(Profile):
    """``amplitude * sin(2 pi (s - start) / period + phase)`` for s >= start, held before.

    amplitude m; period = wavelength (m) in space or 1 / frequency (s) in time;
    phase rad; start m (or s).
    """

    def __init__(self, amplitude: float = 0.01, period: float = 1.0, phase: float = 0.0, start: float = 0.0) -> None:
        _require(period > 0, "road.wavelength (or 1/road.frequency) must be > 0")
        self.amplitude, self.period, self.phase = float(amplitude), float(period), float(phase)
        self.start = self.s_start = float(start)

    def _eval(self, s: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(2.0 * np.pi * (s - self.start) / self.period + self.phase)


class Chirp(Profile):
    """Swept sine ``amplitude * sin(phi(s))`` from ``f_start`` to ``f_end`` over ``[start, start + sweep]``.

    Frequencies in cycles/m (space) or Hz (time); sweep in m or s. method "linear"
    (frequency linear in s) or "log" (exponential/logarithmic sweep, both
    frequencies > 0). phi(start) = 0, so z starts at 0; held before start and
    after the sweep ends. Phase from ``scipy.signal.chirp`` (cos, shifted by -90 deg).
    """

    METHODS = {"linear": "linear", "log": "logarithmic", "logarithmic": "logarithmic"}

    def __init__(
        self,
        amplitude: float = 0.01,
        f_start: float = 0.1,
        f_end: float = 2.0,
        sweep: float = 100.0,
        method: str = "linear",
        start: float = 0.0,
    ) -> None:
        _require(method in self.METHODS, f"road.method must be linear or log, got {method!r}")
        _require(sweep > 0, "road.sweep must be > 0")
        _require(f_start >= 0 and f_end >= 0, "road.f_start and road.f_end must be >= 0")
        if self.METHODS[method] == "logarithmic":
            _require(f_start > 0 and f_end > 0, "road.f_start and road.f_end must be > 0 for a log chirp")
            _require(max(f_start, f_end) <= 1e12 * min(f_start, f_end),
                     "road.f_end / road.f_start must lie within 1e-12 .. 1e12 for a log chirp")
        self.amplitude, self.f_start, self.f_end = float(amplitude), float(f_start), float(f_end)
        self.sweep, self.method = float(sweep), self.METHODS[method]
        self.s_start, self.s_end = float(start), float(start) + float(sweep)

    def _eval(self, s: np.ndarray) -> np.ndarray:
        if self.f_start == self.f_end:
            # scipy's log chirp divides by log(f1/f0); a constant frequency is a plain sine.
            return self.amplitude * np.sin(2 * np.pi * self.f_start * (s - self.s_start))
        return self.amplitude * scipy.signal.chirp(
            s - self.s_start, f0=self.f_start, t1=self.sweep, f1=self.f_end, method=self.method, phi=-90.0
        )


# ------------------------------------------------------------------ sources


@runtime_checkable
class RoadSource(Protocol):
    """Time-domain road input used by the node and the CLI.

    ``sample(t)`` returns ``(front, rear)`` arrays (m) of t's shape at times t (s,
    t = 0 is the start of the run), vectorized. ``duration_s`` is the length of
    the input in s, or None for an unbounded source.
    """

    duration_s: float | None

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


class SpatialSource:
    """A spatial profile driven at constant speed.

    front(t) = profile(x0 + V t), rear(t) = front(t - wheelbase / V).

    Args:
        profile: z(x) (m vs m).
        speed_mps: V > 0, m/s.
        wheelbase_m: distance between front and rear road contacts (>= 0), m.
        x0: m, front-wheel position at t = 0.
        duration_s: s, or None: then the time for the rear wheel to reach the end
            of a finite profile (``(s_end + wheelbase - x0) / V``), else unbounded.
    """

    def __init__(
        self,
        profile: Profile,
        speed_mps: float,
        wheelbase_m: float,
        x0: float = 0.0,
        duration_s: float | None = None,
    ) -> None:
        _require(np.isfinite(speed_mps) and speed_mps > 0, "road.speed must be > 0")
        _require(np.isfinite(wheelbase_m) and wheelbase_m >= 0, "road.wheelbase must be >= 0")
        self.profile, self.speed, self.wheelbase, self.x0 = profile, float(speed_mps), float(wheelbase_m), float(x0)
        self.delay_s = self.wheelbase / self.speed
        _require(math.isfinite(self.delay_s),
                 f"road.wheelbase / road.speed (the rear delay) overflows: {self.wheelbase:g} / {self.speed:g}")
        periodic = getattr(profile, "periodic", False)
        if duration_s is None and np.isfinite(profile.s_end) and not periodic:
            duration_s = max(0.0, (profile.s_end + self.wheelbase - self.x0) / self.speed)
            _require(math.isfinite(duration_s),
                     f"road.speed ({self.speed:g} m/s) is too low: the run would never end; set road.duration")
        self.duration_s = None if duration_s is None else float(duration_s)

    def front(self, t: np.ndarray) -> np.ndarray:
        """Front road elevation (m) at times t (s)."""
        return self.profile(self.x0 + self.speed * np.asarray(t, dtype=float))

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        return self.front(t), self.front(t - self.delay_s)


class TimeSource:
    """A time signal applied at the front; the rear gets it ``rear_delay_s`` later.

    front(t) = signal(t), rear(t) = signal(t - rear_delay_s). The signal holds
    its first value before its start (0 for the built-in time signals), so the
    rear sits at signal(start) until the delay has elapsed. rear_delay_s = 0
    (default) gives in-phase (pure bounce) excitation.
    """

    def __init__(self, signal: Profile, rear_delay_s: float = 0.0, duration_s: float | None = None) -> None:
        _require(np.isfinite(rear_delay_s) and rear_delay_s >= 0, "road.rear_delay must be >= 0")
        self.signal, self.delay_s = signal, float(rear_delay_s)
        if duration_s is None and np.isfinite(signal.s_end):
            duration_s = signal.s_end + self.delay_s
        self.duration_s = None if duration_s is None else float(duration_s)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        return self.signal(t), self.signal(t - self.delay_s)


class TableSource:
    """Road input from sampled ``(time, front, rear)``, linearly interpolated.

    Table time is taken relative to its first sample (run time 0 = ``time[0]``),
    as for MCAP files. Before 0 and after the end the end values are held.
    ``duration_s = time[-1] - time[0]``.

    ``forces``: optional ``(time, front, rear)`` actuator forces (s on the same time axis as
    ``time``, N), sampled likewise by :meth:`sample_forces` (a recorded run of an actuated
    model); without it :meth:`sample_forces` is None.
    """

    def __init__(self, time: np.ndarray, front: np.ndarray, rear: np.ndarray,
                 forces: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        time, front, rear = (np.array(a, dtype=float) for a in (time, front, rear))
        if time.ndim != 1 or time.size < 2 or front.shape != time.shape or rear.shape != time.shape:
            raise RoadConfigError(
                f"road table: time, front, rear must be 1-D of equal length >= 2, got "
                f"{time.shape}, {front.shape}, {rear.shape}"
            )
        for name, a in (("time", time), ("front", front), ("rear", rear)):
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise RoadConfigError(f"road table: {name}[{bad[0]}] is not finite")
        bad = np.flatnonzero(np.diff(time) <= 0)
        if bad.size:
            raise RoadConfigError(f"road table: time must be strictly increasing (time[{bad[0] + 1}])")
        _check_slopes("road table", time, {"front": front, "rear": rear})
        t_first = time[0]
        self.time, self.front, self.rear = time - t_first, front, rear
        self.duration_s = float(self.time[-1])
        self._forces = None
        if forces is not None:
            ft, ff, fr = (np.array(a, dtype=float) for a in forces)
            if ft.ndim != 1 or ft.size < 2 or ff.shape != ft.shape or fr.shape != ft.shape:
                raise RoadConfigError("road table: forces time, front, rear must be 1-D of equal length >= 2")
            for name, a in (("forces time", ft), ("force front", ff), ("force rear", fr)):
                bad = np.flatnonzero(~np.isfinite(a))
                if bad.size:
                    raise RoadConfigError(f"road table: {name}[{bad[0]}] is not finite")
            if np.any(np.diff(ft) <= 0):
                raise RoadConfigError("road table: forces time must be strictly increasing")
            self._forces = (ft - t_first, ff, fr)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        return np.interp(t, self.time, self.front), np.interp(t, self.time, self.rear)

    @property
    def has_forces(self) -> bool:
        return self._forces is not None

    def sample_forces(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Actuator forces (N) at run times ``t`` (s), or None without ``forces``."""
        if self._forces is None:
            return None
        ft, ff, fr = self._forces
        t = np.asarray(t, dtype=float)
        return np.interp(t, ft, ff), np.interp(t, ft, fr)


# ------------------------------------------------------------------ factory


def _check_slopes(what: str, s: np.ndarray, columns: Mapping[str, np.ndarray]) -> None:
    """Linear interpolation must stay finite: every step and slope within the float range."""
    ds = np.diff(s)
    for name, z in columns.items():
        with np.errstate(over="ignore", invalid="ignore"):
            slope = np.diff(z) / ds
        bad = np.flatnonzero(~np.isfinite(slope))
        if bad.size or not np.isfinite(s[-1] - s[0]):
            i = int(bad[0]) if bad.size else 0
            raise RoadConfigError(f"{what}: {name} between samples {i} and {i + 1} changes too fast to interpolate "
                                  f"(slope beyond the float range)")


def _require(ok: Any, message: str) -> None:
    if not ok:
        raise RoadConfigError(message)


_COMMON = ("speed", "wheelbase", "x0", "duration")
#: kind -> settings it accepts besides the common ones (defaults in make_road_source).
ROAD_KINDS: dict[str, tuple[str, ...]] = {
    "iso8608": ("road_class", "seed", "length", "dx", "n_min", "n_max"),
    "bump": ("height", "length", "start"),
    "pothole": ("depth", "length", "start", "shape"),
    "step": ("height", "ramp_length", "start"),
    "sine": ("amplitude", "wavelength", "frequency", "phase", "rear_delay"),
    "chirp": ("amplitude", "domain", "method", "f_start", "f_end", "sweep", "start", "rear_delay"),
    "csv": ("path", "max_abs"),
    "npz": ("path", "max_abs"),
    "mcap": ("path", "front_topic", "rear_topic", "max_abs"),
    "table": ("time", "front", "rear"),
}


class _Settings:
    """Typed access to ``road.<name>`` settings with errors naming the setting."""

    def __init__(self, kind: str, settings: Mapping[str, Any], strict: bool) -> None:
        # None means "not set" (lets callers pass every parameter with None defaults).
        self.kind = kind
        self.values = {k: v for k, v in settings.items() if v is not None}
        allowed = set(_COMMON) | set(ROAD_KINDS[kind])
        unknown = sorted(set(self.values) - allowed)
        if strict and unknown:
            raise RoadConfigError(
                f"road.{unknown[0]} is not a setting of road kind {kind!r} (allowed: {', '.join(sorted(allowed))})"
            )

    def has(self, name: str) -> bool:
        return name in self.values

    def number(self, name: str, default: float | None = None, *, positive: bool = False,
               nonneg: bool = False) -> float:
        if name not in self.values:
            if default is None:
                raise RoadConfigError(f"road.{name} is required for road kind {self.kind!r}")
            return float(default)
        raw = self.values[name]
        try:
            if isinstance(raw, bool):
                raise TypeError
            value = float(raw)
        except OverflowError:  # an integer beyond the float range
            raise RoadConfigError(f"road.{name} must be finite, got an integer of {len(str(raw))} digits") from None
        except (TypeError, ValueError):
            raise RoadConfigError(f"road.{name} must be a number, got {raw!r}") from None
        if not math.isfinite(value):
            raise RoadConfigError(f"road.{name} must be finite, got {raw!r}")
        if abs(value) > MAX_SETTING:  # absurd in SI units; products like speed * t would overflow
            raise RoadConfigError(f"road.{name} must be within +-{MAX_SETTING:g}, got {value:g}")
        if positive and value <= 0:
            raise RoadConfigError(f"road.{name} must be > 0, got {value:g}")
        if positive and value < MIN_POSITIVE:  # e.g. 1 / road.frequency or s / road.wavelength would overflow
            raise RoadConfigError(f"road.{name} must be >= {MIN_POSITIVE:g}, got {value:g}")
        if nonneg and value < 0:
            raise RoadConfigError(f"road.{name} must be >= 0, got {value:g}")
        return value

    def text(self, name: str, default: str | None, choices: tuple[str, ...] | None = None) -> str:
        if name not in self.values:
            if default is None:
                raise RoadConfigError(f"road.{name} is required for road kind {self.kind!r}")
            return default
        raw = self.values[name]
        if isinstance(raw, os.PathLike):
            raw = os.fspath(raw)
        if not isinstance(raw, str) or not raw.strip():
            raise RoadConfigError(f"road.{name} must be a non-empty string, got {raw!r}")
        if choices is not None and raw not in choices:
            raise RoadConfigError(f"road.{name} must be one of {', '.join(choices)}, got {raw!r}")
        return raw

    def integer(self, name: str, default: int) -> int:
        raw = self.values.get(name, default)
        if isinstance(raw, bool) or not isinstance(raw, (int, np.integer)) or raw < 0:
            raise RoadConfigError(f"road.{name} must be a non-negative integer, got {raw!r}")
        return int(raw)

    def duration(self) -> float | None:
        return self.number("duration", positive=True) if self.has("duration") else None


def make_road_source(kind: str, *, strict: bool = True, **settings: Any) -> RoadSource:
    """Build a road source from flat settings (the ``road.*`` parameters without the prefix).

    Common settings: ``speed`` (m/s, > 0; required for spatial kinds),
    ``wheelbase`` (m, >= 0; required for spatial kinds: the model's
    ``RideModel.wheelbase``), ``x0`` (m, front-wheel position at t = 0, default 0),
    ``duration`` (s, > 0; default: end of the data, or unbounded).

    Kinds and their settings (defaults in brackets):

    * ``iso8608``: road_class [C], seed [0], length [10000 m], dx [0.05 m],
      n_min [0.01 cycles/m], n_max [10 cycles/m]. Periodic, unbounded.
    * ``bump``: height [0.05 m], length [0.5 m], start [1 m] (half sine).
    * ``pothole``: depth [0.05 m], length [0.5 m], start [1 m], shape [rounded|half_sine].
    * ``step``: height [0.05 m], ramp_length [0.5 m], start [1 m].
    * ``sine``: amplitude [0.01 m] and exactly one of ``wavelength`` (m, spatial,
      driven at speed) or ``frequency`` (Hz, time domain); phase [0 rad];
      rear_delay [0 s] (time domain only; default in phase).
    * ``chirp``: amplitude [0.01 m], domain [space|time], method [linear|log],
      f_start [0.1] and f_end [2.0] (cycles/m in space, Hz in time),
      sweep [100 m in space, 20 s in time], start [0], rear_delay [0 s] (time only).
    * ``csv``: path. A header with ``x`` and ``z`` (and no ``time``) is a spatial
      profile driven at speed; otherwise a ``time,front,rear`` road file.
    * ``npz``, ``mcap``: path (mcap also front_topic [road/front], rear_topic [road/rear]).
    * ``table``: arrays time (s), front, rear (m).

    Args:
        kind: one of :data:`ROAD_KINDS`.
        strict: reject settings that the kind does not use (typo guard). Pass
            False to hand over every road parameter regardless of kind.

    Raises:
        RoadConfigError: a setting is missing or invalid (message names ``road.<name>``).
        roadio.RoadFileError: a road file is bad.
    """
    if not isinstance(kind, str) or kind not in ROAD_KINDS:
        raise RoadConfigError(f"road.kind must be one of {', '.join(ROAD_KINDS)}, got {kind!r}")
    s = _Settings(kind, settings, strict)
    duration = s.duration()

    def spatial(profile: Profile) -> SpatialSource:
        return SpatialSource(
            profile,
            speed_mps=s.number("speed", positive=True),
            wheelbase_m=s.number("wheelbase", nonneg=True),
            x0=s.number("x0", 0.0),
            duration_s=duration,
        )

    if kind == "iso8608":
        cls = s.text("road_class", "C")
        if cls.upper() not in ISO8608_GD0:
            raise RoadConfigError(f"road.road_class must be one of A-H, got {cls!r}")
        profile = Iso8608Profile(
            road_class=cls,
            length=s.number("length", 10_000.0, positive=True),
            dx=s.number("dx", 0.05, positive=True),
            n_min=s.number("n_min", 0.01, positive=True),
            n_max=s.number("n_max", 10.0, positive=True),
            seed=s.integer("seed", 0),
        )
        return spatial(profile)
    if kind == "bump":
        return spatial(HalfSineBump(s.number("height", 0.05), s.number("length", 0.5, positive=True),
                                    s.number("start", 1.0)))
    if kind == "pothole":
        return spatial(Pothole(s.number("depth", 0.05, positive=True), s.number("length", 0.5, positive=True),
                               s.number("start", 1.0), s.text("shape", "rounded", Pothole.SHAPES)))
    if kind == "step":
        return spatial(SmoothedStep(s.number("height", 0.05), s.number("ramp_length", 0.5, positive=True),
                                    s.number("start", 1.0)))
    if kind == "sine":
        if s.has("wavelength") == s.has("frequency"):
            raise RoadConfigError("road kind 'sine' needs exactly one of road.wavelength (m) or road.frequency (Hz)")
        amplitude, phase = s.number("amplitude", 0.01), s.number("phase", 0.0)
        if s.has("wavelength"):
            if s.has("rear_delay"):
                raise RoadConfigError("road.rear_delay applies to a time-domain sine; a spatial one uses wheelbase/speed")
            return spatial(Sine(amplitude, s.number("wavelength", positive=True), phase))
        signal = Sine(amplitude, 1.0 / s.number("frequency", positive=True), phase)
        return TimeSource(signal, s.number("rear_delay", 0.0, nonneg=True), duration)
    if kind == "chirp":
        domain = s.text("domain", "space", ("space", "time"))
        signal = Chirp(
            amplitude=s.number("amplitude", 0.01),
            f_start=s.number("f_start", 0.1, nonneg=True),
            f_end=s.number("f_end", 2.0, nonneg=True),
            sweep=s.number("sweep", 100.0 if domain == "space" else 20.0, positive=True),
            method=s.text("method", "linear", ("linear", "log", "logarithmic")),
            start=s.number("start", 0.0),
        )
        if domain == "space":
            if s.has("rear_delay"):
                raise RoadConfigError("road.rear_delay applies to a time-domain chirp; a spatial one uses wheelbase/speed")
            return spatial(signal)
        return TimeSource(signal, s.number("rear_delay", 0.0, nonneg=True), duration)
    if kind == "table":
        for name in ("time", "front", "rear"):
            if not s.has(name):
                raise RoadConfigError(f"road.{name} is required for road kind 'table'")
        try:
            table = TableSource(s.values["time"], s.values["front"], s.values["rear"])
        except RoadConfigError:
            raise
        except (TypeError, ValueError, OverflowError) as exc:  # not convertible to float arrays
            raise RoadConfigError(f"road.time, road.front, road.rear must be arrays of numbers ({exc})") from None
        return _with_duration(table, duration)

    # File kinds.
    from . import roadio

    path = s.text("path", None)
    suffix = {"csv": ".csv", "npz": ".npz", "mcap": ".mcap"}[kind]
    if not path.lower().endswith(suffix):
        raise RoadConfigError(f"road.path {path!r} does not end in {suffix} for road kind {kind!r}")
    max_abs_m = s.number("max_abs", positive=True) if s.has("max_abs") else None   # m; None: no bound
    if kind == "csv" and _csv_is_profile(path):
        x, z = roadio.read_profile_csv(path)
        if max_abs_m is not None:
            from .checks import ValidationError, check_road_values

            try:   # the same bound as road topics (the node's road.max_abs)
                check_road_values(path, {"z": z}, max_abs_m, where=lambda i: f"profile sample {i}")
            except ValidationError as exc:
                raise roadio.RoadFileError(str(exc)) from None
        return spatial(SampledProfile(x, z))
    table = roadio.read_road_file(
        path, front_topic=s.text("front_topic", "road/front"), rear_topic=s.text("rear_topic", "road/rear"),
        max_abs_m=max_abs_m,
    )
    return _with_duration(TableSource(table.time, table.front, table.rear), duration)


def _with_duration(source: TableSource, duration: float | None) -> TableSource:
    if duration is not None:
        source.duration_s = duration
    return source


def _csv_is_profile(path: str) -> bool:
    """True when the CSV header names ``x`` and ``z`` but no ``time`` column."""
    from . import roadio

    if not os.path.isfile(path):
        return False  # read_road_file reports the missing file
    try:
        with open(path, encoding="utf-8") as fh:
            for raw in fh:
                line = raw.split("#", 1)[0].strip()
                if line:
                    names = {f.strip().lower() for f in line.split(",")}
                    return {"x", "z"} <= names and "time" not in names
    except (OSError, UnicodeDecodeError) as exc:
        raise roadio.RoadFileError(f"{path}: cannot read ({exc})") from None
    return False  # empty file: read_road_file reports it
