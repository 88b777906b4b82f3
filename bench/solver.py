"""Solver benchmark: real-time stepper, vectorized batch run, and scipy.signal.lsim.

``python -m bench.solver [--steps N] [--quick] [--modes 2 6]`` from the repository root
(``make bench``; a measurement tool, not installed).  For each number of bending modes it
measures, on the
ride model (``model.build_model``, paper vehicle, dt = 1 ms) and a random road (front and
rear, rear delayed by wheelbase / speed):

* stepper: microseconds per ``Stepper.step(front, rear)`` call, including the Python loop
  (median over repeats of blocks of steps);
* batch: ``simulate_batch`` steps per second (best of repeats after one warm-up run, which
  absorbs the first-touch page faults of the large result array), for the ``modal``
  (diagonal lfilter) and ``blocked`` methods, modal with a reused ``out=`` buffer, and
  ``dlsim`` (once, on a prefix);
* lsim: ``scipy.signal.lsim`` (``interp=True``, the same FOH) on the same continuous system
  and input; it is a per-sample Python loop, so it is run on a prefix of at most
  ``--lsim-steps`` samples (best of the same repeats) and scaled linearly to N (stated
  in the printout);
* the ratio batch / lsim measured in the same run, and the maximum relative difference
  between lsim and the batch outputs on the common prefix (a correctness check).
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.signal

from bench.options import positive_int
from flexride_ros.cli.checks import OneLineParser
from flexride_ros.solver.batch import modal_decomposition, simulate_batch
from flexride_ros.solver.discrete import DiscreteModel
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import ModelOptions, RideParams
from flexride_ros.solver.road import Iso8608Profile, SpatialSource
from flexride_ros.solver.statespace import state_space
from flexride_ros.solver.stepper import Stepper

__all__ = ["BenchRow", "run_benchmark", "main", "ride_discrete_model"]

DT = 1e-3  # s, 1 kHz
SPEED = 10.0  # m/s, sets the rear delay


@dataclass
class BenchRow:
    """Figures for one model size (times in s unless stated)."""

    modes: int
    n_state: int
    n_outputs: int
    model_source: str
    steps: int
    stepper_us: float  # median us per step
    batch_s: dict  # method -> best wall time for `steps`
    lsim_steps: int
    lsim_s_scaled: float  # best lsim time, scaled to `steps`
    lsim_maxrel: float  # max |batch - lsim| / max |lsim| per output, worst output
    cond_modal: float
    repeats: int = 1

    def batch_rate(self, method: str) -> float:
        return self.steps / self.batch_s[method]


def ride_discrete_model(modes: int, dt: float = DT) -> tuple[DiscreteModel, float, str]:
    """Discrete ride model with ``modes`` analytical bending modes
    (``build_model(RideParams(...))``, the paper vehicle; the basis pinned so that the figures
    stay comparable across default changes, and the instantaneous accelerations that its lsim
    reference computes); returns (dm, wheelbase, source)."""
    rm = build_model(RideParams(model=ModelOptions(flexible_modes=modes, basis="analytical")))
    return (
        rm.discretize(dt, acceleration_output="instant"),
        float(rm.wheelbase),
        "build_model(RideParams)",
    )


def random_road(N: int, dt: float, wheelbase: float, seed: int = 0) -> np.ndarray:
    """(N, 2) road elevations (m): leaky-integrated white noise (rough-road like, cm scale),
    rear = front delayed by wheelbase / SPEED."""
    rng = np.random.default_rng(seed)
    delay = int(round(wheelbase / SPEED / dt))
    w = rng.normal(size=N + delay) * 2e-3
    z = scipy.signal.lfilter([1.0], [1.0, -0.999], w)
    return np.column_stack([z[delay:], z[:N]])


def _time_stepper(dm: DiscreteModel, u: np.ndarray, block: int, repeats: int) -> float:
    st = Stepper(dm, u0=u[0])
    front = u[:block, 0].tolist()
    rear = u[:block, 1].tolist()
    step = st.step
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        for f, r in zip(front, rear):
            step(f, r)
        samples.append((time.perf_counter() - t) / block * 1e6)
    return statistics.median(samples)


def _time(fn, repeats: int) -> float:
    """Best (minimum) wall time of ``repeats`` calls: on a machine shared with other
    processes the minimum is the stable estimate of the code's own cost (the median of
    the batch runs was seen to vary 2x with the load of other jobs)."""
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return min(samples)


def _lsim(dm: DiscreteModel, u: np.ndarray):
    """Lsim on the continuous shifted-state system; the u' feed-through added afterwards."""
    sysc = scipy.signal.StateSpace(dm.A, dm.B, dm.Cz, dm.Ds)
    T = np.arange(len(u)) * dm.dt
    x0 = dm.static_state(u[0]) - dm.B1 @ u[0]
    _, y, _ = scipy.signal.lsim(sysc, u, T, X0=x0, interp=True)
    du = np.zeros_like(u)
    du[1:] = np.diff(u, axis=0) / dm.dt
    return y + du @ dm.Dd.T


