"""Undamped natural frequencies of a ride model by three independent methods: the one routine
used by the analyses, the CLI (``flexride modes``) and the report.

``method``
    ``"system"``: the eigenvalues of the model's own coupled ``(K, M)`` -- what is simulated
    (:meth:`.system.SecondOrderSystem.undamped_frequencies`, inverse pencil);
    ``"analytical"``: the roots of the characteristic determinant of the uniform beam on its
    end springs (:func:`.analytical.beam_frequencies`), or for a rigid model the closed form of
    :func:`.rigid.rigid_frequencies` on the model's own mass, pitch inertia and spring
    positions;
    ``"fem"``: the Hermite FEM beam with ``elements`` elements (:func:`.fem.fem_frequencies`;
    for a general chassis, offset springs, segments or lumped masses, the chassis FEM of
    :mod:`.chassis`).

The analytical and FEM methods describe the body on its springs; with unsprung masses
(``wheels.*``) only ``"system"`` includes the wheel hop modes, and a rigid model with wheels
falls back to ``"system"`` for ``"analytical"``.
"""

from __future__ import annotations

import numpy as np

from .analytical import beam_frequencies
from .chassis import chassis_fem, chassis_free_modes
from .fem import fem_frequencies
from .model import RideModel, build_model
from .params import AUTO_FLEXIBLE_MODES, RideParams
from .rigid import rigid_frequencies
from .system import SecondOrderSystem

__all__ = ["natural_frequencies", "METHODS"]

METHODS = ("system", "analytical", "fem")


def natural_frequencies(
    model, method: str = "system", count: int | None = None, *, elements: int = 200
) -> np.ndarray:
    """The first ``count`` undamped natural frequencies (rad/s, ascending) of ``model``.

    Parameters
    ----------
    model : a ``RideModel``, its ``RideParams`` (the model is built only when ``method`` needs
        it, or to resolve ``model.flexible_modes = 0``, automatic), or a ``SecondOrderSystem`` /
        ``(system, outputs)`` pair (``method="system"`` only).
    method : ``"system"`` (default), ``"analytical"`` or ``"fem"`` (module docstring).
    count : how many; default all of the system's (``n_dof``) or, for a
        ``RideParams``, ``2 + model.flexible_modes`` (the count built when 0).
    elements : FEM elements for ``method="fem"``.

    Raises
    ------
    ValueError
        unknown method, ``count`` < 1 or more than the method provides, ``elements`` < 2,
        a method that does not describe the model (``fem`` on a rigid model, ``analytical``
        on a general chassis).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if count is not None and (isinstance(count, bool) or int(count) != count or count < 1):
        raise ValueError(f"count must be a positive integer, got {count!r}")
    if isinstance(elements, bool) or int(elements) != elements or elements < 2:
        raise ValueError(f"elements must be an integer >= 2, got {elements!r}")
    if isinstance(model, tuple) and len(model) == 2:
        model = model[0]
    if isinstance(model, SecondOrderSystem):
        if method != "system":
            raise ValueError(
                f"method={method!r} needs a RideModel or RideParams, got a SecondOrderSystem"
            )
        return _first(model.undamped_frequencies(), count, "the system")
    if isinstance(model, RideModel):
        params, built = model.params, model
    elif isinstance(model, RideParams):
        params, built = model, None
    else:
        raise TypeError(
            "model must be a RideModel, RideParams or SecondOrderSystem, "
            f"got {type(model).__name__}"
        )
    rigid = params.model.type == "rigid"
    wheels = params.wheels.front.present or params.wheels.rear.present
    if method == "system" or (rigid and method == "analytical" and wheels):
        built = build_model(params) if built is None else built
        return _first(built.system.undamped_frequencies(), count, f"the {params.model.type} model")
    if (
        count is None and not rigid and params.model.flexible_modes == AUTO_FLEXIBLE_MODES
    ):  # the count built
        built = build_model(params) if built is None else built
        params = built.params
    n = (2 if rigid else 2 + int(params.model.flexible_modes)) if count is None else int(count)
    if rigid:
        if method == "fem":
            raise ValueError(
                "method='fem' describes the flexible beam; the model is rigid (model.type)"
            )
        built = build_model(params) if built is None else built
        M = built.system.M
        x1, x2 = built.attachments
        cg = built.cg_position
        s = params.suspension
        w = rigid_frequencies(
            M[0, 0], M[1, 1], cg - x1, x2 - cg, s.front.stiffness, s.rear.stiffness
        )
        return _first(w, n, "the rigid body on its springs")
    if params.general_chassis:
        if method == "analytical":
            raise ValueError(
                "method='analytical' describes a uniform beam with springs at its ends; "
                "this chassis has offset springs, segments or lumped masses: use 'fem' or 'system'"
            )
        return np.asarray(chassis_free_modes(chassis_fem(params, int(elements)), n)[0][:n])
    if method == "fem":
        return np.asarray(fem_frequencies(params.vehicle, params.suspension, int(elements), n))
    return np.asarray(beam_frequencies(params.vehicle, params.suspension, n))


def _first(w: np.ndarray, count: int | None, what: str) -> np.ndarray:
    if count is None:
        return w
    if count > len(w):
        raise ValueError(f"count = {count} asked, {what} has only {len(w)} modes")
    return w[:count]
