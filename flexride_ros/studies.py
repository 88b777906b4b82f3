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

import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from flexride_ros.compare_study import compare_study, fem_check  # noqa: F401 (re-exported)
from flexride_ros.study_support import (EXCITATIONS, PAPER_MODES, SETTLE_S, STYLES, Study,  # noqa: F401 (report.py)
                                        StudyError, accel_output, flexible_counterpart, model_labels,
                                        out_dir_path, pyplot, rigid_counterpart, save_figure, write_csv)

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
        write_csv(path, cols)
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
    out = out_dir_path(out_dir)
    v, s = params.vehicle, params.suspension
    L = float(v.length)
    x = np.linspace(0.0, L, 401)
    modes = mode_shapes(v, s, count)
    w_fem, Phi = fem_modes(v, s, elements, count)
    H = hermite_matrix(L, elements, x)
    cols: dict[str, np.ndarray] = {"x": x}
    plt = pyplot()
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
    return [save_figure(fig, out / "modes.png"), write_csv(out / "modes.csv", cols)]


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
    acc = accel_output(flex)
    outs = ["bounce", "pitch", "deflection_mid", acc]
    results = {"flexible": analysis.frf(flex, omega, **kw), "rigid": analysis.frf(rig, omega, **kw)}
    if paper:
        results["paper_per_mode"] = analysis.paper_per_mode_frf(flexible_counterpart(params), omega,
                                                                int(paper_modes), **kw)
        prig = analysis.paper_rigid_model(params)
        results["paper_rigid"] = analysis.frf(prig, omega, **kw)
    labels = model_labels(params, int(paper_modes))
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
    out = out_dir_path(out_dir)
    paths = []
    if plot:
        plt = pyplot()
        fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
        where = {"front": "front wheel", "rear": "rear wheel",
                 "both": ("both wheels in phase" if speed is None else
                          f"both wheels, rear delayed by L/V = {flex.wheelbase / speed:.3g} s (V = {speed:g} m/s)")}
        for ax, o in zip(axes.ravel(), outs):
            for key, r in results.items():
                mag = np.abs(r[o])
                if not np.any(mag > 1e-14 * max(1.0, float(np.abs(results['flexible'][o]).max()))):
                    continue   # e.g. the rigid model has no deflection
                ax.loglog(omega, mag, label=labels[key], **STYLES[key])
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
        paths.append(save_figure(fig, out / f"{name}.png"))
    paths.append(write_csv(out / f"{name}.csv", cols))
    return Study(paths, summary)
