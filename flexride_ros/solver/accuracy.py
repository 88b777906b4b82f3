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
import warnings

import numpy as np

from .disk_memo import remembered
from .params import MAX_FLEXIBLE_MODES
from .road import make_road_source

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


def _transition(a0: float, a1: float) -> tuple[np.ndarray, np.ndarray]:
    """``(expm(A DT_S), A)`` for ``A = [[0, 1], [-a0, -a1]]``: ``expm(A dt) = c0 I + c1 A``
    (Cayley-Hamilton).

    Eigenvalues ``lam +- r/2`` (``lam = -a1/2``, ``r = sqrt(a1^2 - 4 a0)``):
    ``c1 = (e1 - e2) / r``, ``c0 = (l1 e2 - l2 e1) / r``; near critical damping
    (``|r dt| < 1e-3``) the same in the cancellation-free form
    ``c1 = e^{lam dt} dt sinh(x)/x``, ``c0 = e^{lam dt} (cosh x - lam dt sinh(x)/x)``,
    ``x = r dt / 2``, by series.
    """
    r = np.sqrt(complex(a1 * a1 - 4.0 * a0))
    A = np.array([[0.0, 1.0], [-a0, -a1]])
    if abs(r) * DT_S >= 1e-3:
        l1, l2 = (-a1 + r) / 2, (-a1 - r) / 2
        e1, e2 = np.exp(l1 * DT_S), np.exp(l2 * DT_S)
        c1 = (e1 - e2) / (l1 - l2)
        c0 = (l1 * e2 - l2 * e1) / (l1 - l2)
    else:
        lam, x2 = -a1 / 2, (r * DT_S / 2) ** 2
        shc, ch = 1 + x2 / 6 + x2 * x2 / 120, 1 + x2 / 2 + x2 * x2 / 24
        e = np.exp(lam * DT_S)
        c1, c0 = e * DT_S * shc, e * (ch - lam * DT_S * shc)
    return np.real(c0 * np.eye(2) + c1 * A), A


