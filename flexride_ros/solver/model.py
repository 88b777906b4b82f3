"""Coupled modal (flexible) or rigid ride model built from :class:`RideParams`.

Flexible model (model.md §2-3): ``q = [y, theta, eta_1 .. eta_n]`` with ``y``
the front-end displacement (m), ``theta`` the chord pitch (rad, rear up =
nose-down = REP 103 positive) and ``eta_i`` (m) the amplitudes of the
chordless shapes ``V_i`` of the first ``n = model.flexible_modes`` BENDING
eigenmodes (free modes 3 .. n+2; modes 1-2 are rigid-like and are represented
exactly by ``y, theta``). The absolute displacement is
``w(x) = y + x theta + sum V_i(x) eta_i``. ``V_i`` are dimensionless, scaled
so that the mean of the full mode ``W_i^2`` over the beam is 1.

Structural damping (``model.structural_damping = zeta``): ``C_struct`` acts on
the eta block only (dissipation by strain, no damping of rigid motion) and is
chosen so that every undamped bending mode ``psi_i`` of the coupled system
(modes 3 .. n+2 of ``K psi = w^2 M psi``, ``psi^T M psi = 1``) gets modal
damping ``psi_i^T C_struct psi_j = 2 zeta w_i delta_ij``. With the analytical
basis this is simply ``diag(2 zeta w_i m)`` (the eta_i are exact free modes of
modal mass m). The rigid-like modes pick up only the small damping of their
bending content; the suspension dampers c1, c2 damp y and theta.

General chassis (``suspension.*.position``, ``chassis.segment_*``, ``chassis.lumped_*``):
FEM modal basis of :mod:`.chassis`; ``y`` is then the body displacement at the FRONT
ATTACHMENT ``x1``, ``theta`` the pitch of the chord through both attachments,
``w(x) = y + (x - x1) theta + sum V_i(x) eta_i``; bounce is the chord at the mass centre,
``deflection_mid = v(L/2)`` (beam middle), ``wheelbase = x2 - x1``, ``beam_length = L``.

Wheels (``wheels.<corner>.mass > 0``): DOFs ``z_wheel_front``, ``z_wheel_rear`` appended after
the body DOFs; the road drives the tyre (``kt (z - u) + ct (z' - u')``), the suspension acts
between the wheel and the body attachment. ``susp_defl_*`` = body - wheel (working space),
``susp_force_*`` the strut force on the body; appended outputs ``wheel_<c>`` (m),
``wheel_<c>_velocity`` (m/s), ``tyre_defl_<c>`` = wheel - road (m, positive = extension),
``tyre_load_<c>`` = ``kt (u - z) + ct (u' - z')`` (N, dynamic, positive = more compression).
Structural damping is fitted on the body modes (without wheels).

Actuators (``actuators.enabled: true``): inputs ``("front", "rear", "force_front",
"force_rear")``; ``force_*`` (N) pushes the body up at the attachment, reaction on the wheel
(or the road without a wheel); ``susp_force_*`` includes it. Appended outputs
``body_velocity_<c>`` (w' at the attachment, m/s) and ``susp_velocity_<c>`` (body - wheel or
road, m/s) for skyhook / groundhook controllers. Such models need ``Stepper.step_inputs(u)``.

Rigid model (``model.type = rigid``): ``q = [z_cg, theta]``, see :mod:`.rigid`,
springs at x = 0 and x = L (wheelbase L), CG at ``vehicle.cg_position``
(default L/2), ``J = vehicle.pitch_inertia`` about the CG (default m L^2/12). With
``suspension.*.position`` the springs sit at x1, x2; with chassis segments / lumped masses
``m``, the CG and ``J`` come from the distribution (:func:`.chassis.mass_properties`).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .accuracy import automatic_flexible_modes, warn_if_inaccurate
from .analytical import beam_frequencies, chordless_basis
from .beam import ChordlessBasis
from .chassis import chassis_basis, chassis_matrices, mass_properties
from .checks import check_model
from .discrete import DiscreteModel, discretize
from .fem import fem_chordless_basis
from .names import names_summary, state_joint_names  # noqa: F401 - state_joint_names: public here too
from .params import (
    AUTO_FLEXIBLE_MODES,
    MAX_FLEXIBLE_MODES,
    SOLVER_SPECS,
    RideParams,
    check_params,
)
from .rigid import rigid_matrices
from .system import OutputMap, SecondOrderSystem

#: Bending bases: chordless analytical bending modes, the same plus the chordless parts
#: of the two rigid-like modes (exact first n+2 free modes), or FEM bending modes.
BASES = SOLVER_SPECS["model.basis"].choices

__all__ = ["RideModel", "build_model", "MAX_FLEXIBLE_MODES", "DEFAULT_STATIONS"]

DEFAULT_STATIONS = 11


@dataclass(frozen=True)
class RideModel:
    """A built ride model: the linear system, its outputs and the geometry.

    ``wheelbase`` (m) is the distance between the spring attachment points
    (the rear road input is the front one delayed by wheelbase / speed).
    ``stations`` / ``seats`` (m from the front) are the deflection and seat
    acceleration points of the outputs ``deflection_<i>`` / ``accel_seat_<i>``.
    """

    params: RideParams
    system: SecondOrderSystem
    outputs: OutputMap
    wheelbase: float
    stations: np.ndarray
    seats: np.ndarray
    cg_position: float = 0.0  # m from the front
    basis: ChordlessBasis | None = field(default=None, repr=False)
    length: float | None = None  # m, beam length (None: = wheelbase, springs at the ends)
    front_position: float = 0.0  # m from the front end: front spring attachment x1

    def __repr__(self) -> str:
        kind = "rigid" if self.is_rigid else f"flexible, basis {self.basis.source}"
        return (
            f"RideModel({kind}: dof={names_summary(self.system.dof_names)}, "
            f"inputs=[{', '.join(self.system.input_names)}], "
            f"outputs={names_summary(self.outputs.names)}, "
            f"wheelbase={self.wheelbase:g} m)"
        )

    def discretize(self, dt: float, *, acceleration_output: str | None = None) -> DiscreteModel:
        """Exact FOH discretization with sample time ``dt`` (s): ``discretize(self, dt, ...)``;
        ``acceleration_output`` None: this model's ``model.acceleration_output``."""
        return discretize(self, dt, acceleration_output=acceleration_output)

    @property
    def is_rigid(self) -> bool:
        return self.basis is None

    @property
    def beam_length(self) -> float:
        """Beam length L (m); the body spans [0, L] (the wheelbase is ``x_rear - x_front``)."""
        return self.wheelbase if self.length is None else self.length

    @property
    def attachments(self) -> tuple[float, float]:
        """``(x_front, x_rear)``: spring attachment points (m from the front end)."""
        return self.front_position, self.front_position + self.wheelbase

    @property
    def wheel_corners(self) -> tuple[str, ...]:
        """Corners with an unsprung mass, in DOF order (``z_wheel_<corner>`` after the body
        DOFs)."""
        return tuple(c for c in ("front", "rear") if getattr(self.params.wheels, c).present)

    def _pad(self, S: np.ndarray) -> np.ndarray:
        extra = self.system.n_dof - S.shape[1]
        return np.hstack([S, np.zeros((S.shape[0], extra))]) if extra else S

    def shape_matrix(self, x) -> np.ndarray:
        """``S`` (len(x), n_dof) with ``w(x) = S @ q``: absolute body displacement (m) at x (m
        from front)."""
        x = self._stations(x)
        if self.basis is None:
            return self._pad(np.column_stack([np.ones_like(x), x - self.cg_position]))
        return self._pad(
            np.column_stack([np.ones_like(x), x - self.front_position, self.basis.evaluate(x)])
        )

    def deflection_matrix(self, x) -> np.ndarray:
        """``D`` (len(x), n_dof) with ``v(x) = D @ q``: bending deflection from the chord (m);
        zeros if rigid."""
        x = self._stations(x)
        if self.basis is None:
            return self._pad(np.zeros((len(x), 2)))
        return self._pad(np.column_stack([np.zeros((len(x), 2)), self.basis.evaluate(x)]))

    def attachment_vectors(self) -> np.ndarray:
        """(2, n_dof) exact rows ``s_j`` with ``w(x_j) = s_j @ q`` at the front / rear
        attachment."""
        n = self.system.n_dof
        s = np.zeros((2, n))
        if self.basis is None:
            x1, x2 = self.attachments
            s[0, :2] = [1.0, x1 - self.cg_position]
            s[1, :2] = [1.0, x2 - self.cg_position]
        else:
            s[0, 0] = 1.0
            s[1, :2] = [1.0, self.wheelbase]
        return s

    def _stations(self, x) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=float))
        L = self.beam_length
        if x.ndim != 1 or np.any(~np.isfinite(x)) or np.any(x < 0) or np.any(x > L):
            raise ValueError(f"x must lie in [0, {L}] m")
        return x


