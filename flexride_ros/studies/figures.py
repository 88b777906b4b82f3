"""Figures of the ride studies (Matplotlib, Agg, no display): FRF magnitude and phase, time
responses with the paper's method on panels of its own, Welch PSDs of accelerations with the
ISO 2631-1 band marked.

Each ``*_figure`` function draws data it is given (the same arrays the studies write to CSV)
and returns the Figure; the caller saves it (:func:`support.save_figure`). Every curve
is a ``Line2D`` whose ``gid`` is ``"<model>"`` (``"<model>:front"`` / ``":rear"`` for the
single-wheel parts of a two-wheel FRF) on axes whose ``label`` is ``"<kind>:<output>"``
(``mag``, ``phase``, ``time``, ``paper``, ``psd``, ``weighting``), so that tests read the plotted
data back.

Conventions: FRF phase in degrees, wrapped to (-180, 180] (``np.angle``) with the line broken
at each wrap; FRF frequency axis in Hz unless ``axis="rad_s"``; PSDs one-sided, in
(signal unit)^2 / Hz; legends sit outside the data area (below the panels).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from flexride_ros.solver.weighting import EVALUATION_BAND_HZ, weighting_response
from flexride_ros.studies.support import Envelope, pyplot

__all__ = [
    "STYLES",
    "NATURAL_FREQUENCY_COLOR",
    "wrapped_phase_deg",
    "welch_psd",
    "frf_figure",
    "time_figure",
    "psd_figure",
]

#: line styles: the FEM reference thick and light underneath, the coupled modal model thin and
#: dark on top (dashed where the FEM is drawn, so both stay visible), the rigid model a wide light
#: red under the flexible one, the paper's method dashed / dotted on panels of its own
STYLES: dict[str, dict[str, Any]] = {
    "fem": dict(color="0.68", lw=4.5, ls="-", zorder=1, solid_capstyle="butt"),
    "flexible": dict(color="#08306b", lw=1.0, ls="-", zorder=4),
    "rigid": dict(color="#f4a582", lw=3.2, ls="-", zorder=2, solid_capstyle="butt"),
    "paper_per_mode": dict(color="#1b7837", lw=1.3, ls="--", zorder=3),
    "paper_rigid": dict(color="#e08214", lw=1.8, ls=":", zorder=3),
}
NATURAL_FREQUENCY_COLOR = "#762a83"
PAPER_KEYS = ("paper_per_mode", "paper_rigid")
_PEAK_BAND_HZ = (4.0, 8.0)  # ISO 2631-1: Wk is largest (about 1) from about 4 to 8 Hz


def _style(key: str, *, dashed: bool = False) -> dict[str, Any]:
    st = dict(STYLES.get(key, dict(color="k", lw=1.0)))
    if dashed:
        st["ls"] = (0, (5, 2.5))
    return st


def wrapped_phase_deg(x: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x, phase)`` with ``phase = degrees(angle(H))`` and a NaN inserted between two points
    whose phase differs by more than 180 degrees (a wrap), so the line is broken there."""
    x = np.asarray(x, dtype=float)
    p = np.degrees(np.angle(H))
    jumps = np.flatnonzero(np.abs(np.diff(p)) > 180.0) + 1
    return np.insert(x, jumps, np.nan), np.insert(p, jumps, np.nan)


def welch_psd(
    x: np.ndarray, fs_hz: float, nperseg: int | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """One-sided Welch PSD of ``x`` (Hann window, 50 % overlap, each segment's mean removed).

    Segment length: ``nperseg`` samples when given (at most ``x.size``; e.g.
    :func:`support.psd_segment_samples`, from the lowest natural frequency); else the largest
    power of two giving at least 8 averaged segments, at most about 8 s (0.12 Hz resolution)
    and at least 16 samples. Returns ``(f_hz, psd, nperseg)``; ``sum(psd) * fs / nperseg`` is
    the mean over the segments of their window-weighted variance (Parseval).
    """
    import scipy.signal

    x = np.asarray(x, dtype=float)
    n = x.size
    if nperseg is not None:
        nper = int(min(max(int(nperseg), 16), n))
    else:
        nper = 2 ** int(np.floor(np.log2(max(2 * n / 9, 16))))
        nper = int(min(nper, 2 ** int(round(np.log2(8 * fs_hz))), n))
    f, p = scipy.signal.welch(
        x,
        fs=fs_hz,
        window="hann",
        nperseg=nper,
        noverlap=nper // 2,
        detrend="constant",
        scaling="density",
    )
    return f, p, nper


def _legend_below(fig, handles, labels, ncol: int = 2) -> None:
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)


