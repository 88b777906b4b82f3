"""Ride studies with figures and data files: roads, comfort, mode shapes and FRFs.

Every study writes a Matplotlib PNG (Agg backend, no display) and a CSV of the plotted data
to an output folder and returns a :class:`Study` (the written paths plus a dict of the key
numbers). The time responses are :mod:`flexride_ros.studies.compare`'s, the shared pieces
(:class:`Study`, the models compared) :mod:`flexride_ros.studies.support`'s. The CLI front
end is :mod:`flexride_ros.cli.studies`; the report page that puts the studies together is
:mod:`flexride_ros.studies.report`.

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

from flexride_ros.solver.road import Iso8608Profile, RoadConfigError, SpatialSource
from flexride_ros.solver.roadio import RoadFileError, read_table
from flexride_ros.studies.figures import frf_figure
from flexride_ros.studies.support import (
    PAPER_MODES,
    Study,
    StudyError,
    accel_output,
    flexible_counterpart,
    frf_top_hz,
    model_labels,
    out_dir_path,
    paper_method_quietly,
    pyplot,
    rigid_counterpart,
    save_figure,
    vehicle_name,
    write_csv,
)

__all__ = [
    "road_columns",
    "write_road",
    "read_uniform_signal",
    "uniform_rate_hz",
    "plot_modes",
    "frf_study",
    "frf_out_paths",
]


# ---------------------------------------------------------------------------- road


def road_columns(
    road_class: str = "C",
    length: float = 1000.0,
    dx: float = 0.05,
    seed: int = 1,
    *,
    speed: float | None = None,
    rate: float | None = None,
    wheelbase: float | None = None,
    duration: float | None = None,
    n_min: float = 0.01,
    n_max: float | None = None,
) -> dict[str, np.ndarray]:
    """A seeded ISO 8608 road (:class:`road.Iso8608Profile`) as named columns.

    Without ``speed``: ``{"x": m, "z": m}``, the profile samples ``x = j dx``
    (``j = 0 .. length/dx - 1``; the road is periodic with period ``length``).
    With ``speed`` (m/s) and ``rate`` (Hz): ``{"time": s, "front": m, "rear": m}`` with
    ``front(t) = z(V t)`` and ``rear(t) = front(t - wheelbase / V)`` (exact: the road is
    periodic, so for ``t < wheelbase / V`` the rear sits on the wrapped road), sampled at
    ``t_k = k / rate`` for ``duration`` s (default ``length / speed``).
    ``n_max`` defaults to ``min(10, 1 / (2 dx))`` cycles/m.
    """
    try:
        if not (dx > 0 and math.isfinite(dx)):
            raise StudyError(f"--dx must be > 0 m, got {dx:g}")
        nmax = min(10.0, 0.5 / dx) if n_max is None else float(n_max)
        profile = Iso8608Profile(
            road_class=road_class,
            length=float(length),
            dx=float(dx),
            n_min=float(n_min),
            n_max=nmax,
            seed=int(seed),
        )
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
        front, rear = SpatialSource(
            profile, speed_mps=float(speed), wheelbase_m=float(wheelbase)
        ).sample(t)
        return {"time": t, "front": np.asarray(front), "rear": np.asarray(rear)}
    except RoadConfigError as exc:
        raise StudyError(str(exc)) from None


def write_road(
    out: str | os.PathLike, replace: bool = False, **kwargs
) -> tuple[Path, dict[str, np.ndarray]]:
    """:func:`road_columns` written to ``out`` (.csv or .npz; an existing file is refused
    unless ``replace``); returns ``(path, columns)``."""
    cols = road_columns(**kwargs)
    path = Path(out)
    try:
        write_csv(path, cols, replace)
    except ValueError as exc:
        raise StudyError(str(exc)) from None
    return path, cols


# ---------------------------------------------------------------------------- comfort


def read_uniform_signal(
    path: str | os.PathLike, column: str, *, rel_tol: float = 1e-6
) -> tuple[float, np.ndarray, np.ndarray]:
    """Read ``time`` and ``column`` from a .csv/.npz table; returns ``(fs_hz, time, values)``.

    The sampling must be uniform: every step within ``rel_tol`` (relative) of the mean step,
    else :class:`StudyError` (resample the file first, e.g. with ``flexride simulate``).
    Column names are matched case-insensitively.
    """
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
    return uniform_rate_hz(path, t, y, column, rel_tol=rel_tol), t, y


def uniform_rate_hz(
    path,
    t: np.ndarray,
    y: np.ndarray,
    column: str,
    *,
    rel_tol: float = 1e-6,
    abs_tol_s: float = 0.0,
) -> float:
    """The sample rate (Hz) of a signal ``y`` sampled at times ``t`` (s), after checking that
    ``t`` is strictly increasing and uniform (every step within ``rel_tol * mean + abs_tol_s`` of
    the mean step) and ``y`` finite; else :class:`StudyError` naming ``path`` and the row."""
    if t.size < 2:
        raise StudyError(f"{path}: needs at least 2 samples, has {t.size}")
    d = np.diff(t)
    if np.any(~np.isfinite(d)) or np.any(d <= 0):
        k = int(np.flatnonzero(~(d > 0))[0]) + 1
        raise StudyError(f"{path}: time must be strictly increasing (row {k})")
    mean = (t[-1] - t[0]) / (t.size - 1)
    dev = np.abs(d - mean)
    if np.max(dev) > rel_tol * mean + abs_tol_s:
        k = int(np.argmax(dev)) + 1
        raise StudyError(
            f"{path}: time is not uniformly sampled "
            f"(step {d[k - 1]:.9g} s at row {k}, mean {mean:.9g} s); "
            "comfort metrics need uniform sampling: resample the signal first"
        )
    if np.any(~np.isfinite(y)):
        raise StudyError(f"{path}: column {column!r} holds non-finite values")
    return 1.0 / mean


# ---------------------------------------------------------------------------- mode shapes (Fig. 5)


def plot_modes(
    params, out_dir, count: int = 6, elements: int = 400, replace: bool = False
) -> list[Path]:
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
    fig, (ax, axd) = plt.subplots(
        2,
        1,
        figsize=(9, 9.0),
        sharex=True,
        layout="constrained",
        gridspec_kw={"height_ratios": [3, 1.2]},
    )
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
        ax.plot(
            x,
            Wa,
            color=c,
            lw=1.8,
            label=f"mode {i + 1} ({kind}): {md.omega:.4f} rad/s = {md.omega / (2 * np.pi):.4g} Hz "
            f"(FEM {w_fem[i]:.4f})",
        )
        ax.plot(x[::16], Wf[::16], "o", color=c, ms=4, mfc="none")
        axd.plot(x, Wf - Wa, color=c, lw=1.2, label=f"mode {i + 1}")
        max_diff = max(max_diff, float(np.max(np.abs(Wf - Wa))))
    ax.plot([], [], "k-", label="analytical (characteristic determinant)")
    ax.plot([], [], "ko", mfc="none", label=f"FEM ({elements} Hermite elements)")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_ylabel("shape function W(x) (dimensionless, mean W² = 1)")
    ax.set_title(f"Mode shapes W(x) of the beam on end springs (cf. paper Fig. 5), L = {L:g} m")
    fig.legend(
        *ax.get_legend_handles_labels(),
        loc="outside lower center",
        ncol=2,
        fontsize=7.5,
        frameon=False,
    )
    ax.grid(alpha=0.3)
    axd.set_xlabel("position along the beam x from the front end (m)")
    axd.set_ylabel("W_FEM − W_analytical (–)")
    axd.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axd.grid(alpha=0.3)
    return [
        save_figure(fig, out / "modes.png", replace, what="--plot"),
        write_csv(out / "modes.csv", cols, replace, what="--plot"),
    ]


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
            wpk = wn * math.sqrt(max(1.0 - 2.0 * zeta**2, 0.0)) or lam.imag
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
#: points per period of the wheelbase comb of a two-wheel FRF (|H| oscillates with period
#: 2 pi / tau in omega) on the grid up to where the figure can show the comb
COMB_POINTS_PER_PERIOD = 12
#: the figure draws a two-wheel |H| itself where one comb period spans at least this many
#: pixels of a panel (about 600 px over the frequency range), above it the bounds over the delay
COMB_MIN_PIXELS = 6.0
PANEL_WIDTH_PX = 600.0
_FRF_CHUNK = 4096  # frequencies per batched solve (bounds the (n_w, n, n) work arrays)


def _frf_chunked(evaluate, omega: np.ndarray) -> dict[str, np.ndarray]:
    """``evaluate(w) -> FrfResult`` over ``omega`` in chunks; ``{output: complex H}``."""
    parts = [evaluate(omega[i : i + _FRF_CHUNK]) for i in range(0, omega.size, _FRF_CHUNK)]
    return {o: np.concatenate([p[o] for p in parts]) for o in parts[0].output_names}


def comb_visible_limit(wmin: float, wmax: float, delay_s: float) -> float:
    """Highest angular frequency (rad/s) up to which one period ``2 pi / tau`` of the wheelbase
    comb spans :data:`COMB_MIN_PIXELS` on a log axis ``wmin..wmax`` :data:`PANEL_WIDTH_PX` wide."""
    decades = math.log10(wmax / wmin)
    return 2 * np.pi / delay_s * PANEL_WIDTH_PX / (COMB_MIN_PIXELS * math.log(10) * decades)


def frf_grid(
    wmin: float, wmax: float, points: int, *, systems: Sequence = (), delay_s: float = 0.0
) -> tuple[np.ndarray, float | None]:
    """The FRF grid (rad/s): ``points`` log-spaced frequencies, refined around every damped
    resonance of ``systems`` and, for a two-wheel input with a delay ``tau = delay_s``, a
    linear grid with :data:`COMB_POINTS_PER_PERIOD` points per comb period ``2 pi / tau``
    from ``wmin`` to 1.5 x :func:`comb_visible_limit`. Returns ``(omega, comb_limit)``: the
    comb is drawn up to ``comb_limit`` rad/s (None: no comb, or up to ``wmax``)."""
    omega = [np.geomspace(wmin, wmax, int(points)), _pole_grid(list(systems), wmin, wmax)]
    limit = None
    if delay_s > 0:
        step = 2 * np.pi / delay_s / COMB_POINTS_PER_PERIOD
        vis = comb_visible_limit(wmin, wmax, delay_s)
        omega.append(np.arange(wmin, min(wmax, 1.5 * vis), step))
        limit = None if vis >= wmax else float(vis)
    return np.unique(np.concatenate(omega)), limit


#: frf's grid defaults (the CLI options default to None so that --frequencies-hz can refuse them)
FRF_OMEGA_MIN_RAD_S = 1.0
FRF_POINTS = 1500


def frf_out_paths(out: str | os.PathLike) -> tuple[Path, Path]:
    """``(csv, png)`` of ``frf --out``: a path ending in ``.csv`` that is not an existing folder
    names the CSV (the PNG beside it, same stem); anything else is a folder holding
    ``frf.csv`` and ``frf.png``."""
    p = Path(out)
    if p.suffix.lower() == ".csv" and not p.is_dir():
        return p, p.with_suffix(".png")
    return p / "frf.csv", p / "frf.png"


def _frf_omega(frequencies_hz, omega_min, omega_max, points, w_nat, systems, tau):
    """``(omega, f_hz, comb_limit)``: the given frequencies, else :func:`frf_grid`."""
    comb_limit = None
    if frequencies_hz is not None:
        f_given = np.asarray(frequencies_hz, dtype=float).ravel()
        if f_given.size == 0 or not np.all(np.isfinite(f_given) & (f_given > 0)):
            raise StudyError("--frequencies-hz: every frequency must be a finite number > 0 Hz")
        return 2 * np.pi * f_given, f_given, comb_limit
    wmax = (
        float(omega_max)
        if omega_max is not None
        else 2 * np.pi * frf_top_hz(np.asarray(w_nat) / (2 * np.pi))
    )
    wmin = float(omega_min)
    if not (0 < wmin < wmax):
        raise StudyError(f"need 0 < omega_min < omega_max, got {wmin:g}, {wmax:g} rad/s")
    if int(points) < 2:
        raise StudyError(f"points must be >= 2, got {points}")
    omega, comb_limit = frf_grid(wmin, wmax, int(points), systems=systems, delay_s=tau)
    return omega, omega / (2 * np.pi), comb_limit


def _frf_evaluate(evaluators, omega: np.ndarray, input: str, tau: float):
    """``(results, bounds)``: H of each model on ``omega`` (``{model: {output: H}}``) and, for
    ``both``, the bounds of |H| over the delay."""
    bounds: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    try:
        if input == "both":
            # H = H_front + H_rear exp(-j w tau) (analysis.frf's formula), from the two
            # single-wheel responses, which also give the bounds of |H| over the delay
            delay = np.exp(-1j * omega * tau)
            results = {}
            for key, ev in evaluators.items():
                hf = _frf_chunked(lambda w, e=ev: e(w, "front"), omega)
                hr = _frf_chunked(lambda w, e=ev: e(w, "rear"), omega)
                results[key] = {o: hf[o] + hr[o] * delay for o in hf}
                bounds[key] = {
                    o: (np.abs(np.abs(hf[o]) - np.abs(hr[o])), np.abs(hf[o]) + np.abs(hr[o]))
                    for o in hf
                }
        else:
            results = {
                key: _frf_chunked(lambda w, e=ev: e(w, input), omega)
                for key, ev in evaluators.items()
            }
    except np.linalg.LinAlgError:
        raise StudyError(
            "a frequency asked for is at an undamped resonance of the model (the "
            "dynamic stiffness is singular there): move it or add damping"
        ) from None
    return results, bounds


def _frf_plot(
    f_given,
    omega,
    results,
    bounds,
    outs,
    labels,
    w_nat,
    *,
    input,
    tau,
    speed,
    axis,
    comb_limit,
    given: bool,
    vehicle: str,
):
    """The FRF figure (:func:`figures.frf_figure`) of the results, in ascending frequency."""
    order = np.argsort(omega, kind="stable")
    where = {
        "front": "under the front wheel only",
        "rear": "under the rear wheel only",
        "both": (
            "under both wheels in phase (no wheelbase delay)"
            if not tau
            else f"under both wheels, the rear delayed by L/V = {tau:.3g} s (V = {speed:g} m/s)"
        ),
    }
    title = (
        f"Frequency response to a unit road displacement {where[input]}\n{vehicle}; "
        "H(jω) = (K − ω²M + jωC)⁻¹(K_in + jωC_in) evaluated directly (cf. paper Fig. 8)"
    )

    def sel(d):
        return {o: d[o][order] for o in outs if o in d}

    return frf_figure(
        f_given[order],
        {k: sel(h) for k, h in results.items()},
        outs,
        labels,
        w_nat / (2 * np.pi),
        title=title,
        output_titles=_FRF_LABELS,
        axis=axis,
        bounds=(
            {
                k: {o: (b[o][0][order], b[o][1][order]) for o in outs if o in b}
                for k, b in bounds.items()
            }
            if tau and not given
            else None
        ),
        comb_to_hz=None if comb_limit is None else comb_limit / (2 * np.pi),
    )


def _frf_evaluators(params, flex, rig, paper: bool, paper_modes: int) -> dict:
    """``{model: evaluate(omega, input)}`` of :func:`frf_study`: the coupled flexible and rigid
    models, and with ``paper`` the paper's per-mode sum and its Table 3 rigid inertia."""
    from flexride_ros.solver import analysis

    evaluators = {
        "flexible": lambda w, i: analysis.frf(flex, w, input=i),
        "rigid": lambda w, i: analysis.frf(rig, w, input=i),
    }
    if paper:
        pflex, prig = flexible_counterpart(params), analysis.paper_rigid_model(params)
        evaluators["paper_per_mode"] = lambda w, i: paper_method_quietly(
            analysis.paper_per_mode_frf, pflex, w, int(paper_modes), input=i
        )
        evaluators["paper_rigid"] = lambda w, i: analysis.frf(prig, w, input=i)
    return evaluators


