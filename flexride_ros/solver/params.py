"""Typed parameter set of the ride model (SI units): the key schema, a mapping of keys
validated into :class:`RideParams`, and where the presets are.

Keys are dotted (``vehicle.mass``) or nested (``vehicle: {mass: ..}``).  Reading them from
a file is :mod:`flexride_ros.config.params_file`'s work (files and presets).
"""

from __future__ import annotations

import difflib
import math
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

from .checks import ValidationError, check_physics
from .number_text import is_number_text


@dataclass(frozen=True)
class Vehicle:
    """Uniform Euler-Bernoulli beam chassis."""

    mass: float = 603.043  # kg, total sprung (beam) mass m = rho A L
    length: float = 4.25  # m, beam length = distance between the spring attachment points
    youngs_modulus: float = 210e9  # Pa
    area_moment: float = 2.6e-5  # m^4
    density: float = 7850.0  # kg/m^3
    pitch_inertia: float | None = (
        None  # kg m^2 about the CG, rigid model only (default m L^2 / 12)
    )
    cg_position: float | None = None  # m from the front end, rigid model only (default L / 2)

    @property
    def area(self) -> float:
        """Cross-section area (m^2) from m = rho A L."""
        return self.mass / (self.density * self.length)

    @property
    def bending_stiffness(self) -> float:
        """E I (N m^2)."""
        return self.youngs_modulus * self.area_moment

    @property
    def mass_per_length(self) -> float:
        """Mass per unit length rho A (kg/m)."""
        return self.mass / self.length


@dataclass(frozen=True)
class Corner:
    stiffness: float  # N/m
    damping: float  # N s/m
    position: float = (
        0.0  # m: attachment distance from ITS end (front from x = 0, rear from x = L)
    )


@dataclass(frozen=True)
class Suspension:
    front: Corner = field(default_factory=lambda: Corner(35000.0, 2570.0))
    rear: Corner = field(default_factory=lambda: Corner(32000.0, 2480.0))


@dataclass(frozen=True)
class Wheel:
    """Unsprung mass and tyre of one corner; ``mass = 0`` means no wheel (the paper's model)."""

    mass: float = 0.0  # kg
    tyre_stiffness: float = 0.0  # N/m
    tyre_damping: float = 0.0  # N s/m

    @property
    def present(self) -> bool:
        return self.mass > 0.0


@dataclass(frozen=True)
class Wheels:
    front: Wheel = field(default_factory=Wheel)
    rear: Wheel = field(default_factory=Wheel)

    @property
    def any(self) -> bool:
        return self.front.present or self.rear.present


@dataclass(frozen=True)
class Chassis:
    """Non-uniform beam and lumped masses (empty = the uniform ``vehicle`` beam).

    Segment ``i`` spans ``[segment_ends[i-1], segment_ends[i]]`` (the first starts at
    x = 0, the last ends at ``vehicle.length``) with bending stiffness
    ``segment_bending_stiffness[i]`` (N m^2) and ``segment_mass_per_length[i]`` (kg/m).
    When segments are given, ``vehicle.mass/youngs_modulus/area_moment/density`` are
    not used. Lumped masses (kg) with optional rotary inertias (kg m^2, about their
    own centre) sit at ``lumped_positions`` (m from the front end).
    """

    segment_ends: tuple[float, ...] = ()
    segment_bending_stiffness: tuple[float, ...] = ()
    segment_mass_per_length: tuple[float, ...] = ()
    lumped_positions: tuple[float, ...] = ()
    lumped_masses: tuple[float, ...] = ()
    lumped_inertias: tuple[float, ...] = ()
    fem_elements: int = 0  # target elements of the FEM basis; 0 = automatic

    @property
    def segmented(self) -> bool:
        return len(self.segment_ends) > 0

    @property
    def lumped(self) -> bool:
        return len(self.lumped_masses) > 0


@dataclass(frozen=True)
class Actuators:
    enabled: bool = False  # adds the inputs force_front, force_rear (N, body up)


#: most deflection stations / seats a model may have (``output.stations``, ``output.seats``)
MAX_OUTPUT_POINTS = 1000


