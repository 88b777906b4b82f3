"""Hermite cubic finite-element model of the beam on end spring-dampers (model.md §6).

DOF order: ``[w_0, r_0, w_1, r_1, ..., w_N, r_N]`` with nodal displacement
``w_j`` (m, up positive) and rotation ``r_j = dw/dx`` (rad) at node
``x_j = j L / N`` (x = 0 front, x = L rear). Consistent mass matrix, the
front spring/damper (k1, c1) acts on ``w_0`` and the rear one (k2, c2) on
``w_N``; the road forces ``k u + c u'`` enter at the same DOFs.

Eigen-solution: with fine meshes the bending stiffness is ~1e10 times the
suspension stiffness and ``eigh(K, M)`` loses the two low modes. We solve the
inverse pencil ``M v = mu K v`` (``mu = 1 / w^2``, largest ``mu`` first) after
splitting off the chord (rigid) coordinates exactly, see :func:`.beam.spring_beam_eig`.

Mode normalization (same as :mod:`.analytical`): ``v^T M v = m`` (mean of W^2
is 1) and ``w_0 > 0`` (else ``r_0 > 0``).
"""

from __future__ import annotations

import functools

import numpy as np

from .beam import (
    ChordlessBasis,
    beam_key,
    beam_matrices,
    beam_matrices_nodes,
    check_count,
    check_elements,
    hermite_matrix_nodes,
    non_negative,
    positive,
    spring_beam_eig,
)
from .params import Suspension, Vehicle
from .system import OutputMap, SecondOrderSystem

__all__ = [
    "beam_matrices",
    "fem_matrices",
    "fem_frequencies",
    "fem_modes",
    "fem_system",
    "fem_output_map",
    "hermite_matrix",
    "fem_chordless_basis",
    "beam_matrices_nodes",
    "hermite_matrix_nodes",
]


def fem_matrices(vehicle: Vehicle, suspension: Suspension, elements: int):
    """``(M, C, K)`` of the beam with its end spring-dampers (no structural damping)."""
    m, L, EI, k1, k2 = beam_key(vehicle, suspension)
    c1 = non_negative(suspension.front.damping, "suspension.front.damping")
    c2 = non_negative(suspension.rear.damping, "suspension.rear.damping")
    M, K = beam_matrices(m, L, EI, elements)
    C = np.zeros_like(M)
    last = M.shape[0] - 2
    K[0, 0] += k1
    K[last, last] += k2
    C[0, 0] += c1
    C[last, last] += c2
    return M, C, K


def fem_frequencies(
    vehicle: Vehicle, suspension: Suspension, elements: int, count: int
) -> np.ndarray:
    """Lowest ``count`` natural frequencies (rad/s, ascending) of the FEM beam on its end
    springs."""
    return spring_beam_eig(*beam_key(vehicle, suspension), check_elements(elements), int(count))[0]


@functools.lru_cache(maxsize=32)
def _modes_cached(m, L, EI, k1, k2, elements, count):
    M, _ = beam_matrices(m, L, EI, elements)
    w, vec = spring_beam_eig(m, L, EI, k1, k2, elements, count)
    vec = vec / np.sqrt(np.einsum("ij,ik,kj->j", vec, M, vec) / m)
    ref = np.where(np.abs(vec[0]) > 1e-8, vec[0], vec[1])
    vec = vec * np.where(ref < 0, -1.0, 1.0)
    w.setflags(write=False)
    vec.setflags(write=False)
    return w, vec


def fem_modes(vehicle: Vehicle, suspension: Suspension, elements: int, count: int):
    """``(omega, Phi)``: lowest ``count`` frequencies (rad/s) and mode vectors (columns,
    ``Phi^T M Phi = m I``)."""
    return _modes_cached(*beam_key(vehicle, suspension), check_elements(elements), int(count))


def hermite_matrix(L: float, elements: int, x, deriv: int = 0) -> np.ndarray:
    """Interpolation matrix ``H`` (len(x), ndof): ``w^(deriv)(x) = H @ dofs`` (Hermite cubics)."""
    n = check_elements(elements)
    return hermite_matrix_nodes(np.linspace(0.0, float(L), n + 1), x, deriv)


