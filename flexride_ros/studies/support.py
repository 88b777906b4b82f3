"""Shared pieces of the ride studies (toolkit, compare, report): the result type, the models
compared, figure and CSV output, batch simulation. ROS-free."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flexride_ros.config.params_file import load_preset
from flexride_ros.recording.paths import NewOutput
from flexride_ros.solver.params import PRESETS
from flexride_ros.solver.roadio import write_table

EXCITATIONS = ("impulse", "sine", "bump", "iso8608")
PAPER_MODES = 4  # the paper sums one 3-DOF system for each of its "first four modes"
SETTLE_S = 0.3  # s: impulse responses are compared after the bending modes have rung out
DPI = 120


class StudyError(ValueError):
    """A bad study setting or input file; the message is one line."""


@dataclass
class Study:
    """What a study wrote (``paths``: PNG and CSV files) and its key numbers (``summary``)."""

    paths: list[Path] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    #: open Matplotlib figures by name, only when a study was asked to keep them (tests read
    #: the plotted data back); close them with ``pyplot().close(fig)``
    figures: dict[str, Any] = field(default_factory=dict)


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def out_dir_path(out_dir: str | os.PathLike) -> Path:
    p = Path(out_dir)
    p.mkdir(parents=True, exist_ok=True)
    return p


def write_csv(
    path: Path, columns: Mapping[str, np.ndarray], replace: bool = False, what: str = "--out"
) -> Path:
    """``columns`` written to ``path`` (.csv or .npz) as a new file (:class:`NewOutput`: an
    existing one is refused unless ``replace``; ``what`` is the option named in a refusal)."""
    with NewOutput(path, what, replace=replace) as fh:
        write_table(path, columns, file=fh)
    return path


def save_figure(
    fig, path: Path, replace: bool = False, close: bool = True, what: str = "--out"
) -> Path:
    """``fig`` saved to ``path`` (the format from its suffix) as a new file (:class:`NewOutput`),
    then closed unless ``close`` is false."""
    with NewOutput(path, what, replace=replace) as fh:
        fig.savefig(fh, dpi=DPI, format=Path(path).suffix.lstrip(".").lower() or "png")
    if close:
        pyplot().close(fig)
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


def paper_method_quietly(func, *args, **kwargs):
    """Call ``func`` (building the paper's per-mode systems) without build_model's accuracy
    warning: those systems are the paper's 4 analytical modes on purpose (they reproduce its
    errors), so a truncation warning about them would only confuse the user."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"model\.basis = ", category=RuntimeWarning)
        return func(*args, **kwargs)


def accel_output(model) -> str:
    """The body acceleration studied: the first seat if any, else the CG."""
    return "accel_seat_0" if len(model.seats) else "accel_cg"


def progress(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, disable=None, leave=False)


def simulate(params_or_model, u: np.ndarray, dt: float):
    """Batch outputs of a model on the road ``u`` (N, 2): ``(names, units, y (N, ny))``."""
    from flexride_ros.solver.batch import simulate_batch
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import RideModel, build_model

    model = (
        params_or_model if isinstance(params_or_model, RideModel) else build_model(params_or_model)
    )
    res = simulate_batch(discretize(model, dt), u)
    return tuple(res.names), tuple(res.units), np.asarray(res.outputs)


def model_labels(params, paper_modes: int) -> dict[str, str]:
    from flexride_ros.solver.model import build_model

    flex = flexible_counterpart(params)
    rig = build_model(rigid_counterpart(params))
    J = float(rig.system.M[1, 1])
    return {
        "flexible": (
            "flexible, coupled modal "
            f"({build_model(flex).params.model.flexible_modes} bending modes)"
        ),
        "rigid": f"rigid, J = {J:.1f} kg m² about the CG",
        "paper_per_mode": (
            f"PAPER'S METHOD: sum of {paper_modes} per-mode 3-DOF systems (eq. 36-37, error)"
        ),
        "paper_rigid": (
            f"PAPER'S rigid: Table 3 J = m L²/3 = "
            f"{params.vehicle.mass * params.vehicle.length**2 / 3:.1f} kg m² (error)"
        ),
        "fem": "FEM beam (validation)",
    }