@dataclass(frozen=True)
class ModelOptions:
    type: str = "flexible"  # "flexible" | "rigid"
    flexible_modes: int = 0  # bending modes kept; 0 = automatic (accuracy.py; the paper kept 2)
    structural_damping: float = 0.0  # modal damping ratio of the bending modes
    basis: str = "augmented"  # "analytical" | "augmented" | "fem" (see SOLVER_KEYS)
    acceleration_output: str = (
        "triangle"  # "triangle" (sharpened, 2 dt delay) | "mean" | "instant" (see SOLVER_KEYS)
    )


@dataclass(frozen=True)
class OutputOptions:
    stations: tuple[float, ...] | None = None  # m from the front; None -> 11 equally spaced over L
    seats: tuple[float, ...] = ()  # m from the front


@dataclass(frozen=True)
class RideParams:
    vehicle: Vehicle = field(default_factory=Vehicle)
    suspension: Suspension = field(default_factory=Suspension)
    model: ModelOptions = field(default_factory=ModelOptions)
    output: OutputOptions = field(default_factory=OutputOptions)
    wheels: Wheels = field(default_factory=Wheels)
    chassis: Chassis = field(default_factory=Chassis)
    actuators: Actuators = field(default_factory=Actuators)

    @property
    def general_chassis(self) -> bool:
        """True when the beam needs the general FEM-mode path (offset springs, segments, lumped
        masses)."""
        s = self.suspension
        return bool(
            s.front.position or s.rear.position or self.chassis.segmented or self.chassis.lumped
        )


# --------------------------------------------------------------------------------------
# Schema, loading and validation
# --------------------------------------------------------------------------------------


