"""The sim node's parameter values -> validated solver model (ROS-free).

``values`` is the mapping of every parameter the sim node declares (solver keys of
:mod:`flexride_ros.solver.params` and node keys of :mod:`flexride_ros.node_params`) to
plain Python values (float arrays as lists).
"""
from __future__ import annotations

from typing import Any, Mapping

from .. import node_params as NP
from ..node_params import ConfigError
from ..solver.discrete import discretize
from ..solver.model import build_model
from ..solver.params import SOLVER_KEYS, ParamsError, params_from_mapping

#: the solver's parameter names (model, vehicle, suspension, output)
SOLVER_NAMES = frozenset(k.name for k in SOLVER_KEYS)


def float_list(value: Any) -> list[float]:
    """A float-array parameter as a list of floats (``None`` -> ``[]``); raises on non-numbers."""
    return [] if value is None else [float(v) for v in value]


def solver_mapping(values: Mapping[str, Any]) -> dict[str, Any]:
    """The solver keys of ``values`` (what ``params_from_mapping`` takes)."""
    return {k: (float_list(values[k]) if k.startswith("output.") else values[k])
            for k in SOLVER_NAMES if k in values}


def validate(values: Mapping[str, Any]) -> list[str]:
    """Reasons why ``values`` (all parameters) are rejected, each naming its parameter;
    builds nothing."""
    reasons = NP.validate({k: v for k, v in values.items() if k not in SOLVER_NAMES})
    fid = values.get("marker.frame_id", "x")
    if not fid or fid.startswith("/") or any(c.isspace() for c in fid):
        reasons.append(f"marker.frame_id = {fid!r} must be a non-empty frame name without "
                       "a leading '/' or spaces")
    for key in ("output.stations", "output.seats"):
        try:
            float_list(values.get(key, []))
        except (TypeError, ValueError):
            reasons.append(f"{key} must be a list of numbers, got {values.get(key)!r}")
    if not reasons:
        try:
            params_from_mapping(solver_mapping(values), source="parameters",
                                allowed_extra=NP.node_parameter_names())
        except ParamsError as e:
            reasons.append(str(e))
    return reasons


def build(values: Mapping[str, Any], dt_s: float) -> tuple[Any, Any, Any]:
    """``(RideParams, RideModel, DiscreteModel at dt_s)``; raises ConfigError / ParamsError."""
    rp = params_from_mapping(solver_mapping(values), source="parameters")
    try:
        model = build_model(rp)
        return rp, model, discretize(model.system, model.outputs, dt_s)
    except ValueError as e:
        raise ConfigError(str(e)) from e


def rebuild(values: Mapping[str, Any], dt_s: float, current: Any) -> tuple[Any, Any]:
    """``(RideModel, DiscreteModel)`` for changed solver ``values`` while running.

    Raises ValueError with the reason if the model cannot be built or its size (states,
    outputs) differs from the ``current`` DiscreteModel (that needs a restart).
    """
    try:
        model = build_model(params_from_mapping(solver_mapping(values), source="parameters"))
        dm = discretize(model.system, model.outputs, dt_s)
    except (ValueError, ParamsError) as e:
        raise ValueError(f"model rebuild failed: {e}") from e
    if dm.n_state != current.n_state or dm.output_names != current.output_names:
        raise ValueError("the change alters the model size; restart the node")
    return model, dm
