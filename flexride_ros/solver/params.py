"""Typed parameter set of the ride model (SI units): the solver keys (each a
:class:`~flexride_ros.solver.schema.Param`), the rules between them, a mapping of keys
validated into :class:`RideParams`, and where the presets are.

Keys are dotted (``vehicle.mass``) or nested (``vehicle: {mass: ..}``).  Reading them from
a file is :mod:`flexride_ros.config.params_file`'s work (files and presets).
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

from .checks import ValidationError, check_physics
from .schema import NONNEGATIVE, POSITIVE, Param, ParamsError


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


#: most bending modes a model may keep (the analytical roots and shapes are validated to 40 free
#: modes, and the augmented basis adds the two rigid-like ones); 0 asks for an automatic count
MAX_FLEXIBLE_MODES = 38
AUTO_FLEXIBLE_MODES = 0
#: why the automatic count is refused for the plain bases (parameters and build_model)
AUTO_NEEDS_AUGMENTED = (
    "the automatic count (0, the default) is for model.basis augmented only: its truncation "
    "estimate does not see the bending the plain basis misses in the rigid-like modes"
)

SOLVER_KEYS: tuple[Param, ...] = (
    Param(
        "vehicle.mass", "float", 603.043, "kg", "total beam (sprung) mass m = rho A L", **POSITIVE
    ),
    Param(
        "vehicle.length",
        "float",
        4.25,
        "m",
        "beam length = distance between the front and rear springs",
        **POSITIVE,
    ),
    Param("vehicle.youngs_modulus", "float", 210e9, "Pa", "Young's modulus E", **POSITIVE),
    Param("vehicle.area_moment", "float", 2.6e-5, "m^4", "area moment of inertia I", **POSITIVE),
    Param(
        "vehicle.density",
        "float",
        7850.0,
        "kg/m^3",
        "density rho (area A = m / (rho L))",
        **POSITIVE,
    ),
    Param(
        "vehicle.pitch_inertia",
        "float",
        0.0,
        "kg m^2",
        "rigid model only: pitch inertia about the CG; 0 means m L^2 / 12",
        **NONNEGATIVE,
    ),
    Param(
        "vehicle.cg_position",
        "float",
        0.0,
        "m",
        "rigid model only: CG distance from the front spring; 0 means L / 2",
        **NONNEGATIVE,
    ),
    Param(
        "suspension.front.stiffness",
        "float",
        35000.0,
        "N/m",
        "front spring stiffness k1",
        **POSITIVE,
    ),
    Param("suspension.front.damping", "float", 2570.0, "N s/m", "front damper c1", **NONNEGATIVE),
    Param(
        "suspension.rear.stiffness",
        "float",
        32000.0,
        "N/m",
        "rear spring stiffness k2",
        **POSITIVE,
    ),
    Param("suspension.rear.damping", "float", 2480.0, "N s/m", "rear damper c2", **NONNEGATIVE),
    Param(
        "suspension.front.position",
        "float",
        0.0,
        "m",
        "front spring attachment: distance from the front end (0 = at the end)",
        **NONNEGATIVE,
    ),
    Param(
        "suspension.rear.position",
        "float",
        0.0,
        "m",
        "rear spring attachment: distance from the rear end (0 = at the end)",
        **NONNEGATIVE,
    ),
    Param(
        "wheels.front.mass",
        "float",
        0.0,
        "kg",
        "front unsprung mass; 0 = no wheel (road on the spring)",
        **NONNEGATIVE,
    ),
    Param(
        "wheels.front.tyre_stiffness",
        "float",
        0.0,
        "N/m",
        "front tyre stiffness (needed with a wheel)",
        **NONNEGATIVE,
    ),
    Param("wheels.front.tyre_damping", "float", 0.0, "N s/m", "front tyre damping", **NONNEGATIVE),
    Param(
        "wheels.rear.mass",
        "float",
        0.0,
        "kg",
        "rear unsprung mass; 0 = no wheel (road on the spring)",
        **NONNEGATIVE,
    ),
    Param(
        "wheels.rear.tyre_stiffness",
        "float",
        0.0,
        "N/m",
        "rear tyre stiffness (needed with a wheel)",
        **NONNEGATIVE,
    ),
    Param("wheels.rear.tyre_damping", "float", 0.0, "N s/m", "rear tyre damping", **NONNEGATIVE),
    Param(
        "chassis.segment_ends",
        "floats",
        [],
        "m",
        "non-uniform beam: end of each segment from the front "
        "(increasing, last = vehicle.length); empty = uniform vehicle beam",
    ),
    Param("chassis.segment_bending_stiffness", "floats", [], "N m^2", "E I of each segment"),
    Param(
        "chassis.segment_mass_per_length", "floats", [], "kg/m", "mass per length of each segment"
    ),
    Param(
        "chassis.lumped_positions",
        "floats",
        [],
        "m",
        "lumped masses (engine, passengers): m from the front",
    ),
    Param("chassis.lumped_masses", "floats", [], "kg", "lumped masses, one per position"),
    Param(
        "chassis.lumped_inertias",
        "floats",
        [],
        "kg m^2",
        "rotary inertia of each lumped mass about its centre; empty = none",
    ),
    Param(
        "chassis.fem_elements",
        "int",
        0,
        "",
        "elements of the general-chassis FEM basis; 0 = automatic",
        minimum=0,
        maximum=2000,
    ),
    Param(
        "actuators.enabled",
        "bool",
        False,
        "",
        "add the actuator force inputs force_front, force_rear (N, pushing the body up)",
    ),
    Param(
        "model.type",
        "str",
        "flexible",
        "",
        "flexible (beam, coupled modal) or rigid (2-DOF)",
        choices=("flexible", "rigid"),
    ),
    Param(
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
    Param(
        "model.structural_damping",
        "float",
        0.0,
        "",
        "modal damping ratio of the bending modes",
        minimum=0.0,
        maximum=0.999,
    ),
    Param(
        "model.basis",
        "str",
        "augmented",
        "",
        "bending basis: analytical bending eigenmodes (n+2 DOF), augmented (adds the chordless "
        "parts of the two rigid-like modes: n+4 DOF, exact first n+2 frequencies) or FEM "
        "bending modes",
        choices=("analytical", "augmented", "fem"),
    ),
    Param(
        "model.acceleration_output",
        "str",
        "triangle",
        "",
        "acceleration outputs at t_k: triangle = the two-step triangle mean sharpened by a "
        "3-tap FIR (an anti-alias against the kHz bending modes, flat over the comfort band; "
        "delay 2 dt), mean = exact mean over the step (t_k - dt, t_k] (delay dt/2), instant = "
        "the sample at t_k (aliases the bending modes at 1-4 kHz; docs/model.md, acceleration "
        "outputs)",
        choices=("triangle", "mean", "instant"),
    ),
    Param(
        "output.stations",
        "floats",
        [],
        "m",
        "deflection stations from the front end; empty means 11 equally spaced over L",
    ),
    Param(
        "output.seats",
        "floats",
        [],
        "m",
        "body points (e.g. seats) for vertical acceleration, from the front end",
    ),
)
SOLVER_KEY_NAMES: tuple[str, ...] = tuple(k.name for k in SOLVER_KEYS)
#: name -> :class:`~flexride_ros.solver.schema.Param` of every solver key
SOLVER_SPECS: dict[str, Param] = {k.name: k for k in SOLVER_KEYS}
_SPECS = SOLVER_SPECS
# Standard ROS keys that may appear in a shared params file.
ROS_STANDARD_KEYS = ("use_sim_time", "start_type_description_service")


def _where(source: str, line: int | None) -> str:
    return f"{source}:{line}" if line else source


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
    """Solver keys' values, each already of its kind, and the errors that name a key."""

    def __init__(
        self, values: dict[str, object], source: str = "", lines: Mapping[str, int] | None = None
    ):
        self.values, self.source, self.lines = values, source, lines or {}

    def get(self, key: str) -> object:
        """The value of ``key``: the one given, else the schema's default."""
        return self.values.get(key, _SPECS[key].default)

    def given(self, key: str) -> bool:
        return key in self.values

    def fail(self, key: str, reason: str) -> NoReturn:
        """Raise :class:`ParamsError` ``SOURCE[:LINE]: KEY: REASON`` (``KEY: REASON`` without
        a source)."""
        where = _where(self.source, self.lines.get(key))
        raise ParamsError(f"{where}: {key}: {reason}" if where else f"{key}: {reason}")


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
            values[key] = _SPECS[key].coerce(value, where)
        elif key not in extra:
            hint = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
            more = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ParamsError(f"{where}: unknown parameter {key!r}{more}")
    return values


