"""Shared pieces of the beam models: parameter checks, the Hermite beam element, quadrature,
the chordless-basis type and the FEM eigen-solve of the beam on end springs.

Used by :mod:`.analytical` (whose root search is cross-checked against the coarse FEM
here), :mod:`.fem` and :mod:`.chassis`. This module imports nothing of the solver but
:mod:`.params`, so those modules depend on it in one direction only.

Hermite DOF order: ``[w_0, r_0, w_1, r_1, ..., w_N, r_N]`` with nodal displacement ``w_j``
(m, up positive) and rotation ``r_j = dw/dx`` (rad) at node ``x_j`` (m from the front).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .params import Suspension, Vehicle

__all__ = [
    "MAX_MODES",
    "ChordlessBasis",
    "positive",
    "non_negative",
    "check_count",
    "check_elements",
    "check_nodes",
    "beam_key",
    "gauss_legendre",
    "hermite_element",
    "beam_matrices",
    "beam_matrices_nodes",
    "hermite_matrix_nodes",
    "chord_split_pencil",
    "chord_split_eig",
    "spring_beam_eig",
    "augmenting_transform",
]

MAX_MODES = 40  # beyond this the analytical scan grid and quadrature have not been validated


# ---------------------------------------------------------------------------
# parameter checks


def positive(value: float, name: str) -> float:
    """``float(value)`` if positive and finite, else ValueError naming ``name``."""
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def non_negative(value: float, name: str) -> float:
    """``float(value)`` if non-negative and finite, else ValueError naming ``name``."""
    v = float(value)
    if not np.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
    return v


def check_count(count: int, name: str = "count") -> int:
    """A mode count in ``1..MAX_MODES``, else ValueError naming ``name``."""
    if isinstance(count, bool) or int(count) != count or not 1 <= int(count) <= MAX_MODES:
        raise ValueError(f"{name} must be an integer in 1..{MAX_MODES}, got {count!r}")
    return int(count)


def check_elements(elements: int) -> int:
    """A positive element count, else ValueError."""
    if isinstance(elements, bool) or int(elements) != elements or int(elements) < 1:
        raise ValueError(f"elements must be a positive integer, got {elements!r}")
    return int(elements)


def check_nodes(nodes) -> np.ndarray:
    """Mesh node positions (m) as a strictly increasing float array of length >= 2."""
    x = np.asarray(nodes, dtype=float)
    if x.ndim != 1 or len(x) < 2 or not np.all(np.isfinite(x)) or np.any(np.diff(x) <= 0.0):
        raise ValueError(
            "nodes must be a strictly increasing 1-D array of at least 2 positions (m)"
        )
    return x


def beam_key(vehicle: Vehicle, suspension: Suspension) -> tuple[float, float, float, float, float]:
    """``(m, L, EI, k1, k2)`` after validation: the only numbers the free end-spring modes
    depend on."""
    m = positive(vehicle.mass, "vehicle.mass")
    L = positive(vehicle.length, "vehicle.length")
    E = positive(vehicle.youngs_modulus, "vehicle.youngs_modulus")
    area_moment = positive(vehicle.area_moment, "vehicle.area_moment")
    positive(vehicle.density, "vehicle.density")
    k1 = positive(suspension.front.stiffness, "suspension.front.stiffness")
    k2 = positive(suspension.rear.stiffness, "suspension.rear.stiffness")
    return m, L, E * area_moment, k1, k2


# ---------------------------------------------------------------------------
# quadrature


@functools.lru_cache(maxsize=8)
def _leggauss(order: int) -> tuple[np.ndarray, np.ndarray]:
    t, w = np.polynomial.legendre.leggauss(order)
    t.setflags(write=False)
    w.setflags(write=False)
    return t, w


def gauss_legendre(
    a: float, b: float, panels: int, order: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes and weights on [a, b] (``panels`` equal panels)."""
    t, w = _leggauss(int(order))
    edges = np.linspace(a, b, panels + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[1:] + edges[:-1])
    x = (mid[:, None] + half[:, None] * t[None, :]).ravel()
    wt = (half[:, None] * w[None, :]).ravel()
    return x, wt


def augmenting_transform(Y: np.ndarray, lead: int = 2) -> np.ndarray:
    """``T`` (m, m) such that the first ``lead`` columns of ``Y @ T`` are those of ``Y`` minus
    their least-squares projection on the others, orthonormal; the other columns unchanged.

    ``Y`` is the shapes under a factor of the inner product wanted (``sqrt(w) V`` on quadrature
    samples, ``Lm^T V`` with ``M = Lm Lm^T``): the augmented bases' added columns made
    independent of the bending ones without changing the span. Formed on ``Y`` itself, not on
    its Gram matrix, whose condition number squares."""
    coef = np.linalg.lstsq(Y[:, lead:], Y[:, :lead], rcond=None)[0]  # (m - lead, lead)
    T = np.eye(Y.shape[1])
    T[lead:, :lead] = -coef
    r = np.linalg.qr(Y @ T[:, :lead], mode="r")
    T[:, :lead] = T[:, :lead] @ np.linalg.inv(r) * np.sign(np.diag(r))
    return T


