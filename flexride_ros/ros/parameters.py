"""Declaring a node's ROS parameters from the ROS-free schema (used by all three nodes).

Each parameter is a :class:`~flexride_ros.solver.schema.Param` (the one spec type);
:func:`node_decls` / :func:`sim_decls` are the ones a node declares
(:func:`flexride_ros.config.node_params.declared`: the sim node's are the solver keys of
:mod:`flexride_ros.solver.params` and its node parameters); :func:`declare` declares them on a
node with a :func:`descriptor` each (ranges and choices visible to ``ros2 param describe``),
start-up values converted from their ROS types and checked by the spec
(:func:`coerce_override`), and returns the plain values (:func:`plain`).
"""

from __future__ import annotations

import difflib
import math
import sys
from typing import Any, Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..config import node_params
from ..config.node_params import ConfigError
from ..solver.params import SOLVER_KEY_NAMES
from ..solver.schema import Param

#: parameters rclpy declares itself on every node (their overrides are not ours to refuse)
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})

_BIG = sys.float_info.max


def node_decls(node: str) -> tuple[Param, ...]:
    """The parameters ``node`` ("sim", "road", "skyhook") declares."""
    return node_params.declared(node)


def sim_decls() -> tuple[Param, ...]:
    """Every parameter the sim node declares (solver keys first)."""
    return node_params.declared("sim")


def descriptor(d: Param) -> ParameterDescriptor:
    """The ParameterDescriptor of ``d``: description (unit), read-only, range or choices."""
    text = f"{d.doc} ({d.unit})" if d.unit else d.doc
    desc = ParameterDescriptor(description=text, read_only=d.read_only)
    if d.kind == "floats":
        # an empty default cannot carry a type in rclpy: typed by the value given
        desc.dynamic_typing = True
        desc.additional_constraints = "list of numbers (m from the front end)"
    if d.choices:
        desc.additional_constraints = "one of: " + ", ".join(d.choices)
    lo, hi = d.minimum, d.maximum
    if d.kind == "float" and (lo is not None or hi is not None):
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=float(lo if lo is not None else -_BIG),
                to_value=float(hi if hi is not None and math.isfinite(hi) else _BIG),
                step=0.0,
            )
        ]
    if d.kind == "int" and (lo is not None or hi is not None):
        desc.integer_range = [
            IntegerRange(
                from_value=int(lo if lo is not None else -(2**63)),
                to_value=int(hi if hi is not None else 2**63 - 1),
                step=1,
            )
        ]
    return desc


def plain(value: Any, kind: str) -> Any:
    """Parameter value -> Python value of ``kind`` (arrays as lists of floats)."""
    if kind == "floats":
        return [] if value is None else [float(v) for v in value]
    if kind == "float" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


_T = Parameter.Type
#: what each kind expects, and an example ``-p`` value
_EXPECTED = {
    "bool": ("a bool", "true"),
    "int": ("an integer", None),
    "float": ("a number", None),
    "str": ("a string", "text"),
    "floats": ("a list of numbers", "[1.0, 2.5]"),
    "strs": ("a list of strings", "['a', 'b']"),
}
#: the words YAML 1.1 (rcl's params parser) turns into a bool
_YAML_TRUE, _YAML_FALSE = ("on", "yes", "true", "y"), ("off", "no", "false", "n")
_ARRAYS = (_T.BYTE_ARRAY, _T.BOOL_ARRAY, _T.INTEGER_ARRAY, _T.DOUBLE_ARRAY, _T.STRING_ARRAY)


def _example(d: Param) -> str:
    what, ex = _EXPECTED.get(d.kind, (d.kind, None))
    if d.choices and d.kind == "str":
        ex = (
            d.choices[0]
            if d.choices[0].lower() not in _YAML_TRUE + _YAML_FALSE
            else f'"\'{d.choices[0]}\'"'
        )
    elif ex is None:
        ex = str(int(d.default)) if d.kind == "int" else repr(float(d.default))
    return f"expected {what}, e.g. -p {d.name}:={ex}"


def _type_name(p: Parameter) -> str:
    return p.type_.name.lower().replace("double", "float").replace("integer", "int")