# --------------------------------------------------------------------------------------
# The rules between keys (check_relations)
# --------------------------------------------------------------------------------------


def _check_cg(v: _Values, length: float) -> None:
    """A rigid model's CG lies between the springs."""
    cg = v.get("vehicle.cg_position")
    if cg and not cg < length:
        v.fail(
            "vehicle.cg_position",
            f"must lie between the springs (0 < x < vehicle.length = {length:g} m), got {cg:g}",
        )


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


def _check_attachments(v: _Values, length: float) -> None:
    """The two spring attachments do not overlap."""
    p1, p2 = v.get("suspension.front.position"), v.get("suspension.rear.position")
    if not p1 + p2 < length:
        rear_given = v.given("suspension.rear.position")
        v.fail(
            "suspension.rear.position" if rear_given else "suspension.front.position",
            f"the attachments overlap: front {p1:g} m + rear {p2:g} m from the ends must be < "
            f"vehicle.length = {length:g} m",
        )


def _check_wheels(v: _Values) -> None:
    """A wheel needs a tyre, a tyre needs a wheel."""
    for corner in ("front", "rear"):
        mass = v.get(f"wheels.{corner}.mass")
        stiffness = v.get(f"wheels.{corner}.tyre_stiffness")
        if mass > 0 and not stiffness > 0:
            v.fail(
                f"wheels.{corner}.tyre_stiffness",
                f"must be > 0 N/m with a wheel (wheels.{corner}.mass = {mass:g} kg)",
            )
        if mass == 0 and (stiffness > 0 or v.get(f"wheels.{corner}.tyre_damping") > 0):
            v.fail(
                f"wheels.{corner}.mass",
                "must be > 0 kg when a tyre is given (a massless tyre "
                "in series with the spring is not modelled)",
            )


