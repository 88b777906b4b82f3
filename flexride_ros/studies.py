"""Ride studies with figures and data files: roads, comfort, mode shapes, FRF, time responses.

Every study writes a Matplotlib PNG (Agg backend, no display) and a CSV of the plotted data
to an output folder and returns a :class:`Study` (the written paths plus a dict of the key
numbers). The CLI front end is :mod:`flexride_ros.cli_studies`; the report page that puts
the studies together is :mod:`flexride_ros.report`.

Models compared (model.md):

* ``flexible`` -- the correct coupled modal model (``build_model`` with ``model.type =
  flexible``): one system in which every bending mode shares ``y`` and ``theta``.
* ``rigid`` -- the rigid half car of the SAME beam: CG at ``L / 2`` and ``J = m L^2 / 12``
  about the CG (or the ``vehicle.pitch_inertia`` / ``cg_position`` of the parameters).
* with ``paper=True`` also, labelled as the paper's method (NOT physics, model.md §8.2-8.3):
  ``paper per-mode sum`` -- one 3-DOF ``[y, theta, eta_i]`` system per mode, outputs added
  (:func:`analysis.paper_per_mode_response`, 4 systems like the paper's "first four modes");
  ``paper rigid`` -- the rigid model with Table 3's ``J = m L^2 / 3`` (inertia about the end).
* ``fem`` (optional, time responses) -- the Hermite-beam FEM of the same beam on the same end
  springs and dampers (validation of the coupled model).

Units: SI in all CSV files (m, rad, s, m/s^2, rad/s); figures show mm / mrad where stated
on the axis.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flexride_ros.solver.names import NamedColumns

__all__ = [
    "Study",
    "StudyError",
    "EXCITATIONS",
    "rigid_counterpart",
    "flexible_counterpart",
    "road_columns",
    "write_road",
    "read_uniform_signal",
    "comfort_of_file",
    "plot_modes",
    "frf_study",
    "compare_study",
    "fem_check",
]

EXCITATIONS = ("impulse", "sine", "bump", "iso8608")
PAPER_MODES = 4          # the paper sums one 3-DOF system for each of its "first four modes"
SETTLE_S = 0.3           # s: impulse responses are compared after the bending modes have rung out
DPI = 120


class StudyError(ValueError):
    """A bad study setting or input file; the message is one line."""


@dataclass
class Study:
    """What a study wrote (``paths``: PNG and CSV files) and its key numbers (``summary``)."""

    paths: list[Path] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------- helpers


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _out_dir(out_dir: str | os.PathLike) -> Path:
    p = Path(out_dir)
    p.mkdir(parents=True, exist_ok=True)
    return p


def _write_csv(path: Path, columns: Mapping[str, np.ndarray]) -> Path:
    from flexride_ros.solver.roadio import write_table

    write_table(path, columns)
    return path


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    _plt().close(fig)
    return path


def rigid_counterpart(params):
    """The rigid half car of the same vehicle (``model.type = rigid``).

    Pitch inertia and CG position come from ``vehicle.pitch_inertia`` / ``cg_position``
    when set, else ``J = m L^2 / 12`` about the CG at ``L / 2`` (the correct rigid
    counterpart of the uniform beam, model.md §8.2).
    """
    if params.model.type == "rigid":
        return params
    return dataclasses.replace(params, model=dataclasses.replace(params.model, type="rigid"))


def flexible_counterpart(params, flexible_modes: int | None = None):
    """The coupled flexible model of the same beam (``model.type = flexible``)."""
    mo = dataclasses.replace(params.model, type="flexible")
    if flexible_modes is not None:
        mo = dataclasses.replace(mo, flexible_modes=int(flexible_modes))
    return dataclasses.replace(params, model=mo)


def _accel_output(model) -> str:
    """The body acceleration studied: the first seat if any, else the CG."""
    return "accel_seat_0" if len(model.seats) else "accel_cg"


def _progress(total: int, desc: str):
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, disable=None, leave=False)


def _simulate(params_or_model, u: np.ndarray, dt: float):
    """Batch outputs of a model on the road ``u`` (N, 2): ``(names, units, y (N, ny))``."""
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import RideModel, build_model

    model = params_or_model if isinstance(params_or_model, RideModel) else build_model(params_or_model)
    res = simulate_batch(discretize(model, dt), u)
    return tuple(res.names), tuple(res.units), np.asarray(res.outputs)


# ---------------------------------------------------------------------------- road


def road_columns(road_class: str = "C", length: float = 1000.0, dx: float = 0.05, seed: int = 1, *,
                 speed: float | None = None, rate: float | None = None, wheelbase: float | None = None,
                 duration: float | None = None, n_min: float = 0.01,
                 n_max: float | None = None) -> dict[str, np.ndarray]:
    """A seeded ISO 8608 road (:class:`road.Iso8608Profile`) as named columns.

    Without ``speed``: ``{"x": m, "z": m}``, the profile samples ``x = j dx``
    (``j = 0 .. length/dx - 1``; the road is periodic with period ``length``).
    With ``speed`` (m/s) and ``rate`` (Hz): ``{"time": s, "front": m, "rear": m}`` with
    ``front(t) = z(V t)`` and ``rear(t) = front(t - wheelbase / V)`` (exact: the road is
    periodic, so for ``t < wheelbase / V`` the rear sits on the wrapped road), sampled at
    ``t_k = k / rate`` for ``duration`` s (default ``length / speed``).
    ``n_max`` defaults to ``min(10, 1 / (2 dx))`` cycles/m.
    """
    from flexride_ros.solver.road import Iso8608Profile, RoadConfigError, SpatialSource

    try:
        if not (dx > 0 and math.isfinite(dx)):
            raise StudyError(f"--dx must be > 0 m, got {dx:g}")
        nmax = min(10.0, 0.5 / dx) if n_max is None else float(n_max)
        profile = Iso8608Profile(road_class=road_class, length=float(length), dx=float(dx),
                                 n_min=float(n_min), n_max=nmax, seed=int(seed))
        if speed is None and rate is None:
            return {"x": profile.s.copy(), "z": profile.z.copy()}
        if speed is None or rate is None:
            raise StudyError("the time-domain road needs both --speed (m/s) and --rate (Hz)")
        if not (speed > 0 and math.isfinite(speed)):
            raise StudyError(f"--speed must be > 0 m/s, got {speed:g}")
        if not (rate > 0 and math.isfinite(rate)):
            raise StudyError(f"--rate must be > 0 Hz, got {rate:g}")
        if wheelbase is None:
            raise StudyError("the time-domain road needs the wheelbase (from --preset/--params)")
        T = float(length) / speed if duration is None else float(duration)
        if not (T > 0 and math.isfinite(T)):
            raise StudyError(f"--duration must be > 0 s, got {T:g}")
        n = int(math.floor(T * rate * (1 + 1e-12) + 1e-9)) + 1
        t = np.arange(n) / float(rate)
        front, rear = SpatialSource(profile, speed_mps=float(speed), wheelbase_m=float(wheelbase)).sample(t)
        return {"time": t, "front": np.asarray(front), "rear": np.asarray(rear)}
    except RoadConfigError as exc:
        raise StudyError(str(exc)) from None


def write_road(out: str | os.PathLike, **kwargs) -> tuple[Path, dict[str, np.ndarray]]:
    """:func:`road_columns` written to ``out`` (.csv or .npz); returns ``(path, columns)``."""
    cols = road_columns(**kwargs)
    path = Path(out)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    try:
        _write_csv(path, cols)
    except ValueError as exc:
        raise StudyError(str(exc)) from None
    return path, cols


# ---------------------------------------------------------------------------- comfort


def read_uniform_signal(path: str | os.PathLike, column: str, *,
                        rel_tol: float = 1e-6) -> tuple[float, np.ndarray, np.ndarray]:
    """Read ``time`` and ``column`` from a .csv/.npz table; returns ``(fs_hz, time, values)``.

    The sampling must be uniform: every step within ``rel_tol`` (relative) of the mean step,
    else :class:`StudyError` (resample the file first, e.g. with ``flexride simulate``).
    Column names are matched case-insensitively.
    """
    from flexride_ros.solver.roadio import RoadFileError, read_table

    try:
        table = read_table(path)
    except (RoadFileError, OSError) as exc:
        raise StudyError(str(exc)) from None
    lower = {k.lower(): k for k in table}
    if "time" not in lower:
        raise StudyError(f"{path}: no 'time' column (columns: {', '.join(table)})")
    if column.lower() not in lower:
        raise StudyError(f"{path}: no column {column!r} (columns: {', '.join(table)})")
    t = np.asarray(table[lower["time"]], dtype=float)
    y = np.asarray(table[lower[column.lower()]], dtype=float)
    if t.size < 2:
        raise StudyError(f"{path}: needs at least 2 samples, has {t.size}")
    d = np.diff(t)
    if np.any(~np.isfinite(d)) or np.any(d <= 0):
        k = int(np.flatnonzero(~(d > 0))[0]) + 1
        raise StudyError(f"{path}: time must be strictly increasing (row {k})")
    mean = (t[-1] - t[0]) / (t.size - 1)
    dev = np.max(np.abs(d - mean))
    if dev > rel_tol * mean:
        k = int(np.argmax(np.abs(d - mean))) + 1
        raise StudyError(
            f"{path}: time is not uniformly sampled (step {d[k - 1]:.9g} s at row {k}, mean {mean:.9g} s); "
            "comfort metrics need uniform sampling: resample the signal first")
    if np.any(~np.isfinite(y)):
        raise StudyError(f"{path}: column {column!r} holds non-finite values")
    return 1.0 / mean, t, y


def comfort_of_file(path: str | os.PathLike, column: str, weighting: str = "Wk", *,
                    discard_s: float = 0.0, integration_s: float = 1.0):
    """ISO 2631-1 metrics (:func:`comfort.comfort_metrics`) of a column of a uniform time table."""
    from flexride_ros.solver.comfort import comfort_metrics, weighting_names

    names = {n.lower(): n for n in weighting_names()}
    if weighting.lower() not in names:
        raise StudyError(f"--weighting must be one of {', '.join(weighting_names())}, got {weighting!r}")
    fs, _t, y = read_uniform_signal(path, column)
    try:
        return comfort_metrics(y, fs, names[weighting.lower()], discard_s=discard_s, integration_s=integration_s)
    except ValueError as exc:
        raise StudyError(str(exc)) from None


# ---------------------------------------------------------------------------- mode shapes (Fig. 5)


def plot_modes(params, out_dir, count: int = 6, elements: int = 400) -> list[Path]:
    """Mode shapes ``W(x)`` of the free beam on its end springs, analytical and FEM overlaid.

    Like the paper's Fig. 5: ``W_i(x)`` over the beam (x from the front end, m), normalized
    to ``mean(W^2) = 1`` (``rho A int W^2 dx = m``), sign ``W(0) > 0``. Analytical shapes
    come from the characteristic determinant (:func:`analytical.mode_shapes`), FEM shapes
    from the Hermite beam with ``elements`` elements (:func:`fem.fem_modes`, evaluated with
    the Hermite interpolation). Writes ``modes.png`` and ``modes.csv`` (columns ``x``,
    ``W<i>_analytical``, ``W<i>_fem``) to ``out_dir``; returns their paths.
    Modes 1-2 are the rigid-like bounce/pitch modes, 3.. the bending modes.
    """
    from flexride_ros.solver.analytical import mode_shapes
    from flexride_ros.solver.fem import fem_modes, hermite_matrix

    count, elements = int(count), int(elements)
    if count < 1:
        raise StudyError(f"count must be >= 1, got {count}")
    if elements < 2:
        raise StudyError(f"elements must be >= 2, got {elements}")
    out = _out_dir(out_dir)
    v, s = params.vehicle, params.suspension
    L = float(v.length)
    x = np.linspace(0.0, L, 401)
    modes = mode_shapes(v, s, count)
    w_fem, Phi = fem_modes(v, s, elements, count)
    H = hermite_matrix(L, elements, x)
    cols: dict[str, np.ndarray] = {"x": x}
    plt = _plt()
    fig, (ax, axd) = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.2]})
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    max_diff = 0.0
    for i, md in enumerate(modes):
        Wa = md.w(x)
        Wf = H @ Phi[:, i]
        if np.dot(Wa, Wf) < 0:
            Wf = -Wf
        cols[f"W{i + 1}_analytical"] = Wa
        cols[f"W{i + 1}_fem"] = Wf
        c = colors[i % len(colors)]
        kind = "rigid-like" if i < 2 else "bending"
        ax.plot(x, Wa, color=c, lw=1.8,
                label=f"mode {i + 1} ({kind}): analytical {md.omega:.4f} rad/s, FEM {w_fem[i]:.4f} rad/s")
        ax.plot(x[::16], Wf[::16], "o", color=c, ms=4, mfc="none")
        axd.plot(x, Wf - Wa, color=c, lw=1.2, label=f"mode {i + 1}")
        max_diff = max(max_diff, float(np.max(np.abs(Wf - Wa))))
    ax.plot([], [], "k-", label="analytical (characteristic determinant)")
    ax.plot([], [], "ko", mfc="none", label=f"FEM ({elements} Hermite elements)")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_ylabel("shape function W(x) (dimensionless, mean W² = 1)")
    ax.set_title(f"Mode shapes W(x) of the beam on end springs (cf. paper Fig. 5), L = {L:g} m")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    axd.set_xlabel("position along the beam x from the front end (m)")
    axd.set_ylabel("W_FEM − W_analytical (–)")
    axd.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axd.grid(alpha=0.3)
    fig.tight_layout()
    return [_save(fig, out / "modes.png"), _write_csv(out / "modes.csv", cols)]


# ---------------------------------------------------------------------------- FRF (Fig. 8)


def _pole_grid(systems: Sequence, wmin: float, wmax: float) -> np.ndarray:
    """Extra frequencies around the damped resonances so that peaks are resolved."""
    pts = []
    for sysm in systems:
        n = sysm.n_dof
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -np.linalg.solve(sysm.M, sysm.K)
        A[n:, n:] = -np.linalg.solve(sysm.M, sysm.C)
        for lam in np.linalg.eigvals(A):
            if lam.imag <= 0:
                continue
            wn = abs(lam)
            zeta = max(-lam.real / wn, 0.0)
            wpk = wn * math.sqrt(max(1.0 - 2.0 * zeta ** 2, 0.0)) or lam.imag
            spread = max(zeta, 1e-4)
            offsets = np.linspace(-6.0, 6.0, 49) * spread
            if zeta < 1e-9:
                offsets = offsets[offsets != 0.0]
            pts.append(wpk * (1.0 + offsets))
    if not pts:
        return np.zeros(0)
    g = np.concatenate(pts)
    return g[(g >= wmin) & (g <= wmax)]


_FRF_LABELS = {
    "bounce": ("bounce / road", "m/m"),
    "pitch": ("pitch / road", "rad/m"),
    "deflection_mid": ("mid-span deflection v(L/2) / road", "m/m"),
    "accel_cg": ("CG vertical acceleration / road", "(m/s²)/m"),
    "accel_seat_0": ("seat 0 vertical acceleration / road", "(m/s²)/m"),
}

_STYLES = {
    "flexible": dict(color="C0", lw=1.8, ls="-"),
    "rigid": dict(color="C3", lw=1.6, ls="-"),
    "paper_per_mode": dict(color="C2", lw=1.2, ls="--"),
    "paper_rigid": dict(color="C1", lw=1.2, ls=":"),
    "fem": dict(color="k", lw=0.9, ls="--"),
}


def _model_labels(params, paper_modes: int) -> dict[str, str]:
    from flexride_ros.solver.model import build_model

    flex = flexible_counterpart(params)
    rig = build_model(rigid_counterpart(params))
    J = float(rig.system.M[1, 1])
    return {
        "flexible": f"flexible, coupled modal ({flex.model.flexible_modes} bending modes)",
        "rigid": f"rigid, J = {J:.1f} kg m² about the CG",
        "paper_per_mode": f"PAPER'S METHOD: sum of {paper_modes} per-mode 3-DOF systems (eq. 36-37, error)",
        "paper_rigid": (f"PAPER'S rigid: Table 3 J = m L²/3 = "
                        f"{params.vehicle.mass * params.vehicle.length ** 2 / 3:.1f} kg m² (error)"),
        "fem": "FEM beam (validation)",
    }


def frf_study(params, out_dir, *, omega_min: float = 1.0, omega_max: float | None = None,
              points: int = 1500, input: str = "front", speed: float | None = None,
              paper: bool = False, paper_modes: int = PAPER_MODES, plot: bool = True,
              name: str = "frf") -> Study:
    """FRFs of bounce, pitch, mid-span deflection and body acceleration, rigid vs flexible.

    Computed directly from ``H(jw) = (K - w^2 M + j w C)^-1 (K_in + j w C_in)``
    (:func:`analysis.frf`, model.md §8.4) on a log grid from ``omega_min`` to ``omega_max``
    rad/s (default 2x the highest natural frequency of the flexible model), refined around
    every damped resonance. ``input``: ``front`` (default: a unit road displacement under the
    front wheel only), ``rear``, or ``both`` (rear = front delayed by wheelbase / ``speed``;
    in phase without ``speed``). ``paper=True`` overlays the paper's per-mode sum and its
    Table 3 rigid inertia, labelled as errors. The body acceleration is the first seat
    (``output.seats``) if any, else the CG.

    Writes ``<name>.png`` (log-log magnitude, 2x2 panels; like the paper's Fig. 8, whose
    panel (a) is the bounce) and ``<name>.csv`` (``omega_rad_s``, ``f_hz`` and for each model
    and output ``<model>_<output>_mag`` and ``_phase_rad``).
    """
    from flexride_ros.solver import analysis
    from flexride_ros.solver.model import build_model

    if input not in ("front", "rear", "both"):
        raise StudyError(f"--input must be front, rear or both, got {input!r}")
    flex = build_model(flexible_counterpart(params))
    rig = build_model(rigid_counterpart(params))
    w_nat = analysis.natural_frequencies(flex)
    wmax = float(omega_max) if omega_max is not None else max(2.0 * float(w_nat[-1]), 100.0)
    wmin = float(omega_min)
    if not (0 < wmin < wmax):
        raise StudyError(f"need 0 < omega_min < omega_max, got {wmin:g}, {wmax:g} rad/s")
    if int(points) < 10:
        raise StudyError(f"points must be >= 10, got {points}")
    omega = np.unique(np.concatenate([np.geomspace(wmin, wmax, int(points)),
                                      _pole_grid([flex.system, rig.system], wmin, wmax)]))
    kw = dict(input=input, wheelbase_m=flex.wheelbase, speed_mps=speed)
    acc = _accel_output(flex)
    outs = ["bounce", "pitch", "deflection_mid", acc]
    results = {"flexible": analysis.frf(flex, omega, **kw), "rigid": analysis.frf(rig, omega, **kw)}
    if paper:
        results["paper_per_mode"] = analysis.paper_per_mode_frf(flexible_counterpart(params), omega,
                                                                int(paper_modes), **kw)
        prig = analysis.paper_rigid_model(params)
        results["paper_rigid"] = analysis.frf(prig, omega, **kw)
    labels = _model_labels(params, int(paper_modes))
    cols: dict[str, np.ndarray] = {"omega_rad_s": omega, "f_hz": omega / (2 * np.pi)}
    summary: dict[str, Any] = {"input": input, "speed_mps": speed,
                               "natural_frequencies_rad_s": [float(w) for w in w_nat]}
    for key, r in results.items():
        for o in outs:
            if o not in r.output_names:
                continue
            H = r[o]
            cols[f"{key}_{o}_mag"] = np.abs(H)
            cols[f"{key}_{o}_phase_rad"] = np.angle(H)
        # peak of the bounce FRF and its static (lowest-frequency) gain
        hb = np.abs(r["bounce"])
        summary[f"{key}_bounce_peak"] = float(hb.max())
        summary[f"{key}_bounce_peak_omega_rad_s"] = float(omega[int(np.argmax(hb))])
        summary[f"{key}_bounce_gain_at_omega_min"] = float(hb[0])
    out = _out_dir(out_dir)
    paths = []
    if plot:
        plt = _plt()
        fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
        where = {"front": "front wheel", "rear": "rear wheel",
                 "both": ("both wheels in phase" if speed is None else
                          f"both wheels, rear delayed by L/V = {flex.wheelbase / speed:.3g} s (V = {speed:g} m/s)")}
        for ax, o in zip(axes.ravel(), outs):
            for key, r in results.items():
                mag = np.abs(r[o])
                if not np.any(mag > 1e-14 * max(1.0, float(np.abs(results['flexible'][o]).max()))):
                    continue   # e.g. the rigid model has no deflection
                ax.loglog(omega, mag, label=labels[key], **_STYLES[key])
            for w in w_nat:
                ax.axvline(w, color="0.75", lw=0.6, ls=":")
            title, unit = _FRF_LABELS.get(o, (o, ""))
            ax.set_title(f"|{title}|", fontsize=10)
            ax.set_ylabel(f"|H| ({unit})")
            ax.grid(True, which="both", alpha=0.25)
        for ax in axes[1]:
            ax.set_xlabel("angular frequency ω (rad/s)")
        axes[0, 0].legend(fontsize=7, loc="lower left")
        axes[1, 0].text(0.02, 0.02, "rigid model: no bending deflection", transform=axes[1, 0].transAxes,
                        fontsize=7, color="C3")
        fig.suptitle(f"Frequency response to a unit road displacement at the {where[input]}\n"
                     "direct H(jω); dotted lines: natural frequencies of the flexible model (cf. paper Fig. 8)",
                     fontsize=10)
        fig.tight_layout()
        paths.append(_save(fig, out / f"{name}.png"))
    paths.append(_write_csv(out / f"{name}.csv", cols))
    return Study(paths, summary)


# ---------------------------------------------------------------------------- time responses (Fig. 6-7)


_TIME_DEFAULTS = {
    # excitation: duration (s), speed (m/s), input
    "impulse": dict(duration=5.0, speed=None, input="front"),
    "sine": dict(duration=30.0, speed=1.0, input="both"),
    "bump": dict(duration=3.0, speed=10.0, input="both"),
    "iso8608": dict(duration=10.0, speed=20.0, input="both"),
}


def _road_input(excitation: str, t: np.ndarray, wheelbase: float, speed: float, *, amplitude, omega,
                road_class, seed, bump_height, bump_length) -> tuple[np.ndarray, dict[str, Any]]:
    from flexride_ros.solver.road import HalfSineBump, Iso8608Profile, SpatialSource, TimeSource, Sine

    info: dict[str, Any] = {"speed_mps": speed, "rear_delay_s": wheelbase / speed}
    if excitation == "sine":
        src = TimeSource(Sine(amplitude, 2 * np.pi / omega), rear_delay_s=wheelbase / speed)
        info.update(amplitude_m=amplitude, omega_rad_s=omega)
    elif excitation == "bump":
        src = SpatialSource(HalfSineBump(bump_height, bump_length, start=1.0), speed, wheelbase)
        info.update(bump_height_m=bump_height, bump_length_m=bump_length, bump_start_m=1.0)
    else:
        length = max(100.0, math.ceil(speed * t[-1] + wheelbase + 1.0))
        src = SpatialSource(Iso8608Profile(road_class, length=length, dx=0.05, seed=seed), speed, wheelbase)
        info.update(road_class=road_class, seed=seed, road_length_m=length)
    front, rear = src.sample(t)
    return np.column_stack([front, rear]), info


def fem_check(params, u: np.ndarray, dt: float, elements: int = 60):
    """Time response of the full FEM beam (same end springs/dampers): ``(names, y)``.

    Outputs ``bounce, pitch, deflection_mid`` (:func:`fem.fem_output_map`)."""
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.fem import fem_output_map, fem_system

    sysm = fem_system(params.vehicle, params.suspension, int(elements))
    outm = fem_output_map(params.vehicle, int(elements))
    res = simulate_batch(discretize((sysm, outm), dt), u)
    return tuple(res.names), np.asarray(res.outputs)


@dataclass(frozen=True, eq=False)
class _Run(NamedColumns):
    """One model's time response in a comparison: ``run["bounce"]`` is a column of ``y``."""

    names: tuple[str, ...]
    y: np.ndarray
    _values_field = "y"


