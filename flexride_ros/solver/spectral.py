"""Spectral (frequency-domain) response of a ride model to a stationary random road.

Physics
-------
The road is a stationary random profile ``z(x)`` with one-sided spatial displacement PSD
``G_d(n)`` (m^3, n in cycles/m; ISO 8608 class by default, :func:`.road.iso8608_psd`),
driven at constant speed ``V``: ``front(t) = z(V t)``, ``rear(t) = front(t - tau)``,
``tau = wheelbase / V`` (the same convention as :class:`.road.SpatialSource`). The temporal
one-sided PSD of the front input is ``G(f) = G_d(f / V) / V`` (m^2/Hz). With the input
cross-spectral matrix ``S_u(f) = G(f) [[1, e^{+j w tau}], [e^{-j w tau}, 1]]``
(``S_u[i, k] = E[U_i U_k^*]``, ``U_rear = U_front e^{-j w tau}``) the output PSD is::

    S_y(f) = H(jw) S_u(f) H(jw)^H = |H_f(jw) + H_r(jw) e^{-j w tau}|^2 G(f),   w = 2 pi f

with ``H_f``, ``H_r`` the responses to the front and rear road inputs (:func:`.analysis.frf`,
``input="both"`` gives the bracket directly). With wheels the road acts on the tyres through
the model's input matrices; with actuators the force inputs are held at 0 (passive).
RMS values are ``sqrt(int S_y df)`` over the road band ``[V n_min, V n_max]`` (the road has
no power outside it); the ISO 2631-1 weighted value is
``a_w = sqrt(int |W(j 2 pi f)|^2 S_acc(f) df)`` with :func:`.comfort.weighting_response`
(the weighting's own band-limiting filters are its band, as in ``flexride comfort``).

Numerics
--------
Frequency grid (:func:`frequency_grid`): ``n_freq`` log-spaced points over the band; a uniform
grid with ``points_per_delay_period`` (25) points per period ``1 / tau`` of the wheelbase
interference ``|H_f + H_r e^{-j w tau}|^2`` (``n_max * wheelbase`` periods over the band,
whatever the speed: ~1100 points for the paper car); and, for every damped pole
``lambda = -sigma + j w_d`` with ``w_d / 2 pi`` in the band, ``points_per_mode`` points
``f = f_d + b tan(theta)`` (``b = sigma / 2 pi``, the half-power half width; theta uniform in
(-pi/2, pi/2)), which makes a resonance's Lorentzian flat in theta. Integration: trapezoid in f.
Discretization error: ``SpectralResult.rel_error`` holds, per output, the relative change of
the mean square on the coarse sub-grid (every other point of each part): an indication of
the order of the error, not a bound. Against ``scipy.integrate.quad`` (epsrel 1e-10) the
mean squares agree to <= 2.4e-4 (RMS 1.2e-4) for the presets, with wheels and a random asymmetric
vehicle at 5-40 m/s (tests/solver/test_spectral.py; ``python -m bench.spectral --accuracy``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import scipy.integrate
import scipy.linalg

from .analysis import frf
from .comfort import weighting_names, weighting_response
from .continuous import continuous_state_space
from .model import RideModel
from .road import ISO8608_GD0, iso8608_psd
from .system import OutputMap

__all__ = [
    "SpectralResult",
    "spectral_response",
    "spectral_responses",
    "spectral_table",
    "frequency_grid",
    "model_poles",
    "WEIGHTED_OUTPUT",
]

#: Output each ISO 2631-1 weighting applies to (We: rotational, the body pitch acceleration).
WEIGHTED_OUTPUT = {
    "Wk": "accel_cg",
    "Wd": "accel_cg",
    "Wf": "accel_cg",
    "We": "pitch_acceleration",
}


@dataclass(frozen=True, eq=False)
class SpectralResult:
    """Random-road response of every requested output.

    Attributes
    ----------
    freq_hz : (nf,) frequency grid (Hz), ascending, covering ``band_hz``.
    psd : (nf, ny) one-sided PSD of each output ((output unit)^2 / Hz).
    names, units : the ny outputs (columns of ``psd``).
    rms : output name -> RMS over the band (output unit).
    a_w : ``weighting``-weighted RMS of its output (``WEIGHTED_OUTPUT``; Wk: ``accel_cg``, m/s^2).
    weighting : the weighting of ``a_w``.
    weighted_rms : weighting name -> weighted RMS (Wk, Wd, Wf of ``accel_cg`` in m/s^2;
        We of ``pitch_acceleration`` in rad/s^2).
    rel_error : output name -> estimated relative error of the mean square (module docstring).
    road_class : ISO 8608 class, or None for a user ``road_psd``.
    speed_mps, n_min, n_max : the road (m/s, cycles/m); ``band_hz = (V n_min, V n_max)``.
    """

    freq_hz: np.ndarray
    psd: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]
    rms: dict[str, float]
    a_w: float
    weighting: str
    weighted_rms: dict[str, float]
    rel_error: dict[str, float]
    road_class: str | None
    speed_mps: float
    n_min: float
    n_max: float
    band_hz: tuple[float, float] = field(default=(0.0, 0.0))

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"unknown output {name!r}; known: {', '.join(self.names)}") from None

    def __getitem__(self, name: str) -> np.ndarray:
        """PSD column of output ``name``: (nf,)."""
        return self.psd[:, self.index(name)]

    def to_dict(self) -> dict:
        """JSON-able summary: ``a_w``, ``rms``, ``weighted_rms`` and the road / band (no PSD
        arrays)."""
        return {
            "a_w": float(self.a_w),
            "weighting": self.weighting,
            "rms": {k: float(v) for k, v in self.rms.items()},
            "weighted_rms": {k: float(v) for k, v in self.weighted_rms.items()},
            "units": dict(zip(self.names, self.units)),
            "road_class": self.road_class,
            "speed_mps": self.speed_mps,
            "n_min": self.n_min,
            "n_max": self.n_max,
            "band_hz": list(self.band_hz),
            "n_frequencies": int(self.freq_hz.size),
            "max_rel_error": float(max(self.rel_error.values(), default=0.0)),
        }


# ---------------------------------------------------------------------------- checks


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _road_class(road_class) -> str:
    cls = str(road_class).strip().upper() if isinstance(road_class, str) else None
    if cls not in ISO8608_GD0:
        raise ValueError(f"road_class must be one of {', '.join(ISO8608_GD0)}, got {road_class!r}")
    return cls


def _weighting(weighting) -> str:
    for name in weighting_names():
        if isinstance(weighting, str) and name.lower() == weighting.strip().lower():
            return name
    raise ValueError(f"weighting must be one of {', '.join(weighting_names())}, got {weighting!r}")


# ---------------------------------------------------------------------------- grid


def model_poles(model: RideModel) -> np.ndarray:
    """Eigenvalues (rad/s) of ``[[0, I], [-M^-1 K, -M^-1 C]]``."""
    sysm = model.system
    n = sysm.n_dof
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.linalg.solve(sysm.M, sysm.K)
    A[n:, n:] = -np.linalg.solve(sysm.M, sysm.C)
    return scipy.linalg.eigvals(A)


def _every_other(n: int) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    mask[::2] = True
    return mask


def frequency_grid(
    model: RideModel,
    f_lo_hz: float,
    f_hi_hz: float,
    n_freq: int = 401,
    points_per_mode: int = 97,
    delay_s: float = 0.0,
    points_per_delay_period: int = 25,
    *,
    poles: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Integration grid (Hz) on ``[f_lo_hz, f_hi_hz]`` and the mask of its coarse sub-grid.

    Union of ``n_freq`` log-spaced points, a uniform grid of ``points_per_delay_period``
    points per period ``1 / delay_s`` of the wheelbase interference ``|H_f + H_r e^{-jw tau}|^2``
    (``f_hi tau`` periods over the band: ``n_max * wheelbase`` of them, whatever the speed),
    and ``points_per_mode`` points ``f_d + b tan(theta)`` at every damped pole in the band
    (module docstring). The coarse sub-grid takes every other point of each part (about half
    the density everywhere) and gives the trapezoid error estimate. ``poles`` (rad/s): the
    model's, when already known (default :func:`model_poles`).
    """
    parts = [np.geomspace(f_lo_hz, f_hi_hz, int(n_freq))]
    if delay_s > 0.0:
        n_lin = int(math.ceil((f_hi_hz - f_lo_hz) * delay_s * points_per_delay_period)) + 1
        parts.append(np.linspace(f_lo_hz, f_hi_hz, max(n_lin, 3) | 1))
    theta = np.linspace(-0.5 * np.pi, 0.5 * np.pi, int(points_per_mode) + 2)[1:-1]
    for lam in model_poles(model) if poles is None else poles:
        if lam.imag <= 0.0:
            continue
        f_d, b = lam.imag / (2 * np.pi), abs(lam.real) / (2 * np.pi)
        if not f_lo_hz < f_d < f_hi_hz:
            continue
        b = max(b, 1e-6 * f_d)
        f = f_d + b * np.tan(theta)
        parts.append(f[(f > f_lo_hz) & (f < f_hi_hz)])
    masks = [_every_other(p.size) for p in parts]
    f, inverse = np.unique(np.concatenate(parts), return_inverse=True)
    coarse = np.zeros(f.size, dtype=bool)
    np.logical_or.at(coarse, inverse, np.concatenate(masks))
    coarse[0] = coarse[-1] = True
    f[0], f[-1] = f_lo_hz, f_hi_hz
    return f, coarse


