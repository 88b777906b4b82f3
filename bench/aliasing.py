"""Measurement: time-domain a_w with the acceleration-output conventions against the spectral
a_w.

``python -m bench.aliasing`` (``--seeds``, ``--seconds``, ``--rates``, ``--kinds``) prints, for
the paper preset (default model: augmented basis, automatic bending-mode count, no tyres) and
the same vehicle with wheels, on ISO 8608 class C at 20 m/s:

* ``spectral``: :func:`flexride_ros.solver.spectral.spectral_response` a_w (continuous, validated
  against quad and seeded roads in tests/solver/test_spectral.py);
* one column pair per ``--kinds`` entry (default ``mean,triangle``; ``instant`` too): the
  time-domain a_w of ``accel_cg`` with that ``model.acceleration_output``, the mean over
  ``--seeds`` seeded roads of ``--seconds`` s (plus 20 s warm-up), with the standard error of
  that mean (from the PSD, as in tests/solver/test_spectral.py);
* ``expected``: the exact ensemble value of the same sampled pipeline, computed in the frequency
  domain (:func:`expected_a_w`): the discrete transfer function of the FOH model from the road
  samples to the output samples, times the digital Wk filter of ``flexride comfort``, integrated
  against the road PSD. It contains every alias the sampling produces, and no statistics.

``--cost``: instead, the CPU cost of the three conventions on the default model at 1 kHz, in
this process: ``Stepper.step`` (one matrix-vector product; the triangle's adds the
displacement history to it) and ``simulate_batch`` of all outputs and of ``accel_cg`` alone (a
second product for the velocities or displacements, then the difference or the 5-tap
filter), best of 5.

``--triangle``: instead, the expected a_w only, of the step mean, of the bare triangle kernel
(sinc^2, the second difference of the displacement samples; not a solver convention) and of
the solver's ``triangle`` (that kernel sharpened by its 3-tap FIR).

``--folds``: for each rate, the bending modes whose alias ``|f - k rate|`` falls in the Wk band
(< 100 Hz), with the attenuation there of the step mean, ``|sinc(f / rate)|``, and of the
triangle, :func:`triangle_gain`.

Road samples: ``dx = V / rate`` (every simulation sample is a road sample, as in
tests/solver/test_spectral.py); the rear input is the front one delayed by wheelbase / V,
which falls between road samples and is linearly interpolated; :func:`expected_a_w` includes
that too.
"""

from __future__ import annotations

import math
import sys
import time
import warnings

import numpy as np
import scipy.integrate
import scipy.signal

from flexride_ros.cli.checks import OneLineParser
from flexride_ros.config import load_preset
from flexride_ros.solver import (
    Stepper,
    build_model,
    comfort_metrics,
    discretize,
    make_road_source,
    params_from_mapping,
    simulate_batch,
    weighting_response,
)
from flexride_ros.solver.discrete import TRIANGLE_SHARPENING, TRIANGLE_TAPS
from flexride_ros.solver.road import iso8608_psd
from flexride_ros.solver.spectral import spectral_response
from flexride_ros.solver.weighting import design_sos

WHEELS = {
    "wheels.front.mass": 45.0,
    "wheels.front.tyre_stiffness": 2.0e5,
    "wheels.front.tyre_damping": 150.0,
    "wheels.rear.mass": 38.0,
    "wheels.rear.tyre_stiffness": 1.8e5,
    "wheels.rear.tyre_damping": 120.0,
}
SPEED_MPS = 20.0
ROAD_CLASS = "C"
OUTPUT = "accel_cg"
#: the solver's acceleration-output conventions, in the order of the tables
KINDS = ("instant", "mean", "triangle")


def vehicles():
    return {"paper": load_preset("paper"), "wheels": params_from_mapping(WHEELS)}


