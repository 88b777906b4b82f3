"""Time responses of the ride models compared (the paper's Figures 6-7): impulse, sine, bump
and ISO 8608 roads, with the FEM check and the paper's method as labelled options.

Models and units as in :mod:`flexride_ros.studies.toolkit`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from flexride_ros.solver import analysis
from flexride_ros.solver.batch import simulate_batch
from flexride_ros.solver.comfort import comfort_metrics
from flexride_ros.solver.discrete import discretize
from flexride_ros.solver.fem import fem_output_map, fem_system
from flexride_ros.solver.frequencies import natural_frequencies
from flexride_ros.solver.model import build_model
from flexride_ros.solver.names import NamedColumns
from flexride_ros.solver.road import HalfSineBump, Iso8608Profile, Sine, SpatialSource, TimeSource
from flexride_ros.studies.figures import psd_figure, time_figure, welch_psd
from flexride_ros.studies.support import (
    EXCITATIONS,
    PAPER_MODES,
    SETTLE_S,
    Study,
    StudyError,
    accel_output,
    action_window_s,
    envelope_window_s,
    flexible_counterpart,
    frf_top_hz,
    model_labels,
    out_dir_path,
    paper_method_quietly,
    progress,
    psd_segment_samples,
    rigid_counterpart,
    save_figure,
    simulate,
    vehicle_name,
    windowed_envelope,
    write_csv,
)

# ----------------------------------------------------------------------- time responses (Fig. 6-7)


_TIME_DEFAULTS = {
    # excitation: duration (s), speed (m/s), input
    "impulse": dict(duration=5.0, speed=None, input="front"),
    "sine": dict(duration=30.0, speed=1.0, input="both"),
    "bump": dict(duration=3.0, speed=10.0, input="both"),
    "iso8608": dict(duration=10.0, speed=20.0, input="both"),
}


def _road_input(
    excitation: str,
    t: np.ndarray,
    wheelbase: float,
    speed: float,
    *,
    amplitude,
    omega,
    road_class,
    seed,
    bump_height,
    bump_length,
) -> tuple[np.ndarray, dict[str, Any]]:
    info: dict[str, Any] = {"speed_mps": speed, "rear_delay_s": wheelbase / speed}
    if excitation == "sine":
        src = TimeSource(Sine(amplitude, 2 * np.pi / omega), rear_delay_s=wheelbase / speed)
        info.update(amplitude_m=amplitude, omega_rad_s=omega)
    elif excitation == "bump":
        src = SpatialSource(HalfSineBump(bump_height, bump_length, start=1.0), speed, wheelbase)
        info.update(bump_height_m=bump_height, bump_length_m=bump_length, bump_start_m=1.0)
    else:
        length = max(100.0, math.ceil(speed * t[-1] + wheelbase + 1.0))
        src = SpatialSource(
            Iso8608Profile(road_class, length=length, dx=0.05, seed=seed), speed, wheelbase
        )
        info.update(road_class=road_class, seed=seed, road_length_m=length)
    front, rear = src.sample(t)
    return np.column_stack([front, rear]), info


def fem_check(params, u: np.ndarray, dt: float, elements: int = 60):
    """Time response of the full FEM beam (same end springs/dampers): ``(names, y)``.

    Outputs ``bounce, pitch, deflection_mid`` (:func:`fem.fem_output_map`)."""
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


def _time_args(
    excitation: str,
    dt: float,
    duration: float | None,
    speed: float | None,
    input: str | None,
    amplitude: float,
    omega: float,
) -> tuple[float, Any, str]:
    """``(duration, speed, input)`` of a comparison, defaults filled in; StudyError naming
    the option for a bad one."""
    if excitation not in EXCITATIONS:
        raise StudyError(
            f"--excitation must be one of {', '.join(EXCITATIONS)}, got {excitation!r}"
        )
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
        raise StudyError(
            f"--input applies to the impulse only; a road ({excitation}) reaches both wheels"
        )
    if excitation == "sine" and not (omega > 0 and amplitude != 0):
        raise StudyError("the sine needs --omega > 0 and a nonzero --amplitude")
    return T, V, inp


def _impulse_runs(
    params,
    pflex,
    flex,
    rig,
    keys: list[str],
    T: float,
    dt: float,
    kw: dict,
    paper_modes: int,
    fem_elements: int,
    bar: Any,
) -> tuple[dict[str, _Run], np.ndarray]:
    """The exact impulse response of each model of ``keys``: ``(runs, t)``."""
    ys: dict[str, _Run] = {}
    for key in keys:
        if key == "flexible":
            r = analysis.impulse_response(flex, T, dt, **kw)
            ys[key] = _Run(r.output_names, np.asarray(r.y))
        elif key == "rigid":
            r = analysis.impulse_response(rig, T, dt, **kw)
            ys[key] = _Run(r.output_names, np.asarray(r.y))
        elif key == "paper_per_mode":
            acc_y = None
            for sub, om in paper_method_quietly(
                analysis.paper_per_mode_systems, pflex, paper_modes
            ):
                r = analysis.impulse_response((sub, om), T, dt, **kw)
                acc_y = np.asarray(r.y) if acc_y is None else acc_y + r.y
            ys[key] = _Run(r.output_names, acc_y)
        elif key == "paper_rigid":
            m = analysis.paper_rigid_model(params)
            r = analysis.impulse_response(m, T, dt, **kw)
            ys[key] = _Run(r.output_names, np.asarray(r.y))
        elif key == "fem":
            sysm = fem_system(params.vehicle, params.suspension, fem_elements)
            om = fem_output_map(params.vehicle, fem_elements)
            r = analysis.impulse_response((sysm, om), T, dt, **kw)
            ys[key] = _Run(r.output_names, np.asarray(r.y))
        bar.update()
    return ys, np.asarray(r.t)


def _road_runs(
    params,
    pflex,
    flex,
    rig,
    keys: list[str],
    u: np.ndarray,
    dt: float,
    paper_modes: int,
    fem_elements: int,
    bar: Any,
) -> dict[str, _Run]:
    """The response of each model of ``keys`` to the road rows ``u`` (front, rear)."""
    ys: dict[str, _Run] = {}
    for key in keys:
        if key == "flexible":
            names, _, y = simulate(flex, u, dt)
        elif key == "rigid":
            names, _, y = simulate(rig, u, dt)
        elif key == "paper_per_mode":
            r = paper_method_quietly(analysis.paper_per_mode_response, pflex, u, dt, paper_modes)
            names, y = r.output_names, np.asarray(r.y)
        elif key == "paper_rigid":
            names, _, y = simulate(analysis.paper_rigid_model(params), u, dt)
        else:
            names, y = fem_check(params, u, dt, fem_elements)
        ys[key] = _Run(tuple(names), y)
        bar.update()
    return ys


def _col(ys: dict[str, _Run], key: str, o: str) -> np.ndarray | None:
    """Output ``o`` of model ``key``, None if that model has no such output."""
    run = ys[key]
    return run[o] if o in run else None


def _key_numbers(
    summary: dict[str, Any],
    ys: dict[str, _Run],
    keys: list[str],
    outs: list[str],
    t: np.ndarray,
    excitation: str,
    *,
    omega: float,
    L: float,
    V: Any,
    acc: str,
    T: float,
    dt: float,
) -> None:
    """Add the peaks, the impulse's jumps and settled peaks, the sine's steady amplitudes,
    the ISO road's comfort metrics and the FEM differences to ``summary``."""
    col = partial(_col, ys)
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
            summary[f"flexible_vs_fem_{o}_rel_l2"] = float(
                np.linalg.norm(c - ref) / np.linalg.norm(ref)
            )


