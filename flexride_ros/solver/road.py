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
H: 262144e-6 m^3), not a class bound, on the band ``[n_min, n_max]`` (default
0.01-10 cycles/m: wavelengths of 10 cm to 100 m; the spectral method,
:mod:`.spectral`, integrates the same band). Two generators follow it:

* without a length, :class:`~.iso8608_stream.Iso8608Stream`: stationary Gaussian noise
  shaped by a filter, seeded per block of road, without end or period;
* with ``length``, :class:`Iso8608Profile`: a seeded sum of harmonics at the FFT
  frequencies ``n_k = k / length`` inside the band (k >= 1: a road shorter than
  ``1 / n_min`` starts at its lowest harmonic ``1 / length``) with deterministic amplitudes
  ``sqrt(2 Gd(n_k) dn)`` and uniform random phases from ``numpy.random.default_rng(seed)``,
  exactly periodic with period ``length`` (a source built from it wraps periodically).

Both are evaluated between their grid points by linear interpolation on a grid of at most
``1 / (16 n_max)``, so that the road sampled at any step keeps its PSD up to ``n_max``.

The profile classes and the ISO 8608 synthesis live in :mod:`.road_profiles` (re-exported
here). This module is part of the pure solver package and never imports ROS.
"""

from __future__ import annotations

import math
import os
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from . import roadio
from .checks import ValidationError, check_road_values
from .iso8608_stream import Iso8608Stream
from .road_profiles import (
    ISO8608_GD0,
    ISO8608_N0,
    MAX_SETTING,
    MIN_POSITIVE,
    Chirp,
    HalfSineBump,
    Iso8608Profile,
    Pothole,
    Profile,
    RoadConfigError,
    SampledProfile,
    Sine,
    SmoothedStep,
    iso8608_psd,
)
from .road_profiles import check_interpolable as _check_slopes
from .road_profiles import require as _require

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
    "band_note",
    "ROAD_KINDS",
]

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
        self.profile, self.speed, self.wheelbase, self.x0 = (
            profile,
            float(speed_mps),
            float(wheelbase_m),
            float(x0),
        )
        self.delay_s = self.wheelbase / self.speed
        _require(
            math.isfinite(self.delay_s),
            "road.wheelbase / road.speed (the rear delay) overflows: "
            f"{self.wheelbase:g} / {self.speed:g}",
        )
        periodic = getattr(profile, "periodic", False)
        if duration_s is None and np.isfinite(profile.s_end) and not periodic:
            duration_s = max(0.0, (profile.s_end + self.wheelbase - self.x0) / self.speed)
            _require(
                math.isfinite(duration_s),
                f"road.speed ({self.speed:g} m/s) is too low: the run would never end; "
                "set road.duration",
            )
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

    def __init__(
        self, signal: Profile, rear_delay_s: float = 0.0, duration_s: float | None = None
    ) -> None:
        _require(np.isfinite(rear_delay_s) and rear_delay_s >= 0, "road.rear_delay must be >= 0")
        self.signal, self.delay_s = signal, float(rear_delay_s)
        if duration_s is None and np.isfinite(signal.s_end):
            duration_s = signal.s_end + self.delay_s
        self.duration_s = None if duration_s is None else float(duration_s)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        return self.signal(t), self.signal(t - self.delay_s)


def _checked_series(
    what: str, time: Any, front: Any, rear: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(time, front, rear)`` as float arrays: 1-D, equal length >= 2, finite, time strictly
    increasing, linearly interpolable; RoadConfigError naming ``what`` and the sample."""
    time, front, rear = (np.array(a, dtype=float) for a in (time, front, rear))
    if time.ndim != 1 or time.size < 2 or front.shape != time.shape or rear.shape != time.shape:
        raise RoadConfigError(
            f"{what}: time, front, rear must be 1-D of equal length >= 2, got "
            f"{time.shape}, {front.shape}, {rear.shape}"
        )
    for name, a in (("time", time), ("front", front), ("rear", rear)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise RoadConfigError(f"{what}: {name}[{bad[0]}] is not finite")
    bad = np.flatnonzero(np.diff(time) <= 0)
    if bad.size:
        raise RoadConfigError(f"{what}: time must be strictly increasing (time[{bad[0] + 1}])")
    _check_slopes(what, time, {"front": front, "rear": rear})
    return time, front, rear


class TableSource:
    """Road input from sampled ``(time, front, rear)``, linearly interpolated.

    Table time is taken relative to its first sample (run time 0 = ``time[0]``),
    as for MCAP files. Before 0 and after the end the end values are held.
    ``duration_s = time[-1] - time[0]``.

    ``forces``: optional ``(time, front, rear)`` actuator forces (s on the same time axis as
    ``time``, N), sampled likewise by :meth:`sample_forces` (a recorded run of an actuated
    model); without it :meth:`sample_forces` is None.
    """

    def __init__(
        self,
        time: np.ndarray,
        front: np.ndarray,
        rear: np.ndarray,
        forces: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> None:
        time, front, rear = _checked_series("road table", time, front, rear)
        t_first = time[0]
        self.time, self.front, self.rear = time - t_first, front, rear
        self.duration_s = float(self.time[-1])
        self._forces = None
        if forces is not None:
            ft, ff, fr = _checked_series("road table forces", *forces)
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
                f"road.{unknown[0]} is not a setting of road kind {kind!r} "
                f"(allowed: {', '.join(sorted(allowed))})"
            )

    def has(self, name: str) -> bool:
        return name in self.values

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        positive: bool = False,
        nonneg: bool = False,
    ) -> float:
        if name not in self.values:
            if default is None:
                raise RoadConfigError(f"road.{name} is required for road kind {self.kind!r}")
            return float(default)
        raw = self.values[name]
        try:
            if isinstance(raw, (bool, str)):  # '1_0' or '20' would pass float(): not a number
                raise TypeError
            value = float(raw)
        except OverflowError:  # an integer beyond the float range
            raise RoadConfigError(
                f"road.{name} must be finite, got an integer of {len(str(raw))} digits"
            ) from None
        except (TypeError, ValueError):
            raise RoadConfigError(f"road.{name} must be a number, got {raw!r}") from None
        if not math.isfinite(value):
            raise RoadConfigError(f"road.{name} must be finite, got {raw!r}")
        if abs(value) > MAX_SETTING:  # absurd in SI units; products like speed * t would overflow
            raise RoadConfigError(f"road.{name} must be within +-{MAX_SETTING:g}, got {value:g}")
        if positive and value <= 0:
            raise RoadConfigError(f"road.{name} must be > 0, got {value:g}")
        if (
            positive and value < MIN_POSITIVE
        ):  # e.g. 1 / road.frequency or s / road.wavelength would overflow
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

    * ``iso8608``: road_class [C], seed [0], n_min [0.01 cycles/m], n_max [10 cycles/m],
      length [0: none], dx. Without a length (or 0) the road has no end and no period
      (:class:`~.iso8608_stream.Iso8608Stream`, dx: its grid, at most 1 / (16 n_max));
      with one it is the periodic sum of harmonics of that period (:class:`Iso8608Profile`,
      dx [0.05 m]: the spacing of its samples).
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
    if kind in ("iso8608", "bump", "pothole", "step"):
        return _spatial(s, _shape_profile(kind, s), duration)
    if kind == "sine":
        return _sine_source(s, duration)
    if kind == "chirp":
        return _chirp_source(s, duration)
    if kind == "table":
        return _table_source(s, duration)
    return _file_source(kind, s, duration)


