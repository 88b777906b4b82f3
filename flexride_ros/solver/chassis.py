"""General chassis: non-uniform beam, lumped masses, springs away from the ends (FEM modal basis).

Geometry (SI, x from the front end, 0 <= x <= L = ``vehicle.length``): the front
spring-damper acts at ``x1 = suspension.front.position``, the rear one at
``x2 = L - suspension.rear.position`` (wheelbase ``d = x2 - x1``). The beam is a
Hermite FEM model (:func:`.beam.beam_matrices_nodes`) on a mesh with nodes at the
ends, the attachments, the segment ends and the lumped masses; elements take the
``chassis.segment_*`` properties of their segment (or the uniform ``vehicle`` beam).
Lumped masses add ``m`` to their node's displacement and ``J`` to its rotation.

Generalized coordinates (the same semantics as the uniform model)::

    w(x, t) = y(t) + (x - x1) theta(t) + sum_i V_i(x) eta_i(t),     V_i(x1) = V_i(x2) = 0

``y`` (m) is the body displacement at the FRONT ATTACHMENT, ``theta`` (rad) the pitch
of the chord through the two attachment points (rear up = nose down = REP 103
positive), extended linearly over the overhangs, ``V_i`` the chordless parts of
the free FEM modes of the beam on its two springs (modes 3 .. n+2, or 1 .. n+2 with
``model.basis: augmented``), normalized like the uniform model (``Phi^T M Phi =
m_total``). The reduced matrices are the exact Galerkin projections of the FEM
model on ``[1, x - x1, V_1 .. V_n]``; the bending block is ``V^T K_b V`` and the
springs act on ``y, theta`` only (the ``V_i`` vanish at the attachment nodes
exactly), so the ~1e10 stiffness ratio never mixes into the soft directions.

The free modes are solved like :mod:`.fem`, by :func:`.beam.chord_split_eig` (chord split
through the attachment points, inverse pencil, Rayleigh quotients).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .beam import augmenting_transform, beam_matrices_nodes, chord_split_eig, hermite_matrix_nodes
from .params import RideParams

__all__ = [
    "ChassisFEM",
    "FemModalBasis",
    "chassis_fem",
    "chassis_free_modes",
    "chassis_basis",
    "chassis_matrices",
    "mass_properties",
]


@dataclass(frozen=True, eq=False)
class ChassisFEM:
    """FEM model of the general chassis (no springs in ``M``/``Kb``).

    ``nodes`` (m), ``M`` consistent + lumped mass, ``Kb`` bending stiffness (DOFs
    ``[w_0, r_0, ...]``), attachment nodes ``i_front``/``i_rear`` at ``x_front``/``x_rear``,
    springs ``k``/dampers ``c`` (front, rear), total ``mass`` (kg), ``x_cg`` (m) and
    ``J_cg`` (kg m^2, pitch inertia about the CG).
    """

    nodes: np.ndarray
    M: np.ndarray
    Kb: np.ndarray
    i_front: int
    i_rear: int
    x_front: float
    x_rear: float
    k: tuple[float, float]
    c: tuple[float, float]
    mass: float
    x_cg: float
    J_cg: float

    @property
    def length(self) -> float:
        return float(self.nodes[-1])

    @property
    def wheelbase(self) -> float:
        return self.x_rear - self.x_front

    def rigid_vectors(self) -> tuple[np.ndarray, np.ndarray]:
        """Nodal vectors of ``w = 1`` and ``w = x - x_front`` (rotation 1)."""
        ndof = self.M.shape[0]
        r1 = np.zeros(ndof)
        r1[0::2] = 1.0
        rx = np.zeros(ndof)
        rx[0::2], rx[1::2] = self.nodes - self.x_front, 1.0
        return r1, rx


def _distribution(params: RideParams):
    """(segment ends, EI, rhoA, lumped x, lumped m, lumped J) of the chassis."""
    v, ch = params.vehicle, params.chassis
    L = float(v.length)
    if ch.segmented:
        ends = np.array(ch.segment_ends, float)
        ends[-1] = L
        EI = np.array(ch.segment_bending_stiffness, float)
        mu = np.array(ch.segment_mass_per_length, float)
    else:
        ends, EI, mu = (
            np.array([L]),
            np.array([v.bending_stiffness]),
            np.array([v.mass_per_length]),
        )
    lx = np.array(ch.lumped_positions, float)
    lm = np.array(ch.lumped_masses, float)
    lj = np.array(ch.lumped_inertias, float) if len(ch.lumped_inertias) else np.zeros(len(lx))
    return ends, EI, mu, lx, lm, lj


def mass_properties(params: RideParams) -> tuple[float, float, float]:
    """``(m, x_cg, J_cg)`` of the chassis in closed form (kg, m from the front, kg m^2 about the
    CG).

    Piecewise-uniform segments (slender beam: no cross-section rotary inertia) plus the
    lumped masses and their own inertias.
    """
    ends, _, mu, lx, lm, lj = _distribution(params)
    starts = np.concatenate([[0.0], ends[:-1]])
    h = ends - starts
    mid = 0.5 * (starts + ends)
    m = float(np.sum(mu * h) + np.sum(lm))
    x_cg = float((np.sum(mu * h * mid) + np.sum(lm * lx)) / m)
    J = float(
        np.sum(mu * (h**3 / 12.0 + h * (mid - x_cg) ** 2))
        + np.sum(lm * (lx - x_cg) ** 2)
        + np.sum(lj)
    )
    return m, x_cg, J


def default_elements(n_modes: int) -> int:
    """Target element count of the FEM basis for ``n_modes`` bending modes."""
    return max(60, 8 * (int(n_modes) + 4))


def chassis_fem(params: RideParams, elements: int | None = None) -> ChassisFEM:
    """FEM model of ``params``' chassis with about ``elements`` elements
    (``chassis.fem_elements`` or auto)."""
    v, s = params.vehicle, params.suspension
    L = float(v.length)
    if elements is None:
        elements = params.chassis.fem_elements or default_elements(params.model.flexible_modes)
    elements = int(elements)
    if elements < 1:
        raise ValueError(f"chassis.fem_elements must be a positive integer, got {elements}")
    x1, x2 = float(s.front.position), L - float(s.rear.position)
    if not 0.0 <= x1 < x2 <= L:
        raise ValueError(
            f"suspension.front.position / suspension.rear.position: attachments x1 = {x1} m, "
            f"x2 = {x2} m must satisfy 0 <= x1 < x2 <= vehicle.length = {L} m"
        )
    ends, EI, mu, lx, lm, lj = _distribution(params)
    # breakpoints: merge points closer than 1e-9 L (they are the same node)
    pts = np.sort(np.concatenate([[0.0, L, x1, x2], ends, lx]))
    keep = [pts[0]]
    for p in pts[1:]:
        if p - keep[-1] > 1e-9 * L:
            keep.append(p)
    keep[-1] = L
    brk = np.array(keep)
    h_target = L / elements
    nodes = [brk[0]]
    for a, b in zip(brk[:-1], brk[1:]):
        ne = max(1, int(np.ceil((b - a) / h_target - 1e-9)))
        nodes.extend(a + (b - a) * np.arange(1, ne + 1) / ne)
    nodes = np.array(nodes)
    nodes[-1] = L
    mid = 0.5 * (nodes[:-1] + nodes[1:])
    seg = np.minimum(np.searchsorted(ends, mid), len(ends) - 1)
    M, Kb = beam_matrices_nodes(nodes, EI[seg], mu[seg])

    def node_of(x: float) -> int:
        return int(np.argmin(np.abs(nodes - x)))

    for x, m_, j_ in zip(lx, lm, lj):
        i = node_of(x)
        M[2 * i, 2 * i] += m_
        M[2 * i + 1, 2 * i + 1] += j_
    m, x_cg, J = mass_properties(params)
    return ChassisFEM(
        nodes=nodes,
        M=M,
        Kb=Kb,
        i_front=node_of(x1),
        i_rear=node_of(x2),
        x_front=float(nodes[node_of(x1)]),
        x_rear=float(nodes[node_of(x2)]),
        k=(float(s.front.stiffness), float(s.rear.stiffness)),
        c=(float(s.front.damping), float(s.rear.damping)),
        mass=m,
        x_cg=x_cg,
        J_cg=J,
    )


def chassis_free_modes(fem: ChassisFEM, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``count`` undamped free modes ``(omega (rad/s), Phi (ndof, count))`` of the beam on
    its springs.

    ``Phi^T M Phi = m_total I``, sign ``w(x_front) > 0`` (else the rotation there).
    """
    M = fem.M
    i1 = 2 * fem.i_front
    w, Phi = chord_split_eig(M, fem.Kb, fem.nodes, fem.i_front, fem.i_rear, fem.k, count)
    Phi = Phi / np.sqrt(np.einsum("ij,ik,kj->j", Phi, M, Phi) / fem.mass)
    ref = np.where(np.abs(Phi[i1]) > 1e-8, Phi[i1], Phi[i1 + 1])
    return w, Phi * np.where(ref < 0, -1.0, 1.0)