class ParamsError(ValueError):
    """A parameter file or mapping is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class KeySpec:
    """One solver parameter: dotted name, kind, constraint, unit and description."""

    name: str
    kind: str  # "float" | "int" | "str" | "floats" | "bool"
    default: object
    unit: str
    doc: str
    minimum: float | None = None  # inclusive unless exclusive_min
    exclusive_min: bool = False
    maximum: float | None = None
    choices: tuple[str, ...] = ()


_POS = dict(minimum=0.0, exclusive_min=True)
_NONNEG = dict(minimum=0.0)
#: most bending modes a model may keep (the analytical roots and shapes are validated to 40 free
#: modes, and the augmented basis adds the two rigid-like ones); 0 asks for an automatic count
MAX_FLEXIBLE_MODES = 38
AUTO_FLEXIBLE_MODES = 0
#: why the automatic count is refused for the plain bases (parameters and build_model)
AUTO_NEEDS_AUGMENTED = (
    "the automatic count (0, the default) is for model.basis augmented only: its truncation "
    "estimate does not see the bending the plain basis misses in the rigid-like modes"
)

SOLVER_KEYS: tuple[KeySpec, ...] = (
    KeySpec(
        "vehicle.mass", "float", 603.043, "kg", "total beam (sprung) mass m = rho A L", **_POS
    ),
    KeySpec(
        "vehicle.length",
        "float",
        4.25,
        "m",
        "beam length = distance between the front and rear springs",
        **_POS,
    ),
    KeySpec("vehicle.youngs_modulus", "float", 210e9, "Pa", "Young's modulus E", **_POS),
    KeySpec("vehicle.area_moment", "float", 2.6e-5, "m^4", "area moment of inertia I", **_POS),
    KeySpec(
        "vehicle.density", "float", 7850.0, "kg/m^3", "density rho (area A = m / (rho L))", **_POS
    ),
    KeySpec(
        "vehicle.pitch_inertia",
        "float",
        0.0,
        "kg m^2",
        "rigid model only: pitch inertia about the CG; 0 means m L^2 / 12",
        **_NONNEG,
    ),
    KeySpec(
        "vehicle.cg_position",
        "float",
        0.0,
        "m",
        "rigid model only: CG distance from the front spring; 0 means L / 2",
        **_NONNEG,
    ),
    KeySpec(
        "suspension.front.stiffness", "float", 35000.0, "N/m", "front spring stiffness k1", **_POS
    ),
    KeySpec("suspension.front.damping", "float", 2570.0, "N s/m", "front damper c1", **_NONNEG),
    KeySpec(
        "suspension.rear.stiffness", "float", 32000.0, "N/m", "rear spring stiffness k2", **_POS
    ),
    KeySpec("suspension.rear.damping", "float", 2480.0, "N s/m", "rear damper c2", **_NONNEG),
    KeySpec(
        "suspension.front.position",
        "float",
        0.0,
        "m",
        "front spring attachment: distance from the front end (0 = at the end)",
        **_NONNEG,
    ),
    KeySpec(
        "suspension.rear.position",
        "float",
        0.0,
        "m",
        "rear spring attachment: distance from the rear end (0 = at the end)",
        **_NONNEG,
    ),
    KeySpec(
        "wheels.front.mass",
        "float",
        0.0,
        "kg",
        "front unsprung mass; 0 = no wheel (road on the spring)",
        **_NONNEG,
    ),
    KeySpec(
        "wheels.front.tyre_stiffness",
        "float",
        0.0,
        "N/m",
        "front tyre stiffness (needed with a wheel)",
        **_NONNEG,
    ),
    KeySpec("wheels.front.tyre_damping", "float", 0.0, "N s/m", "front tyre damping", **_NONNEG),
    KeySpec(
        "wheels.rear.mass",
        "float",
        0.0,
        "kg",
        "rear unsprung mass; 0 = no wheel (road on the spring)",
        **_NONNEG,
    ),
    KeySpec(
        "wheels.rear.tyre_stiffness",
        "float",
        0.0,
        "N/m",
        "rear tyre stiffness (needed with a wheel)",
        **_NONNEG,
    ),
    KeySpec("wheels.rear.tyre_damping", "float", 0.0, "N s/m", "rear tyre damping", **_NONNEG),
    KeySpec(
        "chassis.segment_ends",
        "floats",
        [],
        "m",
        "non-uniform beam: end of each segment from the front "
        "(increasing, last = vehicle.length); empty = uniform vehicle beam",
    ),
    KeySpec("chassis.segment_bending_stiffness", "floats", [], "N m^2", "E I of each segment"),
    KeySpec(
        "chassis.segment_mass_per_length", "floats", [], "kg/m", "mass per length of each segment"
    ),
    KeySpec(
        "chassis.lumped_positions",
        "floats",
        [],
        "m",
        "lumped masses (engine, passengers): m from the front",
    ),
    KeySpec("chassis.lumped_masses", "floats", [], "kg", "lumped masses, one per position"),
    KeySpec(
        "chassis.lumped_inertias",
        "floats",
        [],
        "kg m^2",
        "rotary inertia of each lumped mass about its centre; empty = none",
    ),
    KeySpec(
        "chassis.fem_elements",
        "int",
        0,
        "",
        "elements of the general-chassis FEM basis; 0 = automatic",
        minimum=0,
        maximum=2000,
    ),
    KeySpec(
        "actuators.enabled",
        "bool",
        False,
        "",
        "add the actuator force inputs force_front, force_rear (N, pushing the body up)",
    ),
    KeySpec(
        "model.type",
        "str",
        "flexible",
        "",
        "flexible (beam, coupled modal) or rigid (2-DOF)",
        choices=("flexible", "rigid"),
    ),
    KeySpec(
        "model.flexible_modes",
        "int",
        0,
        "",
        "bending modes kept; 0 = automatic (model.basis augmented): the fewest from 8 whose "
        "estimated truncation error meets the tolerances of docs/convergence.md for this "
        "vehicle (with or without actuators; 16 for a general chassis); 2 with model.basis "
        "analytical gives the paper's four system modes",
        minimum=0,
        maximum=MAX_FLEXIBLE_MODES,
    ),
    KeySpec(
        "model.structural_damping",
        "float",
        0.0,
        "",
        "modal damping ratio of the bending modes",
        minimum=0.0,
        maximum=0.999,
    ),
    KeySpec(
        "model.basis",
        "str",
        "augmented",
        "",
        "bending basis: analytical bending eigenmodes (n+2 DOF), augmented (adds the chordless "
        "parts of the two rigid-like modes: n+4 DOF, exact first n+2 frequencies) or FEM "
        "bending modes",
        choices=("analytical", "augmented", "fem"),
    ),
    KeySpec(
        "model.acceleration_output",
        "str",
        "triangle",
        "",
        "acceleration outputs at t_k: mean = exact mean over the step (t_k - dt, t_k] "
        "(an anti-alias against the kHz bending modes; delay dt/2), instant = the sample at "
        "t_k (aliases them at 1-4 kHz; docs/measurements.md, acceleration outputs)",
        choices=("triangle", "mean", "instant"),
    ),
    KeySpec(
        "output.stations",
        "floats",
        [],
        "m",
        "deflection stations from the front end; empty means 11 equally spaced over L",
    ),
    KeySpec(
        "output.seats",
        "floats",
        [],
        "m",
        "body points (e.g. seats) for vertical acceleration, from the front end",
    ),
)
SOLVER_KEY_NAMES: tuple[str, ...] = tuple(k.name for k in SOLVER_KEYS)
_SPECS = {k.name: k for k in SOLVER_KEYS}
# Standard ROS keys that may appear in a shared params file.
ROS_STANDARD_KEYS = ("use_sim_time", "start_type_description_service")


def _where(source: str, line: int | None) -> str:
    return f"{source}:{line}" if line else source


def _short(v: object, n: int = 60) -> str:
    """``repr(v)``, cut to about ``n`` characters (an error line stays one readable line)."""
    r = repr(v)
    if len(r) <= n:
        return r
    size = (
        f"{len(v)} characters"
        if isinstance(v, str)
        else (f"{len(v)} items" if isinstance(v, (list, tuple, dict)) else f"{len(r)} characters")
    )
    return f"{r[:n]}... ({size})"


def _looks_numeric(v: str) -> bool:
    """A string Python would read as a number ('600', '1_200.0'): quoted, or in YAML 1.1's
    spelling, which C's strtod does not read as a number."""
    try:
        float(v.replace(":", ""))
    except ValueError:
        return False
    return True