# ------------------------------------------------------------------ what a figure shows (data)


#: a response has died out once it stays within this fraction of its peak of its final value
DECAYED_FRACTION = 0.03
#: margin around the action of a time figure, as a fraction of the action's span
ACTION_MARGIN = 0.06
#: upper edge of the ride band (Hz): ISO 2631-1's Wk evaluation band ends at 80 Hz
RIDE_BAND_HZ = 80.0
#: an FRF figure reaches this factor above the highest mode it is about
FRF_TOP_FACTOR = 1.5
#: Welch frequency bins per lowest natural frequency (delta f = f_1 / this)
PSD_BINS_PER_LOWEST_MODE = 8
#: averaged (50 % overlapping) Welch segments a random-road run is made long enough for
PSD_SEGMENTS = 8
#: windows of a random-road envelope: this many periods of the lowest natural frequency
ENVELOPE_PERIODS = 2.0


def input_start_s(t: np.ndarray, u: np.ndarray | None, fraction: float = 1e-3) -> float:
    """The first time at which any road input ``u`` (N, 2) leaves zero by more than
    ``fraction`` of its largest value; ``t[0]`` without an input or when it starts at once."""
    if u is None or not np.size(u):
        return float(t[0])
    a = np.max(np.abs(u), axis=1)
    hot = np.flatnonzero(a > fraction * max(float(a.max()), 1e-300))
    return float(t[hot[0]]) if hot.size else float(t[0])


def decay_end_s(
    t: np.ndarray,
    curves: Sequence[np.ndarray],
    fraction: float = DECAYED_FRACTION,
    from_s: float | None = None,
) -> float:
    """The last time at which any of ``curves`` (arrays on ``t``) is farther from its final
    value than ``fraction`` of its largest such distance (from ``from_s`` on, when given: an
    impulse's first ringing left out): after it every curve has settled. ``t[-1]`` when a
    curve is still moving at the end (a sine)."""
    keep = np.ones(t.shape, bool) if from_s is None else t >= from_s
    if not keep.any():
        return float(t[-1])
    t = t[keep]
    end = float(t[0])
    for y in curves:
        y = np.asarray(y, dtype=float)[keep]
        d = np.abs(y - float(y[-1]))
        peak = float(np.max(d)) if d.size else 0.0
        if peak > 0:
            end = max(end, float(t[np.flatnonzero(d > fraction * peak)[-1]]))
    return end


def action_window_s(
    t: np.ndarray,
    u: np.ndarray | None,
    curves: Sequence[np.ndarray],
    *,
    start_s: float | None = None,
    fraction: float = DECAYED_FRACTION,
    settled_from_s: float | None = None,
) -> tuple[float, float]:
    """The time range a time figure shows: from the first input (``start_s`` when given, e.g.
    an impulse at 0) to where every curve has settled (:func:`decay_end_s`, measured from
    ``settled_from_s`` on), with a margin of :data:`ACTION_MARGIN` of that span on each side,
    within ``t[0]..t[-1]``."""
    t0 = input_start_s(t, u) if start_s is None else float(start_s)
    t1 = decay_end_s(t, curves, fraction, settled_from_s)
    if not t1 > t0:
        return float(t[0]), float(t[-1])
    pad = ACTION_MARGIN * (t1 - t0)
    return max(float(t[0]), t0 - pad), min(float(t[-1]), t1 + pad)


@dataclass(frozen=True)
class Envelope:
    """A random-road response summarized in consecutive windows: their centres ``t`` (s), the
    RMS and the largest absolute value in each."""

    t: np.ndarray
    rms: np.ndarray
    peak: np.ndarray


def envelope_window_s(lowest_hz: float, duration_s: float) -> float:
    """Window length of a random-road envelope: :data:`ENVELOPE_PERIODS` periods of the lowest
    natural frequency (long enough to hold the body motion), at most a tenth of the run."""
    return min(ENVELOPE_PERIODS / float(lowest_hz), duration_s / 10.0)


