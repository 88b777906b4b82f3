"""Cheap estimate of the modal truncation error of a built model, and the warning build_model
emits.

Tolerances (relative L2 error against a converged full FEM on a bump and an ISO 8608
road at 1 kHz): bounce and pitch 1e-3, mid-span deflection 5e-3 (:data:`TOLERANCES`).

Estimate (uniform flexible beam, springs at the ends). The model keeps the first
``n = model.flexible_modes`` bending modes. The omitted ones (``j = n+1 .. n+EXTRA_MODES``) are
taken as the free-free beam modes (``cos lam cosh lam = 1``, ``W(0) = 2``, ``W(L) = +-2``, mean
``W^2`` = 1: at these indices the springs barely change them), each a damped oscillator
(``m eta'' + c_j eta' + (m w_j^2 + k_j) eta = W_j(0) F_f + W_j(L) F_r`` with ``c_j, k_j`` the end
dampers and springs seen by the mode) driven by the model's own suspension forces on the body
(``susp_force_front/rear``). The force is split in two: the damper's road-velocity term
``c u'`` at a corner without a wheel, constant over each step under the FOH road (zero-order
hold, exact), and the rest, continuous in time (first-order hold). A zero-order hold of the whole
force would add a step at every sample; on an undamped vehicle (the ``rig`` preset) the omitted
modes then ring without decay and the estimate ran 60x the FEM error at 16 modes (a false alarm).
Their summed contribution to bounce, pitch and deflection_mid, relative to the
model's outputs, estimates the error on the two canonical roads of ``bench/convergence.py``. For
the ``augmented`` basis the quasi-static part of that response is removed (the chordless
rigid-like shapes already carry the inertia-relief deflection). Checked against the FEM in
``tests/solver/test_convergence.py``; the figures are in docs/convergence.md.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import warnings

import numpy as np

from .batch import simulate_batch
from .discrete import discretize
from .disk_memo import remembered
from .params import MAX_FLEXIBLE_MODES
from .road import make_road_source
from .system import OutputMap

__all__ = [
    "TOLERANCES",
    "truncation_error_estimate",
    "warn_if_inaccurate",
    "automatic_flexible_modes",
]

#: relative L2 tolerances of the issue-14 accuracy goal
TOLERANCES = {"bounce": 1e-3, "pitch": 1e-3, "deflection_mid": 5e-3}
#: the estimate is multiplied by this before the comparison: over the 33 vehicles of
#: docs/convergence.md it ran 0.37-1x the FEM error where the error mattered (pitch the lowest)
SAFETY = 3.0
DT_S = 1e-3  # the node's 1 kHz step
EXTRA_MODES = 30  # omitted modes summed (their share falls as j^-4)
AUTO_MIN_MODES = 8  # fewest modes model.flexible_modes = 0 picks (from 8 no vehicle of
# docs/convergence.md outside a tolerance went unwarned)
AUTO_MARGIN = 0.8  # the automatic count meets SAFETY x estimate <= 0.8 x tolerance
AUTO_PROBE_MODES = (
    16  # modes of the model whose suspension forces drive the estimate of every count
)
AUTO_FALLBACK_MODES = 16  # where the estimate does not apply
ROADS = (
    dict(kind="bump", speed=10.0, height=0.05, length=0.5, start=0.5, seconds=3.0),
    dict(kind="iso8608", speed=20.0, road_class="C", length=200.0, seed=0, seconds=4.0),
)
_NAMES = ("bounce", "pitch", "deflection_mid")


def _free_free(j: np.ndarray):
    """``(lam, W(L/2))`` of free-free elastic modes ``j`` (1-based); ``W(0) = 2``,
    ``W(L) = 2 (-1)^(j+1)``."""
    lam = (j + 0.5) * np.pi
    low = lam < 30.0
    for _ in range(20):  # Newton on cos(l) cosh(l) = 1 (the asymptote is exact to e^-lam above 30)
        lo = lam[low]
        f = np.cos(lo) * np.cosh(lo) - 1.0
        df = np.cos(lo) * np.sinh(lo) - np.sin(lo) * np.cosh(lo)
        lam[low] = lo - f / df
    h = lam / 2
    with np.errstate(over="ignore", invalid="ignore"):
        sig = (np.cosh(lam) - np.cos(lam)) / (np.sinh(lam) - np.sin(lam))
        direct = np.cosh(h) + np.cos(h) - sig * (np.sinh(h) + np.sin(h))
    return lam, np.where(low, direct, np.cos(h) - np.sin(h))


def _transitions(a0: np.ndarray, a1: np.ndarray) -> np.ndarray:
    """``expm(A DT_S)`` (n, 2, 2) for ``A = [[0, 1], [-a0, -a1]]`` (arrays of n oscillators):
    ``expm(A dt) = c0 I + c1 A`` (Cayley-Hamilton).

    Eigenvalues ``lam +- r/2`` (``lam = -a1/2``, ``r = sqrt(a1^2 - 4 a0)``):
    ``c1 = (e1 - e2) / r``, ``c0 = (l1 e2 - l2 e1) / r``; near critical damping
    (``|r dt| < 1e-3``) the same in the cancellation-free form
    ``c1 = e^{lam dt} dt sinh(x)/x``, ``c0 = e^{lam dt} (cosh x - lam dt sinh(x)/x)``,
    ``x = r dt / 2``, by series.
    """
    a0, a1 = np.asarray(a0, dtype=float), np.asarray(a1, dtype=float)
    r = np.sqrt((a1 * a1 - 4.0 * a0).astype(complex))
    near = np.abs(r) * DT_S < 1e-3
    rs = np.where(near, 1.0, r)  # the exact branch is not used there
    l1, l2 = (-a1 + rs) / 2, (-a1 - rs) / 2
    e1, e2 = np.exp(l1 * DT_S), np.exp(l2 * DT_S)
    c1 = (e1 - e2) / (l1 - l2)
    c0 = (l1 * e2 - l2 * e1) / (l1 - l2)
    lam, x2 = -a1 / 2, (r * DT_S / 2) ** 2
    shc, ch = 1 + x2 / 6 + x2 * x2 / 120, 1 + x2 / 2 + x2 * x2 / 24
    e = np.exp(lam * DT_S)
    c1 = np.real(np.where(near, e * DT_S * shc, c1))
    c0 = np.real(np.where(near, e * (ch - lam * DT_S * shc), c0))
    Ad = np.empty(a0.shape + (2, 2))
    Ad[..., 0, 0], Ad[..., 0, 1] = c0, c1
    Ad[..., 1, 0], Ad[..., 1, 1] = -a0 * c1, c0 - a1 * c1
    return Ad


def _filter_coefficients(a0, a1, gain: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretizations (step DT_S) of ``x'' + a1 x' + a0 x = gain f`` for arrays of n
    oscillators, as lfilter coefficients ``(b_zoh, b_foh, a)``, each (n, 3).

    Zero-order hold: ``Bd = A^-1 (Ad - I) B``;
    ``H(z) = ((z - Ad11) Bd0 + Ad01 Bd1) / (z^2 - tr Ad z + det Ad)``.
    First-order hold (``x(t_k)`` from the samples ``f_0 .. f_k`` of a force linear between
    them): ``x_{k+1} = Ad x_k + G0 f_k + G1 f_{k+1}`` with ``Z = A^-1 (Ad - I) B`` (the ZOH
    input), ``J = int_0^dt s e^{As} ds B = A^-1 (dt Ad B - Z)``, ``G1 = Z - J / dt``,
    ``G0 = Z - G1``; first row of ``(z I - Ad)^-1 (G0 + z G1)``
    (tests/solver/test_accuracy_estimate.py: the same as the exponential of the augmented FOH
    matrix to 2e-11). ``A^-1 y = [-(y1 + a1 y0) / a0, y0]``.
    """
    a0, a1 = np.atleast_1d(np.asarray(a0, dtype=float)), np.atleast_1d(np.asarray(a1, dtype=float))
    Ad = _transitions(a0, a1)
    d00, d01, d10, d11 = Ad[:, 0, 0], Ad[:, 0, 1], Ad[:, 1, 0], Ad[:, 1, 1]

    def a_inv(y0, y1):
        return -(y1 + a1 * y0) / a0, y0

    Z0, Z1 = a_inv(gain * d01, gain * (d11 - 1.0))
    J0, J1 = a_inv(DT_S * gain * d01 - Z0, DT_S * gain * d11 - Z1)
    G10, G11 = Z0 - J0 / DT_S, Z1 - J1 / DT_S
    G00, G01 = Z0 - G10, Z1 - G11
    zero = np.zeros_like(a0)
    b_zoh = np.stack([zero, Z0, d01 * Z1 - d11 * Z0], axis=1)
    b_foh = np.stack([G10, G00 - d11 * G10 + d01 * G11, d01 * G01 - d11 * G00], axis=1)
    a = np.stack([np.ones_like(a0), -(d00 + d11), d00 * d11 - d01 * d10], axis=1)
    return b_zoh, b_foh, a


