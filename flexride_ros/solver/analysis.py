"""Frequency and time-domain analysis of a ride model, and the paper's method as an option.

Correct physics (default)
-------------------------
* :func:`frf` -- the frequency response ``H(jw)`` of every output to the road, computed
  directly from the constant matrices (model.md §8.4: a transfer function exists)::

      H_q(jw) = (K - w^2 M + j w C)^-1 (K_in + j w C_in)              (n, m) per w
      H_y(jw) = (Cq + j w Cv - w^2 Ca) H_q(jw) + Du + j w Ddu           (ny, m) per w

  and for a single input ``front`` / ``rear`` the corresponding column, for ``both`` the
  rear input being the front one delayed by ``tau = wheelbase / speed`` (model.md §8.5)::

      H_both(jw) = H_front(jw) + H_rear(jw) exp(-j w tau)

* :func:`impulse_response` -- the EXACT response to a unit road impulse (Dirac), sampled:
  ``z~(t) = expm(A t) B`` evaluated with the transition matrix of the discretized model
  (no pulse-width approximation). Its Fourier transform is ``H(jw)``.
* :func:`sine_response` -- a time-domain run of the discretized model (exact FOH) under a
  road sine, with the steady-state amplitude and phase of every output from a least-squares
  sinusoid fit over the last whole periods.
* :func:`natural_frequencies` -- undamped natural frequencies (rad/s), from :mod:`.frequencies`.

Every entry point takes the model first: a ``RideModel``, a ``(system, outputs)`` pair, or
``system, outputs`` as two arguments (the older spelling). Results name their output columns
(``result["bounce"]``, ``result.get("pitch")``, :class:`.names.NamedColumns`).

The paper's method (reproduces its ERRORS, not physics)
-------------------------------------------------------
* :func:`paper_per_mode_response`, :func:`paper_per_mode_frf`: one 3-DOF system
  ``[y, theta, eta_i]`` per bending mode and the SUM of their rigid-body motions
  (paper eq. 36-37, model.md §8.3): rigid motion is counted once per mode.
* :func:`paper_rigid_params`, :func:`paper_rigid_model`: the rigid half car with the paper's
  Table 3 inertia ``J = m L^2 / 3`` (the inertia about the END) used as if it were about the
  CG (model.md §8.2).

Units: SI. Road elevation in m, ``omega`` in rad/s, time in s. Frequency responses are in
(output unit) per metre of road elevation; impulse responses in (output unit) per (m s) of
road impulse, i.e. (output unit)/s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
import scipy.linalg

from .batch import simulate_batch
from .discrete import DiscreteModel, discretize
from .frequencies import natural_frequencies
from .model import build_model
from .names import NamedColumns
from .params import RideParams
from .system import OutputMap, SecondOrderSystem, accepts_model, check_sizes, model_parts

__all__ = [
    "FrfResult",
    "ImpulseResult",
    "SineResult",
    "PaperPerModeResult",
    "frf",
    "input_weights",
    "impulse_response",
    "sine_response",
    "fit_sinusoid",
    "natural_frequencies",
    "paper_per_mode_systems",
    "paper_per_mode_response",
    "paper_per_mode_frf",
    "paper_rigid_params",
    "paper_rigid_model",
]

InputSel = Literal["front", "rear", "both"]
_INPUTS = ("front", "rear", "both")


# ---------------------------------------------------------------------------
# helpers


def _delay(input: str, wheelbase_m: float | None, speed_mps: float | None) -> float:
    """Rear delay ``tau = wheelbase / speed`` (s) for ``input='both'``; 0 when no speed given."""
    if input not in _INPUTS:
        raise ValueError(f"input must be one of {_INPUTS}, got {input!r}")
    if speed_mps is None:
        return 0.0
    if input != "both":
        return 0.0
    if wheelbase_m is None:
        raise ValueError("speed_mps given without wheelbase_m: the rear delay needs both")
    wb, v = float(wheelbase_m), float(speed_mps)
    if not (math.isfinite(wb) and wb >= 0.0):
        raise ValueError(f"wheelbase_m must be finite and >= 0, got {wheelbase_m!r}")
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"speed_mps must be finite and > 0, got {speed_mps!r}")
    return wb / v


def _check_two_inputs(system: SecondOrderSystem) -> None:
    if system.n_inputs != 2:
        raise ValueError(f"expected a [front, rear] input system, got inputs {system.input_names}")


def input_weights(omega_rad_s, input: InputSel = "front", delay_s: float = 0.0) -> np.ndarray:
    """Complex weights ``(n_omega, 2)`` of the [front, rear] inputs for one road input.

    ``front`` -> ``[1, 0]``, ``rear`` -> ``[0, 1]``, ``both`` -> ``[1, exp(-j w tau)]``
    (rear = front delayed by ``tau = delay_s``).
    """
    w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    out = np.zeros((w.size, 2), dtype=complex)
    if input == "front":
        out[:, 0] = 1.0
    elif input == "rear":
        out[:, 1] = 1.0
    elif input == "both":
        out[:, 0] = 1.0
        out[:, 1] = np.exp(-1j * w * float(delay_s))
    else:
        raise ValueError(f"input must be one of {_INPUTS}, got {input!r}")
    return out


def _frf_matrix(system: SecondOrderSystem, outputs: OutputMap, w: np.ndarray) -> np.ndarray:
    """``H_y(jw)`` for every input column: complex array ``(n_omega, ny, m)``."""
    jw = 1j * w[:, None, None]
    Z = system.K[None] - (w**2)[:, None, None] * system.M[None] + jw * system.C[None]
    F = system.K_in[None] + jw * system.C_in[None]
    Hq = np.linalg.solve(Z, F)  # (nw, n, m)
    Cy = outputs.Cq[None] + jw * outputs.Cv[None] - (w**2)[:, None, None] * outputs.Ca[None]
    return Cy @ Hq + outputs.Du[None] + jw * outputs.Ddu[None]  # (nw, ny, m)


# ---------------------------------------------------------------------------
# frequency response


@dataclass(frozen=True, eq=False)
class FrfResult(NamedColumns):
    """Frequency response of the outputs to one road input.

    Attributes
    ----------
    omega : (n_omega,) angular frequencies (rad/s).
    H : (n_omega, ny) complex; output per metre of road elevation amplitude
        (``y = Re(H A e^{jwt})`` for a road ``A e^{jwt}`` at the front, or the rear for
        ``input='rear'``).
    output_names, output_units : of the ny outputs.
    input : ``'front'``, ``'rear'`` or ``'both'``.
    delay_s : rear delay tau (s) used for ``'both'`` (0: both wheels in phase).
    """

    omega: np.ndarray
    H: np.ndarray
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    input: str
    delay_s: float

    _names_field = "output_names"
    _values_field = "H"  # result["bounce"]: (n_omega,) complex

    @property
    def magnitude(self) -> np.ndarray:
        """``|H|`` (n_omega, ny)."""
        return np.abs(self.H)

    @property
    def phase_rad(self) -> np.ndarray:
        """``angle(H)`` (rad) in (-pi, pi], (n_omega, ny)."""
        return np.angle(self.H)


@accepts_model
def frf(
    model,
    omega_rad_s,
    *,
    input: InputSel = "front",
    wheelbase_m: float | None = None,
    speed_mps: float | None = None,
) -> FrfResult:
    """Frequency response ``H(jw)`` of all outputs, computed directly (no time stepping).

    Parameters
    ----------
    model : a ``RideModel`` or ``(system, outputs)`` (``frf(system, outputs, omega)`` works too).
    omega_rad_s : angular frequencies (rad/s), any shape (flattened), >= 0.
    input : ``'front'``, ``'rear'`` or ``'both'`` (road, per metre), or the name of another
        input column of ``system`` such as ``'force_front'`` (``actuators.enabled``; per newton).
    wheelbase_m, speed_mps : for ``'both'``, the rear input is the front one delayed by
        ``tau = wheelbase_m / speed_mps``; without ``speed_mps`` both wheels move in phase.
        ``wheelbase_m`` defaults to ``model.wheelbase`` for a ``RideModel``.

    Returns
    -------
    FrfResult with ``H`` (n_omega, ny) complex.

    Notes
    -----
    One batched ``np.linalg.solve`` over the stack of dynamic stiffness matrices
    ``K - w^2 M + j w C``. Raises ``numpy.linalg.LinAlgError`` at an undamped resonance.
    """
    system, outputs = model_parts(model)
    if wheelbase_m is None:
        wheelbase_m = getattr(model, "wheelbase", None)
    check_sizes(system, outputs)
    w = np.asarray(omega_rad_s, dtype=float).ravel()
    if not np.all(np.isfinite(w)):
        raise ValueError("omega_rad_s holds non-finite values")
    if input not in _INPUTS and input in system.input_names:
        # another input column, e.g. an actuator force (outputs per newton)
        tau = 0.0
        H = _frf_matrix(system, outputs, w)[:, :, system.input_names.index(input)]
    else:
        if tuple(system.input_names[:2]) != ("front", "rear"):
            raise ValueError(f"expected [front, rear, ...] road inputs, got {system.input_names}")
        tau = _delay(input, wheelbase_m, speed_mps)
        Hm = _frf_matrix(system, outputs, w)
        weights = np.zeros((w.size, system.n_inputs), dtype=complex)
        weights[:, :2] = input_weights(w, input, tau)  # the other inputs (forces) at 0
        H = np.einsum("wym,wm->wy", Hm, weights)
    H.setflags(write=False)
    w.setflags(write=False)
    return FrfResult(
        omega=w,
        H=H,
        output_names=outputs.names,
        output_units=outputs.units,
        input=input,
        delay_s=tau,
    )


# ---------------------------------------------------------------------------
# impulse response


@dataclass(frozen=True, eq=False)
class ImpulseResult(NamedColumns):
    """Exact response to a unit road impulse ``u_j = delta(t - t_j)`` (1 m s), sampled.

    The response is ``y(t) = y_reg(t) + sum_j [direct[:, j] delta(t - t_j)
    + direct_derivative[:, j] delta'(t - t_j)]`` with ``t_front = 0`` and ``t_rear = 0``
    (``input='rear'``) or ``tau`` (``input='both'``). Only the regular part is sampled.

    Attributes
    ----------
    t : (N,) times (s), ``t_k = k dt``.
    y : (N, ny) regular part ``y_reg(t_k)`` ((output unit)/s per m s of road impulse);
        at an impulse instant the value is the right limit ``t -> t_j+``.
    direct, direct_derivative : (ny, 2) coefficients of the Dirac and its derivative in the
        output for a unit impulse on [front, rear] (the feed-through ``Ds`` and ``Dd`` of the
        discrete model). Displacements have neither; accelerations and suspension forces do.
    output_names, output_units, input, delay_s : as in :class:`FrfResult`.
    dt : sample time (s).

    Notes
    -----
    The Fourier transform ``int y e^{-jwt} dt + sum_j w_j (direct_j + j w direct_derivative_j)``
    (``w_j`` the input weights of :func:`input_weights`) equals :func:`frf`'s ``H``.
    The sampled ``y_reg`` jumps at ``t = 0`` (and at ``tau``): integrate with half weight
    there (trapezoid) when building a spectrum, and choose ``dt`` with ``tau / dt`` integer.
    """

    t: np.ndarray
    y: np.ndarray
    direct: np.ndarray
    direct_derivative: np.ndarray
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    input: str
    delay_s: float
    dt: float

    _names_field = "output_names"
    _values_field = "y"


def _propagate(Phi: np.ndarray, z0: np.ndarray, n: int) -> np.ndarray:
    """``[z0, Phi z0, Phi^2 z0, ...]`` (n, nz, c) by doubling (log2(n) matrix products)."""
    Z = z0[None]
    P = Phi
    while Z.shape[0] < n:
        Z = np.concatenate([Z, np.einsum("ij,kjc->kic", P, Z)], axis=0)
        P = P @ P
    return Z[:n]


@accepts_model
def impulse_response(
    model,
    duration_s: float,
    dt: float,
    *,
    input: InputSel = "front",
    wheelbase_m: float | None = None,
    speed_mps: float | None = None,
) -> ImpulseResult:
    """Exact (sampled) response of all outputs to a unit road impulse.

    Method: with the shifted state ``z~ = z - B1 u`` of :mod:`.discrete`, a Dirac
    ``u = e_j delta(t - t_j)`` gives ``z~(t) = expm(A (t - t_j)) B e_j`` for ``t > t_j``;
    it is propagated with the exact transition matrix ``Phi = expm(A dt)`` of the
    discretized model, and a delayed rear impulse (``input='both'``, ``t_j = tau`` off the
    grid) is started with ``expm(A (t_k - tau))``. Outputs are ``y = Cz z~`` plus the
    Dirac feed-through terms reported in :class:`ImpulseResult`. No pulse-width
    approximation: the samples are exact to rounding for any ``dt``.

    Parameters
    ----------
    model : a ``RideModel`` or ``(system, outputs)`` (or ``system, outputs`` as two arguments).
    duration_s : record length T (s); samples ``t_k = k dt``, ``k = 0 .. round(T/dt)``.
    dt : sample time (s).
    input, wheelbase_m, speed_mps : as in :func:`frf`.
    """
    system, outputs = model_parts(model)
    if wheelbase_m is None:
        wheelbase_m = getattr(model, "wheelbase", None)
    _check_two_inputs(system)
    check_sizes(system, outputs)
    tau = _delay(input, wheelbase_m, speed_mps)
    dm = discretize(system, outputs, dt)
    T = float(duration_s)
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"duration_s must be positive and finite, got {duration_s!r}")
    N = int(round(T / dm.dt)) + 1
    t = np.arange(N) * dm.dt
    y = np.zeros((N, dm.n_outputs))
    # (input column, impulse time): front at 0, rear at 0 alone or at tau behind the front
    hits = {"front": [(0, 0.0)], "rear": [(1, 0.0)], "both": [(0, 0.0), (1, tau)]}[input]
    for j, tj in hits:
        k0 = int(math.ceil(tj / dm.dt - 1e-9))  # first sample at or after t_j
        if k0 >= N:
            continue
        z0 = dm.B[:, j]
        offset = k0 * dm.dt - tj
        if offset > 0.0:
            z0 = scipy.linalg.expm(dm.A * offset) @ z0
        Z = _propagate(dm.Phi, z0[:, None], N - k0)[..., 0]  # (N - k0, nz)
        y[k0:] += Z @ dm.Cz.T
    for a in (t, y):
        a.setflags(write=False)
    return ImpulseResult(
        t=t,
        y=y,
        direct=np.array(dm.Ds),
        direct_derivative=np.array(dm.Dd),
        output_names=outputs.names,
        output_units=outputs.units,
        input=input,
        delay_s=tau,
        dt=dm.dt,
    )


# ---------------------------------------------------------------------------
# sine response


def fit_sinusoid(
    t, y, omega_rad_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares fit ``y ~ a sin(w t + phi) + c`` of each column of ``y`` (N, ny).

    Returns ``(amplitude, phase_rad, offset, residual)`` (each (ny,)); ``residual`` is the RMS
    of the fit error divided by the amplitude (~0 for a settled sinusoid; meaningless when the
    amplitude is ~0).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    y2 = y.reshape(len(t), -1)
    X = np.column_stack([np.sin(omega_rad_s * t), np.cos(omega_rad_s * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(X, y2, rcond=None)
    a, b, c = coef
    amp = np.hypot(a, b)
    phase = np.arctan2(b, a)
    rms = np.sqrt(np.mean((y2 - X @ coef) ** 2, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        resid = np.where(
            amp > 0, rms / np.where(amp > 0, amp, 1.0), np.where(rms > 0, np.inf, 0.0)
        )
    return amp, phase, c, resid


@dataclass(frozen=True, eq=False)
class SineResult(NamedColumns):
    """Response to a road sine and its fitted steady state.

    Attributes
    ----------
    t : (N,) s.  u : (N, 2) road [front, rear] (m).  y : (N, ny) outputs.
    omega : rad/s.  amplitude_in : road amplitude A (m).
    amplitude, phase_rad, offset : (ny,) steady state ``y ~ amplitude sin(w t + phase) + offset``
        fitted over the last ``n_periods`` whole periods; the phase is relative to the
        reference road ``A sin(w t)`` (front for ``'front'``/``'both'``, rear for ``'rear'``).
    fit_residual : (ny,) RMS fit error / amplitude (a large value: not yet steady).
    input, delay_s, n_periods, dt : as requested.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    omega: float
    amplitude_in: float
    amplitude: np.ndarray
    phase_rad: np.ndarray
    offset: np.ndarray
    fit_residual: np.ndarray
    input: str
    delay_s: float
    n_periods: int
    dt: float

    _names_field = "output_names"
    _values_field = "y"

    @property
    def gain(self) -> np.ndarray:
        """Complex steady-state gain ``amplitude / A * exp(j phase)`` (compare with frf's H)."""
        return self.amplitude / self.amplitude_in * np.exp(1j * self.phase_rad)


def _sine_road(t: np.ndarray, amplitude: float, w: float, input: str, tau: float) -> np.ndarray:
    """[front, rear] road for a sine that starts at t = 0 (zero before: the road is flat)."""

    def s(tt):
        return np.where(tt >= 0.0, amplitude * np.sin(w * tt), 0.0)

    u = np.zeros((len(t), 2))
    if input in ("front", "both"):
        u[:, 0] = s(t)
    if input == "rear":
        u[:, 1] = s(t)
    elif input == "both":
        u[:, 1] = s(t - tau)
    return u


def _simulate(dm: DiscreteModel, u: np.ndarray) -> np.ndarray:
    """Outputs (N, ny) of the discretized model for the road u (N, 2), batch convention."""
    return np.asarray(simulate_batch(dm, u).outputs)


@accepts_model
def sine_response(
    model,
    amplitude_m: float,
    omega_rad_s: float,
    duration_s: float,
    dt: float,
    *,
    input: InputSel = "front",
    wheelbase_m: float | None = None,
    speed_mps: float | None = None,
    n_periods: int = 4,
) -> SineResult:
    """Time response to a road sine with the discretized model, and its steady state.

    The road is ``A sin(w t)`` for ``t >= 0`` (0 before) at the front (``'front'``,
    ``'both'``) or rear (``'rear'``); for ``'both'`` the rear follows the same road delayed
    by ``tau = wheelbase / speed`` (0 until ``tau``). The model starts at rest in static
    equilibrium (batch convention) and is stepped with the exact FOH discretization
    (:func:`.discrete.discretize`, :func:`.batch.simulate_batch`).  Amplitude and phase are
    a least-squares fit of ``a sin + b cos + c`` over the last ``n_periods`` whole periods.

    Parameters
    ----------
    model : a ``RideModel`` or ``(system, outputs)`` (or ``system, outputs`` as two arguments).
    amplitude_m : road amplitude A (m).  omega_rad_s : w (rad/s) > 0.
    duration_s : length (s); must leave ``n_periods`` periods after the last input starts.
        The transient must have decayed by then (check ``fit_residual``).
    dt : sample time (s); ``w dt`` small (say < 0.1) for the FOH road to follow the sine.
        Accelerations are instantaneous samples here (``acceleration_output="instant"``).

    Accuracy: the FOH road's fundamental has gain ``1 - (w dt)^2 / 12``, while the sampled
    ``u_k`` enters the outputs through the feed-through ``Ds`` unfiltered: an error of about
    ``(w dt)^2 / 12 |Ds| A``, not relative to the output (eta velocities at low frequency, which
    nearly cancel, are the sensitive case). Outputs with a
    road-velocity feed-through (accelerations, suspension forces: ``Dd != 0``) see the left
    slope of the sampled road, which lags ``u'`` by ``w dt / 2`` rad: an extra error of about
    ``(w dt / 2) |Dd| w A`` that can be large relative to a small acceleration (the
    feed-through nearly cancels the state part at low frequency). Use :func:`frf` for exact
    steady-state gains; this function is the time-domain cross-check.
    """
    system, outputs = model_parts(model)
    if wheelbase_m is None:
        wheelbase_m = getattr(model, "wheelbase", None)
    _check_two_inputs(system)
    w = float(omega_rad_s)
    if not (math.isfinite(w) and w > 0):
        raise ValueError(f"omega_rad_s must be positive and finite, got {omega_rad_s!r}")
    A = float(amplitude_m)
    tau = _delay(input, wheelbase_m, speed_mps)
    n_periods = int(n_periods)
    if n_periods < 1:
        raise ValueError("n_periods must be >= 1")
    dm = discretize(
        system, outputs, dt, acceleration_output="instant"
    )  # the sample values the notes describe
    N = int(round(float(duration_s) / dm.dt)) + 1
    t = np.arange(N) * dm.dt
    window = n_periods * 2.0 * math.pi / w
    t_start = t[-1] - window
    if t_start < (tau if input == "both" else 0.0):
        raise ValueError(
            f"duration_s = {duration_s} s leaves no {n_periods} steady periods "
            f"(window {window:.4g} s, rear delay {tau:.4g} s)"
        )
    u = _sine_road(t, A, w, input, tau)
    y = _simulate(dm, u)
    sel = t >= t_start - 1e-12
    amp, ph, off, res = fit_sinusoid(t[sel], y[sel], w)
    for a in (t, u, y, amp, ph, off, res):
        a.setflags(write=False)
    return SineResult(
        t=t,
        u=u,
        y=y,
        output_names=outputs.names,
        output_units=outputs.units,
        omega=w,
        amplitude_in=A,
        amplitude=amp,
        phase_rad=ph,
        offset=off,
        fit_residual=res,
        input=input,
        delay_s=tau,
        n_periods=n_periods,
        dt=dm.dt,
    )


# ---------------------------------------------------------------------------
# the paper's method -- reproduces its errors (model.md §8.2, §8.3), NOT physics


def _flexible_params(params: RideParams, n_modes: int) -> RideParams:
    """The flexible model with ``n_modes`` BENDING eigenmodes as coordinates (one per 3-DOF
    system of the paper): the analytical (or FEM) basis, never the augmented one, whose first
    two shapes are the chordless parts of the rigid-like modes."""
    n_modes = int(n_modes)
    if n_modes < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes}")
    basis = "fem" if params.model.basis == "fem" else "analytical"
    return dataclasses.replace(
        params,
        model=dataclasses.replace(
            params.model, type="flexible", flexible_modes=n_modes, basis=basis
        ),
    )