def _collect_legend(axes) -> tuple[list, list]:
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    return handles, labels


# ------------------------------------------------------------------------------ FRF


def _natural_markers(ax, xn: np.ndarray, *, label: bool) -> None:
    """Purple carets on the top spine at the natural frequencies; with ``label``, their values
    above the axes (skipping a label that would overlap its left neighbour)."""
    if not xn.size:
        return
    tr = ax.get_xaxis_transform()
    ax.plot(
        xn,
        np.ones_like(xn),
        transform=tr,
        marker=7,
        ms=7,
        ls="none",
        color=NATURAL_FREQUENCY_COLOR,
        clip_on=False,
        zorder=6,
    )
    if not label:
        return
    lo, hi = (np.log10(v) for v in ax.get_xlim())
    last = -np.inf
    for v in xn:
        frac = (np.log10(v) - lo) / (hi - lo)
        if frac - last < 0.028:
            continue
        last = frac
        ax.annotate(
            f"{v:.3g}" if v < 100 else f"{v:.0f}",
            (v, 1.0),
            xycoords=tr,
            xytext=(0, 7),
            textcoords="offset points",
            rotation=90,
            ha="center",
            va="bottom",
            fontsize=7,
            color=NATURAL_FREQUENCY_COLOR,
        )


def _frf_legend(fig, all_axes: Sequence[Any], unit: str, xc: float | None) -> None:
    """The FRF figure's legend below the panels: the models, the natural frequency carets
    and, with a comb limit ``xc``, what is drawn right of it."""
    from matplotlib.lines import Line2D

    handles, labs = _collect_legend(all_axes)
    handles.append(Line2D([], [], marker=7, ms=7, ls="none", color=NATURAL_FREQUENCY_COLOR))
    labs.append(
        f"natural frequencies of the flexible model (undamped; values in {unit} above the "
        "top panels)"
    )
    if xc is not None:
        handles.append(Line2D([], [], color="0.35", lw=0.9, ls=(0, (2, 2))))
        labs.append(
            f"right of {xc:.3g} {unit} one comb period is under 6 px: each model drawn as "
            "its upper bound |H_f| + |H_r|"
        )
        from matplotlib.patches import Patch

        handles.append(Patch(color="0.5", alpha=0.16))
        labs.append(
            "grey: phase left out there (the wheelbase delay turns it faster than the "
            "plot can show)"
        )
    _legend_below(fig, handles, labs, ncol=2)


def _magnitude_range(
    curves: Mapping[str, Mapping[str, np.ndarray]], o: str
) -> tuple[float, float]:
    """The largest |H| of output ``o`` over the models, and the smallest one above 1e-14 of it."""
    peak = max((float(np.max(np.abs(h[o]))) for h in curves.values() if o in h), default=0.0)
    floor = min(
        (
            float(np.min(np.abs(h[o])[np.abs(h[o]) > 1e-14 * peak]))
            for h in curves.values()
            if o in h and np.any(np.abs(h[o]) > 1e-14 * peak)
        ),
        default=peak,
    )
    return peak, floor


def _style_frf_axes(axm, axp, o: str, output_titles, peak: float, floor: float) -> None:
    """Log scales, the magnitude range, labels, phase ticks and grids of one output's pair of
    axes."""
    name, yunit = output_titles.get(o, (o, ""))
    axm.set_xscale("log")
    axm.set_yscale("log")
    ymax = axm.get_ylim()[1]
    if peak > 0:  # the curves' own range (the band's deep notches may go below it)
        axm.set_ylim(max(0.5 * floor, ymax * 1e-9), ymax)
    axm.set_ylabel(f"|{name}| ({yunit})", fontsize=9)
    axp.set_ylabel("phase (°)")
    axp.set_ylim(-190, 190)
    axp.set_yticks([-180, -90, 0, 90, 180])
    for ax in (axm, axp):
        ax.grid(True, which="major", color="0.85", lw=0.6)
        ax.grid(True, which="minor", color="0.93", lw=0.4)
    axm.tick_params(labelbottom=False)