def _zoh_filter(a0: float, a1: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization (step DT_S) of ``x'' + a1 x' + a0 x = gain f``, as
    lfilter (b, a) (:func:`_filter_coefficients`)."""
    b, _, a = _filter_coefficients(a0, a1, gain)
    return b[0], a[0]


def _foh_filter(a0: float, a1: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact first-order-hold discretization (step DT_S) of ``x'' + a1 x' + a0 x = gain f``, as
    lfilter (b, a): ``x(t_k)`` from the samples ``f_0 .. f_k`` of a force linear between them
    (:func:`_filter_coefficients`)."""
    _, b, a = _filter_coefficients(a0, a1, gain)
    return b[0], a[0]


def _road(spec: dict, wheelbase: float) -> np.ndarray:
    spec = dict(spec)
    seconds = spec.pop("seconds")
    kind = spec.pop("kind")
    src = make_road_source(kind, wheelbase=wheelbase, **spec)
    t = np.arange(int(round(seconds / DT_S)) + 1) * DT_S
    return np.column_stack(src.sample(t))


@functools.lru_cache(maxsize=16)
def _roads(wheelbase: float) -> tuple[np.ndarray, ...]:
    """The road inputs of :data:`ROADS` for ``wheelbase`` (read-only, kept: every estimate of
    a vehicle with that wheelbase drives the same two roads)."""
    roads = tuple(_road(spec, wheelbase) for spec in ROADS)
    for u in roads:
        u.setflags(write=False)
    return roads


@dataclasses.dataclass(frozen=True)
class _Drive:
    """A model's suspension forces on the body over the roads of :data:`ROADS`.

    Per road: ``jump`` (T, 2), the damper's road-velocity term ``c u'`` at a corner without a
    wheel (constant over each step under the FOH road), ``cont`` (T, 2) the rest (continuous in
    time), and ``ref`` (3,) the L2 norms of the model's bounce, pitch and deflection_mid."""

    jump: tuple[np.ndarray, ...]
    cont: tuple[np.ndarray, ...]
    ref: tuple[np.ndarray, ...]


def _drive(p, model) -> _Drive:

    s = p.suspension
    names = _NAMES + ("susp_force_front", "susp_force_rear")
    rows = [model.outputs.index(n) for n in names]
    om = model.outputs
    units = tuple(om.units[i] for i in rows)
    sub = OutputMap(names, om.Cq[rows], om.Cv[rows], om.Ca[rows], om.Du[rows], om.Ddu[rows], units)
    dm = discretize(model.system, sub, DT_S)  # the five outputs only
    # damper road-velocity coefficient of each corner whose damper stands on the road (no wheel)
    c_road = np.array(
        [0.0 if getattr(p.wheels, c).present else getattr(s, c).damping for c in ("front", "rear")]
    )
    roads = _roads(float(model.wheelbase))
    if dm.n_inputs > 2:  # actuator forces held at zero
        roads = tuple(np.hstack([u, np.zeros((len(u), dm.n_inputs - 2))]) for u in roads)
    jump, cont, ref = [], [], []
    for u in roads:
        y = simulate_batch(dm, u, method="blocked").outputs
        F = y[:, 3:5] - y[0, 3:5]
        F_jump = np.zeros_like(F)  # c u' on step (t_{k-1}, t_k], constant under FOH
        F_jump[1:] = np.diff(u[:, :2], axis=0) / DT_S * c_road
        jump.append(F_jump)
        cont.append(F - F_jump)  # continuous in time
        ref.append(np.linalg.norm(y[:, :3], axis=0))
    return _Drive(tuple(jump), tuple(cont), tuple(ref))


def _mode_constants(p, j: np.ndarray):
    """``(w0, w1, coef, a0, a1, k_static)`` of the free-free modes ``j`` (module docstring):
    end values, contributions (modes, 3) to bounce, pitch, deflection_mid per unit amplitude,
    the oscillator ``eta'' + a1 eta' + a0 eta = f / m`` and its static stiffness."""
    v, s = p.vehicle, p.suspension
    m, L, EI = float(v.mass), float(v.length), float(v.bending_stiffness)
    lam, w_half = _free_free(np.asarray(j, dtype=float))
    w0, w1 = 2.0 * np.ones_like(lam), np.where(np.asarray(j) % 2 == 1, 2.0, -2.0)
    omega = np.sqrt(EI / (m / L)) * (lam / L) ** 2
    c_mode = s.front.damping * w0**2 + s.rear.damping * w1**2
    k_mode = s.front.stiffness * w0**2 + s.rear.stiffness * w1**2
    coef = np.column_stack([(w0 + w1) / 2, (w1 - w0) / L, w_half - (w0 + w1) / 2])  # (modes, 3)
    return w0, w1, coef, omega**2 + k_mode / m, c_mode / m, m * omega**2 + k_mode


def _etas(p, drive: _Drive, j: np.ndarray) -> list[np.ndarray]:
    """Per road, ``E`` (T, len(j)): the amplitude of every free-free mode ``j`` driven by the
    forces of ``drive`` (ZOH of the jump part, FOH of the continuous part); with the augmented
    basis without its quasi-static part (the chordless rigid-like shapes already carry it).

    A mode's force is ``w0 F_front + w1 F_rear`` with ``w0 = 2``, ``w1 = +-2`` (odd / even
    mode): two signals per part. The two filters of a mode share their denominator: both
    numerators are applied first, then the denominator for both roads in one ``lfilter`` call.
    """
    import scipy.signal  # deferred: importing scipy.signal takes ~0.6 s

    w0, w1, _, a0, a1, k_static = _mode_constants(p, j)
    b_zoh, b_foh, a = _filter_coefficients(a0, a1, 1.0 / float(p.vehicle.mass))
    lengths = [len(f) for f in drive.cont]
    T = max(lengths)
    quasi_static_done = p.model.basis == "augmented"
    inputs = {}
    for sign in (2.0, -2.0):  # w1 of odd / even modes
        cont, jump, shifted = (np.zeros((len(lengths), T)) for _ in range(3))
        for r, n in enumerate(lengths):
            fj = 2.0 * drive.jump[r][:, 0] + sign * drive.jump[r][:, 1]
            cont[r, :n] = 2.0 * drive.cont[r][:, 0] + sign * drive.cont[r][:, 1]
            jump[r, :n] = fj
            shifted[r, :n] = np.r_[fj[1:], fj[-1:]]  # the jump over (t_{k-1}, t_k] drives k-1
        inputs[sign] = (cont, shifted, (cont + jump) if quasi_static_done else None)
    eta = np.empty((len(j), len(lengths), T))
    one = np.array([1.0])
    for i in range(len(j)):
        cont, shifted, static = inputs[w1[i]]
        # both numerators first (causal FIRs), then the shared denominator in one pass
        v = b_foh[i, 0] * cont  # b_zoh[i, 0] = 0
        v[:, 1:] += b_zoh[i, 1] * shifted[:, :-1] + b_foh[i, 1] * cont[:, :-1]
        v[:, 2:] += b_zoh[i, 2] * shifted[:, :-2] + b_foh[i, 2] * cont[:, :-2]
        eta[i] = scipy.signal.lfilter(one, a[i], v, axis=-1)
    if quasi_static_done:
        for sign in (2.0, -2.0):
            sel = w1 == sign
            eta[sel] -= inputs[sign][2][None] / k_static[sel, None, None]
    return [eta[:, r, :n].T for r, n in enumerate(lengths)]


def _worst(drive: _Drive, etas: list[np.ndarray], coef: np.ndarray) -> dict[str, float]:
    """Relative error of omitting the modes of ``etas`` (columns, with contributions
    ``coef`` (modes, 3)), worst of the roads."""
    worst = np.zeros(3)
    for E, ref in zip(etas, drive.ref):
        tail = E @ coef  # (T, 3): the omitted modes' bounce, pitch and deflection_mid
        worst = np.maximum(worst, np.linalg.norm(tail, axis=0) / np.where(ref > 0, ref, np.inf))
    return dict(zip(_NAMES, (float(x) for x in worst)))


def truncation_error_estimate(model) -> dict[str, float] | None:
    """Estimated relative L2 truncation error of bounce, pitch, deflection_mid (worst of the two
    roads).

    None for models it does not cover (rigid, general chassis). With actuator inputs: the
    estimate with the forces held at zero (that of the passive vehicle).
    """
    p = model.params
    if model.is_rigid or p.general_chassis:
        return None
    return dict(_memo(_CACHE, p, lambda: _estimate(p, model), "truncation-error", _is_estimate))


_CACHE: dict = {}


def _memo(cache: dict, key, compute, kind: str, valid):
    """``cache[key]``; on a miss what an earlier process kept (:mod:`.disk_memo`, as ``kind``,
    accepted by ``valid``) or ``compute()``; at most 64 entries in ``cache`` (the oldest goes);
    an unhashable ``key`` is computed every time."""
    try:
        hit = cache.get(key)
    except TypeError:
        return compute()
    if hit is None:
        if len(cache) >= 64:
            cache.pop(next(iter(cache)))
        hit = cache[key] = remembered(kind, key, compute, valid)
    return hit


def _is_estimate(v) -> bool:
    return (
        isinstance(v, dict)
        and set(v) == set(TOLERANCES)
        and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and x >= 0 for x in v.values()
        )
    )