def _sub_system(
    system: SecondOrderSystem, outputs: OutputMap, idx: Sequence[int]
) -> tuple[SecondOrderSystem, OutputMap]:
    ix = np.asarray(idx)
    sub = SecondOrderSystem(
        M=system.M[np.ix_(ix, ix)],
        C=system.C[np.ix_(ix, ix)],
        K=system.K[np.ix_(ix, ix)],
        K_in=system.K_in[ix],
        C_in=system.C_in[ix],
        dof_names=tuple(system.dof_names[i] for i in ix),
        input_names=system.input_names,
    )
    out = OutputMap(
        names=outputs.names,
        Cq=outputs.Cq[:, ix],
        Cv=outputs.Cv[:, ix],
        Ca=outputs.Ca[:, ix],
        Du=outputs.Du,
        Ddu=outputs.Ddu,
        units=outputs.units,
    )
    return sub, out


def paper_per_mode_systems(
    params: RideParams, n_modes: int = 4
) -> tuple[tuple[SecondOrderSystem, OutputMap], ...]:
    """PAPER'S ERROR (eq. 32-37), not physics: the ``n_modes`` separate 3-DOF systems.

    System ``i`` is the ``[y, theta, eta_i]`` sub-block (rows and columns) of the coupled
    model ``build_model(params)`` with ``n_modes`` bending modes -- the same ``M, C, K,
    K_in, C_in`` -- and its output map is the matching column block of the coupled output
    map. Summing these systems' outputs is the paper's method; the correct model is the
    single coupled system in which all modes share ``y`` and ``theta``.

    ``n_modes`` counts per-mode systems (bending modes eta_1 .. eta_n). The paper speaks of
    "the first four modes" (two rigid-like + two bending); it sums one system per mode,
    and the rigid motion it multiplies is the same either way (each system reproduces it).
    """
    model = build_model(_flexible_params(params, n_modes))
    sysm, outm = model.system, model.outputs
    n_b = sysm.n_dof - 2
    if n_b != int(n_modes):
        raise RuntimeError(f"build_model returned {n_b} bending modes, asked for {n_modes}")
    return tuple(_sub_system(sysm, outm, (0, 1, 2 + i)) for i in range(n_b))