def _check_segments(v: _Values, length: float) -> None:
    """One EI and one mass per length per segment, all > 0; ends increasing up to the length."""
    ends = v.get("chassis.segment_ends")
    seg_ei = v.get("chassis.segment_bending_stiffness")
    seg_mu = v.get("chassis.segment_mass_per_length")
    if not (len(ends) or len(seg_ei) or len(seg_mu)):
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
            v.fail(key, f"every value must be > 0, got {list(arr)}")
    prev = 0.0
    for e in ends:
        if not e > prev:
            v.fail("chassis.segment_ends", f"must increase strictly from 0, got {list(ends)}")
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
    if not (len(lp) or len(lm) or len(lj)):
        return
    if len(lm) != len(lp):
        v.fail(
            "chassis.lumped_masses",
            f"needs one value per position ({len(lp)} in chassis.lumped_positions), got {len(lm)}",
        )
    if len(lj) and len(lj) != len(lp):
        v.fail(
            "chassis.lumped_inertias",
            f"needs one value per position ({len(lp)}) or none, got {len(lj)}",
        )
    for x in lp:
        if not 0.0 <= x <= length:
            v.fail("chassis.lumped_positions", f"{x:g} m lies outside the beam [0, {length:g}] m")
    if any(not a > 0 for a in lm):
        v.fail("chassis.lumped_masses", f"every mass must be > 0 kg, got {list(lm)}")
    if any(not a >= 0 for a in lj):
        v.fail("chassis.lumped_inertias", f"every inertia must be >= 0 kg m^2, got {list(lj)}")