def _compare_models(params, paper: bool, paper_modes: int, fem_elements: int):
    """The models of :func:`compare_study`: the flexible parameters and model, the rigid model,
    the keys of the runs and their legend labels."""
    pflex = flexible_counterpart(params)
    flex = build_model(pflex)
    rig = build_model(rigid_counterpart(params))
    labels = model_labels(params, int(paper_modes))
    labels["fem"] = f"FEM beam, {int(fem_elements)} Hermite elements (reference)"
    keys = ["flexible", "rigid"] + (["paper_per_mode", "paper_rigid"] if paper else [])
    if fem_elements:
        keys.append("fem")
    return pflex, flex, rig, keys, labels


def _run_excitation(
    excitation: str,
    models,
    summary,
    T: float,
    dt: float,
    V,
    inp,
    road_kw,
    paper_modes: int,
    fem_elements: int,
):
    """Run each model of ``models`` (params, flexible params, flexible, rigid, keys) under the
    excitation, a progress bar over the models; returns the responses, their time axis and the
    road input (None for the impulse)."""
    L = models[2].wheelbase
    N = int(round(T / dt)) + 1
    t = np.arange(N) * dt
    u = None
    with progress(len(models[-1]), f"compare {excitation}") as bar:
        if excitation == "impulse":
            kw = dict(input=inp, wheelbase_m=L, speed_mps=V)
            summary.update(
                input=inp, speed_mps=V, rear_delay_s=L / V if (inp == "both" and V) else 0.0
            )
            ys, t = _impulse_runs(*models, T, dt, kw, paper_modes, fem_elements, bar)
        else:
            u, info = _road_input(excitation, t, L, V, **road_kw)
            summary.update(info)
            ys = _road_runs(*models, u, dt, paper_modes, fem_elements, bar)
    return ys, t, u