def _is_count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_FLEXIBLE_MODES


def _estimate(p, model) -> dict[str, float]:
    n = int(p.model.flexible_modes)
    j = np.arange(n + 1, n + 1 + EXTRA_MODES)
    drive = _drive(p, model)
    return _worst(drive, _etas(p, drive, j), _mode_constants(p, j)[2])


def _within(est: dict[str, float], margin: float = 1.0) -> bool:
    return all(SAFETY * e <= margin * TOLERANCES[k] for k, e in est.items())


def automatic_flexible_modes(params, build) -> int:
    """The bending-mode count ``model.flexible_modes = 0`` stands for: the fewest from
    :data:`AUTO_MIN_MODES` to ``MAX_FLEXIBLE_MODES`` whose estimated truncation error (times
    :data:`SAFETY`) is within :data:`AUTO_MARGIN` of every tolerance; the maximum if none is.

    The estimate for every count comes from one probe model (:data:`AUTO_PROBE_MODES` modes, built
    with ``build``): the suspension forces that drive the omitted modes are converged long before
    the deflections. With actuator inputs the count is that of the passive vehicle (the same model
    with and without them). Where the estimate does not apply (general chassis: offset springs,
    segments, lumped masses) the count is :data:`AUTO_FALLBACK_MODES`. Cached on the parameters,
    in the process and between processes (:mod:`.disk_memo`).
    """
    return _memo(
        _AUTO_CACHE, params, lambda: _choose_count(params, build), "auto-modes", _is_count
    )


