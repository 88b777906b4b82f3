"""Declaring a node's ROS parameters from the ROS-free schemas (used by all three nodes).

A :class:`Decl` is one parameter (name, kind, default, description, read-only, range,
choices).  :func:`node_decls` makes them from :mod:`flexride_ros.node_params`,
:func:`sim_decls` adds the solver keys of :mod:`flexride_ros.solver.params` for the sim node;
:func:`declare` declares them on a node with a :func:`descriptor` each (ranges and choices
visible to ``ros2 param describe``) and returns the plain values (:func:`plain`).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from .. import node_params as NP
from ..solver.params import SOLVER_KEYS, params_from_mapping, params_to_flat

_BIG = sys.float_info.max


@dataclass(frozen=True)
class Decl:
    """One parameter to declare; ``kind``: bool | int | float | str | floats."""

    name: str
    kind: str
    default: Any
    description: str
    read_only: bool
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()


def node_decls(node: str) -> tuple[Decl, ...]:
    """The :mod:`~flexride_ros.node_params` parameters of ``node`` ("sim", "road")."""
    out = []
    for p in NP.node_params(node):
        lo, hi = p.range if p.range is not None else (None, None)
        desc = f"{p.description} ({p.unit})" if p.unit else p.description
        out.append(Decl(p.name, "floats" if p.kind == "float_array" else p.kind, p.default, desc,
                        p.read_only, lo, hi, p.choices))
    return tuple(out)


def sim_decls() -> tuple[Decl, ...]:
    """Every parameter the sim node declares (solver keys first)."""
    out = []
    defaults = params_to_flat(params_from_mapping({}))
    for spec in SOLVER_KEYS:
        kind = "floats" if spec.kind == "floats" else spec.kind
        default = spec.default if kind == "floats" else defaults.get(spec.name, spec.default)
        desc = f"{spec.doc} ({spec.unit})" if spec.unit else spec.doc
        if spec.choices:
            desc += "; one of " + ", ".join(spec.choices)
        out.append(Decl(spec.name, kind, default, desc, spec.name not in NP.DYNAMIC_SOLVER_KEYS,
                        spec.minimum, spec.maximum, spec.choices))
    return tuple(out) + node_decls("sim")


def descriptor(d: Decl) -> ParameterDescriptor:
    """The ParameterDescriptor of ``d``: description, read-only, range or choices."""
    desc = ParameterDescriptor(description=d.description, read_only=d.read_only)
    if d.kind == "floats":
        # an empty default cannot carry a type in rclpy: typed by the value given
        desc.dynamic_typing = True
        desc.additional_constraints = "list of numbers (m from the front end)"
    if d.choices:
        desc.additional_constraints = "one of: " + ", ".join(d.choices)
    if d.kind == "float" and (d.lo is not None or d.hi is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(d.lo if d.lo is not None else -_BIG),
            to_value=float(d.hi if d.hi is not None and math.isfinite(d.hi) else _BIG), step=0.0)]
    if d.kind == "int" and (d.lo is not None or d.hi is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(d.lo if d.lo is not None else -2**63),
            to_value=int(d.hi if d.hi is not None else 2**63 - 1), step=1)]
    return desc


def plain(value: Any, kind: str) -> Any:
    """Parameter value -> Python value of ``kind`` (arrays as lists of floats)."""
    if kind == "floats":
        return [] if value is None else [float(v) for v in value]
    if kind == "float" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def declare(node: Node, decls: Iterable[Decl]) -> dict[str, Any]:
    """Declare ``decls`` on ``node``; return ``{name: plain value}`` as given at start-up.

    An integer given for a float parameter (``-p mass:=600``, YAML ``35000``) is accepted as
    that float.
    """
    table = {d.name: d for d in decls}
    overrides = getattr(node, "_parameter_overrides", None)
    for name, d in table.items():
        if d.kind == "float" and isinstance(overrides, dict) and name in overrides:
            ov = overrides[name]
            if ov.type_ == Parameter.Type.INTEGER:
                overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(ov.value))
        default = d.default
        if d.kind == "floats":
            default = [float(x) for x in default] if default else []
        node.declare_parameter(name, default, descriptor(d))
    return {n: plain(node.get_parameter(n).value, d.kind) for n, d in table.items()}


def overrides(values: Mapping[str, Any] | None) -> list[Parameter]:
    """``parameter_overrides`` for a node from ``{name: value}`` (lists as double arrays)."""
    out = []
    for name, value in (values or {}).items():
        if isinstance(value, (list, tuple)):
            out.append(Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in value]))
        else:
            out.append(Parameter(name, value=value))
    return out