def _coerce(spec: KeySpec, value: object, where: str) -> object:
    """Convert ``value`` to the spec's kind, raising ParamsError naming the key."""
    key = spec.name

    def number(v: object) -> float:
        if isinstance(v, bool) or v is None:
            raise ParamsError(f"{where}: {key}: expected a number, got {_short(v)}")
        if isinstance(v, (int, float)):
            try:
                f = float(v)
            except OverflowError:  # a YAML integer beyond the float range
                raise ParamsError(
                    f"{where}: {key}: must be finite, got an integer of {len(str(v))} digits"
                ) from None
        elif isinstance(v, str):
            # file loaders type numbers as C's strtol / strtod read them ('4e-06' too): a
            # string here is quoted, not such a number ('6_00.0'), or beyond the double range
            if is_number_text(v):
                raise ParamsError(
                    f"{where}: {key}: must be finite, got a number beyond the double range "
                    f"({_short(v)})"
                )
            hint = (
                " (a string: a number is written without quotes, _ or :)"
                if _looks_numeric(v)
                else ""
            )
            raise ParamsError(f"{where}: {key}: expected a number, got {_short(v)}{hint}")
        else:
            raise ParamsError(
                f"{where}: {key}: expected a number, got {type(v).__name__} {_short(v)}"
            )
        if not math.isfinite(f):
            raise ParamsError(f"{where}: {key}: must be finite, got {_short(v)}")
        return f

    def check_range(f: float) -> None:
        if spec.minimum is not None:
            if spec.exclusive_min and not f > spec.minimum:
                raise ParamsError(
                    f"{where}: {key}: must be > {spec.minimum:g} {spec.unit}".rstrip()
                    + f", got {f:g}"
                )
            if not spec.exclusive_min and f < spec.minimum:
                raise ParamsError(f"{where}: {key}: must be >= {spec.minimum:g}, got {f:g}")
        if spec.maximum is not None and f > spec.maximum:
            raise ParamsError(f"{where}: {key}: must be <= {spec.maximum:g}, got {f:g}")

    if spec.kind == "float":
        f = number(value)
        check_range(f)
        return f
    if spec.kind == "int":
        f = number(value)
        if f != int(f):
            raise ParamsError(f"{where}: {key}: expected an integer, got {_short(value)}")
        check_range(f)
        return int(f)
    if spec.kind == "str":
        if not isinstance(value, str):
            raise ParamsError(
                f"{where}: {key}: expected one of {', '.join(spec.choices)}, got {_short(value)}"
            )
        if spec.choices and value not in spec.choices:
            hint = difflib.get_close_matches(value, spec.choices, n=1)
            more = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ParamsError(
                f"{where}: {key}: expected one of {', '.join(spec.choices)}, "
                f"got {_short(value)}{more}"
            )
        return value
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ParamsError(f"{where}: {key}: expected true or false, got {_short(value)}")
        return value
    if spec.kind == "floats":
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ParamsError(f"{where}: {key}: expected a list of numbers, got {_short(value)}")
        return [number(v) for v in value]
    raise AssertionError(spec.kind)  # pragma: no cover