def _points(values) -> np.ndarray:
    """Points on the beam (checked by :func:`~.params.check_params`) as an array."""
    return np.atleast_1d(np.asarray(values, dtype=float))


# ---------------------------------------------------------------------------
# building


def _structural_damping(M: np.ndarray, K: np.ndarray, zeta: float) -> np.ndarray:
    """Bending-block damping ``C_b`` (n, n) giving each coupled bending mode the ratio ``zeta``.

    ``psi_i`` (modes 3 .. n+2 of ``K psi = w^2 M psi``, ``psi^T M psi = 1``) with
    eta-parts ``P = Psi_b[2:]``: ``C_b = P^-T diag(2 zeta w_i) P^-1`` so that
    ``psi_i^T C psi_j = 2 zeta w_i delta_ij`` for the bending modes, while C
    acts on the eta (strain) coordinates only and never damps rigid motion.
    """
    n = M.shape[0] - 2
    if zeta == 0.0:
        return np.zeros((n, n))
    w2, Psi = scipy.linalg.eigh(K, M)
    P = Psi[2:, 2:]
    Pinv = np.linalg.inv(P)
    C = Pinv.T @ np.diag(2.0 * zeta * np.sqrt(w2[2:])) @ Pinv
    return 0.5 * (C + C.T)


