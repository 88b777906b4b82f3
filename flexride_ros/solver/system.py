"""Shared linear-system data types of the solver.

A ride model is a linear, time-invariant second-order system driven by the road
elevations under the front and rear suspensions::

    M q'' + C q' + K q = K_in u + C_in u'        u = [front, rear]  (m)

and a set of linear outputs::

    y = Cq q + Cv q' + Ca q'' + Du u + Ddu u'

The accelerations ``q''`` are eliminated with the equation of motion in one place,
:func:`.continuous.output_equations` (used by the discretization and the state-space export).

Every analysis entry point takes the model as its first argument: a ``RideModel``, a
``(system, outputs)`` pair, or -- the older spelling, still accepted -- ``system`` and
``outputs`` as two positional arguments (:func:`accepts_model`, :func:`model_parts`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .names import NamedIndex, names_summary

__all__ = [
    "SecondOrderSystem",
    "OutputMap",
    "model_parts",
    "accepts_model",
    "check_sizes",
    "readonly",
]


def readonly(a) -> np.ndarray:
    """A C-contiguous float64 read-only copy (shared matrices must not be mutated by callers)."""
    arr = np.array(a, dtype=float, order="C")
    arr.setflags(write=False)
    return arr


def _frozen(a, shape_name: str, ndim: int = 2) -> np.ndarray:
    arr = readonly(a)
    if arr.ndim != ndim:
        raise ValueError(f"{shape_name} must be {ndim}-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{shape_name} holds non-finite values")
    return arr


@dataclass(frozen=True)
class SecondOrderSystem:
    """``M q'' + C q' + K q = K_in u + C_in u'`` with constant matrices.

    Attributes
    ----------
    M, C, K : (n, n) arrays
        Mass (kg, kg m, kg m^2 ...), damping and stiffness in generalized coordinates.
    K_in, C_in : (n, m) arrays
        Road elevation (m) and road velocity (m/s) input matrices.
    dof_names : names of the n generalized coordinates.
    input_names : names of the m inputs (default ``("front", "rear")``).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    K_in: np.ndarray
    C_in: np.ndarray
    dof_names: tuple[str, ...]
    input_names: tuple[str, ...] = ("front", "rear")

    def __post_init__(self) -> None:
        for name in ("M", "C", "K", "K_in", "C_in"):
            object.__setattr__(self, name, _frozen(getattr(self, name), name))
        n = self.M.shape[0]
        m = len(self.input_names)
        for name in ("M", "C", "K"):
            if getattr(self, name).shape != (n, n):
                raise ValueError(f"{name} must be ({n}, {n}), got {getattr(self, name).shape}")
        for name in ("K_in", "C_in"):
            if getattr(self, name).shape != (n, m):
                raise ValueError(f"{name} must be ({n}, {m}), got {getattr(self, name).shape}")
        if len(self.dof_names) != n:
            raise ValueError(f"dof_names has {len(self.dof_names)} names for {n} coordinates")
        object.__setattr__(self, "dof_names", tuple(self.dof_names))
        object.__setattr__(self, "input_names", tuple(self.input_names))

    def __repr__(self) -> str:
        return (
            f"SecondOrderSystem(dof={names_summary(self.dof_names)}, "
            f"inputs=[{', '.join(self.input_names)}])"
        )

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    def undamped_frequencies(self) -> np.ndarray:
        """All undamped natural frequencies (rad/s, ascending) of ``K psi = w^2 M psi``.

        Solved as the inverse pencil ``eigh(M, K)`` (eigenvalues ``1/w^2``): robust when ``K``
        spans many orders of magnitude (stiff bending vs soft suspension, model.md §6).
        ``K`` must be positive definite (true whenever every spring is non-zero).
        """
        lam = scipy.linalg.eigh(self.M, self.K, eigvals_only=True)
        return np.sort(1.0 / np.sqrt(lam))

    def static_displacement(self, u) -> np.ndarray:
        """Static equilibrium ``q = K^-1 K_in u`` for a constant input ``u`` (m)."""
        return np.linalg.solve(self.K, self.K_in @ np.asarray(u, dtype=float))