def compare_study(params, excitation: str, out_dir, *, dt: float = 1e-3, duration: float | None = None,
                  speed: float | None = None, input: str | None = None, amplitude: float = 0.01,
                  omega: float = math.pi / 2, road_class: str = "C", seed: int = 1,
                  bump_height: float = 0.05, bump_length: float = 0.5, paper: bool = False,
                  paper_modes: int = PAPER_MODES, fem_elements: int = 0, plot: bool = True,
                  name: str | None = None) -> Study:
    """Time responses, rigid vs flexible (cf. the paper's Fig. 6-7).

    Excitations (defaults in brackets):

    * ``impulse``: exact response to a unit road impulse (1 m s) [under the front wheel],
      :func:`analysis.impulse_response` [5 s] (the paper's Fig. 6). ``input`` front, rear or
      both (rear delayed by wheelbase / ``speed``).
    * ``sine``: ``amplitude`` [0.01 m] sine of ``omega`` [pi/2 = 1.57 rad/s] starting at
      t = 0, rear delayed by wheelbase / ``speed`` [1 m/s] [30 s] (the paper's Fig. 7). The
      steady-state amplitudes (least-squares fit over the last 4 periods) go in the summary.
    * ``bump``: half-sine bump [0.05 m high, 0.5 m long, 1 m ahead of the front wheel] at
      ``speed`` [10 m/s] [3 s]; peaks in the summary.
    * ``iso8608``: ISO 8608 road [class C, seed 1, dx 0.05 m] at [20 m/s] [10 s]; the
      ISO 2631-1 comfort metrics (Wk of the body acceleration, We of the pitch acceleration;
      first 1 s discarded) in the summary.

    Models: flexible (coupled), rigid; with ``paper=True`` also the paper's per-mode sum
    and Table 3 rigid (labelled as errors); with ``fem_elements > 0`` also the FEM beam and
    the relative L2 differences of bounce, pitch and mid-span deflection to it.
    Writes ``<name>.png`` and ``<name>.csv`` (``time``, ``road_front``, ``road_rear``,
    ``<model>_<output>``); default name ``compare_<excitation>``.
    """
    from flexride_ros.solver import analysis
    from flexride_ros.solver.comfort import comfort_metrics
    from flexride_ros.solver.model import build_model

    if excitation not in EXCITATIONS:
        raise StudyError(f"--excitation must be one of {', '.join(EXCITATIONS)}, got {excitation!r}")
    d = _TIME_DEFAULTS[excitation]
    T = float(d["duration"] if duration is None else duration)
    V = d["speed"] if speed is None else float(speed)
    inp = d["input"] if input is None else input
    if not (dt > 0 and math.isfinite(dt)):
        raise StudyError(f"--dt must be > 0 s, got {dt:g}")
    if not (T > dt and math.isfinite(T)):
        raise StudyError(f"--duration must be > dt, got {T:g} s")
    if V is not None and not (V > 0 and math.isfinite(V)):
        raise StudyError(f"--speed must be > 0 m/s, got {V:g}")
    if inp not in ("front", "rear", "both"):
        raise StudyError(f"--input must be front, rear or both, got {inp!r}")
    if excitation != "impulse" and inp != "both":
        raise StudyError(f"--input applies to the impulse only; a road ({excitation}) reaches both wheels")
    if excitation == "sine" and not (omega > 0 and amplitude != 0):
        raise StudyError("the sine needs --omega > 0 and a nonzero --amplitude")
    pflex = flexible_counterpart(params)
    flex = build_model(pflex)
    rig = build_model(rigid_counterpart(params))
    L = flex.wheelbase
    acc = _accel_output(flex)
    outs = ["bounce", "pitch", "deflection_mid", acc, "pitch_acceleration"]
    labels = _model_labels(params, int(paper_modes))
    keys = ["flexible", "rigid"] + (["paper_per_mode", "paper_rigid"] if paper else [])
    if fem_elements:
        keys.append("fem")
    ys: dict[str, _Run] = {}
    summary: dict[str, Any] = {"excitation": excitation, "duration_s": T, "dt_s": dt}
    N = int(round(T / dt)) + 1
    t = np.arange(N) * dt
    u = None
    with _progress(len(keys), f"compare {excitation}") as bar:
        if excitation == "impulse":
            kw = dict(input=inp, wheelbase_m=L, speed_mps=V)
            summary.update(input=inp, speed_mps=V)
            for key in keys:
                if key == "flexible":
                    r = analysis.impulse_response(flex, T, dt, **kw)
                    ys[key] = _Run(r.output_names, np.asarray(r.y))
                elif key == "rigid":
                    r = analysis.impulse_response(rig, T, dt, **kw)
                    ys[key] = _Run(r.output_names, np.asarray(r.y))
                elif key == "paper_per_mode":
                    acc_y = None
                    for sub, om in analysis.paper_per_mode_systems(pflex, int(paper_modes)):
                        r = analysis.impulse_response((sub, om), T, dt, **kw)
                        acc_y = np.asarray(r.y) if acc_y is None else acc_y + r.y
                    ys[key] = _Run(r.output_names, acc_y)
                elif key == "paper_rigid":
                    m = analysis.paper_rigid_model(params)
                    r = analysis.impulse_response(m, T, dt, **kw)
                    ys[key] = _Run(r.output_names, np.asarray(r.y))
                elif key == "fem":
                    from flexride_ros.solver.fem import fem_output_map, fem_system

                    sysm = fem_system(params.vehicle, params.suspension, int(fem_elements))
                    om = fem_output_map(params.vehicle, int(fem_elements))
                    r = analysis.impulse_response((sysm, om), T, dt, **kw)
                    ys[key] = _Run(r.output_names, np.asarray(r.y))
                bar.update()
            t = np.asarray(r.t)
        else:
            u, info = _road_input(excitation, t, L, V, amplitude=amplitude, omega=omega, road_class=road_class,
                                  seed=seed, bump_height=bump_height, bump_length=bump_length)
            summary.update(info)
            for key in keys:
                if key == "flexible":
                    names, _, y = _simulate(flex, u, dt)
                elif key == "rigid":
                    names, _, y = _simulate(rig, u, dt)
                elif key == "paper_per_mode":
                    r = analysis.paper_per_mode_response(pflex, u, dt, int(paper_modes))
                    names, y = r.output_names, np.asarray(r.y)
                elif key == "paper_rigid":
                    names, _, y = _simulate(analysis.paper_rigid_model(params), u, dt)
                else:
                    names, y = fem_check(params, u, dt, int(fem_elements))
                ys[key] = _Run(tuple(names), y)
                bar.update()

    def col(key: str, o: str) -> np.ndarray | None:
        run = ys[key]
        return run[o] if o in run else None

    # ---- key numbers
    for key in keys:
        for o in outs:
            c = col(key, o)
            if c is not None:
                summary[f"{key}_{o}_peak"] = float(np.max(np.abs(c)))
    if excitation == "impulse":
        late = t >= SETTLE_S
        for key in keys:
            for o in ("bounce", "pitch"):
                c = col(key, o)
                if c is not None:
                    summary[f"{key}_{o}_at_0plus"] = float(c[0])
                    summary[f"{key}_{o}_peak_settled"] = float(np.max(np.abs(c[late])))
    if excitation == "sine":
        n_per = 4
        sel = t >= t[-1] - n_per * 2 * np.pi / omega - 1e-12
        if t[-1] - n_per * 2 * np.pi / omega < L / V:
            raise StudyError("the sine run is too short for a steady state after the rear delay")
        for key in keys:
            run = ys[key]
            amp, _ph, _off, _res = analysis.fit_sinusoid(t[sel], run.y[sel], omega)
            for o in ("bounce", "pitch", "deflection_mid"):
                if o in run:
                    summary[f"{key}_{o}_amplitude"] = float(amp[run.index(o)])
    if excitation == "iso8608":
        fs = 1.0 / dt
        for key in ("flexible", "rigid", "paper_rigid", "paper_per_mode"):
            if key not in ys:
                continue
            for o, wname in ((acc, "Wk"), ("pitch_acceleration", "We")):
                c = col(key, o)
                if c is None:
                    continue
                summary["comfort_discard_s"] = min(1.0, 0.2 * T)
                m = comfort_metrics(c, fs, wname, discard_s=summary["comfort_discard_s"])
                for k, val in m.as_dict().items():
                    summary[f"{key}_{o}_{wname}_{k}"] = float(val)
    if "fem" in ys:
        for o in ("bounce", "pitch", "deflection_mid"):
            ref, c = col("fem", o), col("flexible", o)
            summary[f"flexible_vs_fem_{o}_rel_l2"] = float(np.linalg.norm(c - ref) / np.linalg.norm(ref))

    # ---- files
    out = _out_dir(out_dir)
    name = name or f"compare_{excitation}"
    cols: dict[str, np.ndarray] = {"time": t}
    if u is not None:
        cols["road_front"], cols["road_rear"] = u[:, 0], u[:, 1]
    for key in keys:
        for o in outs:
            c = col(key, o)
            if c is not None:
                cols[f"{key}_{o}"] = c
    paths = []
    if plot:
        shown = outs[:3] if excitation == "impulse" else outs[:4]
        paths.append(_plot_time(t, u, col, keys, labels, shown, excitation, summary, out / f"{name}.png"))
    paths.append(_write_csv(out / f"{name}.csv", cols))
    return Study(paths, summary)