def discrete_frequency_response(
    dm, f_hz: np.ndarray, row: int, triangle: bool = False
) -> np.ndarray:
    """(nf, m) response of output ``row`` at ``t_k`` to the input samples ``u_k`` at
    ``z = e^{j 2 pi f dt}``.

    From the step of :class:`~flexride_ros.solver.discrete.DiscreteModel`:
    ``z~ = (z I - Phi)^-1 (G0 + z G1) u``, ``y = Sz z~ + Su u + Sdu (1 - 1/z) u / dt`` plus, for a
    step-mean row, ``(Pz z~ + Pu u) (1 - 1/z) / dt``, for a triangle row
    ``Ch (Hz z~ + Hu u) sum_j TRIANGLE_TAPS[j] z^-j / dt^2``. ``triangle`` (a step-mean row
    only): the bare triangle instead of the step mean, ``Ca q (1 - 1/z)^2 / dt^2``.
    """
    lam, V = np.linalg.eig(dm.Phi)
    Vi = np.linalg.inv(V)
    z = np.exp(2j * np.pi * np.asarray(f_hz) * dm.dt)
    G0, G1 = Vi @ dm.G0, Vi @ dm.G1
    d = (1.0 - 1.0 / z)[:, None] / dm.dt

    def through(c):  # c (nz,) row on z~ -> (nf, m)
        cv = c @ V
        return np.einsum(
            "j,fjm->fm",
            cv,
            (G0[None] + z[:, None, None] * G1[None]) / (z[:, None, None] - lam[None, :, None]),
        )

    H = through(dm.Sz[row]) + dm.Su[row][None] + dm.Sdu[row][None] * d
    if row in dm.mean_rows:
        i = dm.mean_rows.index(row)
        if triangle:  # Ca (q_k - 2 q_{k-1} + q_{k-2}) / dt^2: the triangle-weighted mean, sinc^2
            n = dm.system.n_dof
            Qz = np.zeros(dm.n_state)
            Qz[:n] = dm.Pz[i][n:]  # Ca on q instead of q'
            H = H + (through(Qz) + (Qz @ dm.B1)[None]) * d * d
        else:
            H = H + (through(dm.Pz[i]) + dm.Pu[i][None]) * d
    elif row in dm.triangle_rows:
        c = dm.Ch[dm.triangle_rows.index(row)]  # Ca q = c @ h
        kernel = sum(tap * z**-j for j, tap in enumerate(TRIANGLE_TAPS)) / dm.dt**2
        H = H + (through(c @ dm.Hz) + (c @ dm.Hu)[None]) * kernel[:, None]
    return H


def expected_a_w(
    model,
    rate_hz: float,
    acceleration_output: str,
    speed_mps: float = SPEED_MPS,
    road_class: str = ROAD_CLASS,
    n_freq: int = 100_001,
) -> float:
    """Exact expected Wk a_w of ``OUTPUT`` from the sampled time-domain pipeline (module
    docstring).

    ``acceleration_output``: a solver convention (``"triangle"``, ``"mean"``, ``"instant"``) or
    ``"bare_triangle"``, a kernel the solver does not offer (the acceleration weighted by a
    triangle over the two steps ending at ``t_k``, i.e. the second difference of the
    displacement samples over dt^2: response sinc^2, delay dt, no sharpening), for
    ``--triangle``."""
    bare = acceleration_output == "bare_triangle"
    if bare:
        acceleration_output = "mean"
    sp = spectral_response(model, road_class, speed_mps)
    lo, hi = sp.band_hz
    f = np.unique(np.concatenate([np.linspace(lo, hi, n_freq), sp.freq_hz]))
    dm = discretize(model, 1.0 / rate_hz, acceleration_output=acceleration_output)
    H = discrete_frequency_response(dm, f, dm.index(OUTPUT), triangle=bare)
    dt, w = dm.dt, 2 * np.pi * f
    alpha = (-model.wheelbase / (speed_mps * dt)) % 1.0  # rear sample between road samples
    rear = np.exp(-1j * w * model.wheelbase / speed_mps) * (
        (1 - alpha) * np.exp(-1j * w * alpha * dt) + alpha * np.exp(1j * w * (1 - alpha) * dt)
    )
    _, Wd = scipy.signal.sosfreqz(design_sos("Wk", rate_hz), worN=f, fs=rate_hz)
    S = (
        np.abs(Wd) ** 2
        * np.abs(H[:, 0] + H[:, 1] * rear) ** 2
        * iso8608_psd(f / speed_mps, road_class)
        / speed_mps
    )
    return math.sqrt(scipy.integrate.trapezoid(S, f))