def band_note(source: object, rate_hz: float) -> str | None:
    """Why a generated ISO 8608 road sampled at ``rate_hz`` cannot carry its band (its top
    ``speed * n_max`` Hz at or above the Nyquist frequency ``rate_hz / 2``: the road's short
    wavelengths then alias at the steps), or None."""
    profile = getattr(source, "profile", None)
    if not isinstance(profile, (Iso8608Profile, Iso8608Stream)):
        return None
    top_hz = source.speed * profile.n_max
    if top_hz < 0.5 * rate_hz:
        return None
    return (
        f"the ISO 8608 road's band reaches {top_hz:g} Hz at {source.speed:g} m/s (n_max "
        f"{profile.n_max:g} cycles/m), above the Nyquist frequency of {rate_hz:g} Hz steps "
        f"({0.5 * rate_hz:g} Hz): its wavelengths under {2 * source.speed / rate_hz:g} m alias; "
        f"raise the rate above {2 * top_hz:g} Hz or lower road.n_max to "
        f"{0.5 * rate_hz / source.speed:g}"
    )


def _spatial(s: _Settings, profile: Profile, duration: float | None) -> SpatialSource:
    """``profile`` driven at ``road.speed`` over ``road.wheelbase`` from ``road.x0``."""
    return SpatialSource(
        profile,
        speed_mps=s.number("speed", positive=True),
        wheelbase_m=s.number("wheelbase", nonneg=True),
        x0=s.number("x0", 0.0),
        duration_s=duration,
    )