#: Guards against pathological documents (YAML aliases can make a small file expand
#: exponentially, deep nesting exhausts the recursion limit).
MAX_KEYS = 10_000
MAX_DEPTH = 32


def flatten_params(
    mapping: Mapping,
    prefix: str = "",
    source: str = "<parameters>",
    _flat: dict[str, object] | None = None,
    _depth: int = 0,
) -> dict[str, object]:
    """``mapping`` with nested mappings joined into dotted keys (``{"a": {"b": 1}}`` ->
    ``{"a.b": 1}``; a later key replaces an earlier one of the same name), each prefixed by
    ``prefix``.  More than MAX_KEYS values or nesting deeper than MAX_DEPTH raises
    :class:`ParamsError` naming ``source``."""
    flat: dict[str, object] = {} if _flat is None else _flat
    if _depth > MAX_DEPTH:
        raise ParamsError(
            f"{source}: parameters nested deeper than {MAX_DEPTH} levels "
            f"(at {prefix.rstrip('.')!r})"
        )
    for k, v in mapping.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            flatten_params(v, name + ".", source, flat, _depth + 1)
        else:
            if len(flat) >= MAX_KEYS:
                raise ParamsError(
                    f"{source}: more than {MAX_KEYS} parameters (YAML alias expansion?)"
                )
            flat[name] = v
    return flat


class _Values:
    """The validated values of a mapping's solver keys, and the errors that name a key."""

    def __init__(self, values: dict[str, object], source: str, lines: Mapping[str, int]):
        self.values, self.source, self.lines = values, source, lines

    def get(self, key: str) -> object:
        """The value of ``key``: the one given, else the schema's default."""
        return self.values.get(key, _SPECS[key].default)

    def given(self, key: str) -> bool:
        return key in self.values

    def fail(self, key: str, reason: str) -> NoReturn:
        """Raise :class:`ParamsError` ``SOURCE[:LINE]: KEY: REASON``."""
        raise ParamsError(f"{_where(self.source, self.lines.get(key))}: {key}: {reason}")


def _schema_values(
    mapping: Mapping, source: str, allowed_extra: Iterable[str], lines: Mapping[str, int]
) -> dict[str, object]:
    """The solver keys of ``mapping`` (flattened), each converted to its kind; an unknown key
    (not a solver key, not in ``allowed_extra`` or ROS_STANDARD_KEYS) raises ParamsError with a
    "did you mean" hint."""
    flat = flatten_params(mapping, source=source)
    extra = set(allowed_extra) | set(ROS_STANDARD_KEYS)
    known = list(SOLVER_KEY_NAMES) + sorted(extra)
    values: dict[str, object] = {}
    for key, value in flat.items():
        where = _where(source, lines.get(key))
        if key in _SPECS:
            values[key] = _coerce(_SPECS[key], value, where)
        elif key not in extra:
            hint = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
            more = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ParamsError(f"{where}: unknown parameter {key!r}{more}")
    return values


def _vehicle(v: _Values) -> Vehicle:
    """The beam; a rigid model's CG must lie between the springs."""
    vehicle = Vehicle(
        mass=v.get("vehicle.mass"),
        length=v.get("vehicle.length"),
        youngs_modulus=v.get("vehicle.youngs_modulus"),
        area_moment=v.get("vehicle.area_moment"),
        density=v.get("vehicle.density"),
        pitch_inertia=v.get("vehicle.pitch_inertia") or None,
        cg_position=v.get("vehicle.cg_position") or None,
    )
    if vehicle.cg_position is not None and not vehicle.cg_position < vehicle.length:
        v.fail(
            "vehicle.cg_position",
            f"must lie between the springs (0 < x < vehicle.length = "
            f"{vehicle.length:g} m), got {vehicle.cg_position:g}",
        )
    return vehicle