def run_benchmark(
    steps: int = 3_600_000,
    modes: Sequence[int] = (2, 6),
    repeats: int = 3,
    lsim_steps: int = 200_000,
    stepper_block: int = 20_000,
    stepper_repeats: int = 7,
    methods: Sequence[str] = ("modal", "blocked"),
    dlsim_steps: int = 100_000,
    verbose: bool = False,
) -> list[BenchRow]:
    """Measure and return one :class:`BenchRow` per entry of ``modes`` (see module docstring)."""
    if steps < 1000:
        raise ValueError(f"steps must be >= 1000, got {steps}")
    rows = []
    for nm in modes:
        dm, wheelbase, source = ride_discrete_model(nm)
        u = random_road(steps, dm.dt, wheelbase)
        if verbose:
            print(f"[bench] {nm} modes: stepper ...", flush=True)
        us = _time_stepper(dm, u, min(stepper_block, steps), stepper_repeats)
        batch_s = {}
        for method in methods:
            if verbose:
                print(f"[bench] {nm} modes: batch {method} ...", flush=True)
            simulate_batch(dm, u, method=method)  # warm-up (first-touch pages)
            batch_s[method] = _time(
                lambda dm=dm, u=u, method=method: simulate_batch(dm, u, method=method), repeats
            )
        if "modal" in methods:
            # Same with a reused result buffer: no page faults for the (N, ny) result.
            buf = np.empty((steps, dm.n_outputs))
            batch_s["modal+out"] = _time(
                lambda dm=dm, u=u, buf=buf: simulate_batch(dm, u, method="modal", out=buf), repeats
            )
            del buf
        nd = min(dlsim_steps, steps)
        batch_s["dlsim"] = (
            _time(lambda dm=dm, u=u, nd=nd: simulate_batch(dm, u[:nd], method="dlsim"), 1)
            * steps
            / nd
        )
        nl = min(lsim_steps, steps)
        if verbose:
            print(f"[bench] {nm} modes: lsim on {nl} steps ...", flush=True)
        y_l = _lsim(dm, u[:nl])
        lsim_s = _time(lambda dm=dm, u=u, nl=nl: _lsim(dm, u[:nl]), repeats) * steps / nl
        y_b = simulate_batch(dm, u[:nl]).outputs
        scale = np.abs(y_l).max(axis=0)
        scale[scale == 0] = 1.0
        maxrel = float((np.abs(y_b - y_l).max(axis=0) / scale).max())
        rows.append(
            BenchRow(
                nm,
                dm.n_state,
                dm.n_outputs,
                source,
                steps,
                us,
                batch_s,
                nl,
                lsim_s,
                maxrel,
                modal_decomposition(dm.Phi).cond,
                repeats,
            )
        )
    return rows


def _best(r: BenchRow) -> float:
    """Best batch wall time (s) among the vectorized methods with a fresh result array."""
    return min(v for k, v in r.batch_s.items() if k in ("modal", "blocked"))