def _shape_profile(kind: str, s: _Settings) -> Profile:
    """The profile of the kinds ``iso8608``, ``bump``, ``pothole`` and ``step``."""
    if kind == "iso8608":
        cls = s.text("road_class", "C")
        if cls.upper() not in ISO8608_GD0:
            raise RoadConfigError(f"road.road_class must be one of A-H, got {cls!r}")
        length = s.number("length", 0.0, nonneg=True)
        n_min = s.number("n_min", 0.01, positive=True)
        n_max = s.number("n_max", 10.0, positive=True)
        if length == 0:  # no length: the road without end
            dx = s.number("dx", 0.0, nonneg=True)
            return Iso8608Stream(cls, n_min, n_max, seed=s.integer("seed", 0), dx=dx or None)
        return Iso8608Profile(
            road_class=cls,
            length=s.number("length", positive=True),
            dx=s.number("dx", 0.05, positive=True),
            n_min=n_min,
            n_max=n_max,
            seed=s.integer("seed", 0),
        )
    if kind == "bump":
        return HalfSineBump(
            s.number("height", 0.05),
            s.number("length", 0.5, positive=True),
            s.number("start", 1.0),
        )
    if kind == "pothole":
        return Pothole(
            s.number("depth", 0.05, positive=True),
            s.number("length", 0.5, positive=True),
            s.number("start", 1.0),
            s.text("shape", "rounded", Pothole.SHAPES),
        )
    return SmoothedStep(
        s.number("height", 0.05),
        s.number("ramp_length", 0.5, positive=True),
        s.number("start", 1.0),
    )


def _sine_source(s: _Settings, duration: float | None) -> RoadSource:
    """Kind ``sine``: spatial with ``road.wavelength``, in time with ``road.frequency``."""
    if s.has("wavelength") == s.has("frequency"):
        raise RoadConfigError(
            "road kind 'sine' needs exactly one of road.wavelength (m) or road.frequency (Hz)"
        )
    amplitude, phase = s.number("amplitude", 0.01), s.number("phase", 0.0)
    if s.has("wavelength"):
        if s.has("rear_delay"):
            raise RoadConfigError(
                "road.rear_delay applies to a time-domain sine; a spatial one uses wheelbase/speed"
            )
        return _spatial(s, Sine(amplitude, s.number("wavelength", positive=True), phase), duration)
    signal = Sine(amplitude, 1.0 / s.number("frequency", positive=True), phase)
    return TimeSource(signal, s.number("rear_delay", 0.0, nonneg=True), duration)


def _chirp_source(s: _Settings, duration: float | None) -> RoadSource:
    """Kind ``chirp``: spatial (``road.domain`` space, the default) or in time."""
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
            raise RoadConfigError(
                "road.rear_delay applies to a time-domain chirp; a spatial one "
                "uses wheelbase/speed"
            )
        return _spatial(s, signal, duration)
    return TimeSource(signal, s.number("rear_delay", 0.0, nonneg=True), duration)


def _table_source(s: _Settings, duration: float | None) -> TableSource:
    """Kind ``table``: the arrays ``road.time``, ``road.front``, ``road.rear``."""
    for name in ("time", "front", "rear"):
        if not s.has(name):
            raise RoadConfigError(f"road.{name} is required for road kind 'table'")
    try:
        table = TableSource(s.values["time"], s.values["front"], s.values["rear"])
    except RoadConfigError:
        raise
    except (TypeError, ValueError, OverflowError) as exc:  # not convertible to float arrays
        raise RoadConfigError(
            f"road.time, road.front, road.rear must be arrays of numbers ({exc})"
        ) from None
    return _with_duration(table, duration)


def _file_source(kind: str, s: _Settings, duration: float | None) -> RoadSource:
    """The file kinds ``csv`` (a spatial ``x,z`` profile or a road file), ``npz``, ``mcap``:
    ``road.path`` with the kind's suffix, samples bounded by ``road.max_abs`` when given."""
    path = s.text("path", None)
    suffix = {"csv": ".csv", "npz": ".npz", "mcap": ".mcap"}[kind]
    if not path.lower().endswith(suffix):
        raise RoadConfigError(
            f"road.path {path!r} does not end in {suffix} for road kind {kind!r}"
        )
    # m; None: no bound
    max_abs_m = s.number("max_abs", positive=True) if s.has("max_abs") else None
    if kind == "csv" and _csv_is_profile(path):
        x, z = roadio.read_profile_csv(path)
        if max_abs_m is not None:
            try:  # the same bound as road topics (the node's road.max_abs)
                check_road_values(path, {"z": z}, max_abs_m, where=lambda i: f"profile sample {i}")
            except ValidationError as exc:
                raise roadio.RoadFileError(str(exc)) from None
        return _spatial(s, SampledProfile(x, z), duration)
    table = roadio.read_road_file(
        path,
        front_topic=s.text("front_topic", "road/front"),
        rear_topic=s.text("rear_topic", "road/rear"),
        max_abs_m=max_abs_m,
    )
    return _with_duration(TableSource(table.time, table.front, table.rear), duration)


def _with_duration(source: TableSource, duration: float | None) -> TableSource:
    if duration is not None:
        source.duration_s = duration
    return source


def _csv_is_profile(path: str) -> bool:
    """True when the CSV header names ``x`` and ``z`` but no ``time`` column."""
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