def relative_standard_error(
    model, seconds: float, speed_mps: float = SPEED_MPS, road_class: str = ROAD_CLASS
) -> float:
    """Relative standard error of a_w over one record of ``seconds``
    (tests/solver/test_spectral.py)."""
    sp = spectral_response(model, road_class, speed_mps)
    S = sp[OUTPUT] * np.abs(weighting_response("Wk", sp.freq_hz)) ** 2
    return (
        0.5
        * math.sqrt(scipy.integrate.trapezoid(S**2, sp.freq_hz) / seconds)
        / scipy.integrate.trapezoid(S, sp.freq_hz)
    )


def time_domain_a_w(
    model,
    rate_hz: float,
    acceleration_output: str,
    seed: int,
    seconds: float,
    warm_s: float = 20.0,
    speed_mps: float = SPEED_MPS,
    road_class: str = ROAD_CLASS,
) -> float:
    """a_w of one seeded road (``flexride simulate`` + ``flexride comfort``)."""
    dm = discretize(model, 1.0 / rate_hz, acceleration_output=acceleration_output)
    src = make_road_source(
        "iso8608",
        road_class=road_class,
        seed=seed,
        speed=speed_mps,
        wheelbase=model.wheelbase,
        dx=speed_mps / rate_hz,
    )
    n = int(round((seconds + warm_s) * rate_hz)) + 1
    u = np.column_stack(src.sample(np.arange(n) * dm.dt))
    acc = simulate_batch(dm, u, names=[OUTPUT])[OUTPUT]
    return comfort_metrics(acc, rate_hz, "Wk", discard_s=warm_s).a_w


def folds(model, rate_hz: float, band_hz: float = 100.0) -> list[tuple[float, float, float]]:
    """(mode frequency, alias frequency, |sinc(f / rate)|) of the bending modes aliasing below
    ``band_hz``."""
    out = []
    for f in model.system.undamped_frequencies()[2:] / (2 * np.pi):
        k = round(f / rate_hz)
        alias = abs(f - k * rate_hz)
        if k >= 1 and alias < band_hz:
            out.append((float(f), float(alias), float(abs(np.sinc(f / rate_hz)))))
    return out


def cost() -> int:
    model = build_model(vehicles()["paper"])
    src = make_road_source(
        "iso8608",
        road_class=ROAD_CLASS,
        seed=0,
        speed=SPEED_MPS,
        wheelbase=model.wheelbase,
        dx=SPEED_MPS / 1000.0,
    )
    u = np.column_stack(src.sample(np.arange(60_001) * 1e-3))

    def best(fn, repeats=5):
        out = []
        for _ in range(repeats):
            t = time.process_time()
            fn()
            out.append(time.process_time() - t)
        return min(out)

    print(
        f"default model ({model.system.n_dof} DOF, {model.outputs.Cq.shape[0]} outputs) "
        "at 1 kHz, CPU s, best of 5"
    )
    res = {}
    for mode in KINDS:
        dm = discretize(model, 1e-3, acceleration_output=mode)
        st = Stepper(dm, u0=u[0])
        fr, rr = [float(x) for x in u[:20_000, 0]], [float(x) for x in u[:20_000, 1]]

        def steps(st=st, fr=fr, rr=rr):
            for a, b in zip(fr, rr):
                st.step(a, b)

        res[mode] = (
            best(steps) / 20_000 * 1e6,
            best(lambda dm=dm: simulate_batch(dm, u)),
            best(lambda dm=dm: simulate_batch(dm, u, names=[OUTPUT])),
        )
        print(
            f"  {mode:<8} Stepper.step {res[mode][0]:6.2f} us   "
            f"simulate_batch 60 s all outputs {res[mode][1]:6.3f} s"
            f"   {OUTPUT} only {res[mode][2]:6.3f} s"
        )
    for mode in KINDS[1:]:
        r = [m / i for m, i in zip(res[mode], res["instant"])]
        print(
            f"  ratio {mode} / instant: step {r[0]:.2f}, batch all {r[1]:.2f}, "
            f"batch {OUTPUT} {r[2]:.2f}"
        )
    return 0