def format_table(rows: list[BenchRow]) -> str:
    lines = []
    r0 = rows[0]
    lines.append(
        f"flexride solver benchmark: dt = {DT * 1e3:g} ms, N = {r0.steps} steps "
        f"({r0.steps * DT / 3600:.3g} h of road), model: {r0.model_source}"
    )
    hdr = (
        f"{'modes':>5} {'states':>6} {'outs':>4} {'step us':>8} "
        f"{'modal st/s':>11} {'+out= st/s':>11} {'blocked st/s':>13} {'dlsim st/s':>11} "
        f"{'lsim st/s':>10} {'batch/lsim':>10} {'lsim err':>9}"
    )
    lines.append(hdr)

    def rate(r, k):
        return r.batch_rate(k) if k in r.batch_s else float("nan")

    for r in rows:
        lines.append(
            f"{r.modes:>5} {r.n_state:>6} {r.n_outputs:>4} {r.stepper_us:>8.2f} "
            f"{rate(r, 'modal'):>11.3g} {rate(r, 'modal+out'):>11.3g} {rate(r, 'blocked'):>13.3g} "
            f"{rate(r, 'dlsim'):>11.3g} {r.steps / r.lsim_s_scaled:>10.3g} "
            f"{r.lsim_s_scaled / _best(r):>10.1f} {r.lsim_maxrel:>9.1e}"
        )
    lines.append(
        f"stepper: median us per Stepper.step(front, rear) incl. the Python loop. batch: best "
        f"of {rows[0].repeats} runs of simulate_batch over the full N after a warm-up run "
        "(fresh result array; "
        f"'+out=' reuses a preallocated one). batch/lsim uses the best of modal / blocked "
        f"with a fresh result array."
    )
    lines.append(
        f"lsim: scipy.signal.lsim(interp=True), best of {rows[0].repeats} runs on the first "
        f"{rows[0].lsim_steps} steps, scaled linearly to N (it loops per sample); "
        "dlsim once on a prefix. "
        f"'lsim err' = max |batch - lsim| / max |lsim| over outputs on that prefix."
    )
    for r in rows:
        goals = [f"step {r.stepper_us:.2f} us <= 10: {'ok' if r.stepper_us <= 10 else 'MISSED'}"]
        if r.modes == 2 and r.steps >= 3_600_000:
            x = r.lsim_s_scaled / _best(r)
            goals.append(
                f"1 h at 1 kHz batch {x:.1f}x lsim >= 20x: {'ok' if x >= 20 else 'MISSED'}"
            )
        lines.append(f"goals, {r.modes} modes: " + "; ".join(goals))
    return "\n".join(lines)