def frf_figure(
    freq_hz: np.ndarray,
    curves: Mapping[str, Mapping[str, np.ndarray]],
    outputs: Sequence[str],
    labels: Mapping[str, str],
    natural_hz: np.ndarray,
    *,
    title: str,
    output_titles: Mapping[str, tuple[str, str]],
    axis: str = "hz",
    bounds: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]] | None = None,
    comb_to_hz: float | None = None,
):
    """Magnitude (log-log) over phase (degrees) for each output, 2 outputs per row.

    ``curves[model][output]``: complex H on ``freq_hz`` (ascending). ``bounds`` (a two-wheel
    input with a wheelbase delay): ``(lo, hi) = (||H_f| - |H_r||, |H_f| + |H_r|)`` per model and
    output, between which ``|H|`` oscillates as the delay turns the rear phase. Above
    ``comb_to_hz`` (the comb is finer than the panel can show) each model's |H| is drawn as its
    upper bound ``hi`` (same style) and its phase is left out; the flexible model's band
    ``lo..hi`` is shaded over the whole range. ``axis``: ``"hz"`` or ``"rad_s"``.
    """
    plt = pyplot()
    scale = 1.0 if axis == "hz" else 2 * np.pi
    x = np.asarray(freq_hz, dtype=float) * scale
    few = x.size < 60  # given frequencies: markers only (a line would suggest values between them)
    xlim = (
        (x[0], x[-1])
        if x.size > 1 and not few
        else ((x[0] / 1.25, x[-1] * 1.25) if x.size else (1.0, 10.0))
    )
    xn = np.asarray(natural_hz, dtype=float) * scale
    xn = xn[(xn >= xlim[0]) & (xn <= xlim[1])]
    unit = "Hz" if axis == "hz" else "rad/s"
    xc = None if (bounds is None or comb_to_hz is None) else comb_to_hz * scale
    above = np.zeros(x.shape, bool) if xc is None else x > xc
    nrow = (len(outputs) + 1) // 2
    fig = plt.figure(figsize=(12.5, 4.3 * nrow + 1.6), layout="constrained")
    gs = fig.add_gridspec(2 * nrow, 2, height_ratios=[2.3, 1.0] * nrow)
    ref = None
    all_axes = []
    for i, o in enumerate(outputs):
        r, c = divmod(i, 2)
        axm = fig.add_subplot(gs[2 * r, c], sharex=ref)
        ref = ref or axm
        axp = fig.add_subplot(gs[2 * r + 1, c], sharex=ref)
        axm.set_label(f"mag:{o}")
        axp.set_label(f"phase:{o}")
        all_axes += [axm, axp]
        peak, floor = _magnitude_range(curves, o)
        if bounds is not None and o in bounds.get("flexible", {}):
            lo, hi = bounds["flexible"][o]
            axm.fill_between(
                x,
                np.maximum(lo, 1e-9 * max(peak, 1e-300)),
                hi,
                color="#c6dbef",
                lw=0,
                zorder=0.5,
                label="flexible: range of |H| over the wheelbase delay, ||H_f| − |H_r|| to "
                "|H_f| + |H_r| (H_f, H_r: one wheel alone)",
            )
        for key, h in curves.items():
            if o not in h:
                continue
            mag = np.abs(h[o])
            if not np.any(mag > 1e-14 * max(1.0, peak)):
                continue  # e.g. the rigid model has no bending deflection
            st = _style(key)
            if few:
                st.update(marker="o", ms=8 if key == "rigid" else 4.5, ls="none")
            axm.plot(x, np.where(above, np.nan, mag), label=labels[key], gid=key, **st)
            xp, pp = wrapped_phase_deg(x, np.where(above, np.nan, h[o]))
            axp.plot(xp, pp, gid=key, **st)
            if above.any() and key in bounds and o in bounds[key]:
                hi = bounds[key][o][1]
                axm.plot(x[above], hi[above], gid=f"{key}:max", **st)
        if above.any():
            axm.axvline(xc, color="0.35", lw=0.9, ls=(0, (2, 2)), zorder=5)
            axp.axvspan(xc, x[-1], color="0.5", alpha=0.08, lw=0)
        _style_frf_axes(axm, axp, o, output_titles, peak, floor)
    ref.set_xlim(*xlim)
    for i, _o in enumerate(outputs):
        _natural_markers(all_axes[2 * i], xn, label=i < 2)
        _natural_markers(all_axes[2 * i + 1], xn, label=False)
    xlabel = "frequency f (Hz)" if axis == "hz" else "angular frequency ω (rad/s)"
    for ax in all_axes[-4:]:
        if ax.get_label().startswith("phase"):
            ax.set_xlabel(xlabel)
    _frf_legend(fig, all_axes, unit, xc if above.any() else None)
    fig.suptitle(title, fontsize=10)
    return fig