def _flexible_system(p: RideParams) -> tuple[SecondOrderSystem, ChordlessBasis]:
    v, s, mo = p.vehicle, p.suspension, p.model
    n = int(mo.flexible_modes)
    basis = (
        fem_chordless_basis(v, s, n)
        if mo.basis == "fem"
        else chordless_basis(v, s, n, augmented=mo.basis == "augmented")
    )
    n = basis.n  # the augmented basis has two more shapes
    m, L, EI, rhoA = v.mass, v.length, v.bending_stiffness, v.mass_per_length
    k1, k2 = s.front.stiffness, s.rear.stiffness
    c1, c2 = s.front.damping, s.rear.damping
    N = n + 2
    M = np.zeros((N, N))
    M[:2, :2] = [[m, m * L / 2], [m * L / 2, m * L**2 / 3]]
    M[0, 2:] = M[2:, 0] = rhoA * basis.int_v
    M[1, 2:] = M[2:, 1] = rhoA * basis.int_xv
    M[2:, 2:] = rhoA * basis.int_vv

    def suspension_block(a1: float, a2: float) -> np.ndarray:
        out = np.zeros((N, N))
        out[:2, :2] = [[a1 + a2, a2 * L], [a2 * L, a2 * L**2]]
        return out

    K = suspension_block(k1, k2)
    K[2:, 2:] = EI * basis.int_ddvv
    C = suspension_block(c1, c2)
    C[2:, 2:] = _structural_damping(M, K, float(mo.structural_damping))
    K_in = np.zeros((N, 2))
    K_in[:2] = [[k1, k2], [0.0, k2 * L]]
    C_in = np.zeros((N, 2))
    C_in[:2] = [[c1, c2], [0.0, c2 * L]]
    names = ("y", "theta") + tuple(f"eta_{i + 1}" for i in range(n))
    return SecondOrderSystem(M, C, K, K_in, C_in, names), basis


