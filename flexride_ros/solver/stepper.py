"""Real-time, allocation-free stepper for a :class:`DiscreteModel`.

Convention (architecture.md): the state at ``t_0`` is ``z0`` (default: static equilibrium
for ``u0``) with last input ``u0``.  Each :meth:`Stepper.step` advances one ``dt`` with the
road linear between the previous and the new sample (exact FOH) and returns the outputs at
the new time.  Damper terms (and ``"instant"`` accelerations) use the left road derivative
``(u_k - u_{k-1}) / dt``; with ``dm.acceleration_output == "triangle"`` (the default) each
acceleration output is the sharpened triangle kernel on the displacement samples
``h_k .. h_{k-4}`` (a delay of ``2 dt``), with ``"mean"`` the exact mean over the step just
taken, ``(t_{k-1}, t_k]`` (:mod:`.discrete`). All are rows of the one step matrix ``F``.

Hot path: the state lives in one preallocated vector ``x = [z~, H, u_prev, u_new]``, where
``H = [h_{k-3}, h_{k-2}, h_{k-1}, h_k]`` is the displacement history of the triangle rows
(4 nh entries, empty for the other conventions), and one step is ``np.dot(F, x, out=r)`` with
``r = [z~_new, H_new, y_new]``, followed by two ``copyto`` between views created once (the
inputs, then state and history together).  No numpy array is allocated per step.
"""

from __future__ import annotations

import numpy as np

from .discrete import HISTORY_LENGTH, DiscreteModel
from .names import NamedIndex, unknown_name

__all__ = ["Stepper"]