def _check_model_options(v: _Values) -> None:
    """A rigid general chassis computes its own pitch inertia and CG, and the automatic mode
    count needs the augmented basis."""
    general = len(v.get("chassis.segment_ends")) or len(v.get("chassis.lumped_masses"))
    if general and v.get("model.type") == "rigid":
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


def check_relations(v: _Values) -> None:
    """Every rule between solver keys, each written once (a key's own kind and range are its
    :class:`~flexride_ros.solver.schema.Param`'s): the CG between the springs, output points
    and lumped masses on the beam, spring attachments that do not overlap, a tyre with each
    wheel, consistent chassis segments and lumped masses, the rigid model's own inertia, the
    automatic mode count with the augmented basis.  ``v`` holds values of their kinds;
    ParamsError naming the key.  Used by :func:`params_from_mapping` and
    :func:`check_params` (the model builder's check)."""
    length = v.get("vehicle.length")
    _check_cg(v, length)
    _check_output_points(v, length)
    _check_attachments(v, length)
    _check_wheels(v)
    _check_segments(v, length)
    _check_lumped(v, length)
    _check_model_options(v)


# --------------------------------------------------------------------------------------
# RideParams from checked values, and back
# --------------------------------------------------------------------------------------


def _ride_params(v: _Values) -> RideParams:
    """The :class:`RideParams` of checked values (no lumped inertias given: zero for each
    mass; 0 for the pitch inertia or the CG: its default)."""

    def corner(c: str) -> Corner:
        keys = ("stiffness", "damping", "position")
        return Corner(*(v.get(f"suspension.{c}.{k}") for k in keys))

    def wheel(c: str) -> Wheel:
        return Wheel(
            *(v.get(f"wheels.{c}.{k}") for k in ("mass", "tyre_stiffness", "tyre_damping"))
        )

    lp, lj = v.get("chassis.lumped_positions"), v.get("chassis.lumped_inertias")
    stations = v.get("output.stations")
    return RideParams(
        vehicle=Vehicle(
            mass=v.get("vehicle.mass"),
            length=v.get("vehicle.length"),
            youngs_modulus=v.get("vehicle.youngs_modulus"),
            area_moment=v.get("vehicle.area_moment"),
            density=v.get("vehicle.density"),
            pitch_inertia=v.get("vehicle.pitch_inertia") or None,
            cg_position=v.get("vehicle.cg_position") or None,
        ),
        suspension=Suspension(front=corner("front"), rear=corner("rear")),
        wheels=Wheels(front=wheel("front"), rear=wheel("rear")),
        chassis=Chassis(
            tuple(v.get("chassis.segment_ends")),
            tuple(v.get("chassis.segment_bending_stiffness")),
            tuple(v.get("chassis.segment_mass_per_length")),
            tuple(lp),
            tuple(v.get("chassis.lumped_masses")),
            tuple(lj) if lj else tuple(0.0 for _ in lp),
            v.get("chassis.fem_elements"),
        ),
        actuators=Actuators(bool(v.get("actuators.enabled"))),
        model=ModelOptions(
            type=v.get("model.type"),
            flexible_modes=v.get("model.flexible_modes"),
            structural_damping=v.get("model.structural_damping"),
            basis=v.get("model.basis"),
            acceleration_output=v.get("model.acceleration_output"),
        ),
        output=OutputOptions(
            stations=tuple(stations) if stations else None, seats=tuple(v.get("output.seats"))
        ),
    )