@dataclass(frozen=True, eq=False)
class FemModalBasis:
    """Chordless FEM shapes ``V_i`` (zero at both attachment points) of the general chassis.

    ``evaluate(x)`` -> (len(x), n) values ``V_j(x_i)``; ``omegas`` the free-mode frequencies
    (rad/s) the shapes come from; ``exact_omegas`` the lowest n+2 free frequencies of the
    FEM model (reference for the truncation check).
    """

    fem: ChassisFEM
    V: np.ndarray
    omegas: np.ndarray
    exact_omegas: np.ndarray
    source: str = "fem-general"

    @property
    def n(self) -> int:
        return self.V.shape[1]

    @property
    def length(self) -> float:
        return self.fem.length

    def evaluate(self, x) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return hermite_matrix_nodes(self.fem.nodes, x) @ self.V


def chassis_basis(
    params: RideParams,
    n: int | None = None,
    augmented: bool | None = None,
    elements: int | None = None,
) -> FemModalBasis:
    """Chordless basis of the first ``n`` bending modes (``+2`` rigid-like ones if
    ``augmented``)."""
    n = int(params.model.flexible_modes if n is None else n)
    augmented = params.model.basis == "augmented" if augmented is None else bool(augmented)
    return _basis_cached(params, n, augmented, elements)


