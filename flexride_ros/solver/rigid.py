"""Rigid 2-DOF half car (paper eq. 1-2) with a general CG position.

Coordinates ``q = [z_cg, theta]``: CG displacement (m, up positive) and pitch
(rad, positive when the rear rises = nose-down = REP 103 positive pitch). The
front spring-damper (k1, c1) is ``l1`` ahead of the CG at x = 0, the rear one
(k2, c2) ``l2`` behind it at x = l1 + l2. A body point at x (m from the front)
moves ``w(x) = z_cg + (x - l1) theta``, so ``w_front = z - l1 theta`` and
``w_rear = z + l2 theta``. ``J`` is the pitch inertia about the CG (kg m^2).

    M = diag(m, J)
    K = [[k1 + k2, k2 l2 - k1 l1], [k2 l2 - k1 l1, k1 l1^2 + k2 l2^2]]   (C likewise with c)
    K_in = [[k1, k2], [-k1 l1, k2 l2]]                                   (C_in likewise)
"""

from __future__ import annotations

import numpy as np

from .beam import non_negative, positive
from .system import SecondOrderSystem

__all__ = ["rigid_matrices", "rigid_system", "rigid_frequencies"]


def _check(value: float, name: str, allow_zero: bool = False) -> float:
    return non_negative(value, name) if allow_zero else positive(value, name)


def rigid_matrices(
    m: float,
    J: float,
    l1: float,
    l2: float,
    k1: float,
    k2: float,
    c1: float = 0.0,
    c2: float = 0.0,
):
    """``(M, C, K, K_in, C_in)`` of the rigid half car (SI units, see module docstring)."""
    m = _check(m, "vehicle.mass")
    J = _check(J, "vehicle.pitch_inertia")
    l1 = _check(l1, "l1 (CG to front spring)", allow_zero=True)
    l2 = _check(l2, "l2 (CG to rear spring)", allow_zero=True)
    if l1 + l2 <= 0.0:
        raise ValueError("the wheelbase l1 + l2 must be positive")
    k1 = _check(k1, "suspension.front.stiffness")
    k2 = _check(k2, "suspension.rear.stiffness")
    c1 = _check(c1, "suspension.front.damping", allow_zero=True)
    c2 = _check(c2, "suspension.rear.damping", allow_zero=True)

    def pair(a1: float, a2: float):
        full = np.array(
            [[a1 + a2, a2 * l2 - a1 * l1], [a2 * l2 - a1 * l1, a1 * l1**2 + a2 * l2**2]]
        )
        inp = np.array([[a1, a2], [-a1 * l1, a2 * l2]])
        return full, inp

    K, K_in = pair(k1, k2)
    C, C_in = pair(c1, c2)
    return np.diag([m, J]), C, K, K_in, C_in


def rigid_system(
    m: float,
    J: float,
    l1: float,
    l2: float,
    k1: float,
    k2: float,
    c1: float = 0.0,
    c2: float = 0.0,
) -> SecondOrderSystem:
    """The rigid half car as a :class:`SecondOrderSystem`, ``q = [z_cg, theta]``."""
    M, C, K, K_in, C_in = rigid_matrices(m, J, l1, l2, k1, k2, c1, c2)
    return SecondOrderSystem(M, C, K, K_in, C_in, ("z_cg", "theta"))


def rigid_frequencies(
    m: float, J: float, l1: float, l2: float, k1: float, k2: float
) -> np.ndarray:
    """Undamped natural frequencies (rad/s, ascending) in closed form.

    ``det(K - s M) = 0`` with ``s = w^2`` is the quadratic
    ``m J s^2 - (m K22 + J K11) s + (K11 K22 - K12^2) = 0``; the larger root
    uses the discriminant directly, the smaller one Vieta's product
    (no cancellation when the two frequencies are far apart).
    """
    M, _, K, _, _ = rigid_matrices(m, J, l1, l2, k1, k2)
    k11, k12, k22 = K[0, 0], K[0, 1], K[1, 1]
    a = m * J
    b = m * k22 + J * k11
    c = k11 * k22 - k12**2
    disc = np.hypot(m * k22 - J * k11, 2.0 * np.sqrt(m * J) * k12)  # = sqrt(b^2 - 4 a c) >= 0
    s_hi = (b + disc) / (2.0 * a)
    s_lo = c / (a * s_hi)
    return np.sqrt(np.array([s_lo, s_hi]))