# ---------------------------------------------------------------------------- main


def _mean_square(f: np.ndarray, S: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Trapezoid integral of ``S`` (nf, k) in f, and its relative change on the coarse grid
    ``keep``."""
    full = scipy.integrate.trapezoid(S, f, axis=0)
    half = scipy.integrate.trapezoid(S[keep], f[keep], axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(full > 0, np.abs(half - full) / np.where(full > 0, full, 1.0), 0.0)
    return full, rel


def _road_psd(road_class, road_psd):
    """``(class or None, G_d)``: the ISO 8608 PSD of ``road_class``, or the callable given."""
    if road_psd is None:
        cls = _road_class(road_class)

        def gd(n):
            return iso8608_psd(n, cls)

        return cls, gd
    if not callable(road_psd):
        raise ValueError(
            f"road_psd must be a callable G_d(n) in m^3, got {type(road_psd).__name__}"
        )
    return None, road_psd


def _output_names(outputs, all_names: tuple[str, ...]) -> tuple[str, ...]:
    """The requested output names (all of them for None), checked, without repeats."""
    if outputs is None:
        return all_names
    if isinstance(outputs, str):
        outputs = [outputs]
    unknown = [o for o in outputs if o not in all_names]
    if unknown:
        raise ValueError(f"outputs: unknown output {unknown[0]!r}; known: {', '.join(all_names)}")
    return tuple(dict.fromkeys(outputs))


def _output_rows(om: OutputMap, need: tuple[str, ...]) -> OutputMap:
    """The rows of ``om`` named ``need``, in that order."""
    all_names = tuple(om.names)
    rows = [all_names.index(n) for n in need]
    return OutputMap(
        need,
        om.Cq[rows],
        om.Cv[rows],
        om.Ca[rows],
        om.Du[rows],
        om.Ddu[rows],
        tuple(om.units[i] for i in rows),
    )


def _checked_band(speed_mps, n_min, n_max, n_freq, points_per_mode) -> tuple[float, float, float]:
    """``(V, n_lo, n_hi)`` checked (ValueError naming the parameter)."""
    V = _positive(speed_mps, "speed_mps")
    n_lo, n_hi = _positive(n_min, "n_min"), _positive(n_max, "n_max")
    if not n_lo < n_hi:
        raise ValueError(f"n_min ({n_lo:g}) must be < n_max ({n_hi:g}) cycles/m")
    for name, val, lo in (("n_freq", n_freq, 16), ("points_per_mode", points_per_mode, 8)):
        if (
            isinstance(val, bool)
            or not isinstance(val, (int, np.integer))
            or not lo <= val <= 1_000_000
        ):
            raise ValueError(f"{name} must be an integer in {lo}..1000000, got {val!r}")
    return V, n_lo, n_hi


def _needed_outputs(model: RideModel, outputs) -> tuple[tuple[str, ...], OutputMap]:
    """The requested output names and the OutputMap of those plus the weighted ones."""
    all_names = tuple(model.outputs.names)
    names = _output_names(outputs, all_names)
    need = tuple(
        dict.fromkeys(names + tuple(o for o in WEIGHTED_OUTPUT.values() if o in all_names))
    )
    return names, _output_rows(model.outputs, need)


def _road_grid(model, V, n_lo, n_hi, n_freq, points_per_mode, gd, poles=None):
    """``(f, coarse, G)``: the grid of the road band at ``V`` and the road's temporal PSD."""
    f, coarse = frequency_grid(
        model,
        V * n_lo,
        V * n_hi,
        int(n_freq),
        int(points_per_mode),
        model.wheelbase / V,
        poles=poles,
    )
    G = np.asarray(gd(f / V), dtype=float) / V
    if G.shape != f.shape or not np.all(np.isfinite(G)) or np.any(G < 0):
        raise ValueError("road_psd must return finite values >= 0 of the shape of n")
    return f, coarse, G


def _assemble(
    H: np.ndarray,
    f: np.ndarray,
    coarse: np.ndarray,
    G: np.ndarray,
    names: tuple[str, ...],
    sub: OutputMap,
    wname: str,
    weightings: Sequence[str] | None,
    road: tuple[str | None, float, float, float],
) -> SpectralResult:
    """The :class:`SpectralResult` of the FRF ``H`` (nf, len(sub.names)) on the grid ``f``."""
    need = tuple(sub.names)
    H2 = np.abs(H) ** 2
    cols = [need.index(n) for n in names]
    psd = H2[:, cols] * G[:, None]
    ms, rel = _mean_square(f, psd, coarse)
    weighted, wrel = {}, {}
    for w, out in WEIGHTED_OUTPUT.items():
        if out not in need or (weightings is not None and w not in weightings and w != wname):
            continue
        Sw = H2[:, need.index(out)] * G * np.abs(weighting_response(w, f)) ** 2
        m, r = _mean_square(f, Sw[:, None], coarse)
        weighted[w], wrel[f"{w}({out})"] = math.sqrt(float(m[0])), float(r[0])
    if wname not in weighted:
        raise ValueError(f"weighting {wname}: the model has no output {WEIGHTED_OUTPUT[wname]}")
    psd.setflags(write=False)
    f.setflags(write=False)
    cls, V, n_lo, n_hi = road
    return SpectralResult(
        freq_hz=f,
        psd=psd,
        names=names,
        units=tuple(sub.units[i] for i in cols),
        rms={n: math.sqrt(float(m)) for n, m in zip(names, ms)},
        a_w=weighted[wname],
        weighting=wname,
        weighted_rms=weighted,
        rel_error={n: float(r) for n, r in zip(names, rel)} | wrel,
        road_class=cls,
        speed_mps=V,
        n_min=n_lo,
        n_max=n_hi,
        band_hz=(V * n_lo, V * n_hi),
    )


def spectral_response(
    model: RideModel,
    road_class: str | None = "C",
    speed_mps: float = 20.0,
    *,
    n_min: float = 0.01,
    n_max: float = 10.0,
    road_psd: Callable[[np.ndarray], np.ndarray] | None = None,
    outputs: Sequence[str] | None = None,
    n_freq: int = 401,
    points_per_mode: int = 97,
    weighting: str = "Wk",
) -> SpectralResult:
    """PSD and RMS of the outputs of ``model`` on a stationary random road at ``speed_mps``.

    Parameters
    ----------
    model : a :class:`RideModel` (``build_model``) with ``front``, ``rear`` road inputs.
    road_class : ISO 8608 class ``"A"`` .. ``"H"`` (geometric-mean ``G_d(n0)``, waviness 2);
        ignored (may be None) when ``road_psd`` is given.
    speed_mps : V (m/s), > 0.
    n_min, n_max : spatial band (cycles/m), the road generator's defaults (0.01, 10).
    road_psd : optional callable ``G_d(n)`` (m^3, one-sided) for n (cycles/m) arrays.
    outputs : output names for ``psd`` / ``rms`` (default: all ``model.outputs.names``).
    n_freq : log-spaced base points (>= 16); ``points_per_mode`` (>= 8) per resonance.
    weighting : the ISO 2631-1 weighting of ``a_w`` (default Wk on ``accel_cg``).

    Raises ValueError naming the parameter (non-finite or non-positive speed or band, unknown
    class, output or weighting, a road PSD that is not finite and >= 0).
    """
    if not isinstance(model, RideModel):
        raise TypeError(f"model must be a RideModel (build_model), got {type(model).__name__}")
    V, n_lo, n_hi = _checked_band(speed_mps, n_min, n_max, n_freq, points_per_mode)
    wname = _weighting(weighting)
    cls, gd = _road_psd(road_class, road_psd)
    names, sub = _needed_outputs(model, outputs)
    f, coarse, G = _road_grid(model, V, n_lo, n_hi, n_freq, points_per_mode, gd)
    # the FRF of the requested outputs and the weighted ones only (rows of the model's OutputMap)
    res = frf(
        (model.system, sub), 2 * np.pi * f, input="both", wheelbase_m=model.wheelbase, speed_mps=V
    )
    return _assemble(res.H, f, coarse, G, names, sub, wname, None, (cls, V, n_lo, n_hi))


#: largest condition number of the eigenvector matrix for which :func:`spectral_responses`
#: sums the modes; above it (near-defective poles) it solves at every frequency instead
MODAL_COND_LIMIT = 1e6


@dataclass(frozen=True, eq=False)
class _ModalFrf:
    """``H(jw)`` of the road inputs from one eigen-decomposition ``A = V diag(lam) V^-1`` of
    the continuous form: ``z = sum_i V_i (V^-1 (B0 + jw B1) u)_i / (jw - lam_i)``, and the
    outputs from the displacements as :func:`.analysis.frf` forms them,
    ``y = (Cq + jw Cv - w^2 Ca) q + (Du + jw Ddu) u`` (the accelerations from ``q``, not from
    the state equation, whose terms cancel at low frequency)."""

    lam: np.ndarray  # (2n,) poles (rad/s)
    Vq: np.ndarray  # (n, 2n) displacement rows of V
    B0: np.ndarray  # (2n, 2) V^-1 B0 of the front and rear road inputs
    B1: np.ndarray  # (2n, 2) V^-1 B1
    outputs: OutputMap

    def H(self, w: np.ndarray, delay_s: float) -> np.ndarray:
        """(nw, ny) responses to the road under both wheels, the rear delayed by ``delay_s``."""
        jw = 1j * w[:, None]
        u = np.ones((w.size, 2), dtype=complex)
        u[:, 1] = np.exp(-1j * w * delay_s)
        du = jw * u
        q = ((u @ self.B0.T + du @ self.B1.T) / (jw - self.lam)) @ self.Vq.T
        om = self.outputs
        return (
            q @ om.Cq.T
            + jw * (q @ om.Cv.T)
            - (w**2)[:, None] * (q @ om.Ca.T)
            + u @ om.Du[:, :2].T
            + du @ om.Ddu[:, :2].T
        )


def _modal_frf(model: RideModel, sub: OutputMap) -> _ModalFrf | None:
    """The modal form of ``model`` for the outputs ``sub``, or None where the eigenvector
    matrix is too ill-conditioned (:data:`MODAL_COND_LIMIT`)."""
    A, B0, B1 = continuous_state_space(model.system)
    lam, V = scipy.linalg.eig(A)
    cond = np.linalg.cond(V)
    if not np.isfinite(cond) or cond > MODAL_COND_LIMIT:
        return None
    Vi = np.linalg.solve(V, np.eye(V.shape[0]))
    n = model.system.n_dof
    return _ModalFrf(lam, V[:n], Vi @ B0[:, :2], Vi @ B1[:, :2], sub)


def spectral_responses(
    model: RideModel,
    roads: Sequence[tuple[str | None, float]],
    *,
    n_min: float = 0.01,
    n_max: float = 10.0,
    road_psd: Callable[[np.ndarray], np.ndarray] | None = None,
    outputs: Sequence[str] | None = None,
    n_freq: int = 401,
    points_per_mode: int = 97,
    weighting: str = "Wk",
    weightings: Sequence[str] | None = None,
) -> list[SpectralResult]:
    """:func:`spectral_response` of one model on several roads ``(road_class, speed_mps)``.

    The frequency response comes from one eigen-decomposition of the continuous state matrix,
    shared by every road (and by the grids' resonance points): per frequency a sum over the
    poles instead of a linear solve. The results equal :func:`spectral_response`'s to ~1e-12
    relative (tests/solver/test_spectral.py); where the eigenvector matrix is ill-conditioned
    (cond > :data:`MODAL_COND_LIMIT`, near-defective poles) it solves at every frequency as
    :func:`spectral_response` does. ``weightings`` (default all) limits ``weighted_rms`` to
    those named (``weighting`` is always computed). Other arguments as
    :func:`spectral_response`; errors too, raised before any road is computed.
    """
    if not isinstance(model, RideModel):
        raise TypeError(f"model must be a RideModel (build_model), got {type(model).__name__}")
    checked = []
    for road_class, speed in roads:
        V, n_lo, n_hi = _checked_band(speed, n_min, n_max, n_freq, points_per_mode)
        checked.append((_road_psd(road_class, road_psd), V))
    wname = _weighting(weighting)
    if weightings is not None:
        weightings = tuple(_weighting(w) for w in weightings)
    names, sub = _needed_outputs(model, outputs)
    modal = _modal_frf(model, sub) if checked else None
    out = []
    for (cls, gd), V in checked:
        poles = None if modal is None else modal.lam
        f, coarse, G = _road_grid(model, V, n_lo, n_hi, n_freq, points_per_mode, gd, poles)
        w = 2 * np.pi * f
        if modal is None:
            H = frf(
                (model.system, sub), w, input="both", wheelbase_m=model.wheelbase, speed_mps=V
            ).H
        else:
            H = modal.H(w, model.wheelbase / V)
        out.append(_assemble(H, f, coarse, G, names, sub, wname, weightings, (cls, V, n_lo, n_hi)))
    return out


def spectral_table(result: SpectralResult) -> list[str]:
    """Readable lines: the weighted values, then every output's RMS with its unit."""
    lines = [
        f"road {result.road_class or 'user PSD'} at {result.speed_mps:g} m/s, "
        f"band {result.band_hz[0]:g}-{result.band_hz[1]:g} Hz ({result.n_min:g}-{result.n_max:g} "
        f"cycles/m), {result.freq_hz.size} frequencies",
        f"  a_w ({result.weighting}, {WEIGHTED_OUTPUT[result.weighting]})  {result.a_w:.6g}",
    ]
    for w, v in result.weighted_rms.items():
        unit = "rad/s^2" if w == "We" else "m/s^2"
        lines.append(f"  weighted {w:<3} ({WEIGHTED_OUTPUT[w]})  {v:.6g} {unit}")
    width = max(len(n) for n in result.names)
    lines.append(f"  {'output':<{width}}  {'RMS':>12}  unit")
    for n, u in zip(result.names, result.units):
        lines.append(f"  {n:<{width}}  {result.rms[n]:>12.6g}  {u}")
    return lines