@functools.lru_cache(maxsize=16)
def _basis_cached(
    params: RideParams, n: int, augmented: bool, elements: int | None
) -> FemModalBasis:
    fem = chassis_fem(params, elements)
    w, Phi = chassis_free_modes(fem, n + 2)
    first = 0 if augmented else 2
    P = Phi[:, first:]
    i1, i2 = 2 * fem.i_front, 2 * fem.i_rear
    d = fem.wheelbase
    x = fem.nodes
    R = np.zeros((len(Phi), 2))
    R[0::2, 0], R[1::2, 0] = (fem.x_rear - x) / d, -1.0 / d
    R[0::2, 1], R[1::2, 1] = (x - fem.x_front) / d, 1.0 / d
    V = P - R @ P[[i1, i2]]
    V[[i1, i2]] = 0.0  # exact (it is already, to rounding)
    if augmented:
        # the chordless parts of the two rigid-like modes lie ever closer to the span of the
        # bending ones as n grows (cond(M) 1.2e11 at 16 modes, refused from ~26): they are
        # replaced by what is left of them after the M-projection on the bending shapes, made
        # M-orthogonal and scaled like the bending ones (V^T M V = total mass): the same span,
        # so the same response
        mass = float(np.sum(fem.M[0::2, 0::2]))
        T = augmenting_transform(np.linalg.cholesky(fem.M).T @ V)
        T[:, :2] *= np.sqrt(mass)
        V = V @ T
        V[[i1, i2]] = 0.0
    for a in (V, w):
        a.setflags(write=False)
    return FemModalBasis(fem=fem, V=V, omegas=w[first:], exact_omegas=w)


def chassis_matrices(params: RideParams, basis: FemModalBasis):
    """``(M, C_susp, K, K_in, C_in)`` in ``q = [y, theta, eta_1..eta_n]`` (no structural damping).

    ``u = [front, rear]`` road elevations under the two springs (m).
    """
    fem = basis.fem
    r1, rx = fem.rigid_vectors()
    T = np.column_stack([r1, rx, basis.V])
    M = T.T @ fem.M @ T
    M = 0.5 * (M + M.T)
    N = T.shape[1]
    d = fem.wheelbase
    (k1, k2), (c1, c2) = fem.k, fem.c

    def susp(a1: float, a2: float):
        out = np.zeros((N, N))
        out[:2, :2] = [[a1 + a2, a2 * d], [a2 * d, a2 * d**2]]
        inp = np.zeros((N, 2))
        inp[:2] = [[a1, a2], [0.0, a2 * d]]
        return out, inp

    K, K_in = susp(k1, k2)
    Kvv = basis.V.T @ fem.Kb @ basis.V
    K[2:, 2:] = 0.5 * (Kvv + Kvv.T)
    C, C_in = susp(c1, c2)
    return M, C, K, K_in, C_in