def _check_output_points(v: _Values, length: float) -> None:
    """Stations and seats: at most MAX_OUTPUT_POINTS each, all on the beam."""
    for key in ("output.stations", "output.seats"):
        if len(v.get(key)) > MAX_OUTPUT_POINTS:  # each point is an output row every step
            v.fail(
                key,
                f"{len(v.get(key))} points, at most {MAX_OUTPUT_POINTS} "
                f"(each is an output row computed and published every step)",
            )
        for x in v.get(key):
            if not 0.0 <= x <= length:
                v.fail(key, f"{x:g} m lies outside the beam [0, {length:g}] m")


def _suspension(v: _Values, length: float) -> Suspension:
    """The two corners; their attachments must not overlap."""
    p1, p2 = v.get("suspension.front.position"), v.get("suspension.rear.position")
    if not p1 + p2 < length:
        rear_given = v.given("suspension.rear.position")
        v.fail(
            "suspension.rear.position" if rear_given else "suspension.front.position",
            f"the attachments overlap: front {p1:g} m + rear {p2:g} m from the ends must be < "
            f"vehicle.length = {length:g} m",
        )
    return Suspension(
        front=Corner(v.get("suspension.front.stiffness"), v.get("suspension.front.damping"), p1),
        rear=Corner(v.get("suspension.rear.stiffness"), v.get("suspension.rear.damping"), p2),
    )


def _wheels(v: _Values) -> Wheels:
    """The unsprung masses: a wheel needs a tyre, a tyre needs a wheel."""
    wheels = {}
    for corner in ("front", "rear"):
        w = Wheel(
            v.get(f"wheels.{corner}.mass"),
            v.get(f"wheels.{corner}.tyre_stiffness"),
            v.get(f"wheels.{corner}.tyre_damping"),
        )
        if w.mass > 0 and not w.tyre_stiffness > 0:
            v.fail(
                f"wheels.{corner}.tyre_stiffness",
                f"must be > 0 N/m with a wheel (wheels.{corner}.mass = {w.mass:g} kg)",
            )
        if w.mass == 0 and (w.tyre_stiffness > 0 or w.tyre_damping > 0):
            v.fail(
                f"wheels.{corner}.mass",
                "must be > 0 kg when a tyre is given (a massless tyre "
                "in series with the spring is not modelled)",
            )
        wheels[corner] = w
    return Wheels(**wheels)


def _check_segments(v: _Values, length: float) -> None:
    """One EI and one mass per length per segment, all > 0; ends increasing up to the length."""
    ends = v.get("chassis.segment_ends")
    seg_ei = v.get("chassis.segment_bending_stiffness")
    seg_mu = v.get("chassis.segment_mass_per_length")
    if not (ends or seg_ei or seg_mu):
        return
    for key, arr in (
        ("chassis.segment_bending_stiffness", seg_ei),
        ("chassis.segment_mass_per_length", seg_mu),
    ):
        if len(arr) != len(ends):
            v.fail(
                key,
                f"needs one value per segment ({len(ends)} in chassis.segment_ends), "
                f"got {len(arr)}",
            )
        if any(not a > 0 for a in arr):
            v.fail(key, f"every value must be > 0, got {arr}")
    prev = 0.0
    for e in ends:
        if not e > prev:
            v.fail("chassis.segment_ends", f"must increase strictly from 0, got {ends}")
        prev = e
    if abs(ends[-1] - length) > 1e-9 * length:
        v.fail(
            "chassis.segment_ends",
            f"the last segment must end at vehicle.length = {length:g} m, got {ends[-1]:g}",
        )