def coerce_override(d: Param, p: Parameter) -> Parameter:
    """The start-up value ``p`` (``-p`` or params file) of parameter ``d`` as the type ``d``
    declares, or ConfigError (one line: the parameter, the type expected, an example, what
    was given).

    Accepted conversions: an integer for a float (``-p vehicle.mass:=600``), an integral
    float for an integer (``-p rate_hz:=1000.0``, what ROS users type: the parameter stays an
    integer, a whole number of steps per second), an empty list of any type (or no value:
    rcl's reading of ``[]``) for an array.  The value is then checked by ``d``
    (:meth:`~flexride_ros.solver.schema.Param.check`: finite, in range, one of the choices).
    """
    t, v = p.type_, p.value
    out: Parameter | None = None
    if d.kind == "float":
        if t == _T.DOUBLE:
            out = p
        elif t == _T.INTEGER:
            out = Parameter(d.name, _T.DOUBLE, float(v))
    elif d.kind == "int":
        if t == _T.INTEGER:
            out = p
        elif t == _T.DOUBLE and math.isfinite(v) and float(v).is_integer() and abs(v) < 2**63:
            out = Parameter(d.name, _T.INTEGER, int(v))
    elif d.kind == "bool":
        out = p if t == _T.BOOL else None
    elif d.kind == "str":
        out = p if t == _T.STRING else None
        if (
            t == _T.BOOL and d.choices
        ):  # YAML 1.1 read -p rerun.mode:=off as false: the choice meant
            meant = [c for c in d.choices if c in (_YAML_TRUE if v else _YAML_FALSE)]
            out = Parameter(d.name, _T.STRING, meant[0]) if len(meant) == 1 else None
    elif d.kind == "floats":
        if t == _T.DOUBLE_ARRAY:
            out = p
        elif t == _T.INTEGER_ARRAY or (t in _ARRAYS and len(v) == 0):
            out = Parameter(d.name, _T.DOUBLE_ARRAY, [float(x) for x in v])
        elif t == _T.NOT_SET:  # rcl reads an empty YAML list ([]) as no value
            out = Parameter(d.name, _T.DOUBLE_ARRAY, [])
    elif d.kind == "strs":
        if t == _T.STRING_ARRAY:
            out = p
        elif (t in _ARRAYS and len(v) == 0) or t == _T.NOT_SET:
            out = Parameter(d.name, _T.STRING_ARRAY, [])
    else:
        out = p
    if out is None:
        given = "nothing" if t == _T.NOT_SET else f"{v!r} ({_type_name(p)})"
        raise ConfigError(f"{d.name}: {_example(d)}; got {given}")
    reason = d.check(out.value)
    if reason:
        raise ConfigError(reason)
    return out


def declare(node: Node, decls: Iterable[Param]) -> dict[str, Any]:
    """Declare ``decls`` on ``node``; return ``{name: plain value}`` as given at start-up.

    Start-up values are checked and converted first (:func:`coerce_override`); every
    mistake (type, range, non-finite) raises ConfigError naming the parameter, the type
    expected and an example, never rclpy's InvalidParameterTypeException traceback.
    """
    table = {d.name: d for d in decls}
    overrides = getattr(node, "_parameter_overrides", None)
    problems = []
    if isinstance(overrides, dict):
        # -p NAME:=VALUE (or a file's) for no parameter of any node here is a typo; another
        # node's, from a params file shared by the nodes, is not
        shared = set(node_params.node_parameter_names()) | set(SOLVER_KEY_NAMES)
        for name in sorted(set(overrides) - set(table)):
            if name in RCLPY_PARAMETERS or name in shared or name.startswith("qos_overrides."):
                continue
            hint = difflib.get_close_matches(name, list(table), n=1) if len(name) <= 200 else []
            problems.append(
                f"{node_params.shown_name(name)}: not a parameter of this node"
                + (f" (did you mean {hint[0]}?)" if hint else "")
                + "; its parameters are in docs/parameters.md"
            )
    for name, d in table.items():
        if isinstance(overrides, dict) and name in overrides:
            try:
                overrides[name] = coerce_override(d, overrides[name])
            except ConfigError as e:
                problems.append(str(e))
    if problems:
        raise ConfigError("; ".join(problems))
    for name, d in table.items():
        default = d.default
        if d.kind == "floats":
            default = [float(x) for x in default] if default else []
        try:
            node.declare_parameter(name, default, descriptor(d))
        except (
            ParameterException,
            TypeError,
        ) as e:  # a case coerce_override missed: still one line
            raise ConfigError(f"{name}: {_example(d)}; {e}") from None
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