def triangle_table(rates) -> int:
    """Expected a_w (relative to spectral) of the step mean, the bare triangle kernel and the
    solver's sharpened triangle, per vehicle and rate."""
    print(
        f"expected a_w (Wk, {OUTPUT}) on ISO 8608 {ROAD_CLASS} at {SPEED_MPS:g} m/s, "
        "relative to spectral"
    )
    print(
        f"{'vehicle':<7} {'modes':>5} {'rate Hz':>7} {'spectral':>8} {'mean':>8} "
        f"{'bare tri':>8} {'triangle':>8}"
    )
    for label, params in vehicles().items():
        model = build_model(params)
        ref = spectral_response(model, ROAD_CLASS, SPEED_MPS).a_w
        for rate in rates:
            m, b, t = (
                expected_a_w(model, rate, k) / ref - 1
                for k in ("mean", "bare_triangle", "triangle")
            )
            print(
                f"{label:<7} {model.params.model.flexible_modes:>5} {rate:>7g} {ref:>8.4g} "
                f"{m:>+8.2%} {b:>+8.2%} {t:>+8.2%}",
                flush=True,
            )
    return 0


def time_domain_table(rates, kinds, seeds: int, seconds: float, show_folds: bool) -> int:
    """Time-domain and expected a_w of each convention in ``kinds``, per vehicle and rate."""
    print(
        f"a_w (Wk, {OUTPUT}) on ISO 8608 {ROAD_CLASS} at {SPEED_MPS:g} m/s; "
        f"time domain: {seeds} seeds x "
        f"{seconds:g} s (+20 s warm-up); deviations relative to spectral"
    )
    print(
        f"{'vehicle':<7} {'rate Hz':>7} {'spectral':>8} | "
        + " | ".join(f"{k:>16} {'expected':>8}" for k in kinds)
        + f" | {'1 s.e.':>6}"
    )
    for label, params in vehicles().items():
        model = build_model(params)
        ref = spectral_response(model, ROAD_CLASS, SPEED_MPS).a_w
        se = relative_standard_error(model, seconds) / math.sqrt(seeds)
        for rate in rates:
            row = []
            for mode in kinds:
                td = np.mean(
                    [time_domain_a_w(model, rate, mode, seed, seconds) for seed in range(seeds)]
                )
                ex = expected_a_w(model, rate, mode)
                row.append(f"{td:>7.4g} ({td / ref - 1:>+6.2%}) {ex / ref - 1:>+8.2%}")
            print(
                f"{label:<7} {rate:>7g} {ref:>8.4g} | " + " | ".join(row) + f" | {se:>6.2%}",
                flush=True,
            )
        if show_folds:
            for rate in rates:
                for f, alias, att in folds(model, rate):
                    print(
                        f"        {rate:>7g} Hz: bending mode {f:8.1f} Hz aliases to "
                        f"{alias:5.1f} Hz; step mean |sinc| {att:.3f}, "
                        f"triangle {triangle_gain(f / rate):.4f}"
                    )
    return 0


def triangle_gain(f_dt: float) -> float:
    """|response| of the solver's triangle kernel at ``f dt`` (solver/discrete.py)."""
    a = TRIANGLE_SHARPENING
    return float(np.sinc(f_dt) ** 2 * (1 + 2 * a * (1 - math.cos(2 * math.pi * f_dt))))


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m bench.aliasing", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=4, help="seeded roads per case (default 4)")
    ap.add_argument(
        "--seconds", type=float, default=100.0, help="record length per seed (s, default 100)"
    )
    ap.add_argument(
        "--rates", default="1000,2000,4000,8000", help="sample rates (Hz), comma separated"
    )
    ap.add_argument(
        "--folds", action="store_true", help="list the bending modes that alias into the Wk band"
    )
    ap.add_argument("--cost", action="store_true", help="CPU cost of the conventions instead")
    ap.add_argument(
        "--kinds",
        default="mean,triangle",
        help=f"acceleration outputs of the time-domain table, comma separated "
        f"({', '.join(KINDS)}; default mean,triangle)",
    )
    ap.add_argument(
        "--triangle",
        action="store_true",
        help="instead: the expected a_w of the step mean, the bare triangle (sinc^2) and the "
        "sharpened triangle, no simulation",
    )
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)
    if args.cost:
        return cost()
    rates = [float(r) for r in args.rates.split(",")]
    if args.triangle:
        return triangle_table(rates)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        ap.error(f"--kinds: one or more of {', '.join(KINDS)}, got {args.kinds!r}")
    return time_domain_table(rates, kinds, args.seeds, args.seconds, args.folds)


if __name__ == "__main__":
    sys.exit(main())