def _choose_count(params, build) -> int:
    if params.general_chassis:
        return AUTO_FALLBACK_MODES
    # the passive vehicle: actuator inputs (forces at the spring attachments) do not change the
    # count
    probe_p = dataclasses.replace(
        params,
        model=dataclasses.replace(params.model, flexible_modes=AUTO_PROBE_MODES),
        actuators=dataclasses.replace(params.actuators, enabled=False),
    )
    with _quiet():  # the probe's own accuracy is not the user's model: no estimate of it
        probe = build(probe_p)
    drive = _drive(probe_p, probe)
    j = np.arange(AUTO_MIN_MODES + 1, MAX_FLEXIBLE_MODES + EXTRA_MODES + 1)
    coef = _mode_constants(probe_p, j)[2]
    etas: list[np.ndarray] = []  # columns: the modes of j computed so far
    for c in range(AUTO_MIN_MODES, MAX_FLEXIBLE_MODES + 1):
        first = c - AUTO_MIN_MODES  # the count c omits j[first : first + EXTRA_MODES]
        have = etas[0].shape[1] if etas else 0
        if have < first + EXTRA_MODES:  # the next modes, a few at a time (most stop at 8)
            more = _etas(probe_p, drive, j[have : min(len(j), first + EXTRA_MODES + 3)])
            etas = more if not etas else [np.hstack([e, m]) for e, m in zip(etas, more)]
        window = slice(first, first + EXTRA_MODES)
        if _within(_worst(drive, [e[:, window] for e in etas], coef[window]), AUTO_MARGIN):
            return c
    return MAX_FLEXIBLE_MODES