def _frf_table(
    results, bounds, outs, omega, f_given, tau: float, cols: dict, summary: dict
) -> None:
    """Fill the CSV columns (magnitude, phase, and with a delay the bounds) and the bounce peaks
    of the summary, model by model."""
    for key, r in results.items():
        for o in outs:
            if o in r:
                cols[f"{key}_{o}_mag"] = np.abs(r[o])
                cols[f"{key}_{o}_phase_rad"] = np.angle(r[o])
                if tau and key in bounds:
                    cols[f"{key}_{o}_min_mag"], cols[f"{key}_{o}_max_mag"] = bounds[key][o]
        hb = np.abs(r["bounce"])
        k = int(np.argmax(hb))
        summary[f"{key}_bounce_peak"] = float(hb.max())
        summary[f"{key}_bounce_peak_omega_rad_s"] = float(omega[k])
        summary[f"{key}_bounce_peak_hz"] = float(f_given[k])
        summary[f"{key}_bounce_gain_at_omega_min"] = float(hb[int(np.argmin(omega))])


def frf_study(
    params,
    out_dir,
    *,
    omega_min: float = FRF_OMEGA_MIN_RAD_S,
    omega_max: float | None = None,
    points: int = FRF_POINTS,
    frequencies_hz: Sequence[float] | None = None,
    input: str = "front",
    speed: float | None = None,
    paper: bool = False,
    paper_modes: int = PAPER_MODES,
    plot: bool = True,
    name: str = "frf",
    axis: str = "hz",
    keep_figures: bool = False,
    replace: bool = False,
) -> Study:
    """FRFs of bounce, pitch, mid-span deflection and body acceleration, rigid vs flexible.

    Computed directly from ``H(jw) = (K - w^2 M + j w C)^-1 (K_in + j w C_in)``
    (:func:`analysis.frf`, model.md §8.4). Frequencies: exactly ``frequencies_hz`` (Hz, in the
    order given, nothing added) when given; else :func:`frf_grid` from ``omega_min`` to
    ``omega_max`` rad/s (default :func:`support.frf_top_hz` of the flexible model's natural
    frequencies: 1.5x the highest mode in the ride band, 0-80 Hz, or the first one above it).
    ``input``: ``front`` (default: a unit road displacement under the front wheel only),
    ``rear``, or ``both`` (rear = front delayed by wheelbase / ``speed``; in phase without
    ``speed``). ``paper=True`` overlays the paper's per-mode sum and its Table 3 rigid inertia,
    labelled as errors. The body acceleration is the first seat (``output.seats``) if any, else
    the CG. ``params.model.flexible_modes`` / ``basis`` set the flexible model.

    Writes ``<name>.csv``: ``frequency_hz``, ``omega_rad_s`` and for each model and output
    ``<model>_<output>_mag`` (output unit per m of road) and ``_phase_rad`` (``np.angle``); for
    ``both`` with a delay also ``<model>_<output>_min_mag`` / ``_max_mag``, the bounds
    ``||H_f| - |H_r||`` and ``|H_f| + |H_r|`` between which ``|H|`` oscillates with the delay.
    With ``plot``, ``<name>.png`` (:func:`figures.frf_figure`: magnitude over phase, Hz axis, or
    rad/s with ``axis="rad_s"``; a two-wheel |H| is drawn itself where the figure can show its
    comb, above that as its bounds). ``keep_figures`` puts the open Figure in
    ``Study.figures["frf"]``. An existing output file is refused unless ``replace``.
    """
    from flexride_ros.solver import analysis
    from flexride_ros.solver.model import build_model

    if input not in ("front", "rear", "both"):
        raise StudyError(f"--input must be front, rear or both, got {input!r}")
    if axis not in ("hz", "rad_s"):
        raise StudyError(f"axis must be hz or rad_s, got {axis!r}")
    flex = build_model(flexible_counterpart(params))
    rig = build_model(rigid_counterpart(params))
    w_nat = np.asarray(analysis.natural_frequencies(flex), dtype=float)
    tau = flex.wheelbase / speed if (input == "both" and speed) else 0.0
    omega, f_given, comb_limit = _frf_omega(
        frequencies_hz, omega_min, omega_max, points, w_nat, [flex.system, rig.system], tau
    )
    acc = accel_output(flex)
    outs = ["bounce", "pitch", "deflection_mid", acc]
    evaluators = _frf_evaluators(params, flex, rig, paper, paper_modes)
    results, bounds = _frf_evaluate(evaluators, omega, input, tau)
    labels = model_labels(params, int(paper_modes))
    cols: dict[str, np.ndarray] = {"frequency_hz": f_given, "omega_rad_s": omega}
    summary: dict[str, Any] = {
        "input": input,
        "speed_mps": speed,
        "rear_delay_s": tau,
        "natural_frequencies_rad_s": [float(w) for w in w_nat],
        "natural_frequencies_hz": [float(w / (2 * np.pi)) for w in w_nat],
        "points": int(omega.size),
        "comb_drawn_to_rad_s": comb_limit,
    }
    _frf_table(results, bounds, outs, omega, f_given, tau, cols, summary)
    out = out_dir_path(out_dir)
    paths, figs = [], {}
    if plot:
        fig = _frf_plot(
            f_given,
            omega,
            results,
            bounds,
            outs,
            labels,
            w_nat,
            input=input,
            tau=tau,
            speed=speed,
            axis=axis,
            comb_limit=comb_limit,
            given=frequencies_hz is not None,
            vehicle=vehicle_name(params),
        )
        if keep_figures:
            figs["frf"] = fig
        paths.append(save_figure(fig, out / f"{name}.png", replace, close=not keep_figures))
    paths.append(write_csv(out / f"{name}.csv", cols, replace))
    return Study(paths, summary, figs)
