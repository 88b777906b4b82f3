"""Road profiles z(s) and the ISO 8608 road (pure numpy/scipy, no ROS).

The conventions (units, held ends, the ISO 8608 synthesis) are those of
:mod:`flexride_ros.solver.road`, which re-exports everything here and adds the road
sources (time-domain inputs under the front and rear springs) and their factory.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

__all__ = [
    "RoadConfigError",
    "ISO8608_GD0",
    "ISO8608_N0",
    "MAX_SETTING",
    "MIN_POSITIVE",
    "MAX_ISO_SAMPLES",
    "GRID_PER_BAND_TOP",
    "iso8608_class",
    "iso8608_psd",
    "Profile",
    "SampledProfile",
    "Iso8608Profile",
    "HalfSineBump",
    "Pothole",
    "SmoothedStep",
    "Sine",
    "Chirp",
    "check_interpolable",
    "periodic_linear",
    "require",
]

#: ISO 8608 reference spatial frequency, cycles/m.
ISO8608_N0 = 0.1
#: Bounds of every numeric road setting (SI units): beyond them the signals overflow.
MAX_SETTING = 1e12
MIN_POSITIVE = 1e-12
#: Largest ISO 8608 road synthesized (samples of its evaluation grid, ~0.8 GB of working memory).
MAX_ISO_SAMPLES = 2**25
#: The ISO 8608 road is evaluated on a grid of at most 1 / (GRID_PER_BAND_TOP n_max): linear
#: interpolation on it keeps at least sinc^2(1/16) = 98.7 % of the PSD at the band's top
#: (positions on the grid get the exact values)
GRID_PER_BAND_TOP = 16
#: ISO 8608 geometric-mean Gd(n0) per class, m^3.
ISO8608_GD0 = {c: 16e-6 * 4**i for i, c in enumerate("ABCDEFGH")}


class RoadConfigError(ValueError):
    """Invalid road setting; the one-line message names the setting (``road.<name>``)."""


def iso8608_class(road_class: str) -> str:
    """The ISO 8608 class letter ("A" .. "H", any case); RoadConfigError naming road.road_class."""
    cls = str(road_class).upper()
    if cls not in ISO8608_GD0:
        raise RoadConfigError(f"road.road_class must be one of A-H, got {road_class!r}")
    return cls


def iso8608_psd(n: np.ndarray | float, road_class: str) -> np.ndarray:
    """ISO 8608 one-sided displacement PSD Gd(n) in m^3 at spatial frequency n (cycles/m)."""
    cls = iso8608_class(road_class)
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
            raise ValueError(
                "SampledProfile: need equal 1-D arrays of >= 2 samples, "
                f"got {s.shape} and {z.shape}"
            )
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(z))):
            raise ValueError("SampledProfile: samples must be finite")
        if np.any(np.diff(s) <= 0):
            raise ValueError("SampledProfile: positions must be strictly increasing")
        check_interpolable("road profile", s, {"z": z})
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
        if self.periodic:
            return periodic_linear(s, float(self.s[0]), float(self.s[1] - self.s[0]), self.z)
        # np.interp holds end values
        return np.interp(s, self.s, self.z)


def periodic_linear(
    s: np.ndarray, s0: float, dx: float, z: np.ndarray, refine: int = 1
) -> np.ndarray:
    """Linear interpolation at ``s`` of the periodic samples ``z[j]`` at ``s0 + j dx / refine``
    (the period is ``len(z) dx / refine``); on a uniform grid the cell is a division
    (``np.interp`` with a period sorts the whole grid on every call). Positions ``s0 + i dx``
    fall on ``z[i refine]`` as exactly as on a grid of ``dx``."""
    u = (np.asarray(s, dtype=float) - s0) / dx * refine
    i = np.floor(u)
    frac = u - i
    n = z.shape[0]
    j = np.mod(i, n).astype(np.intp)
    k = j + 1
    k[k == n] = 0
    return z[j] + frac * (z[k] - z[j])


class Iso8608Profile(SampledProfile):
    """Seeded ISO 8608 random road (see the module docstring), periodic in x.

    The road is the sum of its harmonics ``n_k = k / length`` inside the band. ``s`` and ``z``
    are its samples at ``x = j dx``; between them it is evaluated by linear interpolation on a
    grid ``refine`` times finer (``grid_dx = dx / refine``, at most
    ``1 / (GRID_PER_BAND_TOP n_max)``), whose values are the harmonic sum too. So a road
    sampled anywhere (at each step of a vehicle at any speed) keeps its PSD within 1.3 % up to
    ``n_max``, where linear interpolation of the ``dx`` samples alone would lose up to 60 %.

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
        cls = iso8608_class(road_class)
        require(dx > 0, "road.dx must be > 0")
        require(0 < n_min < n_max, "road.n_min and road.n_max must satisfy 0 < n_min < n_max")
        require(
            n_max <= 0.5 / dx * (1 + 1e-12),
            f"road.n_max ({n_max}) must be <= 1/(2 road.dx) = {0.5 / dx:g}",
        )
        require(
            length * n_max > 1.0,
            f"road.length ({length:g} m) must be > 1/road.n_max = {1 / n_max:g} m "
            "(no harmonic of the road would be inside the band)",
        )
        ratio = length / dx
        refine = max(1, math.ceil(dx * GRID_PER_BAND_TOP * n_max * (1 - 1e-12)))
        require(
            math.isfinite(ratio) and ratio * refine <= MAX_ISO_SAMPLES,
            f"road.length / road.dx ({ratio:g}) must be <= {MAX_ISO_SAMPLES // refine} samples"
            + (
                f" (the road is evaluated on a grid of road.dx / {refine}, for road.n_max "
                f"{n_max:g} cycles/m: at most {MAX_ISO_SAMPLES} points)"
                if refine > 1
                else ""
            ),
        )
        n_samples = int(round(ratio))
        require(n_samples >= 4, "road.length must be at least 4 road.dx")
        self.road_class, self.seed = cls, seed
        self.n_min, self.n_max = float(n_min), float(n_max)
        self.dx = float(dx)
        dn = 1.0 / (n_samples * dx)
        k = np.arange(n_samples // 2 + 1)
        n = k * dn
        # Nyquist bin excluded: irfft treats it as real and halves its power.
        band = (
            (n >= n_min * (1 - 1e-12)) & (n <= n_max * (1 + 1e-12)) & (k > 0) & (2 * k < n_samples)
        )
        rng = np.random.default_rng(seed)
        phase = rng.uniform(0.0, 2.0 * np.pi, size=k.size)
        amp = np.zeros(k.size)
        amp[band] = np.sqrt(2.0 * iso8608_psd(n[band], cls) * dn)
        # irfft(c)_j = sum_k A_k cos(2 pi k j / N + phi_k) when c_k = N/2 A_k e^{i phi_k}.
        coefficients = amp * np.exp(1j * phase)
        z = np.fft.irfft(0.5 * n_samples * coefficients, n=n_samples)
        super().__init__(np.arange(n_samples) * dx, z, periodic=True)
        self.refine = refine
        self.grid_dx = self.dx / refine
        if refine == 1:
            self.grid_z = self.z
        else:  # the same harmonics on the finer grid (zero-padded spectrum)
            m = n_samples * refine
            fine = np.zeros(m // 2 + 1, dtype=complex)
            fine[: k.size] = 0.5 * m * coefficients
            self.grid_z = np.fft.irfft(fine, n=m)
            self.grid_z[::refine] = self.z  # equal to rounding: the samples themselves

    def _eval(self, s: np.ndarray) -> np.ndarray:
        return periodic_linear(s, 0.0, self.dx, self.grid_z, self.refine)


class HalfSineBump(Profile):
    """Half-sine bump ``height * sin(pi (s - start) / length)`` on ``[start, start + length]``,
    0 elsewhere.

    height m (negative gives a dip), length and start in m (or s).
    """

    def __init__(self, height: float = 0.05, length: float = 0.5, start: float = 1.0) -> None:
        require(length > 0, "road.length must be > 0")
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

    def __init__(
        self, depth: float = 0.05, length: float = 0.5, start: float = 1.0, shape: str = "rounded"
    ) -> None:
        require(depth > 0, "road.depth must be > 0 (the pothole goes down by depth)")
        require(length > 0, "road.length must be > 0")
        require(
            shape in self.SHAPES,
            f"road.shape must be one of {', '.join(self.SHAPES)}, got {shape!r}",
        )
        self.depth, self.length, self.start, self.shape = (
            float(depth),
            float(length),
            float(start),
            shape,
        )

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
        require(ramp_length > 0, "road.ramp_length must be > 0")
        self.height, self.ramp_length, self.start = float(height), float(ramp_length), float(start)

    def _eval(self, s: np.ndarray) -> np.ndarray:
        xi = np.clip((s - self.start) / self.ramp_length, 0.0, 1.0)
        return self.height * 0.5 * (1.0 - np.cos(np.pi * xi))


class Sine(Profile):
    """``amplitude * sin(2 pi (s - start) / period + phase)`` for s >= start, held before.

    amplitude m; period = wavelength (m) in space or 1 / frequency (s) in time;
    phase rad; start m (or s).
    """

    def __init__(
        self, amplitude: float = 0.01, period: float = 1.0, phase: float = 0.0, start: float = 0.0
    ) -> None:
        require(period > 0, "road.wavelength (or 1/road.frequency) must be > 0")
        self.amplitude, self.period, self.phase = float(amplitude), float(period), float(phase)
        self.start = self.s_start = float(start)

    def _eval(self, s: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(2.0 * np.pi * (s - self.start) / self.period + self.phase)


class Chirp(Profile):
    """Swept sine ``amplitude * sin(phi(s))`` from ``f_start`` to ``f_end`` over
    ``[start, start + sweep]``.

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
        require(method in self.METHODS, f"road.method must be linear or log, got {method!r}")
        require(sweep > 0, "road.sweep must be > 0")
        require(f_start >= 0 and f_end >= 0, "road.f_start and road.f_end must be >= 0")
        if self.METHODS[method] == "logarithmic":
            require(
                f_start > 0 and f_end > 0,
                "road.f_start and road.f_end must be > 0 for a log chirp",
            )
            require(
                max(f_start, f_end) <= 1e12 * min(f_start, f_end),
                "road.f_end / road.f_start must lie within 1e-12 .. 1e12 for a log chirp",
            )
        self.amplitude, self.f_start, self.f_end = float(amplitude), float(f_start), float(f_end)
        self.sweep, self.method = float(sweep), self.METHODS[method]
        self.s_start, self.s_end = float(start), float(start) + float(sweep)

    def _eval(self, s: np.ndarray) -> np.ndarray:
        import scipy.signal

        if self.f_start == self.f_end:
            # scipy's log chirp divides by log(f1/f0); a constant frequency is a plain sine.
            return self.amplitude * np.sin(2 * np.pi * self.f_start * (s - self.s_start))
        return self.amplitude * scipy.signal.chirp(
            s - self.s_start,
            f0=self.f_start,
            t1=self.sweep,
            f1=self.f_end,
            method=self.method,
            phi=-90.0,
        )


def check_interpolable(what: str, s: np.ndarray, columns: Mapping[str, np.ndarray]) -> None:
    """Linear interpolation must stay finite: every step and slope within the float range."""
    ds = np.diff(s)
    for name, z in columns.items():
        with np.errstate(over="ignore", invalid="ignore"):
            slope = np.diff(z) / ds
        bad = np.flatnonzero(~np.isfinite(slope))
        if bad.size or not np.isfinite(s[-1] - s[0]):
            i = int(bad[0]) if bad.size else 0
            raise RoadConfigError(
                f"{what}: {name} between samples {i} and {i + 1} changes too fast to interpolate "
                f"(slope beyond the float range)"
            )


def require(ok: Any, message: str) -> None:
    """Raise RoadConfigError(``message``) unless ``ok``."""
    if not ok:
        raise RoadConfigError(message)