def fem_system(vehicle: Vehicle, suspension: Suspension, elements: int) -> SecondOrderSystem:
    """Full FEM model ``M q'' + C q' + K q = K_in u + C_in u'``, ``u = [front, rear]`` (m)."""
    m, L, EI, k1, k2 = beam_key(vehicle, suspension)
    M, C, K = fem_matrices(vehicle, suspension, elements)
    ndof = M.shape[0]
    K_in = np.zeros((ndof, 2))
    C_in = np.zeros((ndof, 2))
    K_in[0, 0], K_in[-2, 1] = k1, k2
    C_in[0, 0], C_in[-2, 1] = C[0, 0], C[-2, -2]
    n = ndof // 2 - 1
    names = tuple(f"{kind}_{j}" for j in range(n + 1) for kind in ("w", "r"))
    return SecondOrderSystem(M, C, K, K_in, C_in, names)


def fem_output_map(vehicle: Vehicle, elements: int, stations=()) -> OutputMap:
    """Outputs of :func:`fem_system`: bounce, pitch, deflection_mid, deflection_<i> at
    ``stations``.

    bounce = (w(0) + w(L)) / 2 (m), pitch = (w(L) - w(0)) / L (rad, rear up positive),
    deflection v(x) = w(x) - chord (m) by Hermite interpolation.
    """
    L = positive(vehicle.length, "vehicle.length")
    n = check_elements(elements)
    ndof = 2 * (n + 1)
    ends = np.zeros((2, ndof))
    ends[0, 0] = ends[1, -2] = 1.0
    xs = np.concatenate([[L / 2], np.atleast_1d(np.asarray(stations, dtype=float))])
    chord = np.outer(1 - xs / L, ends[0]) + np.outer(xs / L, ends[1])
    defl = hermite_matrix(L, n, xs) - chord
    Cq = np.vstack([0.5 * (ends[0] + ends[1]), (ends[1] - ends[0]) / L, defl])
    names = ("bounce", "pitch", "deflection_mid") + tuple(
        f"deflection_{i}" for i in range(len(xs) - 1)
    )
    units = ("m", "rad") + ("m",) * len(xs)
    zq = np.zeros_like(Cq)
    zu = np.zeros((len(names), 2))
    return OutputMap(names, Cq, zq, zq, zu, zu, units)


@functools.lru_cache(maxsize=32)
def _chordless_cached(m, L, EI, k1, k2, n, elements) -> ChordlessBasis:
    w, Phi = _modes_cached(m, L, EI, k1, k2, elements, n + 2)
    M, Kb = beam_matrices(m, L, EI, elements)
    xn = np.linspace(0.0, L, elements + 1)
    r1 = np.zeros(M.shape[0])
    r1[0::2] = 1.0  # the function 1
    rx = np.zeros(M.shape[0])
    rx[0::2], rx[1::2] = xn, 1.0  # the function x
    P = Phi[:, 2:]
    chord = np.outer(r1 - rx / L, P[0]) + np.outer(rx / L, P[-2])
    V = P - chord  # chordless, exactly representable (cubic minus linear)
    rhoA = m / L
    arrays = dict(
        int_v=V.T @ M @ r1 / rhoA,
        int_xv=V.T @ M @ rx / rhoA,
        int_vv=V.T @ M @ V / rhoA,
        int_ddvv=V.T @ Kb @ V / EI,
        omegas=np.array(w[2:]),
    )
    for a in arrays.values():
        a.setflags(write=False)

    def shapes(x: np.ndarray) -> np.ndarray:
        return hermite_matrix(L, elements, x) @ V

    return ChordlessBasis(length=L, shape_function=shapes, source="fem", **arrays)


def fem_chordless_basis(
    vehicle: Vehicle, suspension: Suspension, n: int, elements: int | None = None
) -> ChordlessBasis:
    """Chordless shapes of the first ``n`` FEM bending modes (modes 3 .. n+2) and their integrals.

    Default mesh ``max(60, 8 (n + 2))`` elements, so the shapes match the
    analytical ones to ~1e-6. Integrals are exact for the Hermite shapes.
    """
    n = check_count(n, "model.flexible_modes")
    elements = max(60, 8 * (n + 2)) if elements is None else check_elements(elements)
    return _chordless_cached(*beam_key(vehicle, suspension), n, elements)