# ------------------------------------------------------------------------------ time responses


_TIME_SCALE = {
    "bounce": (1e3, "mm"),
    "pitch": (1e3, "mrad"),
    "deflection_mid": (1e3, "mm"),
    "accel_cg": (1.0, "m/s²"),
    "accel_seat_0": (1.0, "m/s²"),
    "pitch_acceleration": (1.0, "rad/s²"),
}
_IMPULSE_SCALE = {
    "bounce": (1.0, "1/s (m per m·s of road impulse)"),
    "pitch": (1.0, "rad/(m s)"),
    "deflection_mid": (1.0, "1/s (m per m·s)"),
}
TIME_TITLES = {
    "bounce": "CG bounce",
    "pitch": "pitch (positive nose-down, REP 103)",
    "deflection_mid": "mid-span bending deflection v(L/2)",
    "accel_cg": "CG vertical acceleration (incl. bending)",
    "accel_seat_0": "seat 0 vertical acceleration (incl. bending)",
    "pitch_acceleration": "pitch acceleration",
}


def _road_panel(ax, t: np.ndarray, u: np.ndarray, *, front_only: bool = False) -> None:
    """The road-input row of :func:`time_figure`: both wheels' elevations, in mm (a long
    random road: the front one only, thin, the rear being the same later)."""
    if front_only:
        ax.plot(
            t,
            u[:, 0] * 1e3,
            color="0.25",
            lw=0.5,
            label="road under the front wheel (the rear one is the same, delayed by "
            "wheelbase / speed)",
        )
        ax.set_title("road input", fontsize=9.5, loc="left")
        ax.set_ylabel("elevation (mm)", fontsize=9)
        ax.grid(color="0.9", lw=0.6)
        return
    ax.plot(t, u[:, 0] * 1e3, color="0.2", lw=1.1, label="road under the front wheel", zorder=3)
    ax.plot(
        t,
        u[:, 1] * 1e3,
        color="0.5",
        lw=1.6,
        ls=(0, (4, 2)),
        label="road under the rear wheel (the front's, delayed by wheelbase / speed)",
        zorder=2,
    )
    ax.set_title("road input", fontsize=9.5, loc="left")
    ax.set_ylabel("elevation (mm)", fontsize=9)
    ax.grid(color="0.9", lw=0.6)


def _accel_peaks_note(ax, runs, o: str, drawn: Sequence[str], k: float, unit: str) -> None:
    """Print the peak |a| of each drawn curve in the corner of an acceleration axis."""
    peaks = ", ".join(f"{key} {np.max(np.abs(runs[key][o])) * k:.3g}" for key in drawn)
    ax.text(
        0.99,
        0.96,
        f"peak |a| ({unit}): {peaks}",
        transform=ax.transAxes,
        ha="right",
        va="top",
        fontsize=7,
        color="0.25",
        zorder=10,
        bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=1.5),
    )


def _impulse_ylim(
    ax,
    t: np.ndarray,
    runs,
    o: str,
    drawn: Sequence[str],
    k: float,
    settle_s: float,
    impulse_times_s: Sequence[float],
) -> None:
    """Scale the y axis on the response after ``settle_s`` of each impulse; print the peaks
    that fall off that scale."""
    late = np.ones(t.shape, bool)
    for ti in impulse_times_s:
        late &= ~((t >= ti) & (t < ti + settle_s))
    vals = [runs[key][o] for key in drawn if o in runs[key]]
    lim = max((float(np.max(np.abs(v[late]))) for v in vals if late.any()), default=0.0)
    if lim > 0:
        ax.set_ylim(-1.35 * lim * k, 1.35 * lim * k)
        off = ", ".join(
            f"{key} {np.max(np.abs(runs[key][o][~late])):.3g}"
            for key in drawn
            if np.max(np.abs(runs[key][o][~late])) > 1.35 * lim
        )
        at = " and ".join(f"{ti:.3g} s" for ti in impulse_times_s)
        if off:
            ax.text(
                0.99,
                0.04,
                f"off scale within {settle_s:g} s after the impulse at {at}: peak {off}",
                transform=ax.transAxes,
                ha="right",
                fontsize=7,
                color="0.3",
                zorder=10,
                bbox=dict(facecolor="white", edgecolor="none", alpha=0.85, pad=1.5),
            )