def blas_blocks(rows: int = 3_600_000, k: int = 14, c: int = 27, repeats: int = 3) -> str:
    """The design decision behind ``batch._BLAS_BLOCK_MNK``: the output GEMM of a batch run
    ``(rows, k) @ (k, c)`` as ONE numpy call (OpenBLAS may thread it) against row blocks of
    ``m*n*k <= 2^16`` (single-threaded in OpenBLAS), best of ``repeats``, in the same run."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(rows, k))
    G = rng.normal(size=(k, c))
    out = np.empty((rows, c))
    step = max(32, (1 << 16) // (k * c))

    def blocked():
        for i in range(0, rows, step):
            np.matmul(X[i : i + step], G, out=out[i : i + step])

    one = _time(lambda: np.matmul(X, G, out=out), repeats)
    blk = _time(blocked, repeats)
    return (
        f"output GEMM ({rows} x {k}) @ ({k} x {c}): one call {one * 1e3:.1f} ms, "
        f"row blocks of {step} {blk * 1e3:.1f} ms, ratio one/blocked {one / blk:.2f}"
    )


def _rel_rms(y: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((y - ref) ** 2) / np.mean(ref**2)))


def dropped_e(
    duration_s: float = 10.0, speed_mps: float = 20.0, road_class: str = "C", seed: int = 1
) -> str:
    """The design decision behind the velocity-input state space, two measurements (the paper
    vehicle, 2 analytical bending modes).

    1. ISO 8608 road at 1 kHz: relative RMS error of ``accel_cg`` and ``susp_force_front`` when
       the shifted form's ``(A, B, C, D)`` is used alone (``E u'`` dropped, what
       ``control.ss(A, B, C, D)`` does), against ``simulate_batch`` on the same samples;
    2. a smooth road (two sines, 1.1 and 3.7 Hz, smooth start, 10 m/s, 1 s at 10 kHz) with its
       exact derivative: the same dropped-E error, and the velocity-input form's error.
    """
    from flexride_ros.config import load_preset

    # pinned: the paper vehicle with 2 analytical bending modes (the default model before issue 14)
    model = build_model(
        dataclasses.replace(
            load_preset("paper"), model=ModelOptions(flexible_modes=2, basis="analytical")
        )
    )
    ss = state_space(model)
    drop = scipy.signal.StateSpace(ss.A, ss.B, ss.C, ss.D)
    names = ("accel_cg", "susp_force_front")
    # 1. rough road, the solver's own samples
    dt = DT
    t = np.arange(0.0, duration_s, dt)
    src = SpatialSource(
        Iso8608Profile(
            road_class, length=max(100.0, speed_mps * duration_s + 20.0), dx=0.05, seed=seed
        ),
        speed_mps,
        model.wheelbase,
    )
    u = np.column_stack(src.sample(t))
    dm = model.discretize(dt, acceleration_output="instant")  # sample values, as the export
    res = simulate_batch(dm, u)
    _, y, _ = scipy.signal.lsim(drop, u, t, X0=ss.initial_state(dm.static_state(u[0]), u[0]))
    rough = ", ".join(f"{n} {100 * _rel_rms(y[:, res.index(n)], res[n]):.1f} %" for n in names)
    # 2. smooth road with its exact derivative
    w1, w2, t_ramp, tau = 2 * np.pi * 1.1, 2 * np.pi * 3.7, 0.3, model.wheelbase / 10.0
    dt = 1e-4
    t = np.arange(0.0, 1.0, dt)

    def road(tt, derivative=False):
        s = np.clip(tt, 0.0, None)
        g = np.exp(-((s / t_ramp) ** 2))
        f = 0.01 * np.sin(w1 * s) + 0.004 * np.sin(w2 * s + 0.3)
        if not derivative:
            return f * (1.0 - g)
        df = 0.01 * w1 * np.cos(w1 * s) + 0.004 * w2 * np.cos(w2 * s + 0.3)
        return np.where(tt > 0, df * (1.0 - g) + f * 2.0 * s / t_ramp**2 * g, 0.0)

    u = np.column_stack([road(t), road(t - tau)])
    du = np.column_stack([road(t, True), road(t - tau, True)])
    res = simulate_batch(model.discretize(dt, acceleration_output="instant"), u)
    left = np.vstack([np.zeros((1, 2)), np.diff(u, axis=0) / dt])
    ref = res.outputs + (du - left) @ ss.E.T  # the batch run with the exact road velocity
    _, y_drop, _ = scipy.signal.lsim(drop, u, t)
    _, y_vel, _ = scipy.signal.lsim(ss.velocity_inputs().to_scipy(), np.hstack([u, du]), t)
    smooth = "; ".join(
        f"{n}: E dropped {100 * _rel_rms(y_drop[:, res.index(n)], ref[:, res.index(n)]):.1f} %, "
        f"velocity inputs {100 * _rel_rms(y_vel[:, res.index(n)], ref[:, res.index(n)]):.1g} %"
        for n in names
    )
    return (
        f"{model!r}\nISO 8608 class {road_class} road, {speed_mps:g} m/s, "
        f"{duration_s:g} s at 1 kHz, (A, B, C, D) "
        f"with E dropped, relative RMS error against simulate_batch: {rough}\n"
        f"smooth road, exact road velocity, 10 kHz: {smooth}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    ap = OneLineParser(prog="python -m bench.solver", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--steps",
        type=positive_int,
        default=3_600_000,
        help="batch length N (default 3.6e6 = 1 h at 1 kHz)",
    )
    ap.add_argument("--quick", action="store_true", help="N = 100000 and fewer repeats (seconds)")
    ap.add_argument(
        "--modes", type=positive_int, nargs="+", default=[2, 6], help="bending modes (default 2 6)"
    )
    ap.add_argument(
        "--repeats", type=positive_int, default=None, help="batch and lsim repeats (best of)"
    )
    ap.add_argument(
        "--lsim-steps", type=positive_int, default=None, help="lsim prefix length (default 200000)"
    )
    ap.add_argument(
        "--blas",
        action="store_true",
        help="only the BLAS block-size measurement (one GEMM vs blocks)",
    )
    ap.add_argument(
        "--statespace",
        action="store_true",
        help="only the state-space form measurement (E u' dropped vs velocity inputs)",
    )
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    if args.statespace:
        print(dropped_e())
        return 0
    if args.blas:
        print(blas_blocks(rows=min(args.steps, 3_600_000), repeats=args.repeats or 3))
        return 0
    steps = 100_000 if args.quick and args.steps == 3_600_000 else args.steps
    repeats = args.repeats or (2 if args.quick else 3)
    lsim_steps = args.lsim_steps or (20_000 if args.quick else 200_000)
    if steps < 1000:
        ap.error("--steps must be >= 1000")
    rows = run_benchmark(
        steps=steps,
        modes=args.modes,
        repeats=repeats,
        lsim_steps=lsim_steps,
        stepper_repeats=5 if args.quick else 7,
        dlsim_steps=min(20_000 if args.quick else 100_000, steps),
        verbose=args.verbose,
    )
    print(format_table(rows))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