def _plot_time(t, u, col, keys, labels, outs, excitation, summary, path: Path) -> Path:
    plt = _plt()
    impulse = excitation == "impulse"
    panels = list(outs) + ([] if u is None else ["road"])
    nrow = (len(panels) + 1) // 2
    fig, axes = plt.subplots(nrow, 2, figsize=(11, 3.1 * nrow + 0.8), sharex=True)
    axes = axes.ravel()
    scale = {"bounce": (1e3, "mm"), "pitch": (1e3, "mrad"), "deflection_mid": (1e3, "mm"),
             "accel_cg": (1.0, "m/s²"), "accel_seat_0": (1.0, "m/s²")}
    if impulse:
        scale = {"bounce": (1.0, "m per m·s of road impulse = 1/s"),
                 "pitch": (1.0, "rad per m·s = rad/(m s)"),
                 "deflection_mid": (1.0, "m per m·s = 1/s"),
                 "accel_cg": (1.0, "(m/s²) per m·s, regular part"),
                 "accel_seat_0": (1.0, "(m/s²) per m·s, regular part")}
    titles = {"bounce": "CG bounce", "pitch": "pitch (positive nose-down, REP 103)",
              "deflection_mid": "mid-span bending deflection v(L/2)",
              "accel_cg": "CG vertical acceleration (incl. bending)",
              "accel_seat_0": "seat 0 vertical acceleration (incl. bending)"}
    for ax, o in zip(axes, panels):
        if o == "road":
            ax.plot(t, u[:, 0] * 1e3, color="0.3", lw=1.0, label="front")
            ax.plot(t, u[:, 1] * 1e3, color="0.6", lw=1.0, ls="--", label="rear (delayed by L/V)")
            ax.set_title("road input", fontsize=10)
            ax.set_ylabel("road elevation (mm)")
            ax.legend(fontsize=7)
        else:
            k, unit = scale.get(o, (1.0, ""))
            for key in keys:
                c = col(key, o)
                if c is None or (key in ("rigid", "paper_rigid") and o == "deflection_mid"):
                    continue
                ax.plot(t, c * k, label=labels[key], **_STYLES[key])
            ax.set_title(titles.get(o, o), fontsize=10)
            ax.set_ylabel(f"{o} ({unit})" if not impulse else unit, fontsize=8 if impulse else 10)
            if impulse and o in ("bounce", "pitch"):
                # A road Dirac through a damper makes q' jump at t = 0+ and excites every bending
                # mode (the jump grows with the modes kept); scale the axis on the settled response.
                late = t >= SETTLE_S
                lim = 0.0
                for key in keys:
                    c = col(key, o)
                    if c is not None:
                        lim = max(lim, float(np.max(np.abs(c[late]))))
                        if key in ("rigid", "paper_rigid", "flexible"):
                            lim = max(lim, float(np.max(np.abs(c[1:]))))
                if lim > 0:
                    ax.set_ylim(-1.3 * lim, 1.3 * lim)
                    off = ", ".join(f"{key} {col(key, o)[0]:.3g}" for key in keys
                                    if col(key, o) is not None and abs(col(key, o)[0]) > 1.3 * lim)
                    if off:
                        ax.text(0.98, 0.03, f"off scale at t = 0+: {off}", transform=ax.transAxes,
                                ha="right", fontsize=7, color="0.3")
        ax.grid(alpha=0.3)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for ax in axes[max(len(panels) - 2, 0):len(panels)]:
        ax.set_xlabel("time (s)")
        ax.tick_params(labelbottom=True)
    axes[0].legend(fontsize=7, loc="best")
    what = {"impulse": f"unit road impulse at the {summary.get('input')} wheel(s) (cf. paper Fig. 6)",
            "sine": (f"road sine {summary.get('amplitude_m', 0) * 1e3:g} mm at {summary.get('omega_rad_s', 0):.3g} rad/s, "
                     f"rear delayed by {summary.get('rear_delay_s', 0):.3g} s (cf. paper Fig. 7)"),
            "bump": (f"half-sine bump {summary.get('bump_height_m', 0) * 1e3:g} mm x {summary.get('bump_length_m', 0):g} m "
                     f"at {summary.get('speed_mps')} m/s"),
            "iso8608": (f"ISO 8608 class {summary.get('road_class')} road (seed {summary.get('seed')}) "
                        f"at {summary.get('speed_mps')} m/s")}[excitation]
    fig.suptitle(f"Time response, rigid vs flexible: {what}", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