def compare_study(
    params,
    excitation: str,
    out_dir,
    *,
    dt: float = 1e-3,
    duration: float | None = None,
    speed: float | None = None,
    input: str | None = None,
    amplitude: float = 0.01,
    omega: float = math.pi / 2,
    road_class: str = "C",
    seed: int = 1,
    bump_height: float = 0.05,
    bump_length: float = 0.5,
    paper: bool = False,
    paper_modes: int = PAPER_MODES,
    fem_elements: int = 0,
    plot: bool = True,
    name: str | None = None,
    keep_figures: bool = False,
    replace: bool = False,
) -> Study:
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
    Writes ``<name>.csv`` (``time``, ``road_front``, ``road_rear``, ``<model>_<output>``) and,
    with ``plot``, ``<name>.png`` (:func:`figures.time_figure`: the paper's method on panels of
    its own); default name ``compare_<excitation>``. For ``iso8608`` and runs of at least
    :data:`PSD_MIN_DURATION_S` (not the impulse) also ``<name>_psd.csv`` and, with ``plot``,
    ``<name>_psd.png``: Welch PSDs of the body and pitch accelerations with the ISO 2631-1
    band (:func:`figures.psd_figure`). ``keep_figures`` puts the open Figures in
    ``Study.figures`` (``"time"``, ``"psd"``). An existing output file is refused unless
    ``replace``.
    """
    T, V, inp = _time_args(excitation, dt, duration, speed, input, amplitude, omega)
    pflex, flex, rig, keys, labels = _compare_models(params, paper, paper_modes, fem_elements)
    L = flex.wheelbase
    acc = accel_output(flex)
    outs = ["bounce", "pitch", "deflection_mid", acc, "pitch_acceleration"]
    summary: dict[str, Any] = {
        "excitation": excitation,
        "duration_s": T,
        "dt_s": dt,
        "acceleration_output": getattr(params.model, "acceleration_output", "instant"),
    }
    models = (params, pflex, flex, rig, keys)
    road_kw = dict(
        amplitude=amplitude,
        omega=omega,
        road_class=road_class,
        seed=seed,
        bump_height=bump_height,
        bump_length=bump_length,
    )
    pm, fe = int(paper_modes), int(fem_elements)
    ys, t, u = _run_excitation(excitation, models, summary, T, dt, V, inp, road_kw, pm, fe)
    look = _look(params, flex)
    _key_numbers(
        summary, ys, keys, outs, t, excitation, omega=omega, L=L, V=V, acc=acc, T=T, dt=dt
    )
    return _write_comparison(
        out_dir_path(out_dir),
        name or f"compare_{excitation}",
        t,
        u,
        ys,
        keys,
        outs,
        labels,
        summary,
        excitation=excitation,
        acc=acc,
        T=T,
        inp=inp,
        look=look,
        plot=plot,
        keep_figures=keep_figures,
        replace=replace,
    )


@dataclass(frozen=True)
class _Look:
    """What the figures of a comparison say about the vehicle: its name (titles) and its
    lowest natural frequency (Hz: the PSD's resolution and a random road's windows)."""

    vehicle: str
    lowest_hz: float
    top_hz: float  #: the top of the PSD's frequency axis (:func:`support.frf_top_hz`)


def _look(params, model) -> _Look:
    """The vehicle's name, lowest natural frequency and :func:`support.frf_top_hz` (Hz)."""
    f = np.asarray(natural_frequencies(model), dtype=float) / (2 * np.pi)
    return _Look(vehicle_name(params), float(f[f > 0][0]), frf_top_hz(f))