_AUTO_CACHE: dict = {}


_QUIET: contextvars.ContextVar[bool] = contextvars.ContextVar(
    "flexride_accuracy_quiet", default=False
)


@contextlib.contextmanager
def _quiet():
    """Models built inside: no estimate and no warning (internal probes and counterparts)."""
    token = _QUIET.set(True)
    try:
        yield
    finally:
        _QUIET.reset(token)


def warn_if_inaccurate(model, stacklevel: int = 3) -> dict[str, float] | None:
    """Warn (RuntimeWarning) when the estimate times :data:`SAFETY` exceeds a tolerance; returns
    the estimate (None inside :func:`_quiet`: nothing is estimated there)."""
    if _QUIET.get():
        return None
    est = truncation_error_estimate(model)
    if est is None:
        return None
    over = [k for k, e in est.items() if not _within({k: e})]
    if over:
        p = model.params.model
        detail = ", ".join(
            f"{k} ~{100 * est[k]:.2g} % (tolerance {100 * TOLERANCES[k]:g} %)" for k in over
        )
        warnings.warn(
            f"model.basis = {p.basis} with model.flexible_modes = {p.flexible_modes}: "
            "estimated truncation error "
            f"against a converged FEM at 1 kHz: {detail}; "
            + (
                f"no count up to {MAX_FLEXIBLE_MODES} meets them here"
                if p.flexible_modes >= MAX_FLEXIBLE_MODES
                else f"raise model.flexible_modes (max {MAX_FLEXIBLE_MODES})"
                + (
                    " or set it to 0 (automatic)"
                    if p.basis == "augmented"
                    else " or use model.basis: augmented (with model.flexible_modes 0: automatic)"
                )
            ),
            RuntimeWarning,
            stacklevel=stacklevel,
        )
    return est