def _check_lumped(v: _Values, length: float) -> None:
    """One mass (> 0) per position on the beam, and one inertia (>= 0) per position or none."""
    lp, lm = v.get("chassis.lumped_positions"), v.get("chassis.lumped_masses")
    lj = v.get("chassis.lumped_inertias")
    if not (lp or lm or lj):
        return
    if len(lm) != len(lp):
        v.fail(
            "chassis.lumped_masses",
            f"needs one value per position ({len(lp)} in chassis.lumped_positions), got {len(lm)}",
        )
    if lj and len(lj) != len(lp):
        v.fail(
            "chassis.lumped_inertias",
            f"needs one value per position ({len(lp)}) or none, got {len(lj)}",
        )
    for x in lp:
        if not 0.0 <= x <= length:
            v.fail("chassis.lumped_positions", f"{x:g} m lies outside the beam [0, {length:g}] m")
    if any(not a > 0 for a in lm):
        v.fail("chassis.lumped_masses", f"every mass must be > 0 kg, got {lm}")
    if any(not a >= 0 for a in lj):
        v.fail("chassis.lumped_inertias", f"every inertia must be >= 0 kg m^2, got {lj}")


def _chassis(v: _Values, length: float) -> Chassis:
    """Segments and lumped masses, checked (no inertias given: zero for each mass)."""
    _check_segments(v, length)
    _check_lumped(v, length)
    lj = v.get("chassis.lumped_inertias")
    return Chassis(
        tuple(v.get("chassis.segment_ends")),
        tuple(v.get("chassis.segment_bending_stiffness")),
        tuple(v.get("chassis.segment_mass_per_length")),
        tuple(v.get("chassis.lumped_positions")),
        tuple(v.get("chassis.lumped_masses")),
        tuple(lj) if lj else tuple(0.0 for _ in v.get("chassis.lumped_positions")),
        v.get("chassis.fem_elements"),
    )


def _model_options(v: _Values, chassis: Chassis) -> ModelOptions:
    """The model options; a rigid general chassis computes its own pitch inertia and CG, and
    the automatic mode count needs the augmented basis."""
    if (chassis.segmented or chassis.lumped) and v.get("model.type") == "rigid":
        for key in ("vehicle.pitch_inertia", "vehicle.cg_position"):
            if v.get(key):
                v.fail(
                    key,
                    "is computed from chassis.segment_* / chassis.lumped_* in the rigid "
                    "model; remove one of them",
                )
    if (
        v.get("model.type") == "flexible"
        and v.get("model.flexible_modes") == AUTO_FLEXIBLE_MODES
        and v.get("model.basis") != "augmented"
    ):
        v.fail(
            "model.basis" if v.given("model.basis") else "model.flexible_modes",
            f"model.basis {v.get('model.basis')} needs model.flexible_modes set "
            f"(1..{MAX_FLEXIBLE_MODES}): " + AUTO_NEEDS_AUGMENTED,
        )
    return ModelOptions(
        type=v.get("model.type"),
        flexible_modes=v.get("model.flexible_modes"),
        structural_damping=v.get("model.structural_damping"),
        basis=v.get("model.basis"),
        acceleration_output=v.get("model.acceleration_output"),
    )


def params_from_mapping(
    mapping: Mapping,
    source: str = "<parameters>",
    allowed_extra: Iterable[str] = (),
    lines: Mapping[str, int] | None = None,
) -> RideParams:
    """Build and validate :class:`RideParams` from a plain mapping.

    ``mapping`` holds solver keys, flat (``"vehicle.mass": 603``) or nested
    (``{"vehicle": {"mass": 603}}``). Keys in ``allowed_extra`` (for example the
    node's own parameters) are accepted and ignored; any other unknown key raises
    :class:`ParamsError` with a "did you mean" hint. ``source`` (a file name) and
    ``lines`` (key -> line number) only make the messages precise.
    """
    if not isinstance(mapping, Mapping):
        raise ParamsError(
            f"{source}: expected a mapping of parameters, got {type(mapping).__name__}"
        )
    lines = lines or {}
    v = _Values(_schema_values(mapping, source, allowed_extra, lines), source, lines)
    vehicle = _vehicle(v)
    length = vehicle.length
    _check_output_points(v, length)
    suspension = _suspension(v, length)
    wheels = _wheels(v)
    chassis = _chassis(v, length)
    stations = v.get("output.stations")
    params = RideParams(
        vehicle=vehicle,
        suspension=suspension,
        wheels=wheels,
        chassis=chassis,
        actuators=Actuators(bool(v.get("actuators.enabled"))),
        model=_model_options(v, chassis),
        output=OutputOptions(
            stations=tuple(stations) if stations else None,
            seats=tuple(v.get("output.seats")),
        ),
    )
    try:
        check_physics(params)
    except ValidationError as exc:
        key = str(exc).split(":", 1)[0]
        raise ParamsError(f"{_where(source, lines.get(key))}: {exc}") from None
    return params


