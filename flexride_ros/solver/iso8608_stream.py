"""An ISO 8608 road of unbounded length that never repeats (pure numpy, no ROS).

The road is stationary Gaussian noise shaped to the ISO 8608 PSD: white noise ``w_j`` on a
grid ``x_j = j dx`` (``dx <= 1 / (GRID_PER_BAND_TOP n_max)``), filtered by a zero-phase FIR
``h`` whose response is ``|H(n)| = sqrt(Gd(n) / (2 dx))`` on the band ``[n_min, n_max]`` and
zero outside it, so that ``z = h * w`` has the one-sided PSD ``2 dx |H(n)|^2 = Gd(n)`` in the
band. The FIR has ``BLOCK`` taps (frequency resolution ``1 / (BLOCK dx)``, at most a tenth
of ``n_min``); blocks of ``BLOCK`` road samples are filtered by overlap-save FFTs.

The noise of block ``b`` (grid indices ``[b BLOCK, (b + 1) BLOCK)``, ``b`` of any sign) is
drawn from ``numpy.random.default_rng([seed, b + BLOCK_OFFSET])``: the road is a function of
the seed and the position only, the same whatever order or size of the requests (a node
sampling it step by step and ``flexride simulate`` sampling it in chunks see the same road),
and it has no period. Between grid points it is linearly interpolated, which keeps at least
sinc^2(1 / GRID_PER_BAND_TOP) = 98.7 % of the PSD at ``n_max``.

Its expected PSD is :meth:`Iso8608Stream.design_psd` (the filter's, at any n), within
``DESIGN_TOLERANCE`` of ISO 8608 over every octave of the band (tests check both that and
the generated samples against it).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from .road_profiles import (
    GRID_PER_BAND_TOP,
    Profile,
    iso8608_class,
    iso8608_psd,
    require,
)

__all__ = ["Iso8608Stream", "DESIGN_TOLERANCE"]

#: the FIR's frequency resolution is at most this fraction of n_min
RESOLUTION_PER_N_MIN = 0.1
#: the design PSD averaged over any octave of the band is within this of ISO 8608's
DESIGN_TOLERANCE = 0.008
#: blocks kept computed (the front and the rear wheel each need one or two)
CACHED_BLOCKS = 6
#: added to a block index in the seed sequence, which takes non-negative integers only
BLOCK_OFFSET = 2**62
#: the most FIR taps (2^22: 64 MB of spectrum; n_min >= 10 / (2^22 dx))
MAX_TAPS = 2**22


class Iso8608Stream(Profile):
    """Seeded ISO 8608 road without end or period (see the module docstring).

    Args:
        road_class: "A" .. "H".
        n_min, n_max: cycles/m, the band (0 < n_min < n_max).
        seed: non-negative integer.
        dx: m, the grid; default and upper bound ``1 / (GRID_PER_BAND_TOP n_max)``.
    """

    def __init__(
        self,
        road_class: str = "C",
        n_min: float = 0.01,
        n_max: float = 10.0,
        seed: int = 0,
        dx: float | None = None,
    ) -> None:
        cls = iso8608_class(road_class)
        require(0 < n_min < n_max, "road.n_min and road.n_max must satisfy 0 < n_min < n_max")
        require(int(seed) == seed and seed >= 0, f"road.seed must be >= 0, got {seed!r}")
        finest = 1.0 / (GRID_PER_BAND_TOP * n_max)
        self.dx = finest if dx is None else min(float(dx), finest)
        taps = 2 ** math.ceil(math.log2(1.0 / (RESOLUTION_PER_N_MIN * n_min * self.dx)))
        require(
            taps <= MAX_TAPS,
            f"road.n_min ({n_min:g} cycles/m) is too low for road.n_max ({n_max:g}): the "
            f"filter would need {taps} taps (at most {MAX_TAPS}); raise road.n_min",
        )
        self.road_class, self.seed = cls, int(seed)
        self.n_min, self.n_max = float(n_min), float(n_max)
        self.block = taps
        n = np.fft.rfftfreq(2 * taps, d=self.dx)
        amp = np.zeros(n.size)
        band = (n >= n_min) & (n <= n_max)
        amp[band] = np.sqrt(iso8608_psd(n[band], cls) / (2.0 * self.dx))
        # zero-phase design on 2 * taps points, made causal by a shift of taps / 2 samples and
        # cut to taps samples (the zero-phase kernel decays from its centre); the shift is
        # undone when reading, so the road has no delay
        h = np.roll(np.fft.irfft(amp, n=2 * taps), taps // 2)[:taps]
        self.taps = h
        self._kernel = np.fft.rfft(h, n=2 * taps)
        self._blocks: OrderedDict[int, np.ndarray] = OrderedDict()
        self._noise_blocks: OrderedDict[int, np.ndarray] = OrderedDict()

    def design_psd(self, n: np.ndarray) -> np.ndarray:
        """The expected one-sided PSD of the grid samples at n (cycles/m), m^3: the FIR's
        ``2 dx |H(n)|^2``."""
        n = np.asarray(n, dtype=float)
        flat = n.ravel()
        j = (np.arange(self.taps.size) - self.block // 2) * self.dx
        H = np.empty(flat.size, dtype=complex)
        for k in range(0, flat.size, 8):  # 8 frequencies at a time: bounded memory
            H[k : k + 8] = np.exp(-2j * np.pi * np.outer(flat[k : k + 8], j)) @ self.taps
        return (2.0 * self.dx * np.abs(H) ** 2).reshape(n.shape)

    def _noise(self, b: int) -> np.ndarray:
        w = self._noise_blocks.get(b)
        if w is None:
            rng = np.random.default_rng([self.seed, b + BLOCK_OFFSET])
            w = self._noise_blocks[b] = rng.standard_normal(self.block)
            while len(self._noise_blocks) > CACHED_BLOCKS:
                self._noise_blocks.popitem(last=False)
        return w

    def grid_block(self, b: int) -> np.ndarray:
        """Road samples (m) at grid indices ``[b BLOCK, (b + 1) BLOCK)`` (read-only)."""
        z = self._blocks.get(b)
        if z is not None:
            self._blocks.move_to_end(b)
            return z
        # overlap-save: the output sample i of the block needs the noise from i - taps + 1;
        # the causal shift taps / 2 is undone by taking the noise of blocks b - 1 .. b + 1
        B, half = self.block, self.block // 2
        w = np.concatenate([self._noise(b - 1), self._noise(b), self._noise(b + 1)])
        seg = w[half : half + 2 * B].copy()  # a fresh (aligned) array: the same bits every time
        y = np.fft.irfft(np.fft.rfft(seg) * self._kernel, n=2 * B)[B:]
        y.flags.writeable = False
        self._blocks[b] = y
        while len(self._blocks) > CACHED_BLOCKS:
            self._blocks.popitem(last=False)
        return y

    def grid(self, i0: int, count: int) -> np.ndarray:
        """Road samples (m) at grid indices ``i0 .. i0 + count - 1``."""
        out = np.empty(count)
        i, end = i0, i0 + count
        while i < end:
            b = i // self.block
            j = i - b * self.block
            take = min(self.block - j, end - i)
            out[i - i0 : i - i0 + take] = self.grid_block(b)[j : j + take]
            i += take
        return out

    def _eval(self, s: np.ndarray) -> np.ndarray:
        u = np.asarray(s, dtype=float) / self.dx
        i = np.floor(u)
        return self._interpolate(i, u - i)

    def _interpolate(self, i: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """``z[i] + frac (z[i + 1] - z[i])`` on the grid, a few blocks at a time."""
        if i.size == 0:
            return np.zeros(i.shape)
        lo, hi = int(i.min()), int(i.max()) + 1
        if hi - lo + 1 <= 4 * self.block:
            z = self.grid(lo, hi - lo + 1)
            k = (i - lo).astype(np.intp)
            return z[k] + frac * (z[k + 1] - z[k])
        flat_i, flat_f = i.ravel(), frac.ravel()
        order = np.argsort(flat_i, kind="stable")
        out = np.empty(flat_i.size)
        for part in np.array_split(order, max(1, (hi - lo) // self.block)):
            out[part] = self._interpolate(flat_i[part], flat_f[part])
        return out.reshape(i.shape)
