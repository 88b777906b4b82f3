"""Physics checks shared by every entry point (CLI, params files, the node): ROS-free.

One validator, three stages, each raising :class:`ValidationError` (a ``ValueError``) whose
message is one line naming the parameter and the reason:

* :func:`check_physics` (called by ``params_from_mapping`` on every parameter set): every
  dimensional value lies in the range the model is built and tested for
  (:data:`PHYSICAL_RANGES`), and the dimensionless spring-to-beam ratio ``k L^3 / (E I)``
  lies where the analytical mode search converges (:data:`SPRING_BEAM_RATIO`).
  Values outside these ranges overflow (``mass 1e-300``), divide by zero (``length 1e-300``)
  or defeat the root search (tiny springs, huge ``E I``) before any pole exists to check.
* :func:`check_model`: a built model's poles are finite and not unstable.
* :func:`check_discrete`: its discretization at ``dt`` is finite and its transition matrix
  has spectral radius <= 1 (+ rounding).

The node calls the same three functions: ``params_from_mapping`` (start-up and every
SetParameters), then ``check_model(build_model(p))`` and ``check_discrete(discretize(m, dt))``
before swapping the running model; a failure is the rejection reason.

Also :func:`check_number` (one option or parameter: type, range, finite) and
:func:`check_finite_result` (a result that is not finite is an error with its cause,
never printed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

__all__ = [
    "ValidationError",
    "PHYSICAL_RANGES",
    "SPRING_BEAM_RATIO",
    "ROAD_MAX_ABS_M",
    "check_number",
    "check_physics",
    "check_model",
    "check_discrete",
    "check_finite_result",
    "check_road_values",
]


class ValidationError(ValueError):
    """A value is outside what the model can represent; the message names it (one line)."""


#: |road height| above this (m) is refused, in files as on topics (the node's road.max_abs
#: default).
ROAD_MAX_ABS_M = 1.0

#: (minimum, maximum, unit) of each dimensional parameter, both inclusive; 0 stays allowed
#: where the schema gives 0 a meaning (no wheel, no damper, default inertia). The ranges span
#: a toy rig (grams, centimetres) to a heavy truck frame with margins of 10^3 or more on both
#: sides; outside them double precision overflows or the eigenproblem loses all its digits.
PHYSICAL_RANGES: dict[str, tuple[float, float, str]] = {
    "vehicle.mass": (1e-3, 1e7, "kg"),
    "vehicle.length": (1e-2, 1e3, "m"),
    "vehicle.youngs_modulus": (1e3, 1e13, "Pa"),
    "vehicle.area_moment": (1e-16, 10.0, "m^4"),
    "vehicle.density": (1.0, 1e6, "kg/m^3"),
    "suspension.front.stiffness": (1e-3, 1e10, "N/m"),
    "suspension.rear.stiffness": (1e-3, 1e10, "N/m"),
    "suspension.front.damping": (0.0, 1e8, "N s/m"),
    "suspension.rear.damping": (0.0, 1e8, "N s/m"),
    "wheels.front.mass": (0.0, 1e6, "kg"),
    "wheels.rear.mass": (0.0, 1e6, "kg"),
    "wheels.front.tyre_stiffness": (0.0, 1e10, "N/m"),
    "wheels.rear.tyre_stiffness": (0.0, 1e10, "N/m"),
    "wheels.front.tyre_damping": (0.0, 1e8, "N s/m"),
    "wheels.rear.tyre_damping": (0.0, 1e8, "N s/m"),
}
#: nonzero values of these must be at least this fraction of the reference (the rest: maximum)
_RELATIVE = {
    # pitch inertia relative to m L^2 (a uniform beam: 1/12); tiny values make M singular
    "vehicle.pitch_inertia": (1e-4, 10.0, "vehicle.mass * vehicle.length^2"),
    # an unsprung mass far below the body mass gives a wheel-hop pole beyond any step rate
    "wheels.front.mass": (1e-6, 1e3, "vehicle.mass"),
    "wheels.rear.mass": (1e-6, 1e3, "vehicle.mass"),
}
#: k L^3 / (E I) of each spring (paper vehicle ~0.5, rig ~20): the analytical root search
#: resolves the rigid-like roots only within this window.
SPRING_BEAM_RATIO = (1e-6, 1e6)
_SEGMENT_RANGES = {
    "chassis.segment_bending_stiffness": (1e-10, 1e14, "N m^2"),
    "chassis.segment_mass_per_length": (1e-4, 1e7, "kg/m"),
    "chassis.lumped_masses": (1e-6, 1e7, "kg"),
    "chassis.lumped_inertias": (0.0, 1e7, "kg m^2"),
}


def check_number(
    name: str,
    value: object,
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    integer: bool = False,
    exclusive_min: bool = False,
    unit: str = "",
) -> float | int:
    """``value`` as a finite float (or int with ``integer``) in [minimum, maximum]; else
    :class:`ValidationError` ``"<name>: must be ..., got <value>"``."""
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or value is None:
        raise ValidationError(f"{name}: expected {kind}, got {value!r}")
    try:
        f = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValidationError(f"{name}: expected {kind}, got {value!r}") from None
    if not math.isfinite(f):
        raise ValidationError(f"{name}: must be finite, got {value!r}")
    if integer and f != int(f):
        raise ValidationError(f"{name}: expected an integer, got {value!r}")
    u = f" {unit}" if unit else ""
    lo = "" if minimum is None else (f"> {minimum:g}" if exclusive_min else f">= {minimum:g}")
    if (
        minimum is not None
        and (f <= minimum if exclusive_min else f < minimum)
        or maximum is not None
        and f > maximum
    ):
        span = (
            lo
            if maximum is None
            else (f"<= {maximum:g}" if minimum is None else f"{lo} and <= {maximum:g}")
        )
        raise ValidationError(f"{name}: must be {span}{u}, got {value!r}")
    return int(f) if integer else f


def _range_error(key: str, value: float, lo: float, hi: float, unit: str) -> ValidationError:
    return ValidationError(
        f"{key}: {value:g} {unit} is outside the range the model is built for "
        f"[{lo:g}, {hi:g}] {unit}"
    )


def _flat(params) -> dict[str, object]:
    """The dotted values checked here, read from RideParams' attributes (no import of params.py:
    it imports this module)."""
    v, s, w, c = params.vehicle, params.suspension, params.wheels, params.chassis
    flat: dict[str, object] = {
        "vehicle.mass": v.mass,
        "vehicle.length": v.length,
        "vehicle.youngs_modulus": v.youngs_modulus,
        "vehicle.area_moment": v.area_moment,
        "vehicle.density": v.density,
        "vehicle.pitch_inertia": v.pitch_inertia or 0.0,
    }
    for corner in ("front", "rear"):
        flat[f"suspension.{corner}.stiffness"] = getattr(s, corner).stiffness
        flat[f"suspension.{corner}.damping"] = getattr(s, corner).damping
        for k in ("mass", "tyre_stiffness", "tyre_damping"):
            flat[f"wheels.{corner}.{k}"] = getattr(getattr(w, corner), k)
    for k in (
        "segment_ends",
        "segment_bending_stiffness",
        "segment_mass_per_length",
        "lumped_masses",
        "lumped_inertias",
    ):
        flat[f"chassis.{k}"] = list(getattr(c, k))
    return flat


def check_physics(params, where: str = "") -> None:
    """Raise :class:`ValidationError` if a value of ``params`` (RideParams) is outside
    :data:`PHYSICAL_RANGES` or the spring-to-beam ratio outside :data:`SPRING_BEAM_RATIO`.

    ``where`` (a file name) prefixes the message."""
    pre = f"{where}: " if where else ""
    flat = _flat(params)
    for key, (lo, hi, unit) in PHYSICAL_RANGES.items():
        v = float(flat[key])
        if v == 0.0 and lo == 0.0:
            continue
        if key in _RELATIVE and v == 0.0:
            continue
        if not lo <= v <= hi:
            raise ValidationError(pre + str(_range_error(key, v, lo, hi, unit)))
    mass, length = float(flat["vehicle.mass"]), float(flat["vehicle.length"])
    refs = {"vehicle.mass * vehicle.length^2": mass * length**2, "vehicle.mass": mass}
    for key, (lo, hi, ref_name) in _RELATIVE.items():
        v = float(flat[key])
        if v == 0.0:
            continue
        r = v / refs[ref_name]
        if not lo <= r <= hi:
            raise ValidationError(
                f"{pre}{key}: {v:g} is {r:.3g} x {ref_name}; the model needs "
                f"{lo:g} .. {hi:g} x {ref_name}"
            )
    for key, (lo, hi, unit) in _SEGMENT_RANGES.items():
        for v in flat.get(key) or ():
            if (v != 0.0 or lo > 0.0) and not lo <= float(v) <= hi:
                raise ValidationError(pre + str(_range_error(key, float(v), lo, hi, unit)))
    segmented = bool(flat.get("chassis.segment_ends"))
    ei = (
        min(flat["chassis.segment_bending_stiffness"])
        if segmented
        else float(flat["vehicle.youngs_modulus"]) * float(flat["vehicle.area_moment"])
    )
    if params.model.type == "flexible":
        lo, hi = SPRING_BEAM_RATIO
        for corner in ("front", "rear"):
            k = float(flat[f"suspension.{corner}.stiffness"])
            ratio = k * length**3 / ei
            if not lo <= ratio <= hi:
                raise ValidationError(
                    f"{pre}suspension.{corner}.stiffness: k L^3 / (E I) = {ratio:.3g} "
                    f"(k = {k:g} N/m, L = {length:g} m, E I = {ei:g} N m^2) is outside "
                    f"{lo:g} .. {hi:g}, where the flexible "
                    "model's modes can be computed; use model.type rigid for a beam this stiff"
                )


def _poles(system) -> np.ndarray:
    M, C, K = (np.asarray(a, dtype=float) for a in (system.M, system.C, system.K))
    n = M.shape[0]
    # condition of the diagonally scaled M: the DOFs mix units (m, rad, modal, wheel), which
    # alone gives cond(M) ~1e15 for valid models (wheels + a lumped mass without inertia)
    d = np.sqrt(np.abs(np.diag(M)))
    cond = (
        np.linalg.cond(M / np.outer(d, d)) if np.all(d > 0) and np.all(np.isfinite(d)) else np.inf
    )
    if not np.isfinite(cond) or cond > 1e12:
        raise ValidationError(
            f"the mass matrix is singular or ill-conditioned (condition number {cond:.3g}): "
            "check vehicle.mass, vehicle.pitch_inertia, wheels.*.mass, chassis.lumped_*"
        )
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    if not np.all(np.isfinite(A)):
        raise ValidationError(
            "the model's state matrix is not finite (stiffness / mass ratios overflow)"
        )
    return np.linalg.eigvals(A)


def check_model(model) -> np.ndarray:
    """Poles (1/s) of a built model (RideModel or SecondOrderSystem); raise
    :class:`ValidationError` if one is not finite or has a positive real part beyond
    rounding (``Re s > 1e-9 |s|``: undamped models sit on the imaginary axis)."""
    system = getattr(model, "system", model)
    poles = _poles(system)
    if not np.all(np.isfinite(poles)):
        raise ValidationError(
            "the model has non-finite poles: check the stiffness and mass values"
        )
    scale = max(float(np.max(np.abs(poles))), 1e-300)
    bad = poles.real > 1e-9 * scale + 1e-12
    if np.any(bad):
        s = poles[bad][0]
        raise ValidationError(
            f"the model is unstable (pole {s.real:.4g}{s.imag:+.4g}j 1/s): check the stiffness "
            "and damping values (negative or inconsistent?)"
        )
    return poles


def check_discrete(dm) -> None:
    """Raise :class:`ValidationError` if a DiscreteModel's matrices are not finite or its
    transition matrix grows (spectral radius > 1 + 1e-9)."""
    for name in ("Phi", "G0", "G1", "B1", "Cz", "Ds", "Dd"):
        a = getattr(dm, name)
        if not np.all(np.isfinite(a)):
            raise ValidationError(
                f"the model discretized at dt = {dm.dt:g} s has non-finite {name}: the time "
                "step or the parameter values are out of range"
            )
    rho = float(np.max(np.abs(np.linalg.eigvals(dm.Phi)))) if dm.Phi.size else 0.0
    if rho > 1.0 + 1e-9:
        raise ValidationError(
            f"the model discretized at dt = {dm.dt:g} s grows (spectral radius {rho:.6g} > 1)"
        )


def check_finite_result(values: Mapping[str, object], what: str, cause: str = "") -> None:
    """Raise :class:`ValidationError` naming the first non-finite float of ``values``
    (``what``: the result, e.g. ``frf``; ``cause``: the likely reason, appended)."""
    for k, v in values.items():
        if isinstance(v, (float, np.floating)) and not math.isfinite(float(v)):
            more = f": {cause}" if cause else ""
            raise ValidationError(f"{what}: result {k} is {float(v)!r}{more}")


def check_road_values(
    name: str, columns: Mapping[str, np.ndarray], max_abs_m: float = ROAD_MAX_ABS_M, where=None
) -> None:
    """Raise :class:`ValidationError` if a road height exceeds ``max_abs_m`` (the node's
    ``road.max_abs``); ``where(i)`` names sample i (e.g. ``line 7``)."""
    for col, values in columns.items():
        values = np.asarray(values, dtype=float)
        bad = np.flatnonzero(~(np.abs(values) <= max_abs_m))
        if bad.size:
            i = int(bad[0])
            loc = f"{where(i)}, " if where else ""
            raise ValidationError(
                f"{name}: {loc}column {col}: |{float(values[i])!r}| m exceeds road.max_abs = "
                f"{max_abs_m:g} m"
            )