def _time_grid(fig, rows: Sequence[str], columns: Sequence[str]) -> tuple[list, Any]:
    """One axes per row and column, all on ONE shared time axis (``sharex``) and of the same
    width; the road row (``"road"``) the lowest and flatter. Returns ``([(ax, kind, row)],
    ref)`` with ``kind`` the column (``"time"``, ``"paper"``); the axes are labelled
    ``"<kind>:<row>"`` (``"road"`` in the first column, ``"road:paper"`` in the second)."""
    ratios = [0.75 if o == "road" else 1.0 for o in rows]
    gs = fig.add_gridspec(len(rows), len(columns), height_ratios=ratios)
    ref, cells = None, []
    for r, o in enumerate(rows):
        for c, kind in enumerate(columns):
            ax = fig.add_subplot(gs[r, c], sharex=ref)
            ref = ref or ax
            if o == "road":
                ax.set_label("road" if c == 0 else f"road:{kind}")
            else:
                ax.set_label(f"{kind}:{o}")
            cells.append((ax, kind, o))
    return cells, ref


def _curve_style(key: str, o: str, runs) -> dict[str, Any]:
    """A model's line style on a time panel: the coupled model dashed over the FEM; the rigid
    model on top of the flexible one in an acceleration (small beside the bending-driven
    one), with the flexible one thinned so both show."""
    st = _style(key, dashed=key == "flexible" and o in runs.get("fem", {}))
    if o.startswith("accel") and key in ("rigid", "paper_rigid"):
        st.update(zorder=5, lw=max(st["lw"], 2.2))
    if o.startswith("accel") and key in ("flexible", "paper_per_mode"):
        st.update(lw=0.7, alpha=0.85)
    return st


def _panel_curves(ax, t, kind: str, o: str, keys, runs, labels, k: float) -> list[str]:
    """Draw the models of ``keys`` for output ``o`` on ``ax`` (the paper's column also the
    coupled flexible model thin grey, for reference); returns the keys drawn."""
    if kind == "paper" and o in runs.get("flexible", {}):
        ref = runs["flexible"][o]
        x, y = (ref.t, ref.rms) if isinstance(ref, Envelope) else (t, ref)
        ax.plot(
            x,
            y * k,
            color="0.6",
            lw=0.8,
            zorder=1,
            label="coupled flexible model (reference, thin grey)",
            gid="flexible",
        )
    drawn = []
    for key in keys:
        y = runs[key].get(o)
        if y is None or (key in ("rigid", "paper_rigid") and o == "deflection_mid"):
            continue
        st = _curve_style(key, o, runs)
        if isinstance(y, Envelope):  # the RMS in the model's style, the peak thin dotted
            ax.plot(y.t, y.rms * k, label=labels[key], gid=key, drawstyle="steps-mid", **st)
            st.update(lw=min(st["lw"], 1.2), ls=(0, (1.0, 1.3)), alpha=1.0)
            ax.plot(y.t, y.peak * k, gid=f"{key}:peak", drawstyle="steps-mid", **st)
        else:
            ax.plot(t, y * k, label=labels[key], gid=key, **st)
        drawn.append(key)
    return drawn


def _finish_time_figure(fig, cells, ref, xlim, title: str, envelope_s: float | None) -> None:
    """Time tick labels and a "time (s)" label on the bottom row only, the x range, the legend
    below and the title."""
    bottom = max(ax.get_subplotspec().rowspan.start for ax, _, _ in cells)
    for ax, _, _ in cells:
        last = ax.get_subplotspec().rowspan.start == bottom
        ax.tick_params(labelbottom=last)
        if last:
            ax.set_xlabel("time (s)")
    ref.set_xlim(*xlim)
    axes = [ax for ax, _, _ in cells]
    handles, labs = _collect_legend(axes)
    if envelope_s is not None:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="0.3", lw=1.2, drawstyle="steps-mid"))
        labs.append(f"steps in the model's style: RMS in each {envelope_s:.2g} s window")
        handles.append(Line2D([], [], color="0.3", lw=1.0, ls=(0, (1.0, 1.3))))
        labs.append("thin dotted, same colour: largest |value| in each window")
    _legend_below(fig, handles, labs, ncol=2)
    fig.suptitle(title, fontsize=10)


