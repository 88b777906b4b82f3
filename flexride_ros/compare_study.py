"""Time responses of the ride models compared (the paper's Figures 6-7): impulse, sine, bump
and ISO 8608 roads, with the FEM check and the paper's method as labelled options.

Models and units as in :mod:`flexride_ros.studies`.
"""
from __future__ import annotations

import math
from pathlib import Path
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexride_ros.solver.names import NamedColumns
from flexride_ros.study_support import (EXCITATIONS, PAPER_MODES, SETTLE_S, STYLES, Study, StudyError,
                                        accel_output, flexible_counterpart, model_labels, out_dir_path,
                                        progress, pyplot, rigid_counterpart, save_figure, simulate,
                                        write_csv)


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
    acc = accel_output(flex)
    outs = ["bounce", "pitch", "deflection_mid", acc, "pitch_acceleration"]
    labels = model_labels(params, int(paper_modes))
    keys = ["flexible", "rigid"] + (["paper_per_mode", "paper_rigid"] if paper else [])
    if fem_elements:
        keys.append("fem")
    ys: dict[str, _Run] = {}
    summary: dict[str, Any] = {"excitation": excitation, "duration_s": T, "dt_s": dt}
    N = int(round(T / dt)) + 1
    t = np.arange(N) * dt
    u = None
    with progress(len(keys), f"compare {excitation}") as bar:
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
                    names, _, y = simulate(flex, u, dt)
                elif key == "rigid":
                    names, _, y = simulate(rig, u, dt)
                elif key == "paper_per_mode":
                    r = analysis.paper_per_mode_response(pflex, u, dt, int(paper_modes))
                    names, y = r.output_names, np.asarray(r.y)
                elif key == "paper_rigid":
                    names, _, y = simulate(analysis.paper_rigid_model(params), u, dt)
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
    out = out_dir_path(out_dir)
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
    paths.append(write_csv(out / f"{name}.csv", cols))
    return Study(paths, summary)


def _plot_time(t, u, col, keys, labels, outs, excitation, summary, path: Path) -> Path:
    plt = pyplot()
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
                ax.plot(t, c * k, label=labels[key], **STYLES[key])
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
    return save_figure(fig, path)