def _zoh_filter(a0: float, a1: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization (step DT_S) of ``x'' + a1 x' + a0 x = gain f``, as
    lfilter (b, a).

    ``Bd = A^-1 (Ad - I) B``; ``H(z) = ((z - Ad11) Bd0 + Ad01 Bd1) / (z^2 - tr Ad z + det Ad)``.
    """
    Ad, A = _transition(a0, a1)
    Bd = np.linalg.solve(A, (Ad - np.eye(2)) @ np.array([0.0, gain]))
    b = np.array([0.0, Bd[0], Ad[0, 1] * Bd[1] - Ad[1, 1] * Bd[0]])
    a = np.array([1.0, -np.trace(Ad), np.linalg.det(Ad)])
    return b, a


def _foh_filter(a0: float, a1: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact first-order-hold discretization (step DT_S) of ``x'' + a1 x' + a0 x = gain f``, as
    lfilter (b, a): ``x(t_k)`` from the samples ``f_0 .. f_k`` of a force linear between them.

    ``x_{k+1} = Ad x_k + G0 f_k + G1 f_{k+1}`` with ``Z = A^-1 (Ad - I) B`` (the ZOH input),
    ``J = int_0^dt s e^{As} ds B = A^-1 (dt Ad B - Z)``, ``G1 = Z - J / dt``,
    ``G0 = Z - G1``; first row of ``(z I - Ad)^-1 (G0 + z G1)``
    (tests/solver/test_accuracy_estimate.py: the same as the exponential of the augmented FOH
    matrix to 2e-11).
    """
    Ad, A = _transition(a0, a1)
    B = np.array([0.0, gain])
    Z = np.linalg.solve(A, (Ad - np.eye(2)) @ B)
    J = np.linalg.solve(A, DT_S * Ad @ B - Z)
    G1 = Z - J / DT_S
    G0 = Z - G1
    b = np.array(
        [G1[0], G0[0] - Ad[1, 1] * G1[0] + Ad[0, 1] * G1[1], Ad[0, 1] * G0[1] - Ad[1, 1] * G0[0]]
    )
    a = np.array([1.0, -np.trace(Ad), np.linalg.det(Ad)])
    return b, a


def _road(spec: dict, wheelbase: float) -> np.ndarray:
    spec = dict(spec)
    seconds = spec.pop("seconds")
    kind = spec.pop("kind")
    src = make_road_source(kind, wheelbase=wheelbase, **spec)
    t = np.arange(int(round(seconds / DT_S)) + 1) * DT_S
    return np.column_stack(src.sample(t))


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


def _mode_responses(p, model, j: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per road of :data:`ROADS`: ``(resp, ref)``, ``resp[i]`` (steps, 3) the contribution of
    free-free mode ``j[i]`` to bounce, pitch, deflection_mid under the model's suspension forces,
    ``ref`` (3,) the L2 norms of the model's own outputs."""
    import scipy.signal

    from .batch import simulate_batch
    from .discrete import discretize

    v, s = p.vehicle, p.suspension
    m, L, EI = float(v.mass), float(v.length), float(v.bending_stiffness)
    lam, w_half = _free_free(np.asarray(j, dtype=float))
    w0, w1 = 2.0 * np.ones_like(lam), np.where(np.asarray(j) % 2 == 1, 2.0, -2.0)
    omega = np.sqrt(EI / (m / L)) * (lam / L) ** 2
    c_mode = s.front.damping * w0**2 + s.rear.damping * w1**2
    k_mode = s.front.stiffness * w0**2 + s.rear.stiffness * w1**2
    coef = np.column_stack([(w0 + w1) / 2, (w1 - w0) / L, w_half - (w0 + w1) / 2])  # (modes, 3)
    quasi_static_done = p.model.basis == "augmented"
    dm = discretize(model.system, model.outputs, DT_S)
    names = _NAMES + ("susp_force_front", "susp_force_rear")
    # damper road-velocity coefficient of each corner whose damper stands on the road (no wheel)
    c_road = np.array(
        [0.0 if getattr(p.wheels, c).present else getattr(s, c).damping for c in ("front", "rear")]
    )
    out = []
    for spec in ROADS:
        u = _road(spec, float(model.wheelbase))
        if dm.n_inputs > 2:  # actuator forces held at zero
            u = np.hstack([u, np.zeros((len(u), dm.n_inputs - 2))])
        y = simulate_batch(dm, u, names=names, method="blocked").outputs
        F = y[:, 3:5] - y[0, 3:5]
        F_jump = np.zeros_like(F)  # c u' on step (t_{k-1}, t_k], constant under FOH
        F_jump[1:] = np.diff(u[:, :2], axis=0) / DT_S * c_road
        F_cont = F - F_jump  # continuous in time
        resp = np.empty((len(lam), len(u), 3))
        for i in range(len(lam)):
            a0, a1 = omega[i] ** 2 + k_mode[i] / m, c_mode[i] / m
            f_jump = w0[i] * F_jump[:, 0] + w1[i] * F_jump[:, 1]
            f_cont = w0[i] * F_cont[:, 0] + w1[i] * F_cont[:, 1]
            b, a = _zoh_filter(a0, a1, 1.0 / m)
            eta = scipy.signal.lfilter(
                b, a, np.r_[f_jump[1:], f_jump[-1:]]
            )  # from f_jump over (t_{k-1}, t_k]
            b, a = _foh_filter(a0, a1, 1.0 / m)
            eta += scipy.signal.lfilter(b, a, f_cont)
            if quasi_static_done:
                eta = eta - (f_cont + f_jump) / (m * omega[i] ** 2 + k_mode[i])
            resp[i] = np.outer(eta, coef[i])
        out.append((resp, np.linalg.norm(y[:, :3], axis=0)))
    return out


def _worst(per_road, first: int) -> dict[str, float]:
    """Relative error of omitting modes ``first .. first + EXTRA_MODES - 1`` (indices into
    :func:`_mode_responses`' ``j``), worst of the roads."""
    worst = np.zeros(3)
    for resp, ref in per_road:
        tail = resp[first : first + EXTRA_MODES].sum(axis=0)
        worst = np.maximum(worst, np.linalg.norm(tail, axis=0) / np.where(ref > 0, ref, np.inf))
    return dict(zip(_NAMES, (float(x) for x in worst)))


def _estimate(p, model) -> dict[str, float]:
    n = int(p.model.flexible_modes)
    return _worst(_mode_responses(p, model, np.arange(n + 1, n + 1 + EXTRA_MODES)), 0)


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
    per_road = _mode_responses(
        probe_p, probe, np.arange(AUTO_MIN_MODES + 1, MAX_FLEXIBLE_MODES + EXTRA_MODES + 1)
    )
    return next(
        (
            c
            for c in range(AUTO_MIN_MODES, MAX_FLEXIBLE_MODES + 1)
            if _within(_worst(per_road, c - AUTO_MIN_MODES), AUTO_MARGIN)
        ),
        MAX_FLEXIBLE_MODES,
    )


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