class Stepper(NamedIndex):
    """Steps a :class:`DiscreteModel` in real time.

    Parameters
    ----------
    dm : the discrete model (sample time ``dm.dt``).
    u0 : initial road input (m), length ``dm.n_inputs``; default zeros.
    z0 : initial physical state ``[q, q']``; default static equilibrium for ``u0``.
    t0 : time of the initial state (s), default 0.

    Notes
    -----
    :meth:`step` and :meth:`step_inputs` return a view into an internal buffer that is
    **overwritten by the next call** (and replaced by :meth:`set_model`); copy it to keep it.
    """

    _names_field = "output_names"  # index(name): position in the step() output

    def __init__(self, dm: DiscreteModel, u0=None, z0=None, t0: float = 0.0) -> None:
        if not isinstance(dm, DiscreteModel):
            raise TypeError(f"dm must be a DiscreteModel, got {type(dm).__name__}")
        self._install(dm)
        self.reset(u0=u0, z0=z0, t0=t0)

    # ---- setup -------------------------------------------------------------------------
    def _install(self, dm: DiscreteModel) -> None:
        """Build F and the buffers/views for ``dm`` (state not set)."""
        nz, m, ny = dm.n_state, dm.n_inputs, dm.n_outputs
        nx = nz + HISTORY_LENGTH * dm.history_size  # state and history
        self._dm = dm
        self._nz, self._m, self._ny = nz, m, ny
        self._F = np.ascontiguousarray(dm.step_matrix())
        self._x = np.zeros(nx + 2 * m)
        self._r = np.zeros(nx + ny)
        # Views created once: slicing in the hot path would allocate view objects.
        self._zt = self._x[:nz]
        self._hist = self._x[nz:nx].reshape(HISTORY_LENGTH, dm.history_size)
        self._x_state = self._x[:nx]
        self._u_prev = self._x[nx : nx + m]
        self._u_new = self._x[nx + m :]
        self._r_state = self._r[:nx]
        self._y = self._r[nx:]
        self._i_front = nx + m  # index of u_new[0] in x (fast 2-input path)
        self._i_rear = nx + m + 1
        # The (front, rear) fast path is only meaningful for 2 inputs; shadow it otherwise.
        if m != 2:
            self.step = self._step_wrong_arity
        elif "step" in self.__dict__:
            del self.step
        self._index = {name: i for i, name in enumerate(dm.output_names)}

    def reset(self, u0=None, z0=None, t0: float = 0.0) -> None:
        """Restart at time ``t0`` (s) with input ``u0`` (m) and physical state ``z0``.

        ``z0=None`` selects the static equilibrium for ``u0``.  The current outputs are the
        instantaneous ones at ``t0`` with zero road velocity (no step precedes them); the first
        step's mean accelerations are taken from this state, and the triangle rows' history
        continues it with zero acceleration before ``t0`` (``DiscreteModel.start_history``).
        """
        dm = self._dm
        u0 = np.zeros(self._m) if u0 is None else dm.check_input(u0, "u0")
        z0 = dm.static_state(u0) if z0 is None else dm.check_state(z0, "z0")
        t0 = float(t0)
        if not np.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0}")
        self._u_new[:] = u0
        self._u_prev[:] = u0
        self._start(z0, u0)
        self._t_base = t0
        self._k_base = 0
        self._count = 0

    def set_model(self, dm: DiscreteModel) -> None:
        """Switch to a new discrete model (e.g. new damping or dt) without a jump.

        The physical state ``z = [q, q']`` and the last input are kept:
        ``z~_new = z - B1_new u_prev``.  The next step's road derivative uses the last input
        and the new ``dt``.  The output buffer is replaced (the outputs of the current
        instant are recomputed with the new output map and zero road velocity).

        The triangle rows' history restarts as at :meth:`reset` (zero acceleration before now).

        Raises ValueError if the state size or the number of inputs differs.
        """
        if not isinstance(dm, DiscreteModel):
            raise TypeError(f"dm must be a DiscreteModel, got {type(dm).__name__}")
        if dm.n_state != self._nz:
            raise ValueError(
                f"set_model: new model has state size {dm.n_state}, current {self._nz}; "
                "a change of the number of modes needs a new Stepper (reset)"
            )
        if dm.n_inputs != self._m:
            raise ValueError(f"set_model: new model has {dm.n_inputs} inputs, current {self._m}")
        z = self.state
        u = self._u_new.copy()
        time_now = self.time_s
        count = self._count
        self._install(dm)
        self._u_new[:] = u
        self._u_prev[:] = u
        self._start(z, u)
        self._t_base = time_now
        self._k_base = count
        self._count = count

    def _start(self, z: np.ndarray, u: np.ndarray) -> None:
        """State ``z`` (physical) at input ``u``: shifted state, fresh history, outputs with
        zero road velocity."""
        dm = self._dm
        self._zt[:] = z - dm.B1 @ u
        if dm.history_size:
            self._hist[:] = dm.start_history(z, u)
        self._r_state[:] = self._x_state
        self._y[:] = dm.output(z, u, np.zeros(self._m))

    # ---- hot path ----------------------------------------------------------------------
    def step(self, front: float, rear: float) -> np.ndarray:
        """Advance one ``dt`` to road inputs ``front``, ``rear`` (m); 2-input models only.

        Returns the outputs at the new time (reused buffer, overwritten on the next call).
        The inputs are not validated here (hot path): pass finite floats.
        """
        x = self._x
        np.copyto(self._u_prev, self._u_new)
        x[self._i_front] = front
        x[self._i_rear] = rear
        np.dot(self._F, x, out=self._r)
        np.copyto(self._x_state, self._r_state)
        self._count += 1
        return self._y

    def _step_wrong_arity(self, *args, **kwargs) -> np.ndarray:
        raise TypeError(
            f"step(front, rear) needs a 2-input model; this model has {self._m} inputs "
            f"({', '.join(self._dm.input_names)}): use step_inputs(u)"
        )

    def step_inputs(self, u) -> np.ndarray:
        """Advance one ``dt`` to the input vector ``u`` (m, length ``n_inputs``), any m.

        Returns the outputs at the new time (reused buffer, overwritten on the next call).
        ``u`` is copied; its length is checked (ValueError otherwise).
        """
        np.copyto(self._u_prev, self._u_new)
        try:
            np.copyto(self._u_new, u, casting="same_kind")
        except ValueError:
            np.copyto(self._u_new, self._u_prev)  # leave the state untouched
            raise ValueError(f"u must have shape ({self._m},), got {np.shape(u)}") from None
        np.dot(self._F, self._x, out=self._r)
        np.copyto(self._x_state, self._r_state)
        self._count += 1
        return self._y

    # ---- inspection --------------------------------------------------------------------
    @property
    def model(self) -> DiscreteModel:
        return self._dm

    @property
    def dt(self) -> float:
        return self._dm.dt

    @property
    def outputs(self) -> np.ndarray:
        """Current outputs (the same buffer :meth:`step` returns)."""
        return self._y

    @property
    def output_names(self) -> tuple[str, ...]:
        return self._dm.output_names

    def get(self, name: str) -> float:
        """Current value of output ``name`` (KeyError naming the known outputs)."""
        try:
            return float(self._y[self._index[name]])
        except KeyError:
            raise unknown_name(name, self.output_names) from None

    @property
    def state(self) -> np.ndarray:
        """Physical state ``z = [q, q']`` (a copy)."""
        return self._zt + self._dm.B1 @ self._u_new

    @state.setter
    def state(self, z) -> None:
        """Set the physical state at the current time and input (outputs recomputed, u' = 0;
        the triangle rows' history restarts as at :meth:`reset`)."""
        z = self._dm.check_state(z, "state")
        self._start(z, self._u_new.copy())

    @property
    def last_input(self) -> np.ndarray:
        """Last road input (m), a copy."""
        return self._u_new.copy()

    @property
    def step_count(self) -> int:
        """Steps taken since the last :meth:`reset`."""
        return self._count

    @property
    def time_s(self) -> float:
        """Time of the current state (s)."""
        return self._t_base + (self._count - self._k_base) * self._dm.dt