def time_figure(
    t: np.ndarray,
    u: np.ndarray | None,
    runs: Mapping[str, Mapping[str, Any]],
    labels: Mapping[str, str],
    outputs: Sequence[str],
    *,
    title: str,
    xlim: tuple[float, float] | None = None,
    impulse: bool = False,
    settle_s: float = 0.0,
    impulse_times_s: Sequence[float] = (0.0,),
    envelope_s: float | None = None,
):
    """One row per output and the road input at the bottom, all panels on ONE time axis:
    the correct models (FEM reference, coupled flexible, rigid) on the left; with the paper's
    method in ``runs``, its curves on a right-hand column with their own y axes (the coupled
    flexible model thin grey there for reference) and the road under that column too.

    ``runs[model][output]``: an array on ``t``, or an :class:`~support.Envelope` (a random
    road: RMS and peak in windows of ``envelope_s``, drawn instead of the signal). ``xlim``:
    the time range shown (default all of ``t``). For an impulse the y axes of bounce and
    pitch are scaled on the response after ``settle_s`` of each impulse at
    ``impulse_times_s`` (the Dirac excites every bending mode: the peaks just after it are
    off scale and printed instead)."""
    plt = pyplot()
    paper = [k for k in PAPER_KEYS if k in runs]
    correct = [k for k in ("fem", "rigid", "flexible") if k in runs]
    columns = ["time", "paper"] if paper else ["time"]
    rows = list(outputs) + ([] if u is None else ["road"])
    fig = plt.figure(figsize=(13.0 if paper else 9.0, 2.3 * len(rows) + 1.9), layout="constrained")
    cells, ref = _time_grid(fig, rows, columns)
    scales = _IMPULSE_SCALE if impulse else _TIME_SCALE
    what = {"time": "correct models", "paper": "the paper's method (errors)"}
    for ax, kind, o in cells:
        if o == "road":
            _road_panel(ax, t, u, front_only=envelope_s is not None)
            continue
        k, unit = scales.get(o, (1.0, ""))
        keys = paper if kind == "paper" else correct
        drawn = _panel_curves(ax, t, kind, o, keys, runs, labels, k)
        raw = envelope_s is None
        if o.startswith("accel") and drawn and raw:
            _accel_peaks_note(ax, runs, o, drawn, k, unit)
        none = o == "deflection_mid" and kind == "time" and "rigid" in correct
        ax.set_title(
            f"{TIME_TITLES.get(o, o)}: {what[kind]}"
            + (" (the rigid model has none)" if none else ""),
            fontsize=9.5,
            loc="left",
        )
        ax.set_ylabel(unit if raw else f"{unit} (RMS, peak)", fontsize=9)
        ax.grid(color="0.9", lw=0.6)
        if not raw:
            ax.set_ylim(bottom=0.0)
        if impulse and o in ("bounce", "pitch"):
            _impulse_ylim(ax, t, runs, o, drawn, k, settle_s, impulse_times_s)
    xl = xlim if xlim is not None else (float(t[0]), float(t[-1]))
    _finish_time_figure(fig, cells, ref, xl, title, envelope_s)
    return fig


# ------------------------------------------------------------------------------ PSD


def _weighting_panel(fig, cell, f: np.ndarray, pos: np.ndarray, outputs):
    """The top panel of :func:`psd_figure`: the gains |W(f)| of the outputs' weightings; returns
    the axis and its frequency grid."""
    axw = fig.add_subplot(cell)
    axw.set_label("weighting")
    fw = np.geomspace(max(f[pos][0], 0.05), f[-1], 600)
    weights = list(dict.fromkeys(w for _, w, _ in outputs))
    for w, ls in zip(weights, ("-", "--", ":")):
        axw.plot(
            fw,
            np.abs(weighting_response(w, fw)),
            color="k",
            lw=1.2,
            ls=ls,
            label=f"ISO 2631-1 {w} gain |{w}(f)|",
        )
    axw.set_ylabel("|W| (–)")
    axw.set_title(
        "ISO 2631-1 frequency weightings (solver/weighting.py)", fontsize=9.5, loc="left"
    )
    return axw, fw