@dataclass(frozen=True)
class OutputMap(NamedIndex):
    """Linear outputs ``y = Cq q + Cv q' + Ca q'' + Du u + Ddu u'``.

    One row per entry of ``names``; ``units`` gives each output's SI unit;
    ``index(name)`` the row of an output (KeyError listing the known ones).
    """

    names: tuple[str, ...]
    Cq: np.ndarray
    Cv: np.ndarray
    Ca: np.ndarray
    Du: np.ndarray
    Ddu: np.ndarray
    units: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in ("Cq", "Cv", "Ca", "Du", "Ddu"):
            object.__setattr__(self, name, _frozen(getattr(self, name), name))
        ny = len(self.names)
        if len(set(self.names)) != ny:
            raise ValueError("output names must be unique")
        if len(self.units) != ny:
            raise ValueError("one unit per output name")
        n = self.Cq.shape[1]
        m = self.Du.shape[1]
        for name, cols in (("Cq", n), ("Cv", n), ("Ca", n), ("Du", m), ("Ddu", m)):
            if getattr(self, name).shape != (ny, cols):
                raise ValueError(f"{name} must be ({ny}, {cols}), got {getattr(self, name).shape}")
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "units", tuple(self.units))

    def __repr__(self) -> str:
        return (
            f"OutputMap(outputs={names_summary(self.names)}, dof={self.Cq.shape[1]}, "
            f"inputs={self.Du.shape[1]})"
        )

    def select(self, names) -> "OutputMap":
        """A new map holding only the outputs ``names``, in that order."""
        rows = [self.index(n) for n in names]
        return OutputMap(
            names=tuple(names),
            Cq=self.Cq[rows],
            Cv=self.Cv[rows],
            Ca=self.Ca[rows],
            Du=self.Du[rows],
            Ddu=self.Ddu[rows],
            units=tuple(self.units[r] for r in rows),
        )


def check_sizes(system: SecondOrderSystem, outputs: OutputMap) -> None:
    """ValueError unless ``outputs`` has one column per dof and per input of ``system``."""
    n, m = system.n_dof, system.n_inputs
    if outputs.Cq.shape[1] != n:
        raise ValueError(
            f"outputs has {outputs.Cq.shape[1]} coordinate columns, system has {n} dofs"
        )
    if outputs.Du.shape[1] != m:
        raise ValueError(f"outputs has {outputs.Du.shape[1]} input columns, system has {m} inputs")


def model_parts(model) -> tuple[SecondOrderSystem, OutputMap]:
    """``(system, outputs)`` of a ``RideModel`` (anything with ``.system`` and ``.outputs``) or
    of a ``(SecondOrderSystem, OutputMap)`` pair; ``TypeError`` otherwise."""
    if isinstance(model, tuple) and len(model) == 2:
        system, outputs = model
    else:
        system, outputs = getattr(model, "system", None), getattr(model, "outputs", None)
    if not isinstance(system, SecondOrderSystem) or not isinstance(outputs, OutputMap):
        raise TypeError(
            "expected a RideModel or a (SecondOrderSystem, OutputMap) pair as the system, got "
            f"{type(model).__name__}"
        )
    return system, outputs


def accepts_model(func):
    """Decorator for ``func(model, ...)``: also accept the older ``func(system, outputs, ...)``.

    A :class:`SecondOrderSystem` first argument (or ``system=`` / ``outputs=`` keywords) is
    folded into the pair ``(system, outputs)`` before ``func`` sees it; ``func`` then calls
    :func:`model_parts`.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        if "system" in kwargs:
            if args:
                raise TypeError(f"{func.__name__}: system= given together with a positional model")
            args = ((kwargs.pop("system"), kwargs.pop("outputs", None)),)
        elif len(args) >= 2 and (
            isinstance(args[0], SecondOrderSystem) or isinstance(args[1], OutputMap)
        ):
            if not isinstance(args[1], OutputMap):
                raise TypeError(
                    f"{func.__name__}(system, outputs, ...): outputs must be an OutputMap, got "
                    f"{type(args[1]).__name__} (or pass a RideModel)"
                )
            args = ((args[0], args[1]),) + args[2:]  # model_parts checks the system
        elif args and isinstance(args[0], SecondOrderSystem):
            if "outputs" in kwargs:
                args = ((args[0], kwargs.pop("outputs")),)
            else:
                raise TypeError(f"{func.__name__}(system, outputs, ...): the OutputMap is missing")
        return func(*args, **kwargs)

    return wrapper
