"""Benchmark: spectral random-road cases per second against time-domain cases, same metric (a_w).

``python -m bench.spectral`` computes the Wk-weighted a_w at the CG of the paper preset (and of a
vehicle with wheels) on ISO 8608 class C at several speeds, two ways, in this process:

* spectral: :func:`flexride_ros.solver.spectral.spectral_response` (model built once per vehicle;
  one case = one speed), and the spectral case including ``build_model`` (what a sweep over
  vehicle parameters pays);
* time domain: one seeded road (``make_road_source``), ``simulate_batch`` of ``accel_cg`` at
  8 kHz (the default models' bending modes reach several kHz; with instantaneous samples they
  alias into the Wk band at 1-4 kHz, +7 % at 1 kHz and +28 % at 4 kHz; the default step means
  leave +2.6 % at 1 kHz and < 0.1 % from 2 kHz: ``python -m bench.aliasing``) over ``--seconds``
  (default 200 s, plus 20 s warm-up), the Wk filter and a_w
  (``comfort_metrics``), i.e. what ``flexride simulate`` + ``flexride comfort`` compute. Its
  statistical standard error for that duration (from the PSD, as in
  tests/solver/test_spectral.py) is printed, with the observed deviation from the spectral value.

``--accuracy``: instead, the grid + trapezoid mean square against ``scipy.integrate.quad``
(epsrel 1e-10) of the same integrand, per vehicle, speed and output, and the built-in estimate.

Prints cases per CPU second of each (``time.process_time``: this machine is shared, CPU time
does not count the time other processes hold the cores) and the ratio, measured in the same run.
"""

from __future__ import annotations

import math
import sys
import time
import warnings

import numpy as np
import scipy.integrate

from flexride_ros.cli.checks import OneLineParser
from flexride_ros.solver import (
    build_model,
    comfort_metrics,
    discretize,
    frf,
    iso8608_psd,
    make_road_source,
    params_from_mapping,
    simulate_batch,
    weighting_response,
)
from flexride_ros.solver.spectral import model_poles, spectral_response

WHEELS = {
    "wheels.front.mass": 45.0,
    "wheels.front.tyre_stiffness": 2.0e5,
    "wheels.front.tyre_damping": 150.0,
    "wheels.rear.mass": 38.0,
    "wheels.rear.tyre_stiffness": 1.8e5,
    "wheels.rear.tyre_damping": 120.0,
}


def main(argv=None) -> int:
    from flexride_ros.config import load_preset

    ap = OneLineParser(prog="python -m bench.spectral", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--seconds", type=float, default=200.0, help="time-domain road duration per case (s)"
    )
    ap.add_argument(
        "--rate", type=float, default=8000.0, help="time-domain rate (Hz, default 8000)"
    )
    ap.add_argument("--repeat", type=int, default=20, help="spectral repetitions per speed")
    ap.add_argument(
        "--accuracy", action="store_true", help="discretization error against quad instead"
    )
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)
    if args.accuracy:
        return accuracy()
    speeds = (10.0, 20.0, 30.0)
    vehicles = {"paper": load_preset("paper"), "wheels": params_from_mapping(WHEELS)}
    print(
        f"a_w (Wk, accel_cg) on ISO 8608 C; time domain: {args.seconds:g} s + 20 s warm-up "
        f"at {args.rate:g} Hz"
    )
    print(
        f"{'vehicle':<8} {'V m/s':>6} {'spectral':>10} {'time dom.':>10} {'rel. dev':>9} "
        f"{'1-sigma':>8}"
    )
    t_spec = t_spec_build = t_time = 0.0
    n_spec = n_time = 0
    for label, params in vehicles.items():
        model = build_model(params)
        for V in speeds:
            t0 = time.process_time()
            for _ in range(args.repeat):
                sp = spectral_response(model, "C", V)
            t_spec += time.process_time() - t0
            n_spec += args.repeat
            t0 = time.process_time()
            spectral_response(build_model(params), "C", V)
            t_spec_build += time.process_time() - t0
            # time domain, same metric
            t0 = time.process_time()
            dm = discretize(model, 1.0 / args.rate)
            src = make_road_source(
                "iso8608",
                road_class="C",
                seed=int(V),
                speed=V,
                wheelbase=model.wheelbase,
                dx=min(0.05, V / args.rate),
            )
            n = int((args.seconds + 20.0) * args.rate) + 1
            u = np.column_stack(src.sample(np.arange(n) / args.rate))
            acc = simulate_batch(dm, u, names=["accel_cg"])["accel_cg"]
            a_w = comfort_metrics(acc, args.rate, "Wk", discard_s=20.0).a_w
            t_time += time.process_time() - t0
            n_time += 1
            S = sp["accel_cg"] * np.abs(weighting_response("Wk", sp.freq_hz)) ** 2
            se = (
                0.5
                * math.sqrt(scipy.integrate.trapezoid(S**2, sp.freq_hz) / args.seconds)
                / scipy.integrate.trapezoid(S, sp.freq_hz)
            )
            print(
                f"{label:<8} {V:>6g} {sp.a_w:>10.5g} {a_w:>10.5g} {a_w / sp.a_w - 1:>+9.4f} "
                f"{se:>8.4f}"
            )
    spec_rate, time_rate = n_spec / t_spec, n_time / t_time
    print(
        f"spectral: {spec_rate:.1f} cases per CPU s ({1e3 / spec_rate:.2f} ms/case, "
        "model built once); with build_model "
        f"per case {len(vehicles) * len(speeds) / t_spec_build:.1f} cases/s"
    )
    print("(cases/s below are per CPU second)")
    print(
        f"time domain ({args.seconds:g} s road at {args.rate:g} Hz): {time_rate:.3f} cases/s "
        f"({1 / time_rate:.2f} s/case)"
    )
    print(
        f"ratio spectral / time-domain cases per second: {spec_rate / time_rate:.0f}x "
        f"(with build_model: {len(vehicles) * len(speeds) / t_spec_build / time_rate:.0f}x)"
    )
    return 0


def accuracy() -> int:
    from flexride_ros.config import load_preset

    vehicles = {"paper": load_preset("paper"), "wheels": params_from_mapping(WHEELS)}
    names = ("bounce", "pitch", "accel_cg", "susp_defl_front", "deflection_mid")
    print(
        f"{'vehicle':<8} {'V':>4} {'nf':>5}  max |ms/quad - 1| over {', '.join(names)}   "
        "built-in estimate (max)"
    )
    for label, params in vehicles.items():
        model = build_model(params)
        for V in (5.0, 8.0, 20.0, 40.0):
            res = spectral_response(model, "C", V)
            lo, hi = res.band_hz
            pts = sorted(
                {
                    p.imag / (2 * np.pi)
                    for p in model_poles(model)
                    if lo < p.imag / (2 * np.pi) < hi
                }
            )
            worst = 0.0
            for name in names:
                j = model.outputs.names.index(name)

                def g(f, model=model, V=V, j=j):
                    H = frf(
                        model,
                        [2 * np.pi * f],
                        input="both",
                        wheelbase_m=model.wheelbase,
                        speed_mps=V,
                    ).H[0, j]
                    return abs(H) ** 2 * float(iso8608_psd(f / V, "C")) / V

                q, _ = scipy.integrate.quad(
                    g, lo, hi, points=pts or None, limit=4000, epsabs=0.0, epsrel=1e-10
                )
                worst = max(worst, abs(res.rms[name] ** 2 / q - 1))
            est = max(res.rel_error[n] for n in names)
            print(f"{label:<8} {V:>4g} {res.freq_hz.size:>5}  {worst:.2e}   {est:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