def psd_figure(
    f_hz: np.ndarray,
    psds: Mapping[str, Mapping[str, np.ndarray]],
    labels: Mapping[str, str],
    outputs: Sequence[tuple[str, str, str]],
    *,
    title: str,
    a_w: Mapping[str, Mapping[str, float]] | None = None,
    f_max_hz: float | None = None,
):
    """Log-log Welch PSDs: a top panel with the ISO 2631-1 weightings' gains |W(f)| and one
    panel per ``(output, weighting, unit)`` in ``outputs`` with each model's PSD (solid) and its
    weighted PSD ``|W(f)|^2 S(f)`` (thin, same colour; its integral over 0.5-80 Hz is a_w^2).
    The evaluation band 0.5-80 Hz is shaded light, Wk's 4-8 Hz most-sensitive region darker.
    ``a_w[model][output]``: the time-domain a_w, quoted in the legend. ``f_max_hz``: the top of
    the frequency axis (default the Nyquist frequency; e.g. :func:`support.frf_top_hz`)."""
    plt = pyplot()
    f = np.asarray(f_hz, dtype=float)
    pos = f > 0
    top_hz = float(f[-1]) if f_max_hz is None else min(float(f_max_hz), float(f[-1]))
    shown = pos & (f <= top_hz)
    fig = plt.figure(figsize=(10.5, 2.2 + 3.4 * len(outputs) + 1.4), layout="constrained")
    gs = fig.add_gridspec(1 + len(outputs), 1, height_ratios=[0.75] + [1.5] * len(outputs))
    axw, fw = _weighting_panel(fig, gs[0], f, pos, outputs)
    band = EVALUATION_BAND_HZ["Wk"]
    axes = [axw]
    for i, (o, w, unit) in enumerate(outputs):
        ax = fig.add_subplot(gs[1 + i], sharex=axw)
        ax.set_label(f"psd:{o}")
        axes.append(ax)
        W2 = np.abs(weighting_response(w, f[pos])) ** 2
        top = 0.0
        for key, d in psds.items():
            if o not in d:
                continue
            st = _style(key)
            st.pop("alpha", None)
            aw = (a_w or {}).get(key, {}).get(o)
            lab = labels[key] + (f": a_w ({w}) = {aw:.3g} {unit}" if aw is not None else "")
            ax.plot(
                f[pos],
                d[o][pos],
                label=lab,
                gid=key,
                **{**st, "lw": min(st["lw"], 1.6), "ls": "-"},
            )
            ax.plot(
                f[pos],
                W2 * d[o][pos],
                gid=f"{key}:weighted",
                color=st["color"],
                lw=0.8,
                ls=(0, (3, 1.5)),
                zorder=st.get("zorder", 2) + 1,
            )
            top = max(top, float(np.max(d[o][shown])))
        ax.plot(
            [],
            [],
            color="0.3",
            lw=0.8,
            ls=(0, (3, 1.5)),
            label=f"thin dashed: weighted PSD |{w}|² S (integral over 0.5–80 Hz = a_w²)",
        )
        ax.set_xscale("log")
        ax.set_yscale("log")
        if top > 0:
            ax.set_ylim(top * 1e-7, top * 4)
        ax.set_ylabel(f"PSD (({unit})²/Hz)")
        ax.set_title(f"{TIME_TITLES.get(o, o)}: one-sided Welch PSD", fontsize=9.5, loc="left")
    for ax in axes:
        ax.axvspan(*band, color="#fee391", alpha=0.35, lw=0, zorder=0)
        ax.axvspan(*_PEAK_BAND_HZ, color="#fe9929", alpha=0.25, lw=0, zorder=0)
        ax.grid(True, which="major", color="0.85", lw=0.6)
        ax.grid(True, which="minor", color="0.93", lw=0.4)
        ax.tick_params(labelbottom=False)
    axes[-1].tick_params(labelbottom=True)
    axes[-1].set_xlabel("frequency f (Hz)")
    axw.set_xlim(fw[0], top_hz)
    handles, labs = _collect_legend(axes)
    from matplotlib.patches import Patch

    handles += [Patch(color="#fee391", alpha=0.6), Patch(color="#fe9929", alpha=0.45)]
    labs += [
        f"ISO 2631-1 evaluation band {band[0]:g}–{band[1]:g} Hz",
        f"{_PEAK_BAND_HZ[0]:g}–{_PEAK_BAND_HZ[1]:g} Hz: Wk near its maximum "
        "(most sensitive to vertical vibration)",
    ]
    _legend_below(fig, handles, labs, ncol=2)
    fig.suptitle(title, fontsize=10)
    return fig