def _output_map(model: RideModel) -> OutputMap:
    nq, mi = model.system.n_dof, model.system.n_inputs
    L = model.beam_length
    x1, x2 = model.attachments
    nb = nq - len(model.wheel_corners)  # body DOFs
    names, units, rows = [], [], []  # rows: (Cq, Cv, Ca, Du, Ddu)
    zq, zu = np.zeros(nq), np.zeros(mi)

    def add(name, unit, cq=zq, cv=zq, ca=zq, du=zu, ddu=zu):
        names.append(name)
        units.append(unit)
        rows.append((cq, cv, ca, du, ddu))

    bounce, pitch = np.zeros(nq), np.zeros(nq)
    pitch[1] = 1.0
    if model.is_rigid:
        bounce[0] = 1.0  # z_cg
    else:
        bounce[:2] = [1.0, model.cg_position - x1]  # chord at the CG (uniform: midpoint)
    add("bounce", "m", cq=bounce)
    add("pitch", "rad", cq=pitch)
    add("bounce_velocity", "m/s", cv=bounce)
    add("pitch_velocity", "rad/s", cv=pitch)
    add("bounce_acceleration", "m/s^2", ca=bounce)
    add("pitch_acceleration", "rad/s^2", ca=pitch)
    if not model.is_rigid:
        for i in range(nb - 2):
            add(f"eta_{i + 1}", "m", cq=np.eye(nq)[2 + i])
        for i in range(nb - 2):
            add(f"eta_{i + 1}_velocity", "m/s", cv=np.eye(nq)[2 + i])
    add("deflection_mid", "m", cq=model.deflection_matrix([L / 2])[0])
    for i, row in enumerate(
        model.deflection_matrix(model.stations) if len(model.stations) else []
    ):
        add(f"deflection_{i}", "m", cq=row)
    add("accel_cg", "m/s^2", ca=model.shape_matrix([model.cg_position])[0])
    for i, row in enumerate(model.shape_matrix(model.seats) if len(model.seats) else []):
        add(f"accel_seat_{i}", "m/s^2", ca=row)
    ends = model.shape_matrix([x1, x2])
    wheels = model.wheel_corners
    actuated = model.params.actuators.enabled

    def wheel_row(corner: str) -> np.ndarray:
        return np.eye(nq)[nb + wheels.index(corner)] if corner in wheels else None

    # relative displacement body - lower end (wheel or road): (cq, du)
    rel = []
    for j, corner in enumerate(("front", "rear")):
        e = np.eye(mi)[j]
        zw = wheel_row(corner)
        rel.append((ends[j] - zw, zu) if zw is not None else (ends[j], -e))
    for j, corner in enumerate(("front", "rear")):
        add(f"susp_defl_{corner}", "m", cq=rel[j][0], du=rel[j][1])
    for j, corner in enumerate(("front", "rear")):
        c = getattr(model.params.suspension, corner)
        cq, du = rel[j]
        du = c.stiffness * -du
        if actuated:
            du = du + np.eye(mi)[2 + j]  # the actuator is part of the strut force on the body
        add(
            f"susp_force_{corner}",
            "N",
            cq=-c.stiffness * cq,
            cv=-c.damping * cq,
            du=du,
            ddu=-c.damping * rel[j][1],
        )
    # unsprung masses and tyres (appended only when present)
    for kind in ("wheel", "wheel_velocity", "tyre_defl", "tyre_load"):
        for j, corner in enumerate(wheels and ("front", "rear")):
            zw = wheel_row(corner)
            if zw is None:
                continue
            e = np.eye(mi)[j]
            w = getattr(model.params.wheels, corner)
            if kind == "wheel":
                add(f"wheel_{corner}", "m", cq=zw)
            elif kind == "wheel_velocity":
                add(f"wheel_{corner}_velocity", "m/s", cv=zw)
            elif kind == "tyre_defl":
                add(f"tyre_defl_{corner}", "m", cq=zw, du=-e)
            else:
                add(
                    f"tyre_load_{corner}",
                    "N",
                    cq=-w.tyre_stiffness * zw,
                    cv=-w.tyre_damping * zw,
                    du=w.tyre_stiffness * e,
                    ddu=w.tyre_damping * e,
                )
    # actuator feedback signals (appended only with actuators.enabled)
    if actuated:
        for j, corner in enumerate(("front", "rear")):
            add(f"body_velocity_{corner}", "m/s", cv=ends[j])
        for j, corner in enumerate(("front", "rear")):
            cq, du = rel[j]
            add(f"susp_velocity_{corner}", "m/s", cv=cq, ddu=du)
    mats = [np.array([r[k] for r in rows]) for k in range(5)]
    return OutputMap(tuple(names), *mats, units=tuple(units))


#: Relative error of the two rigid-like frequencies above which build_model warns.
RIGID_LIKE_WARN_REL = 0.01


def rigid_like_frequency_error(params: RideParams, system: SecondOrderSystem) -> np.ndarray:
    """Relative error of the model's two lowest frequencies against the exact free beam.

    The plain chordless bending basis cannot represent the bending content of the two
    rigid-like modes; when the suspension is stiff against the beam this error is large.
    """
    exact = beam_frequencies(params.vehicle, params.suspension, 2)
    return system.undamped_frequencies()[:2] / exact - 1.0