def params_to_flat(params: RideParams) -> dict[str, object]:
    """Every solver key with its value (ROS-parameter friendly: no None, lists of floats).

    Optional values use their "default" encoding (0 for pitch inertia and CG position);
    ``output.stations`` is written out explicitly.
    """
    v, s, m, o = params.vehicle, params.suspension, params.model, params.output
    return {
        "vehicle.mass": v.mass,
        "vehicle.length": v.length,
        "vehicle.youngs_modulus": v.youngs_modulus,
        "vehicle.area_moment": v.area_moment,
        "vehicle.density": v.density,
        "vehicle.pitch_inertia": v.pitch_inertia or 0.0,
        "vehicle.cg_position": v.cg_position or 0.0,
        "suspension.front.stiffness": s.front.stiffness,
        "suspension.front.damping": s.front.damping,
        "suspension.rear.stiffness": s.rear.stiffness,
        "suspension.rear.damping": s.rear.damping,
        "suspension.front.position": s.front.position,
        "suspension.rear.position": s.rear.position,
        **{
            f"wheels.{c}.{k}": float(getattr(getattr(params.wheels, c), k))
            for c in ("front", "rear")
            for k in ("mass", "tyre_stiffness", "tyre_damping")
        },
        **{
            f"chassis.{k}": [float(x) for x in getattr(params.chassis, k)]
            for k in (
                "segment_ends",
                "segment_bending_stiffness",
                "segment_mass_per_length",
                "lumped_positions",
                "lumped_masses",
                "lumped_inertias",
            )
        },
        "chassis.fem_elements": int(params.chassis.fem_elements),
        "actuators.enabled": bool(params.actuators.enabled),
        "model.type": m.type,
        "model.flexible_modes": m.flexible_modes,
        "model.structural_damping": m.structural_damping,
        "model.basis": m.basis,
        "model.acceleration_output": m.acceleration_output,
        "output.stations": [float(x) for x in station_positions(params)],
        "output.seats": [float(x) for x in o.seats],
    }


def station_positions(params: RideParams) -> tuple[float, ...]:
    """Deflection stations (m from the front end): the configured ones or 11 equally spaced."""
    if params.output.stations:
        return tuple(params.output.stations)
    length = params.vehicle.length
    return tuple(length * i / 10.0 for i in range(11))


# --------------------------------------------------------------------------------------
# Presets (config/*.yaml)
# --------------------------------------------------------------------------------------

PRESETS = {
    "paper": "paper.yaml",  # the paper's Table 4 vehicle (flexible)
    # Table 3 rigid model as printed (J = m L^2/3, the END inertia)
    "paper_rigid": "paper_rigid.yaml",
    "rig": "rig.yaml",  # the paper's experimental rig (Table 5)
}


def config_dir() -> Path:
    """The folder holding the presets: the repo's ``config/`` or an installed share dir."""
    here = Path(__file__).resolve()
    candidates = [here.parents[2] / "config"]
    candidates += [p / "share" / "flexride_ros" / "config" for p in here.parents]
    candidates.append(Path(sys.prefix) / "share" / "flexride_ros" / "config")
    for c in candidates:
        if (c / PRESETS["paper"]).is_file():
            return c
    raise ParamsError(
        "cannot find the flexride_ros presets folder (config/); is the package installed?"
    )


def preset_path(name: str) -> Path:
    """Path of preset ``name`` (one of :data:`PRESETS`)."""
    if name not in PRESETS:
        hint = difflib.get_close_matches(name, PRESETS, n=1)
        more = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise ParamsError(f"unknown preset {name!r}{more}; presets: {', '.join(PRESETS)}")
    return config_dir() / PRESETS[name]