def _write_comparison(
    out: Path,
    name: str,
    t: np.ndarray,
    u: np.ndarray | None,
    ys: dict[str, _Run],
    keys: list[str],
    outs: list[str],
    labels: dict[str, str],
    summary: dict[str, Any],
    *,
    excitation: str,
    acc: str,
    T: float,
    inp: str,
    look: _Look,
    plot: bool,
    keep_figures: bool,
    replace: bool,
) -> Study:
    """Write the comparison's CSV and figures (and the PSDs of a long run) into ``out``."""
    col = partial(_col, ys)
    cols: dict[str, np.ndarray] = {"time": t}
    if u is not None:
        cols["road_front"], cols["road_rear"] = u[:, 0], u[:, 1]
    for key in keys:
        for o in outs:
            c = col(key, o)
            if c is not None:
                cols[f"{key}_{o}"] = c
    paths, figs = [], {}

    def emit(key: str, fig, path: Path) -> None:
        if keep_figures:
            figs[key] = fig
        paths.append(save_figure(fig, path, replace, close=not keep_figures))

    psd_wanted = excitation == "iso8608" or T >= PSD_MIN_DURATION_S
    psd_cols = (
        _psd_columns(t, col, keys, acc, summary, look.lowest_hz)
        if psd_wanted and excitation != "impulse"
        else None
    )
    if plot:
        shown = outs[:3] if excitation == "impulse" else outs[:4]
        fig = _time_plot(t, u, col, keys, shown, labels, summary, excitation, inp, look)
        emit("time", fig, out / f"{name}.png")
        if psd_cols is not None:
            emit(
                "psd",
                _psd_plot(psd_cols, keys, labels, acc, summary, excitation, look),
                out / f"{name}_psd.png",
            )
    paths.append(write_csv(out / f"{name}.csv", cols, replace))
    if psd_cols is not None:
        paths.append(write_csv(out / f"{name}_psd.csv", psd_cols, replace))
    return Study(paths, summary, figs)


#: runs at least this long (s) also get the PSD figure (a time plot of them is a solid band)
PSD_MIN_DURATION_S = 60.0


def _time_plot(t, u, col, keys, shown, labels, summary, excitation, inp, look):
    """The time figure (:func:`figures.time_figure`) of a comparison: the range from the first
    input to where the responses have settled; a random road as RMS and peak in windows."""
    runs = {key: {o: col(key, o) for o in shown if col(key, o) is not None} for key in keys}
    title = f"{_time_title(excitation, summary)}\n{look.vehicle}"
    times = [0.0] + (
        [summary["rear_delay_s"]] if summary.get("rear_delay_s") and inp == "both" else []
    )
    envelope_s = None
    if excitation == "iso8608":
        envelope_s = envelope_window_s(look.lowest_hz, float(t[-1] - t[0]))
        runs = {
            key: {o: windowed_envelope(t, y, envelope_s) for o, y in d.items()}
            for key, d in runs.items()
        }
        xlim = (float(t[0]), float(t[-1]))
        title += f"; the whole {t[-1] - t[0]:g} s run, as RMS and peak in windows"
    else:
        impulse = excitation == "impulse"
        curves = [y for d in runs.values() for y in d.values()]
        xlim = action_window_s(
            t,
            u,
            curves,
            start_s=0.0 if impulse else None,
            settled_from_s=max(times) + SETTLE_S if impulse else None,
        )
        if xlim[1] < t[-1] - 1e-9 or xlim[0] > t[0] + 1e-9:
            title += (
                f"; {xlim[0]:.2f}-{xlim[1]:.2f} s shown (first input to settled) of the "
                f"{t[-1] - t[0]:g} s run"
            )
    return time_figure(
        t,
        u,
        runs,
        labels,
        shown,
        title=title,
        xlim=xlim,
        impulse=excitation == "impulse",
        settle_s=SETTLE_S,
        impulse_times_s=times,
        envelope_s=envelope_s,
    )