# ---------------------------------------------------------------------------
# chordless modal basis (the type; the analytical, FEM and chassis modules build it)


@dataclass(frozen=True)
class ChordlessBasis:
    """A basis of chordless bending shapes ``V_i`` (``V_i(0) = V_i(L) = 0``) and its integrals.

    The model (model.md §3) needs, for i, j = 1..n::

        int_v[i]     = int_0^L V_i dx          (m)
        int_xv[i]    = int_0^L x V_i dx        (m^2)
        int_vv[i,j]  = int_0^L V_i V_j dx      (m)
        int_ddvv[i,j]= int_0^L V_i'' V_j'' dx  (1/m^3)

    ``V_i`` are dimensionless (see the normalization of the source), so the
    modal coordinates ``eta_i`` are in metres. ``evaluate(x)`` returns the
    (len(x), n) matrix ``V_j(x_i)``. ``omegas`` are the free-mode frequencies
    the shapes come from (rad/s), for information.
    """

    length: float
    int_v: np.ndarray
    int_xv: np.ndarray
    int_vv: np.ndarray
    int_ddvv: np.ndarray
    omegas: np.ndarray
    shape_function: object  # callable x (m) -> (len(x), n)
    source: str = "analytical"

    def evaluate(self, x) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return np.asarray(self.shape_function(x)).reshape(len(x), len(self.int_v))

    @property
    def n(self) -> int:
        return len(self.int_v)


# ---------------------------------------------------------------------------
# Hermite beam elements


def hermite_element(h: float, EI: float, rhoA: float) -> tuple[np.ndarray, np.ndarray]:
    """Consistent mass and bending stiffness (4x4) of one Hermite element of length ``h`` (m)."""
    Me = (
        rhoA
        * h
        / 420.0
        * np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h * h, -22 * h, 4 * h * h],
            ]
        )
    )
    Ke = (
        EI
        / h**3
        * np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h * h, -6 * h, 4 * h * h],
            ]
        )
    )
    return Me, Ke


def beam_matrices_nodes(nodes, EI, rhoA) -> tuple[np.ndarray, np.ndarray]:
    """Consistent mass and bending stiffness of a free Hermite beam on an arbitrary mesh.

    ``nodes`` (N+1,) strictly increasing positions (m); ``EI`` (N m^2) and ``rhoA`` (kg/m)
    per element (N,) or scalars. DOF order ``[w_0, r_0, ..., w_N, r_N]``.
    """
    x = check_nodes(nodes)
    n = len(x) - 1
    EI = np.broadcast_to(np.asarray(EI, dtype=float), (n,))
    rhoA = np.broadcast_to(np.asarray(rhoA, dtype=float), (n,))
    if np.any(~(EI > 0)) or np.any(~(rhoA > 0)):
        raise ValueError("EI and rhoA must be positive for every element")
    ndof = 2 * (n + 1)
    M = np.zeros((ndof, ndof))
    K = np.zeros((ndof, ndof))
    for e in range(n):
        Me, Ke = hermite_element(x[e + 1] - x[e], EI[e], rhoA[e])
        s = slice(2 * e, 2 * e + 4)
        M[s, s] += Me
        K[s, s] += Ke
    return M, K


def beam_matrices(m: float, L: float, EI: float, elements: int) -> tuple[np.ndarray, np.ndarray]:
    """Assembled consistent mass (kg, kg m, kg m^2) and bending stiffness of a free uniform
    beam (mass ``m``, length ``L``, ``EI``) on ``elements`` equal elements."""
    n = check_elements(elements)
    return beam_matrices_nodes(np.linspace(0.0, float(L), n + 1), EI, m / L)