def _warn_if_rigid_like_modes_missed(params: RideParams, system: SecondOrderSystem) -> None:
    if params.model.basis == "augmented":
        return  # exact by construction
    err = rigid_like_frequency_error(params, system)
    if np.max(np.abs(err)) > RIGID_LIKE_WARN_REL:
        warnings.warn(
            f"model.basis = {params.model.basis} "
            f"with model.flexible_modes = {params.model.flexible_modes} "
            f"misses the rigid-like frequencies by {100 * err[0]:.1f} % / {100 * err[1]:.1f} % "
            "(the suspension is stiff against the beam); "
            "use model.basis: augmented or more flexible modes",
            RuntimeWarning,
            stacklevel=3,
        )


def _add_wheels_and_actuators(
    system: SecondOrderSystem, attach: np.ndarray, params: RideParams
) -> SecondOrderSystem:
    """Append the unsprung masses (``z_wheel_<corner>``) and the actuator inputs to a body system.

    ``attach`` (2, n) rows ``s_j`` with ``w(x_j) = s_j @ q``. The body system holds the
    ground-referenced suspension ``k_j (s_j q - u_j)^2 / 2`` (``K``, ``K_in[:, j] = k_j s_j``);
    with a wheel ``z_j`` it becomes ``k_j (s_j q - z_j)^2 / 2 + kt_j (z_j - u_j)^2 / 2`` (same
    for the dampers), i.e. ``K += k_j (e e^T - s e^T - e s^T) + kt_j e e^T`` and the road column
    moves to the tyre, ``K_in[:, j] = kt_j e``. The body block is untouched.

    Actuator force ``F_j`` (N, pushing the body up at ``x_j``, reaction on the wheel, or on the
    road without a wheel): generalized force ``(s_j - e_j) F_j``, input columns 2 + j, no ``u'``
    term.
    """
    wheels = params.wheels
    corners = tuple(c for c in ("front", "rear") if getattr(wheels, c).present)
    if not corners and not params.actuators.enabled:
        return system
    n0 = system.n_dof
    N = n0 + len(corners)

    def pad(A: np.ndarray, cols: int | None = None) -> np.ndarray:
        out = np.zeros((N, N if cols is None else cols))
        out[: A.shape[0], : A.shape[1]] = A
        return out

    M, C, K = pad(system.M), pad(system.C), pad(system.K)
    K_in, C_in = pad(system.K_in, system.n_inputs), pad(system.C_in, system.n_inputs)
    S = np.hstack([attach, np.zeros((2, N - n0))])
    lower = np.zeros((2, N))  # the body-suspension reaction point: wheel DOF (or none)
    s_ = params.suspension
    for j, corner in enumerate(("front", "rear")):
        w = getattr(wheels, corner)
        if not w.present:
            continue
        i = n0 + corners.index(corner)
        e = np.eye(N)[i]
        lower[j] = e
        sj = S[j]
        k, c = getattr(s_, corner).stiffness, getattr(s_, corner).damping
        K += k * (
            np.outer(e, e) - np.outer(sj, e) - np.outer(e, sj)
        ) + w.tyre_stiffness * np.outer(e, e)
        C += c * (np.outer(e, e) - np.outer(sj, e) - np.outer(e, sj)) + w.tyre_damping * np.outer(
            e, e
        )
        M[i, i] = w.mass
        K_in[:, j] = w.tyre_stiffness * e
        C_in[:, j] = w.tyre_damping * e
    names = tuple(system.dof_names) + tuple(f"z_wheel_{c}" for c in corners)
    inputs = tuple(system.input_names)
    if params.actuators.enabled:
        K_in = np.hstack([K_in, (S - lower).T])
        C_in = np.hstack([C_in, np.zeros((N, 2))])
        inputs = inputs + ("force_front", "force_rear")
    return SecondOrderSystem(M, C, K, K_in, C_in, names, inputs)


def _general_flexible_system(p: RideParams):
    """Body system of the general chassis (FEM modal basis, :mod:`.chassis`)."""
    basis = chassis_basis(p)
    M, C, K, K_in, C_in = chassis_matrices(p, basis)
    C[2:, 2:] = _structural_damping(M, K, float(p.model.structural_damping))
    names = ("y", "theta") + tuple(f"eta_{i + 1}" for i in range(basis.n))
    return SecondOrderSystem(M, C, K, K_in, C_in, names), basis


