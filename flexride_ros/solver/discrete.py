"""Exact first-order-hold (FOH) discretization of a :class:`SecondOrderSystem`.

Continuous model (model.md §7), physical state ``z = [q, q']`` (size ``nz = 2 n``)::

    z' = A z + B0 u + B1 u'
    A  = [[0, I], [-M^-1 K, -M^-1 C]]      B0 = [[0], [M^-1 K_in]]      B1 = [[0], [M^-1 C_in]]

The road-velocity term is removed with the shifted state ``z~ = z - B1 u``::

    z~' = A z~ + B u,        B = B0 + A B1

With the road linear between samples (FOH), ``u(t_k + s) = u_k + s (u_{k+1} - u_k) / dt``,
the exact transition over one step is::

    z~_{k+1} = Phi z~_k + G0 u_k + G1 u_{k+1}

obtained from ONE ``scipy.linalg.expm`` of the augmented matrix
``[[A dt, B dt, 0], [0, 0, I], [0, 0, 0]]`` (sizes nz, m, m).  Because ``u`` is continuous
under FOH, ``z`` (displacements and velocities) is continuous too; only the accelerations
jump at the samples, where the left derivative of the road on the step just taken is used::

    u'_k = (u_k - u_{k-1}) / dt
    q''  = M^-1 (K_in u + C_in u' - C q' - K q)
    y_k  = Cz z_k  + D u_k + Dd u'_k          (physical state)
         = Cz z~_k + Ds u_k + Dd u'_k         (shifted state, Ds = D + Cz B1)

Acceleration outputs (``acceleration_output``, solver key ``model.acceleration_output``).
Every output row with an acceleration term ``Ca q''`` reports that term at ``t_k`` as:

``"triangle"`` (default)
    A sharpened triangle-weighted mean, exact from the displacement samples. The
    triangle-weighted mean of ``Ca q''`` over the two steps ``(t_{k-2}, t_k]`` is the second
    difference ``T_k = Ca (q_k - 2 q_{k-1} + q_{k-2}) / dt^2`` (response ``sinc^2(f dt)``:
    double zeros at every multiple of the rate, so the kHz bending modes excited by the FOH
    road's slope kinks do not fold into the comfort band). The 3-tap FIR
    ``-a T_k + (1 + 2a) T_{k-1} - a T_{k-2}`` with ``a = 1/6`` (magnitude
    ``1 + 2a (1 - cos(2 pi f dt))``) then cancels, to ``O((f dt)^4)``, the in-band loss of the
    triangle and of the road's FOH hold (another ``sinc^2``, on the input), while the images
    stay suppressed to second order. On ``h = Ca q`` the two make the symmetric 5-tap kernel::

        (-a h_k + (1+4a) h_{k-1} - (2+6a) h_{k-2} + (1+4a) h_{k-3} - a h_{k-4}) / dt^2

    whose weights sum to zero with zero first moment: it is linear phase, a pure delay of
    ``2 dt`` (the value at ``t_k`` is the filtered acceleration at ``t_{k-2}``), response
    ``sinc^2(f dt) (1 + 2a (1 - cos(2 pi f dt)))``. With the sampled pipeline (digital Wk, ISO
    8608 C at 20 m/s) the expected a_w of ``accel_cg`` on the default vehicle without tyres is
    within 1.5 % of the continuous one at 500 Hz and within 0.7 % at >= 1 kHz
    (docs/measurements.md, "A sharpened triangle (``triangle``): the default").
    Start-up: before ``t_0`` the history continues the initial state with zero acceleration,
    ``h_{-j} = h_0 - j dt h'_0`` (exact for a vehicle at rest on a constant road, the default
    start), so the kernel sees only the acceleration after ``t_0``; the same holds after
    ``Stepper.set_model`` and the ``Stepper.state`` setter, which restart the history.
``"mean"``
    The exact mean over the step ``(t_{k-1}, t_k]``: ``Ca (q'_k - q'_{k-1}) / dt``, with
    ``q'_k = [0 I] z~_k + M^-1 C_in u_k`` exact at the samples (a delay of ``dt / 2``). It is an
    integrate-and-dump anti-alias filter, ``|sinc(f dt)|``: zeros at every multiple of the
    sample rate, but only first order, so a bending mode near a multiple of the rate still
    folds (default vehicle at 1 kHz: +2.2 % on a_w; docs/measurements.md, "Acceleration
    outputs: instantaneous samples vs step means").
``"instant"``
    The sample ``y_k`` above (left road derivative); the kHz bending modes of the default model
    (no tyres) alias into the ISO 2631 band.

Other terms of the same row (displacement, velocity, road) stay sample values in all three.
The output at the initial time (``Stepper.reset``, row 0 of a batch) is the instantaneous value
with zero road velocity (no step precedes it).

Units: SI throughout; ``dt`` in s, ``u`` in m (road elevation), ``u'`` in m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .checks import check_discrete
from .continuous import continuous_state_space, output_equations
from .names import NamedIndex, names_summary
from .system import OutputMap, SecondOrderSystem, accepts_model, model_parts, readonly

__all__ = [
    "DiscreteModel",
    "discretize",
    "continuous_state_space",
    "ACCELERATION_OUTPUTS",
    "DEFAULT_ACCELERATION_OUTPUT",
    "TRIANGLE_SHARPENING",
    "TRIANGLE_TAPS",
    "HISTORY_LENGTH",
]

#: values of ``acceleration_output`` (module docstring); the first is the default.
ACCELERATION_OUTPUTS = ("triangle", "mean", "instant")
DEFAULT_ACCELERATION_OUTPUT = ACCELERATION_OUTPUTS[0]

#: ``a`` of the triangle's 3-tap compensation ``-a T_k + (1 + 2a) T_{k-1} - a T_{k-2}``: 1/6
#: cancels the ``(f dt)^2`` terms of the triangle's and the FOH hold's losses (module docstring).
TRIANGLE_SHARPENING = 1.0 / 6.0
_A = TRIANGLE_SHARPENING
#: weights of ``h_k, h_{k-1}, ..., h_{k-4}`` (times ``1 / dt^2``) of a ``"triangle"`` row.
TRIANGLE_TAPS = (-_A, 1.0 + 4.0 * _A, -(2.0 + 6.0 * _A), 1.0 + 4.0 * _A, -_A)
#: displacement samples before ``t_k`` that a ``"triangle"`` row needs (``h_{k-1} .. h_{k-4}``).
HISTORY_LENGTH = len(TRIANGLE_TAPS) - 1


@dataclass(frozen=True, eq=False)
class DiscreteModel(NamedIndex):
    """Exact FOH discretization of a second-order system with its outputs.

    Shifted state ``z~ = z - B1 u`` (``z = [q, q']``, physical).  One step::

        z~_{k+1} = Phi z~_k + G0 u_k + G1 u_{k+1}
        y_{k+1}  = Sz z~_{k+1} + Su u_{k+1} + Sdu (u_{k+1} - u_k) / dt
                   + E (p_{k+1} - p_k) / dt,          p_k = Pz z~_k + Pu u_k

    With ``acceleration_output = "instant"`` (or for rows without an acceleration term)
    ``Sz, Su, Sdu`` are ``Cz, Ds, Dd`` and the ``p`` term is absent. With ``"mean"`` the rows
    ``mean_rows`` (those with ``Ca != 0``) carry ``p = Ca q'`` (exact velocity at the samples)
    and ``Sz, Su, Sdu`` keep only their non-acceleration terms (module docstring). With
    ``"triangle"`` those rows are ``triangle_rows`` instead and add, in place of the ``p`` term,
    the 5-tap kernel on the displacement samples ``h_k = Hz z~_k + Hu u_k = Hq q_k``::

        y_k += Ch sum_j TRIANGLE_TAPS[j] h_{k-j} / dt^2,      j = 0 .. 4

    ``h`` is ``Ca q`` of those rows, or ``q`` itself when there are more rows than degrees of
    freedom (``Ch`` is then ``Ca``, else the identity), so that the history is as short as it
    can be exactly.

    Attributes
    ----------
    dt : sample time (s).
    Phi : (nz, nz) transition matrix ``expm(A dt)``.
    G0, G1 : (nz, m) FOH input matrices for ``u_k`` and ``u_{k+1}``.
    B1 : (nz, m) shift ``z = z~ + B1 u``.
    Cz : (ny, nz) output matrix on the state (physical or shifted, same matrix).
    D : (ny, m) feed-through of ``u`` for the physical state.
    Ds : (ny, m) feed-through of ``u`` for the shifted state (``D + Cz B1``).
    Dd : (ny, m) feed-through of the road velocity ``u'`` (m/s).
    A, B : continuous shifted-state matrices (``z~' = A z~ + B u``), for reference/lsim.
    system, outputs : the continuous model this was built from.
    acceleration_output : ``"triangle"``, ``"mean"`` or ``"instant"`` (module docstring).
    mean_rows : output rows reported as step means (empty unless ``"mean"``).
    triangle_rows : output rows reported with the triangle kernel (empty unless
        ``"triangle"``).
    Sz, Su, Sdu : (ny, nz), (ny, m), (ny, m) sample part of every output (shifted state).
    Pz, Pu : (len(mean_rows), nz), (len(mean_rows), m): ``p = Pz z~ + Pu u = Ca q'`` (m/s, rad/s
        or the unit of the acceleration times s) of the mean rows.
    Hz, Hu : (nh, nz), (nh, m): the displacement samples ``h = Hz z~ + Hu u`` of the triangle
        rows (``nh = 0`` unless ``"triangle"``).
    Ch : (len(triangle_rows), nh): ``Ca q = Ch h`` on those rows.

    ``Cz, D, Ds, Dd`` are always the instantaneous output equations (:meth:`output`).
    """

    dt: float
    Phi: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    B1: np.ndarray
    Cz: np.ndarray
    D: np.ndarray
    Ds: np.ndarray
    Dd: np.ndarray
    A: np.ndarray
    B: np.ndarray
    system: SecondOrderSystem
    outputs: OutputMap
    acceleration_output: str
    mean_rows: tuple[int, ...]
    Sz: np.ndarray
    Su: np.ndarray
    Sdu: np.ndarray
    Pz: np.ndarray
    Pu: np.ndarray
    triangle_rows: tuple[int, ...]
    Hz: np.ndarray
    Hu: np.ndarray
    Ch: np.ndarray

    _names_field = "output_names"

    def __repr__(self) -> str:
        return (
            f"DiscreteModel(dt={self.dt:g} s, states={self.n_state}, "
            f"inputs=[{', '.join(self.input_names)}], outputs={names_summary(self.output_names)}, "
            f"acceleration_output={self.acceleration_output})"
        )

    # ---- sizes and names -------------------------------------------------------------
    @property
    def n_state(self) -> int:
        """State size ``nz = 2 n``."""
        return self.Phi.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.G0.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.Cz.shape[0]

    @property
    def history_size(self) -> int:
        """``nh``: entries of one displacement sample ``h`` of the triangle rows (0 unless
        ``"triangle"``); a step needs :data:`HISTORY_LENGTH` of them before ``t_k``."""
        return self.Hz.shape[0]

    @property
    def output_names(self) -> tuple[str, ...]:
        return self.outputs.names

    @property
    def output_units(self) -> tuple[str, ...]:
        return self.outputs.units

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.system.input_names

    @property
    def state_names(self) -> tuple[str, ...]:
        """``q`` names then ``<q>_dot`` names."""
        d = self.system.dof_names
        return tuple(d) + tuple(f"{x}_dot" for x in d)

    # ---- input / state checking ------------------------------------------------------
    def check_input(self, u, name: str = "u") -> np.ndarray:
        """``u`` as a float vector of length m; ValueError naming ``name`` otherwise."""
        arr = np.asarray(u, dtype=float)
        if arr.shape != (self.n_inputs,):
            raise ValueError(
                f"{name} must have shape ({self.n_inputs},) "
                f"[{', '.join(self.input_names)}], got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} holds non-finite values: {arr}")
        return arr

    def check_state(self, z, name: str = "z") -> np.ndarray:
        """``z`` as a float vector of length nz; ValueError naming ``name`` otherwise."""
        arr = np.asarray(z, dtype=float)
        if arr.shape != (self.n_state,):
            raise ValueError(
                f"{name} must have shape ({self.n_state},) = [q, q'], got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} holds non-finite values")
        return arr

    # ---- state conversions -----------------------------------------------------------
    def to_shifted(self, z, u) -> np.ndarray:
        """``z~ = z - B1 u`` from the physical state ``z = [q, q']`` and input ``u`` (m)."""
        return self.check_state(z) - self.B1 @ self.check_input(u)

    def to_physical(self, zt, u) -> np.ndarray:
        """``z = z~ + B1 u``."""
        return self.check_state(zt, "zt") + self.B1 @ self.check_input(u)

    def static_state(self, u0) -> np.ndarray:
        """Physical static equilibrium for a constant road ``u0`` (m):
        ``K q = K_in u0, q' = 0``."""
        u0 = self.check_input(u0, "u0")
        n = self.system.n_dof
        z = np.zeros(2 * n)
        z[:n] = self.system.static_displacement(u0)
        return z

    # ---- reference (allocating) evaluation: for tests, tools and the batch run ------
    def output(self, z, u, du) -> np.ndarray:
        """Instantaneous outputs for physical state ``z``, input ``u`` (m) and road velocity
        ``du`` (m/s)."""
        return (
            self.Cz @ self.check_state(z)
            + self.D @ self.check_input(u)
            + self.Dd @ self.check_input(du, "du")
        )

    def output_shifted(self, zt, u, du) -> np.ndarray:
        """Outputs for shifted state ``z~``, input ``u`` (m) and road velocity ``du`` (m/s)."""
        return (
            self.Cz @ self.check_state(zt, "zt")
            + self.Ds @ self.check_input(u)
            + self.Dd @ self.check_input(du, "du")
        )

    def output_after_step(self, zt_prev, u_prev, zt, u, history=None) -> np.ndarray:
        """Outputs at ``t_k`` by this model's convention, from the shifted states and inputs at
        ``t_{k-1}`` (``zt_prev``, ``u_prev``) and ``t_k`` (``zt``, ``u``); what a step returns.

        ``history`` (``"triangle"`` only, required there): the displacement samples
        ``h_{k-4}, .., h_{k-1}`` of the triangle rows, shape (4, nh), oldest first (see
        :meth:`start_history` for the samples before ``t_0``)."""
        zt_prev, zt = self.check_state(zt_prev, "zt_prev"), self.check_state(zt, "zt")
        u_prev, u = self.check_input(u_prev, "u_prev"), self.check_input(u, "u")
        y = self.Sz @ zt + self.Su @ u + self.Sdu @ (u - u_prev) / self.dt
        if self.mean_rows:
            y[list(self.mean_rows)] += (
                self.Pz @ (zt - zt_prev) + self.Pu @ (u - u_prev)
            ) / self.dt
        if self.triangle_rows:
            hist = np.asarray(history, dtype=float) if history is not None else None
            if hist is None or hist.shape != (HISTORY_LENGTH, self.history_size):
                raise ValueError(
                    f"history must have shape ({HISTORY_LENGTH}, {self.history_size}) "
                    f"for triangle rows, got {None if hist is None else hist.shape}"
                )
            h = np.vstack([hist, (self.Hz @ zt + self.Hu @ u)[None]])  # h_{k-4} .. h_k
            taps = np.asarray(TRIANGLE_TAPS[::-1])
            y[list(self.triangle_rows)] += self.Ch @ (taps @ h) / self.dt**2
        return y

    def start_history(self, z, u) -> np.ndarray:
        """The displacement samples ``h_{-3}, .., h_0`` (4, nh) of the triangle rows that a run
        starting at physical state ``z`` and input ``u`` (m) assumes: ``h_0 = Hq q``, and before
        it the initial state continued with zero acceleration, ``h_{-j} = h_0 - j dt Hq q'``
        (module docstring). Oldest first; the first step's history."""
        z, u = self.check_state(z), self.check_input(u)
        n = self.system.n_dof
        zt = z - self.B1 @ u
        h0 = self.Hz @ zt + self.Hu @ u
        v0 = self.Hz[:, :n] @ z[n:]  # Hz = [Hq, 0]: h' = Hq q'
        lag = np.arange(HISTORY_LENGTH - 1, -1, -1.0)[:, None]  # 3, 2, 1, 0
        return h0[None] - lag * self.dt * v0[None]

    def step_shifted(self, zt, u_prev, u_new) -> np.ndarray:
        """One exact FOH step of the shifted state: ``Phi z~ + G0 u_prev + G1 u_new``."""
        return (
            self.Phi @ self.check_state(zt, "zt")
            + self.G0 @ self.check_input(u_prev, "u_prev")
            + self.G1 @ self.check_input(u_new, "u_new")
        )

    def step_matrix(self) -> np.ndarray:
        """Combined one-step matrix ``F`` (nz + 4 nh + ny, nz + 4 nh + 2 m).

        It maps a step's state, displacement history and inputs to the next state, the next
        history and the outputs::

            [z~_{k+1}; H_{k+1}; y_{k+1}] = F @ [z~_k; H_k; u_k; u_{k+1}]
            H_k = [h_{k-3}; h_{k-2}; h_{k-1}; h_k]      (triangle rows only: nh = 0 otherwise)

        (used by the real-time stepper so that a step is a single matrix-vector product; without
        triangle rows it is ``[z~_{k+1}; y_{k+1}] = F @ [z~_k; u_k; u_{k+1}]``). The output rows
        follow the class docstring: for a mean row::

            (p_{k+1} - p_k) / dt = Pz ((Phi - I) z~_k + G0 u_k + G1 u_{k+1}) / dt
                                   + Pu (u_{k+1} - u_k) / dt

        and a triangle row adds ``Ch (TRIANGLE_TAPS[0] h_{k+1} + ... + TRIANGLE_TAPS[4]
        h_{k-3}) / dt^2`` with ``h_{k+1} = Hz (Phi z~_k + G0 u_k + G1 u_{k+1}) + Hu u_{k+1}``.
        """
        nz, m, ny, nh = self.n_state, self.n_inputs, self.n_outputs, self.history_size
        L = HISTORY_LENGTH
        nx = nz + L * nh  # state and history: the part of x a step replaces
        dd = self.Sdu / self.dt
        F = np.zeros((nx + ny, nx + 2 * m))
        zs, u0s, u1s = slice(0, nz), slice(nx, nx + m), slice(nx + m, nx + 2 * m)
        F[zs, zs] = self.Phi
        F[zs, u0s] = self.G0
        F[zs, u1s] = self.G1
        y = slice(nx, nx + ny)
        F[y, zs] = self.Sz @ self.Phi
        F[y, u0s] = self.Sz @ self.G0 - dd
        F[y, u1s] = self.Sz @ self.G1 + self.Su + dd
        if self.mean_rows:
            rows = nx + np.asarray(self.mean_rows)
            F[rows, zs] += self.Pz @ (self.Phi - np.eye(nz)) / self.dt
            F[rows, u0s] += (self.Pz @ self.G0 - self.Pu) / self.dt
            F[rows, u1s] += (self.Pz @ self.G1 + self.Pu) / self.dt
        if nh:
            hist = [slice(nz + b * nh, nz + (b + 1) * nh) for b in range(L)]  # blocks of H
            for b in range(L - 1):  # H_{k+1} blocks 0..2 are H_k blocks 1..3
                F[hist[b], hist[b + 1]] = np.eye(nh)
            new = hist[L - 1]  # h_{k+1}
            F[new, zs] = self.Hz @ self.Phi
            F[new, u0s] = self.Hz @ self.G0
            F[new, u1s] = self.Hz @ self.G1 + self.Hu
            rows = nx + np.asarray(self.triangle_rows)
            C = self.Ch / self.dt**2
            for b in range(L):  # H_k block b is h_{k-3+b}: lag 4 - b from k+1
                F[rows, hist[b]] += TRIANGLE_TAPS[L - b] * C
            F[np.ix_(rows, range(nx + 2 * m))] += TRIANGLE_TAPS[0] * C @ F[new]
        return F


def _check_dt(dt) -> float:
    try:
        val = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}") from None
    if not math.isfinite(val) or val <= 0.0:
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    return val


def _acceleration_output(model, value) -> str:
    if value is None:
        value = getattr(
            getattr(getattr(model, "params", None), "model", None),
            "acceleration_output",
            DEFAULT_ACCELERATION_OUTPUT,
        )
    if value not in ACCELERATION_OUTPUTS:
        raise ValueError(
            f"acceleration_output (model.acceleration_output) must be one of "
            f"{', '.join(ACCELERATION_OUTPUTS)}, got {value!r}"
        )
    return value


@accepts_model
def discretize(model, dt: float, *, acceleration_output: str | None = None) -> DiscreteModel:
    """Exact FOH discretization of ``model`` with sample time ``dt`` (s).

    ``model``: a ``RideModel`` or a ``(system, outputs)`` pair; ``discretize(system, outputs,
    dt)`` is accepted too (``RideModel.discretize(dt)`` is the same call). Exact for any road
    that is linear between samples and stable for any ``dt`` (no ODE solver; one matrix
    exponential). See the module docstring for the equations.

    ``acceleration_output``: ``"triangle"``, ``"mean"`` or ``"instant"`` (module docstring);
    ``None`` takes the RideModel's ``model.acceleration_output``, or
    :data:`DEFAULT_ACCELERATION_OUTPUT` for a pair.

    Raises
    ------
    ValueError
        ``dt`` not positive and finite; ``outputs`` sizes not matching ``system``;
        singular mass matrix; unknown ``acceleration_output``.
    TypeError
        ``model`` neither a RideModel nor a (SecondOrderSystem, OutputMap) pair.
    """
    mode = _acceleration_output(model, acceleration_output)
    system, outputs = model_parts(model)
    dt = _check_dt(dt)
    n, m = system.n_dof, system.n_inputs
    cf = output_equations(system, outputs)
    A, B1 = cf.A, cf.B1
    B = cf.B0 + A @ B1
    nz = 2 * n

    # Augmented FOH exponential, time scaled by dt: with tau = s/dt in [0, 1],
    # dz~/dtau = dt (A z~ + B u), du/dtau = w = u_{k+1} - u_k, dw/dtau = 0.
    aug = np.zeros((nz + 2 * m, nz + 2 * m))
    aug[:nz, :nz] = A * dt
    aug[:nz, nz : nz + m] = B * dt
    aug[nz : nz + m, nz + m :] = np.eye(m)
    E = scipy.linalg.expm(aug)
    Phi = E[:nz, :nz]
    Gu = E[:nz, nz : nz + m]  # response to a constant u_k over the step
    Gw = E[:nz, nz + m :]  # response to the ramp (u_{k+1} - u_k) tau
    G0 = Gu - Gw
    G1 = Gw
    Ds = cf.D + cf.Cz @ B1

    # Step-mean rows: p = Ca q' = Ca [0 I] z = Pz z~ + Pu u; triangle rows: h = Hq q = Hz z~ + Hu u
    # (Hq = Ca of the rows, or I when that is shorter), Ca q = Ch h. Their sample part keeps the
    # other terms.
    Ca = outputs.Ca
    acc_rows = tuple(int(i) for i in np.flatnonzero(np.any(Ca != 0.0, axis=1)))
    mean_rows = acc_rows if mode == "mean" else ()
    triangle_rows = acc_rows if mode == "triangle" else ()
    Pz = np.zeros((len(mean_rows), nz))
    Pz[:, n:] = Ca[list(mean_rows)]
    Pu = Pz @ B1
    t = list(triangle_rows)
    Hq, Ch = (Ca[t], np.eye(len(t))) if len(t) <= n else (np.eye(n), Ca[t])
    Hz = np.zeros((len(Hq), nz))
    Hz[:, :n] = Hq
    Hu = Hz @ B1
    r = list(acc_rows) if mode != "instant" else []
    Sz, Sd, Sdu = cf.Cz.copy(), cf.D.copy(), cf.Dd.copy()
    Sz[r] = np.hstack([outputs.Cq[r], outputs.Cv[r]])
    Sd[r] = outputs.Du[r]
    Sdu[r] = outputs.Ddu[r]
    Su = Sd + Sz @ B1

    dm = DiscreteModel(
        dt=dt,
        Phi=readonly(Phi),
        G0=readonly(G0),
        G1=readonly(G1),
        B1=readonly(B1),
        Cz=readonly(cf.Cz),
        D=readonly(cf.D),
        Ds=readonly(Ds),
        Dd=readonly(cf.Dd),
        A=readonly(A),
        B=readonly(B),
        system=system,
        outputs=outputs,
        acceleration_output=mode,
        mean_rows=mean_rows,
        Sz=readonly(Sz),
        Su=readonly(Su),
        Sdu=readonly(Sdu),
        Pz=readonly(Pz),
        Pu=readonly(Pu),
        triangle_rows=triangle_rows,
        Hz=readonly(Hz),
        Hu=readonly(Hu),
        Ch=readonly(Ch),
    )
    # finite and not growing at dt (ValidationError, a ValueError)
    check_discrete(dm)
    return dm
