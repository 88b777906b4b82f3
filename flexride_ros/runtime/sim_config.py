"""The sim node's parameter values -> validated solver model (ROS-free).

``values`` is the mapping of every parameter the sim node declares (solver keys of
:mod:`flexride_ros.solver.params` and node keys of :mod:`flexride_ros.config.node_params`) to
plain Python values (float arrays as lists): checked by :func:`validate`, built by
:func:`build` and :func:`rebuild`.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any, Callable, Mapping, Sequence

from ..config import node_params
from ..config.node_params import ConfigError
from ..recording.paths import output_path
from ..solver.checks import ValidationError, check_discrete, check_model
from ..solver.discrete import discretize
from ..solver.model import build_model
from ..solver.params import AUTO_FLEXIBLE_MODES, SOLVER_KEYS, ParamsError, params_from_mapping

#: the solver's parameter names (model, vehicle, suspension, output)
SOLVER_NAMES = frozenset(k.name for k in SOLVER_KEYS)


def solver_mapping(values: Mapping[str, Any]) -> dict[str, Any]:
    """The solver keys of ``values`` (what ``params_from_mapping`` takes)."""
    return {k: values[k] for k in SOLVER_NAMES if k in values}


def validate(values: Mapping[str, Any], input_files: Sequence[str] = ()) -> list[str]:
    """Reasons why ``values`` (all parameters) are rejected, each naming its parameter;
    builds nothing: the node parameters and their rules
    (:func:`flexride_ros.config.node_params.validate`; ``input_files``: the node's
    ``--params-file`` paths, which no output may be), then the solver keys and theirs
    (:func:`~flexride_ros.solver.params.params_from_mapping`)."""
    reasons = node_params.validate(values, input_files)
    if not reasons:
        try:
            params_from_mapping(solver_mapping(values), source="parameters")
        except ParamsError as e:
            reasons.append(str(e))
    return reasons


def output_paths(values: Mapping[str, Any]) -> list[str]:
    """Start-up only: why ``record.path`` / ``rerun.path`` (with ``rerun.mode = save``) cannot
    be created (an existing bag directory, a directory, a parent that is a file), so the node
    refuses them before anything starts rather than running without them.

    Not for runtime changes: the running recorder has created its bag directory by then.
    """
    reasons = []
    for key in ("record.path", "rerun.path"):
        value = values.get(key, "")
        if value and (key == "record.path" or values.get("rerun.mode") == "save"):
            try:
                output_path(value, key, replace=bool(values.get("replace", False)))
            except ValueError as e:
                reasons.append(str(e))
    return reasons


def checked_model(
    rp: Any, dt_s: float, warn: Callable[[str], Any] | None = None
) -> tuple[Any, Any]:
    """``(RideModel, DiscreteModel at dt_s)`` of ``rp``, both checked: poles finite and not
    unstable (:func:`~flexride_ros.solver.checks.check_model`), the discretization finite with
    spectral radius <= 1 (:func:`~flexride_ros.solver.checks.check_discrete`): the model the
    node steps cannot produce non-finite or growing outputs from bounded inputs.
    ``warn(text)``: where build_model's RuntimeWarnings go (the node's logger), instead of
    Python's warnings. Raises ValueError (ValidationError) with the reason."""
    if warn is None:
        model = build_model(rp)
    else:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            model = build_model(rp)
        for w in caught:
            warn(str(w.message))
    check_model(model)
    dm = discretize(model, dt_s)  # the RideModel: model.acceleration_output applies
    check_discrete(dm)
    return model, dm


def build(
    values: Mapping[str, Any], dt_s: float, warn: Callable[[str], Any] | None = None
) -> tuple[Any, Any, Any]:
    """``(RideParams, RideModel, DiscreteModel at dt_s)`` (checked as :func:`checked_model`,
    ``warn`` as there); raises ConfigError / ParamsError."""
    rp = params_from_mapping(solver_mapping(values), source="parameters")
    try:
        model, dm = checked_model(rp, dt_s, warn)
        return rp, model, dm
    except (ValueError, FloatingPointError, ArithmeticError) as e:
        raise ConfigError(str(e)) from e


def rebuild(
    values: Mapping[str, Any],
    dt_s: float,
    current: Any,
    modes: int | None = None,
    warn: Callable[[str], Any] | None = None,
) -> tuple[Any, Any]:
    """``(RideModel, DiscreteModel)`` for changed solver ``values`` while running.

    ``modes``: the bending-mode count of the running model. With ``model.flexible_modes = 0``
    (automatic) that count is kept instead of choosing again: the state size cannot change while
    running, and a damper change would otherwise move the choice (build_model still warns when
    the kept count is outside the tolerances for the new values: to ``warn`` as in
    :func:`checked_model`).

    Raises ValueError with the reason if the model cannot be built, fails the checks of
    :func:`checked_model` (non-finite or unstable poles, a non-finite or growing
    discretization at ``dt_s``) or its size (states, outputs) differs from the ``current``
    DiscreteModel (that needs a restart).  The running model is not touched here.
    """
    try:
        rp = params_from_mapping(solver_mapping(values), source="parameters")
        if modes is not None and rp.model.flexible_modes == AUTO_FLEXIBLE_MODES:
            rp = dataclasses.replace(
                rp, model=dataclasses.replace(rp.model, flexible_modes=int(modes))
            )
        model, dm = checked_model(rp, dt_s, warn)
    except (ValueError, ParamsError, ValidationError, ArithmeticError) as e:
        raise ValueError(f"model rebuild failed: {e}") from e
    if dm.n_state != current.n_state or dm.output_names != current.output_names:
        raise ValueError("the change alters the model size; restart the node")
    return model, dm


def modes_note(values, model) -> str:
    """`` (augmented basis, 8 bending modes, automatic)`` for a flexible model, else ``""``."""
    if values["model.type"] != "flexible":
        return ""
    m = model.params.model
    auto = ", automatic" if values["model.flexible_modes"] == AUTO_FLEXIBLE_MODES else ""
    return f" ({m.basis} basis, {m.flexible_modes} bending modes{auto})"