def _psd_columns(t, col, keys, acc, summary, lowest_hz: float) -> dict[str, np.ndarray]:
    """Welch PSDs (:func:`figures.welch_psd`) of the body and pitch accelerations of each model
    after ``comfort_discard_s`` (the comfort metrics' start-up cut): ``frequency_hz`` and
    ``<model>_<output>_psd`` ((m/s²)²/Hz, (rad/s²)²/Hz). Segments of
    :func:`support.psd_segment_samples`: the lowest natural frequency ``lowest_hz`` resolved."""
    dt = float(t[1] - t[0])
    discard = summary.get("comfort_discard_s", min(1.0, 0.2 * float(t[-1])))
    summary.setdefault("comfort_discard_s", discard)
    sel = t >= t[0] + discard - 1e-12
    nseg = psd_segment_samples(1.0 / dt, lowest_hz, int(np.count_nonzero(sel)))
    cols: dict[str, np.ndarray] = {}
    for key in keys:
        for o in (acc, "pitch_acceleration"):
            c = col(key, o)
            if c is None:
                continue
            f, p, nper = welch_psd(c[sel], 1.0 / dt, nseg)
            cols.setdefault("frequency_hz", f)
            cols[f"{key}_{o}_psd"] = p
            summary["psd_segment_samples"] = nper
    summary["psd_discard_s"] = discard
    summary["psd_lowest_mode_hz"] = lowest_hz
    n = int(np.count_nonzero(sel))
    summary["psd_segments"] = max(1, (n - nseg) // (nseg // 2) + 1)
    return cols


def _psd_plot(cols, keys, labels, acc, summary, excitation, look):
    psds = {
        key: {
            o: cols[f"{key}_{o}_psd"]
            for o in (acc, "pitch_acceleration")
            if f"{key}_{o}_psd" in cols
        }
        for key in keys
        if key != "fem"
    }
    a_w = {
        key: {
            o: summary[f"{key}_{o}_{w}_a_w"]
            for o, w in ((acc, "Wk"), ("pitch_acceleration", "We"))
            if f"{key}_{o}_{w}_a_w" in summary
        }
        for key in psds
    }
    df = float(cols["frequency_hz"][1])
    title = (
        f"Acceleration spectra, {_time_title(excitation, summary).split(': ', 1)[1]}\n"
        f"{look.vehicle}\n"
        f"Welch, Hann, {summary['psd_segment_samples']} samples per segment "
        f"(Δf = {df:.3g} Hz = 1/{look.lowest_hz / df:.3g} of the lowest mode, "
        f"{look.lowest_hz:.3g} Hz), {summary['psd_segments']} segments, 50 % overlap, "
        f"first {summary['psd_discard_s']:g} s left out\n"
        f"accelerations as output at dt = {summary['dt_s']:g} s "
        f"(model.acceleration_output: {summary['acceleration_output']})"
    )
    return psd_figure(
        cols["frequency_hz"],
        psds,
        labels,
        [(acc, "Wk", "m/s²"), ("pitch_acceleration", "We", "rad/s²")],
        title=title,
        a_w=a_w,
        f_max_hz=look.top_hz,
    )


def _time_title(excitation: str, summary) -> str:
    where = {
        "front": "under the front wheel",
        "rear": "under the rear wheel",
        "both": (
            f"under both wheels, the rear {summary.get('rear_delay_s', 0):.3g} s later"
            if summary.get("rear_delay_s")
            else "under both wheels at once"
        ),
    }
    what = {
        "impulse": f"unit road impulse {where.get(summary.get('input'), '')} (cf. paper Fig. 6)",
        "sine": (
            f"road sine {summary.get('amplitude_m', 0) * 1e3:g} mm "
            f"at {summary.get('omega_rad_s', 0):.3g} "
            f"rad/s, rear delayed by {summary.get('rear_delay_s', 0):.3g} s (cf. paper Fig. 7)"
        ),
        "bump": (
            f"half-sine bump {summary.get('bump_height_m', 0) * 1e3:g} mm x "
            f"{summary.get('bump_length_m', 0):g} m at {summary.get('speed_mps')} m/s"
        ),
        "iso8608": (
            f"ISO 8608 class {summary.get('road_class')} road (seed {summary.get('seed')}) "
            f"at {summary.get('speed_mps')} m/s"
        ),
    }[excitation]
    return f"Time response, rigid vs flexible: {what}"