def windowed_envelope(t: np.ndarray, y: np.ndarray, window_s: float) -> Envelope:
    """RMS and peak |y| of ``y`` (on ``t``) in consecutive windows of ``window_s`` (the last,
    incomplete window left out)."""
    dt = float(t[1] - t[0])
    n = max(int(round(window_s / dt)), 1)
    k = y.size // n
    blocks = np.asarray(y[: k * n], dtype=float).reshape(k, n)
    centres = t[: k * n].reshape(k, n).mean(axis=1)
    return Envelope(centres, np.sqrt(np.mean(blocks**2, axis=1)), np.max(np.abs(blocks), axis=1))


def psd_segment_samples(fs_hz: float, lowest_hz: float, n: int) -> int:
    """Welch segment length (samples) that resolves the lowest natural frequency ``lowest_hz``
    with :data:`PSD_BINS_PER_LOWEST_MODE` bins (delta f = f_1 / that), at most ``n``."""
    return int(min(math.ceil(PSD_BINS_PER_LOWEST_MODE * fs_hz / lowest_hz), n))


def psd_run_s(lowest_hz: float, discard_s: float, segments: int = PSD_SEGMENTS) -> float:
    """A random-road run (s) long enough for ``segments`` averaged (50 % overlapping) Welch
    segments of :func:`psd_segment_samples` after ``discard_s``: ``(segments + 1) / 2``
    segment lengths, rounded up to a whole second."""
    seg = PSD_BINS_PER_LOWEST_MODE / float(lowest_hz)
    return float(math.ceil(discard_s + 0.5 * (segments + 1) * seg))


def frf_top_hz(natural_hz: Sequence[float], band_hz: float = RIDE_BAND_HZ) -> float:
    """The top of an FRF figure's frequency range: :data:`FRF_TOP_FACTOR` above the highest
    mode it is about, the modes in the ride band (up to ``band_hz``) and the first mode above
    it (it shapes the response at the band's edge); modes higher up are left out."""
    f = np.sort(np.asarray(natural_hz, dtype=float))
    f = f[f > 0]
    if not f.size:
        return band_hz
    above = f[f > band_hz]
    top = above[0] if above.size else f[-1]
    return float(FRF_TOP_FACTOR * top)


# ------------------------------------------------------------------ which vehicle a figure shows


@functools.lru_cache(maxsize=None)
def _preset(name: str):
    return load_preset(name)


def preset_of(params) -> str | None:
    """The name of the built-in preset whose beam and suspension ``params`` has (its model
    options and wheels may differ), or None."""
    for name in PRESETS:
        try:
            p = _preset(name)
        except Exception:  # noqa: BLE001 (a missing preset names no vehicle)
            continue
        if (
            p.vehicle == params.vehicle
            and p.suspension == params.suspension
            and p.chassis == params.chassis
        ):
            return name
    return None


def wheels_text(front_mass, front_tyre, rear_mass, rear_tyre) -> str:
    """``"no wheels (road on the springs)"`` or the wheels' masses and tyre rates."""
    if not (front_mass > 0 or rear_mass > 0):
        return "no wheels (road on the springs)"
    if front_mass == rear_mass and front_tyre == rear_tyre:
        return f"{front_mass:g} kg wheels on {front_tyre / 1e3:g} kN/m tyres"
    return (
        f"wheels {front_mass:g} / {rear_mass:g} kg (front / rear) on "
        f"{front_tyre / 1e3:g} / {rear_tyre / 1e3:g} kN/m tyres"
    )


def vehicle_name(params, preset: str | None = None) -> str:
    """The vehicle of a figure's title: its preset (``preset`` when given, else the preset it
    matches) or its mass and length, and its wheels, e.g. ``"preset paper, no wheels (road on
    the springs)"``."""
    name = preset or preset_of(params)
    v, w = params.vehicle, params.wheels
    who = (
        f"preset {name}"
        if name
        else f"vehicle from parameters (m = {v.mass:.4g} kg, L = {v.length:.4g} m)"
    )
    wheels = wheels_text(w.front.mass, w.front.tyre_stiffness, w.rear.mass, w.rear.tyre_stiffness)
    return f"{who}, {wheels}"