def _rigid_system(params: RideParams, x1: float, x2: float) -> tuple[SecondOrderSystem, float]:
    """``(system, cg)`` of the rigid model with springs at ``x1``, ``x2`` (m from the front)."""
    v, s = params.vehicle, params.suspension
    L = float(v.length)
    if params.chassis.segmented or params.chassis.lumped:
        mass, cg, J = mass_properties(params)
    else:
        mass = v.mass
        cg = L / 2 if v.cg_position is None else float(v.cg_position)
        J = v.mass * L**2 / 12 if v.pitch_inertia is None else float(v.pitch_inertia)
    if not x1 <= cg <= x2:
        raise ValueError(
            f"vehicle.cg_position: the rigid model needs the CG ({cg:g} m) between the "
            f"springs [{x1:g}, {x2:g}] m"
        )
    M, C, K, K_in, C_in = rigid_matrices(
        mass,
        J,
        cg - x1,
        x2 - cg,
        s.front.stiffness,
        s.rear.stiffness,
        s.front.damping,
        s.rear.damping,
    )
    return SecondOrderSystem(M, C, K, K_in, C_in, ("z_cg", "theta")), cg


def build_model(params: RideParams) -> RideModel:
    """Build the coupled modal (``model.type = flexible``) or rigid model of ``params``.

    Springs at the ends of a uniform beam use the analytical (or ``model.basis``) path;
    offset springs, segments or lumped masses use the FEM modal basis of :mod:`.chassis`
    (``model.basis: augmented`` adds the chordless parts of the rigid-like modes there too).
    Wheels and actuator inputs are appended by :func:`_add_wheels_and_actuators`.

    ``model.flexible_modes = 0`` is resolved first (:func:`.accuracy.automatic_flexible_modes`):
    the returned model's ``params`` hold the count used.

    Raises ValueError naming the offending parameter key.
    """
    check_params(params)  # every key and the rules between them, as a file's values
    if params.model.flexible_modes == AUTO_FLEXIBLE_MODES and params.model.type == "flexible":
        n = automatic_flexible_modes(params, build_model)
        params = dataclasses.replace(
            params, model=dataclasses.replace(params.model, flexible_modes=n)
        )
    v, s = params.vehicle, params.suspension
    L = float(v.length)
    x1, x2 = float(s.front.position), L - float(s.rear.position)
    stations = (
        np.linspace(0.0, L, DEFAULT_STATIONS)
        if params.output.stations is None
        else _points(params.output.stations)
    )
    seats = (
        np.zeros(0)
        if params.output.seats is None or len(params.output.seats) == 0
        else _points(params.output.seats)
    )
    general = params.general_chassis
    if params.model.type == "rigid":
        (system, cg), basis = _rigid_system(params, x1, x2), None
    elif general:
        system, basis = _general_flexible_system(params)
        cg = basis.fem.x_cg
        x1 = basis.fem.x_front  # the mesh node (the same point to 1e-9 L)
        x2 = basis.fem.x_rear
        if params.model.basis != "augmented":
            err = system.undamped_frequencies()[:2] / basis.exact_omegas[:2] - 1.0
            if np.max(np.abs(err)) > RIGID_LIKE_WARN_REL:
                warnings.warn(
                    "general chassis with model.flexible_modes = "
                    f"{params.model.flexible_modes} misses the rigid-like frequencies by "
                    f"{100 * err[0]:.1f} % / {100 * err[1]:.1f} %; "
                    "use model.basis: augmented or more flexible modes",
                    RuntimeWarning,
                    stacklevel=2,
                )
    else:
        cg = L / 2  # uniform beam
        system, basis = _flexible_system(params)
        _warn_if_rigid_like_modes_missed(params, system)
    model = RideModel(
        params,
        system,
        None,
        x2 - x1,
        stations,
        seats,
        cg,
        basis,
        length=None if (x1 == 0.0 and x2 == L) else L,
        front_position=x1,
    )
    system = _add_wheels_and_actuators(system, model.attachment_vectors(), params)
    for a in (stations, seats):
        a.setflags(write=False)
    model = RideModel(
        params,
        system,
        None,
        x2 - x1,
        stations,
        seats,
        cg,
        basis,
        length=None if (x1 == 0.0 and x2 == L) else L,
        front_position=x1,
    )
    object.__setattr__(model, "outputs", _output_map(model))

    check_model(model)
    warn_if_inaccurate(model)  # estimated truncation error vs the tolerances of accuracy.py
    return model