def hermite_matrix_nodes(nodes, x, deriv: int = 0) -> np.ndarray:
    """Interpolation matrix ``H`` (len(x), ndof) on an arbitrary mesh:
    ``w^(deriv)(x) = H @ dofs``."""
    xn = check_nodes(nodes)
    n = len(xn) - 1
    x = np.atleast_1d(np.asarray(x, dtype=float))
    tol = 1e-12 * (xn[-1] - xn[0])
    if np.any((x < xn[0] - tol) | (x > xn[-1] + tol)):
        raise ValueError(f"stations must lie in [{xn[0]}, {xn[-1]}] m")
    e = np.clip(np.searchsorted(xn, x, side="right") - 1, 0, n - 1)
    h = xn[e + 1] - xn[e]
    s = np.clip((x - xn[e]) / h, 0.0, 1.0)
    if deriv == 0:
        N = [
            1 - 3 * s**2 + 2 * s**3,
            h * (s - 2 * s**2 + s**3),
            3 * s**2 - 2 * s**3,
            h * (-(s**2) + s**3),
        ]
    elif deriv == 2:
        N = [(-6 + 12 * s) / h**2, (-4 + 6 * s) / h, (6 - 12 * s) / h**2, (-2 + 6 * s) / h]
    else:
        raise ValueError("deriv must be 0 or 2")
    H = np.zeros((len(x), 2 * (n + 1)))
    rows = np.arange(len(x))
    for k in range(4):
        H[rows, 2 * e + k] = N[k]
    return H


# ---------------------------------------------------------------------------
# FEM eigen-solve of the uniform beam on end springs


def chord_split_pencil(
    M: np.ndarray, Kb: np.ndarray, nodes, i_front: int, i_rear: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(T, M', Kb')`` of :func:`chord_split_eig`'s split ``d = T [a; b]`` (``a`` the
    displacements at the two attachments driving the chord, ``b`` the other DOFs):
    ``M' = T^T M T`` and the bending stiffness on ``b`` (the springs are not in it: they are
    ``diag(k_front, k_rear)`` on ``a``)."""
    x = check_nodes(nodes)
    ndof = M.shape[0]
    x1, x2 = x[i_front], x[i_rear]
    d = x2 - x1
    R = np.zeros((ndof, 2))
    R[0::2, 0], R[1::2, 0] = (x2 - x) / d, -1.0 / d
    R[0::2, 1], R[1::2, 1] = (x - x1) / d, 1.0 / d
    b = np.setdiff1d(np.arange(ndof), [2 * i_front, 2 * i_rear])
    T = np.zeros((ndof, ndof))
    T[:, :2] = R
    T[b, 2 + np.arange(len(b))] = 1.0
    return T, T.T @ M @ T, Kb[np.ix_(b, b)]


def chord_split_eig(
    M: np.ndarray,
    Kb: np.ndarray,
    nodes,
    i_front: int,
    i_rear: int,
    k: tuple[float, float],
    count: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``count`` (omega (rad/s), DOF vectors) of a free Hermite beam (``M``, bending
    stiffness ``Kb``) on two springs ``k = (k_front, k_rear)`` at the nodes ``i_front``,
    ``i_rear``.

    The soft spring directions are split off exactly before the eigen-solve:
    ``d = R a + E b`` with ``a`` the displacements at the two attachments driving the chord
    (the linear function through them, on which the beam stiffness vanishes exactly) and
    ``b`` the remaining DOFs (:func:`chord_split_pencil`). Then
    ``K' = diag(k_front, k_rear) (+) E^T Kb E`` is block
    diagonal, so the Cholesky round-off of the ~1e12 times stiffer bending block no longer
    leaks into the rigid-like modes (a plain ``eigh(M, K)`` loses them, model.md §6). Solved
    as the inverse pencil ``M' z = mu K' z`` (mu = 1/w^2); the frequencies are Rayleigh
    quotients (the eigenvalues carry an absolute error ~eps mu_max, large relative to the
    stiff modes; the quotient squares the vector error). Vectors are not normalized.
    """
    T, Mp, Kbb = chord_split_pencil(M, Kb, nodes, i_front, i_rear)
    ndof = M.shape[0]
    Kp = np.zeros_like(Mp)
    Kp[0, 0], Kp[1, 1] = k
    Kp[2:, 2:] = Kbb
    count = min(int(count), ndof)
    _, z = scipy.linalg.eigh(Mp, Kp, subset_by_index=[ndof - count, ndof - 1])
    w2 = np.einsum("ij,ik,kj->j", z, Kp, z) / np.einsum("ij,ik,kj->j", z, Mp, z)
    order = np.argsort(w2)
    return np.sqrt(w2[order]), T @ z[:, order]


def spring_beam_eig(
    m: float, L: float, EI: float, k1: float, k2: float, elements: int, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``count`` (omega (rad/s), DOF vectors) of the uniform Hermite beam (``elements``
    equal elements) on end springs ``k1`` (x = 0), ``k2`` (x = L): :func:`chord_split_eig`."""
    M, Kb = beam_matrices(m, L, EI, elements)
    return chord_split_eig(M, Kb, np.linspace(0.0, L, elements + 1), 0, elements, (k1, k2), count)
