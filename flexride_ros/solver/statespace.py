"""Continuous state-space export of a ride model, for control design.

The model ``M q'' + C q' + K q = K_in u + C_in u'`` has a road-VELOCITY input (the
dampers and tyre dampers act on ``u'``). :func:`state_space` returns it in one of two forms,
both as a :class:`RideStateSpace` (arrays in, named result out, like ``scipy.signal`` /
python-control systems):

**Shifted form** (default; the form of :mod:`.discrete` and of the exported files)::

    x = z - B1 u,         z = [q, q'] (physical state),   B1 = [0; M^-1 C_in]
    x' = A x + B u
    y  = C x + D u + E u'

with ``A = [[0, I], [-M^-1 K, -M^-1 C]]``, ``B = B0 + A B1`` (``B0 = [0; M^-1 K_in]``),
``C = Cz`` and ``D = D_phys + Cz B1`` (:func:`.continuous.output_equations`). ``E`` (ny, m) is
the DERIVATIVE FEEDTHROUGH: non-zero only for outputs that depend on ``u'`` directly
(damper / tyre forces, and the accelerations, whose transfer from a road elevation through a
viscous damper is improper). A standard ``(A, B, C, D)`` tool DROPS ``E``:
``control.ss(A, B, C, D)`` or ``scipy.signal.lsim`` then get those outputs wrong (by tens of
percent for ``accel_cg`` on a road). :meth:`RideStateSpace.to_scipy` therefore refuses outputs
with ``E != 0`` in this form. Force inputs (``force_*``) have zero ``B1`` and ``E`` columns.

**Velocity-input form** (``state_space(model, velocity_inputs=True)`` or
:meth:`RideStateSpace.velocity_inputs`): the road velocity is an explicit input, one
``<name>_velocity`` (m/s) per road input, after the original inputs::

    u_v = [front, rear, (force_front, force_rear,) front_velocity, rear_velocity]
    z' = A z + [B0, B1_road] u_v,     y = Cz z + [D_phys, Dd_road] u_v        (E = 0, B1 = 0)

on the physical state ``z = [q, q']``. It is proper, so ``control.ss(A, B, C, D)`` and
``scipy.signal.StateSpace`` take it as is; the caller supplies the road velocity (the
derivative of the road, not a finite difference of its samples).

``export_state_space(model, path)`` writes the shifted form to ``.npz`` (arrays + name
arrays) or ``.json`` (nested lists + names + units + the convention); :func:`load_state_space`
reads both back as a ``dict``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .continuous import output_equations
from .names import names_summary, unknown_name
from .system import accepts_model, model_parts, readonly

__all__ = [
    "RideStateSpace",
    "state_space",
    "export_state_space",
    "load_state_space",
    "CONVENTION",
    "VELOCITY_CONVENTION",
]

FORMAT = "flexride_state_space/1"
CONVENTION = (
    "x' = A x + B u; y = C x + D u + E u'; x = z - B1 u (shifted state), z = [q, q'] physical; "
    "E = derivative feedthrough of the inputs (road velocity terms)"
)
VELOCITY_CONVENTION = (
    "z' = A z + B u; y = C z + D u; z = [q, q'] physical state; the road velocities are "
    "explicit inputs <name>_velocity (m/s) after the other inputs; E = 0, B1 = 0"
)

_ARRAYS = ("A", "B", "C", "D", "E", "B1")
_NAMES = ("state_names", "input_names", "input_units", "output_names", "output_units")


@dataclass(frozen=True, eq=False)
class RideStateSpace:
    """A continuous LTI export of a ride model (see the module docstring for both forms).

    Attributes
    ----------
    A (nx, nx), B (nx, m), C (ny, nx), D (ny, m), E (ny, m), B1 (nx, m) : float arrays.
    state_names, input_names, input_units, output_names, output_units : tuples of str.
    velocity_form : False for the shifted form, True for the velocity-input form.

    Item access ``ss["A"]``, ``keys()`` and ``items()`` give the same fields as the dict
    returned before (plus ``format`` and ``convention``), for existing callers.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    B1: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    velocity_form: bool = False

    @property
    def format(self) -> str:
        return FORMAT

    @property
    def convention(self) -> str:
        return VELOCITY_CONVENTION if self.velocity_form else CONVENTION

    def __repr__(self) -> str:
        form = "velocity inputs" if self.velocity_form else "shifted state, E u' feedthrough"
        return (
            f"RideStateSpace({form}: states={len(self.state_names)}, "
            f"inputs=[{', '.join(self.input_names)}], "
            f"outputs={names_summary(self.output_names)})"
        )

    # ---- mapping compatibility -----------------------------------------------------------
    def keys(self) -> tuple[str, ...]:
        return ("format", "convention") + _ARRAYS + _NAMES

    def __getitem__(self, key: str):
        if key not in self.keys():
            raise unknown_name(key, self.keys(), "state-space field")
        return getattr(self, key)

    def items(self):
        return [(k, self[k]) for k in self.keys()]

    def as_dict(self) -> dict:
        """The fields as a plain ``dict`` (names as lists), the layout of the exported files."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.items()}

    # ---- conversions -------------------------------------------------------------------
    def output_index(self, name: str) -> int:
        try:
            return self.output_names.index(name)
        except ValueError:
            raise unknown_name(name, self.output_names) from None

    def select(self, outputs) -> "RideStateSpace":
        """The same system with only the outputs ``outputs`` (names), in that order."""
        rows = [self.output_index(n) for n in outputs]
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        kw.update(
            C=readonly(self.C[rows]),
            D=readonly(self.D[rows]),
            E=readonly(self.E[rows]),
            output_names=tuple(self.output_names[r] for r in rows),
            output_units=tuple(self.output_units[r] for r in rows),
        )
        return RideStateSpace(**kw)

    def velocity_inputs(self) -> "RideStateSpace":
        """The velocity-input form (module docstring) of a shifted-form export."""
        if self.velocity_form:
            return self
        road = [j for j, unit in enumerate(self.input_units) if unit == "m"]
        other = [j for j in range(len(self.input_names)) if j not in road]
        if np.any(self.B1[:, other]) or np.any(self.E[:, other]):
            raise ValueError(
                "inputs other than road displacements have a derivative term; "
                "the velocity-input form needs it only on the road inputs"
            )
        # physical state: z = x + B1 u, so z' = A z + (B - A B1) u + B1 u',
        # y = C z + (D - C B1) u + E u'
        B0 = self.B - self.A @ self.B1
        D0 = self.D - self.C @ self.B1
        nv = len(road)
        n = len(self.state_names) // 2
        base = [s.rstrip("~") for s in self.state_names]
        return RideStateSpace(
            A=self.A,
            B=readonly(np.hstack([B0, self.B1[:, road]])),
            C=self.C,
            D=readonly(np.hstack([D0, self.E[:, road]])),
            E=readonly(np.zeros((len(self.output_names), len(self.input_names) + nv))),
            B1=readonly(np.zeros((2 * n, len(self.input_names) + nv))),
            state_names=tuple(base),
            input_names=self.input_names + tuple(f"{self.input_names[j]}_velocity" for j in road),
            input_units=self.input_units + ("m/s",) * nv,
            output_names=self.output_names,
            output_units=self.output_units,
            velocity_form=True,
        )

    def to_scipy(self, outputs=None):
        """``scipy.signal.StateSpace(A, B, C, D)`` of this form (optionally only ``outputs``).

        In the shifted form the ``E u'`` term has no place in ``(A, B, C, D)``: outputs with a
        non-zero row of ``E`` raise ValueError naming them (use :meth:`velocity_inputs` first,
        which is exact for every output). The state of the returned system is ``x = z - B1 u``
        (shifted) or ``z`` (velocity form): start ``lsim`` from :meth:`initial_state`.
        """
        import scipy.signal

        ss = self if outputs is None else self.select(outputs)
        bad = [n for n, row in zip(ss.output_names, ss.E) if np.any(row)]
        if bad:
            raise ValueError(
                "outputs with a road-velocity feedthrough E u' cannot be expressed by "
                "(A, B, C, D) "
                f"in the shifted form: {', '.join(bad)}; use .velocity_inputs().to_scipy()"
            )
        return scipy.signal.StateSpace(
            np.array(ss.A), np.array(ss.B), np.array(ss.C), np.array(ss.D)
        )

    def initial_state(self, z, u) -> np.ndarray:
        """The state of this form for the physical state ``z = [q, q']`` and input ``u``
        (``z - B1 u``; the velocity form has ``B1 = 0``)."""
        return np.asarray(z, dtype=float) - self.B1 @ np.asarray(u, dtype=float)


@accepts_model
def state_space(model, *, velocity_inputs: bool = False) -> RideStateSpace:
    """The continuous state space of ``model`` (a ``RideModel`` or ``(system, outputs)``;
    ``state_space(system=..., outputs=...)`` is accepted too), shifted form by default, the
    velocity-input form with ``velocity_inputs=True`` (module docstring)."""
    system, outputs = model_parts(model)
    n = system.n_dof
    cf = output_equations(system, outputs)
    A, B1 = cf.A, cf.B1
    d = system.dof_names
    ss = RideStateSpace(
        A=readonly(A),
        B=readonly(cf.B0 + A @ B1),
        C=readonly(cf.Cz),
        D=readonly(cf.D + cf.Cz @ B1),
        E=readonly(cf.Dd),
        B1=readonly(B1),
        state_names=tuple(f"{x}~" if np.any(B1[i]) else x for i, x in enumerate(d))
        + tuple(f"{x}_dot~" if np.any(B1[n + i]) else f"{x}_dot" for i, x in enumerate(d)),
        input_names=tuple(system.input_names),
        input_units=tuple(
            "N" if name.startswith("force_") else "m" for name in system.input_names
        ),
        output_names=tuple(outputs.names),
        output_units=tuple(outputs.units),
    )
    return ss.velocity_inputs() if velocity_inputs else ss


def export_state_space(model, path: str | os.PathLike, file: BinaryIO | None = None) -> Path:
    """Write the shifted-form state space of ``model`` to ``path`` (``.npz`` or ``.json``);
    returns the path.

    ``path``'s suffix chooses the format; the bytes go to ``file`` (an open binary file) when
    given, else to ``path`` itself.  State names ending in ``~`` are shifted
    (``x_i = z_i - (B1 u)_i``, non-zero rows of B1).
    """
    path = Path(path)
    ss = state_space(model)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        np.savez(
            path if file is None else file,
            **{k: ss[k] for k in _ARRAYS},
            **{k: np.array(ss[k], dtype=str) for k in _NAMES},
            format=np.array(FORMAT),
            convention=np.array(CONVENTION),
        )
    elif suffix == ".json":
        doc = {
            k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in ss.as_dict().items()
        }
        text = json.dumps(doc, indent=1).encode("utf-8")
        if file is None:
            path.write_bytes(text)
        else:
            file.write(text)
    else:
        raise ValueError(f"{path}: unknown state-space format {suffix!r}; use .npz or .json")
    return path


def load_state_space(path: str | os.PathLike) -> dict:
    """Read a file written by :func:`export_state_space` (arrays as float64, names as lists of
    str)."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        with np.load(path, allow_pickle=False) as f:
            out = {k: np.array(f[k], dtype=float) for k in _ARRAYS}
            out.update({k: [str(s) for s in f[k]] for k in _NAMES})
            out["format"], out["convention"] = str(f["format"]), str(f["convention"])
        return out
    doc = json.loads(path.read_text(encoding="utf-8"))
    if doc.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file")
    for k in _ARRAYS:
        rows = len(doc[k])
        doc[k] = np.array(doc[k], dtype=float).reshape(rows, -1) if rows else np.zeros((0, 0))
    return doc
