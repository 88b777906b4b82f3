"""The continuous first-order form of a second-order ride model and its output equations.

``M q'' + C q' + K q = K_in u + C_in u'`` with the physical state ``z = [q, q']``::

    z' = A z + B0 u + B1 u'
    A  = [[0, I], [-M^-1 K, -M^-1 C]]      B0 = [[0], [M^-1 K_in]]      B1 = [[0], [M^-1 C_in]]

The outputs ``y = Cq q + Cv q' + Ca q'' + Du u + Ddu u'`` with ``q''`` eliminated by the
equation of motion (the ``q''`` rows of ``A, B0, B1``)::

    y  = Cz z + D u + Dd u'
    Cz = [Cq, Cv] + Ca A[n:],  D = Du + Ca B0[n:],  Dd = Ddu + Ca B1[n:]

This is the one place where the accelerations are eliminated: :mod:`.discrete` (the FOH
stepping) and :mod:`.statespace` (the export) both start from :func:`output_equations`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .system import OutputMap, SecondOrderSystem, check_sizes

__all__ = ["ContinuousForm", "continuous_state_space", "output_equations"]


def continuous_state_space(system: SecondOrderSystem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B0, B1)`` of ``z' = A z + B0 u + B1 u'`` with ``z = [q, q']``.

    Raises ValueError if the mass matrix ``M`` is singular or ill-conditioned.
    """
    n, m = system.n_dof, system.n_inputs
    M = system.M
    cond = np.linalg.cond(M)
    if not np.isfinite(cond) or cond > 1e14:
        raise ValueError(f"system.M is singular or ill-conditioned (cond = {cond:.3g})")
    # One factorization for all the M^-1 products.
    lu = scipy.linalg.lu_factor(M)
    MiK, MiC, MiKin, MiCin = (
        scipy.linalg.lu_solve(lu, X) for X in (system.K, system.C, system.K_in, system.C_in)
    )
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -MiK
    A[n:, n:] = -MiC
    B0 = np.zeros((2 * n, m))
    B0[n:] = MiKin
    B1 = np.zeros((2 * n, m))
    B1[n:] = MiCin
    return A, B0, B1


@dataclass(frozen=True, eq=False)
class ContinuousForm:
    """``z' = A z + B0 u + B1 u'``, ``y = Cz z + D u + Dd u'`` (physical state ``z = [q, q']``)."""

    A: np.ndarray
    B0: np.ndarray
    B1: np.ndarray
    Cz: np.ndarray
    D: np.ndarray
    Dd: np.ndarray


def output_equations(system: SecondOrderSystem, outputs: OutputMap) -> ContinuousForm:
    """The continuous form of ``system`` and ``outputs`` with ``q''`` eliminated (module
    docstring).

    Raises ValueError if ``outputs`` is not sized for ``system`` or ``M`` is singular.
    """
    check_sizes(system, outputs)
    n = system.n_dof
    A, B0, B1 = continuous_state_space(system)
    Cz = np.hstack([outputs.Cq, outputs.Cv]) + outputs.Ca @ A[n:]
    D = outputs.Du + outputs.Ca @ B0[n:]
    Dd = outputs.Ddu + outputs.Ca @ B1[n:]
    return ContinuousForm(A, B0, B1, Cz, D, Dd)