@dataclass(frozen=True, eq=False)
class PaperPerModeResult(NamedColumns):
    """PAPER'S ERROR, not physics: summed outputs of the per-mode 3-DOF systems.

    Attributes
    ----------
    t : (N,) s.  y : (N, ny) the paper's summed outputs (eq. 36-37: bounce and pitch add up
    one rigid-body motion per mode; deflections add the modal contributions, eq. 35).
    per_mode : (n_modes, N, ny) the outputs of each 3-DOF system.
    output_names, output_units : as the coupled model's.
    """

    t: np.ndarray
    y: np.ndarray
    per_mode: np.ndarray
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]

    _names_field = "output_names"
    _values_field = "y"


def paper_per_mode_response(
    params: RideParams, u, dt: float, n_modes: int = 4
) -> PaperPerModeResult:
    """REPRODUCES THE PAPER'S ERROR (eq. 36-37, model.md §8.3), not physics.

    Solves one 3-DOF system ``[y, theta, eta_i]`` per bending mode
    (:func:`paper_per_mode_systems`) under the same road ``u`` (N, 2) [front, rear] (m,
    sampled every ``dt`` s) with the exact FOH discretization and batch convention (start in
    static equilibrium for ``u[0]``), and ADDS their outputs, so that the rigid-body motion
    is counted ``n_modes`` times: with four systems a 0.01 m, 1.57 rad/s road sine gives
    ~0.04 m bounce where the correct coupled model gives ~0.01 m.
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 2 or u.shape[1] != 2:
        raise ValueError(f"u must have shape (N, 2) [front, rear], got {u.shape}")
    per = []
    outm = None
    for sub, out in paper_per_mode_systems(params, n_modes):
        per.append(_simulate(discretize(sub, out, dt), u))
        outm = out
    per_mode = np.stack(per)
    y = per_mode.sum(axis=0)
    t = np.arange(u.shape[0]) * float(dt)
    for a in (t, y, per_mode):
        a.setflags(write=False)
    return PaperPerModeResult(
        t=t, y=y, per_mode=per_mode, output_names=outm.names, output_units=outm.units
    )


def paper_per_mode_frf(
    params: RideParams,
    omega_rad_s,
    n_modes: int = 4,
    *,
    input: InputSel = "front",
    wheelbase_m: float | None = None,
    speed_mps: float | None = None,
) -> FrfResult:
    """REPRODUCES THE PAPER'S ERROR (model.md §8.3), not physics: the sum of the FRFs of the
    per-mode 3-DOF systems (the frequency-domain counterpart of
    :func:`paper_per_mode_response`; e.g. its bounce tends to ``n_modes`` at w -> 0)."""
    res = [
        frf(s, o, omega_rad_s, input=input, wheelbase_m=wheelbase_m, speed_mps=speed_mps)
        for s, o in paper_per_mode_systems(params, n_modes)
    ]
    H = sum(r.H for r in res)
    H.setflags(write=False)
    r0 = res[0]
    return FrfResult(
        omega=r0.omega,
        H=H,
        output_names=r0.output_names,
        output_units=r0.output_units,
        input=input,
        delay_s=r0.delay_s,
    )


def paper_rigid_params(params: RideParams) -> RideParams:
    """REPRODUCES THE PAPER'S ERROR (Table 3, model.md §8.2), not physics.

    The rigid model with ``J = m L^2 / 3`` (the beam's inertia about its END, 4x the
    ``m L^2 / 12`` about the CG) used as the pitch inertia about the CG at ``L / 2``.
    This alone lowers the rigid pitch frequency from ~18.26 to ~9.13 rad/s on the paper
    vehicle (the paper's "sluggish rigid pitch").
    """
    v = params.vehicle
    J_end = v.mass * v.length**2 / 3.0
    return dataclasses.replace(
        params,
        vehicle=dataclasses.replace(v, pitch_inertia=J_end, cg_position=v.length / 2.0),
        model=dataclasses.replace(params.model, type="rigid"),
    )


def paper_rigid_model(params: RideParams):
    """REPRODUCES THE PAPER'S ERROR: ``build_model(paper_rigid_params(params))``."""
    return build_model(paper_rigid_params(params))