def params_from_mapping(
    mapping: Mapping,
    source: str = "<parameters>",
    allowed_extra: Iterable[str] = (),
    lines: Mapping[str, int] | None = None,
) -> RideParams:
    """Build and validate :class:`RideParams` from a plain mapping.

    ``mapping`` holds solver keys, flat (``"vehicle.mass": 603``) or nested
    (``{"vehicle": {"mass": 603}}``). Keys in ``allowed_extra`` (for example a program's
    own parameters) are accepted and ignored; any other unknown key raises
    :class:`ParamsError` with a "did you mean" hint. ``source`` (a file name) and
    ``lines`` (key -> line number) only make the messages precise.  Each key is checked by
    its :class:`~flexride_ros.solver.schema.Param`, then the keys together by
    :func:`check_relations` and the physics by
    :func:`~flexride_ros.solver.checks.check_physics`.
    """
    if not isinstance(mapping, Mapping):
        raise ParamsError(
            f"{source}: expected a mapping of parameters, got {type(mapping).__name__}"
        )
    lines = lines or {}
    v = _Values(_schema_values(mapping, source, allowed_extra, lines), source, lines)
    check_relations(v)
    params = _ride_params(v)
    try:
        check_physics(params)
    except ValidationError as exc:
        key = str(exc).split(":", 1)[0]
        raise ParamsError(f"{_where(source, lines.get(key))}: {exc}") from None
    return params


def _attributes(params: RideParams) -> dict[str, object]:
    """Every solver key's value as ``params`` holds it (no pitch inertia or CG: 0, no
    stations: an empty list, as a file gives them)."""
    v, s, m, o, c = params.vehicle, params.suspension, params.model, params.output, params.chassis
    return {
        "vehicle.mass": v.mass,
        "vehicle.length": v.length,
        "vehicle.youngs_modulus": v.youngs_modulus,
        "vehicle.area_moment": v.area_moment,
        "vehicle.density": v.density,
        "vehicle.pitch_inertia": 0.0 if v.pitch_inertia is None else v.pitch_inertia,
        "vehicle.cg_position": 0.0 if v.cg_position is None else v.cg_position,
        **{
            f"suspension.{corner}.{k}": getattr(getattr(s, corner), k)
            for corner in ("front", "rear")
            for k in ("stiffness", "damping", "position")
        },
        **{
            f"wheels.{corner}.{k}": getattr(getattr(params.wheels, corner), k)
            for corner in ("front", "rear")
            for k in ("mass", "tyre_stiffness", "tyre_damping")
        },
        **{
            f"chassis.{k}": getattr(c, k)
            for k in (
                "segment_ends",
                "segment_bending_stiffness",
                "segment_mass_per_length",
                "lumped_positions",
                "lumped_masses",
                "lumped_inertias",
            )
        },
        "chassis.fem_elements": c.fem_elements,
        "actuators.enabled": params.actuators.enabled,
        "model.type": m.type,
        "model.flexible_modes": m.flexible_modes,
        "model.structural_damping": m.structural_damping,
        "model.basis": m.basis,
        "model.acceleration_output": m.acceleration_output,
        "output.stations": [] if o.stations is None else o.stations,
        "output.seats": () if o.seats is None else o.seats,
    }


def check_params(params: RideParams) -> None:
    """``params``, however built (by hand, field by field), checked as a file's values are:
    each key by its :class:`~flexride_ros.solver.schema.Param`, then :func:`check_relations`;
    ParamsError ``KEY: reason``."""
    values = {k: _SPECS[k].coerce(x) for k, x in _attributes(params).items()}
    check_relations(_Values(values))


def params_to_flat(params: RideParams) -> dict[str, object]:
    """Every solver key with its value (ROS-parameter friendly: no None, lists of floats).

    Optional values use their "default" encoding (0 for pitch inertia and CG position);
    ``output.stations`` is written out explicitly.
    """
    flat = _attributes(params)
    flat["output.stations"] = station_positions(params)
    return {k: _plain(_SPECS[k].kind, x) for k, x in flat.items()}


def _plain(kind: str, x: object) -> object:
    """``x`` as the plain Python value of ``kind``."""
    if kind == "floats":
        return [float(i) for i in x]
    return {"float": float, "int": int, "bool": bool}.get(kind, lambda y: y)(x)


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
