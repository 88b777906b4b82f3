"""Convergence study of the coupled modal model against a full FEM (issue 14, "Accurate default").

``python -m bench.convergence`` (or ``make convergence``) prints the tables and writes them to
``docs/convergence.md``; ``python -m bench.convergence --cost`` prints only the Stepper cost
per step of the old and the new default; ``--quick`` runs fewer vehicles (a smoke run).

Family of vehicles (seeded, :func:`random_vehicles`): uniform beam on end springs with

* beam-to-suspension stiffness number ``beta = k_mean L^3 / (E I)`` log-uniform over
  [0.05, 150] (3.5 decades; the paper vehicle is 0.47, the paper's rig 127),
* body mass 150..2500 kg (log-uniform), length 2.5..5 m, bounce frequency 0.9..2.2 Hz,
* asymmetric springs (k2/k1 log-uniform in [0.6, 1.6]) and dampers (damping ratio 0.1..0.5
  per corner, drawn independently),
* every second vehicle with wheels (unsprung-to-corner-sprung mass ratio 0.06..0.25 per
  corner, tyre 5..12 times the spring, small tyre damping),

plus the flexible presets in ``config/`` (and ``flexride_ros/presets/`` if present).

Reference: the full Hermite FEM of the same vehicle (:func:`flexride_ros.solver.fem_system`
with the wheel DOFs appended here, independently of ``build_model``), discretized with the same
exact FOH (:func:`discretize`) at the same ``dt`` and run with the same :func:`simulate_batch`.
Its own convergence is shown by doubling the elements.

Roads: a 50 mm x 0.5 m half-sine bump at 10 m/s (3 s) and an ISO 8608 class C road at 20 m/s
(4 s, seed = vehicle index), rear input delayed by wheelbase / speed, dt = 1 ms.
Metric: relative L2 error ``||y - y_ref|| / ||y_ref||`` of bounce, pitch and deflection_mid.
"""

from __future__ import annotations

import dataclasses
import glob
import statistics
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexride_ros.cli.checks import OneLineParser
from flexride_ros.config import load_params, node_params
from flexride_ros.solver import (
    OutputMap,
    SecondOrderSystem,
    Stepper,
    build_model,
    discretize,
    fem_output_map,
    fem_system,
    make_road_source,
    params_from_mapping,
    simulate_batch,
)
from flexride_ros.solver.accuracy import (
    AUTO_FALLBACK_MODES,
    AUTO_MARGIN,
    AUTO_MIN_MODES,
    AUTO_PROBE_MODES,
    SAFETY,
    truncation_error_estimate,
)
from flexride_ros.solver.fem import fem_modes
from flexride_ros.solver.params import MAX_FLEXIBLE_MODES, params_to_flat

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "convergence.md"

DT = 1e-3  # s: the node's 1 kHz
OUTPUTS = ("bounce", "pitch", "deflection_mid")
TOL = {"bounce": 1e-3, "pitch": 1e-3, "deflection_mid": 5e-3}
BASES = ("analytical", "augmented", "fem")
MODES = (2, 4, 6, 8, 12, 16, 20, 24, 32)
AUTO = 0  # model.flexible_modes = 0: the count build_model picks per vehicle
#: the FEM modal basis gives the analytical basis's shapes to ~1e-6: a few counts show it
ESTIMATED = ("analytical", "augmented")  # bases whose warning is checked against the measurement
BASIS_MODES = {"analytical": MODES, "augmented": MODES + (AUTO,), "fem": (2, 6, 12)}
DEFAULT = ("augmented", AUTO)  # the chosen default (model.basis, model.flexible_modes)
FEM_ELEMENTS = 96  # reference mesh; its convergence: 48 vs 96 (and 192 with --fem-192)
COST_HEADING = "## Stepper cost (paper vehicle, 1 kHz; `python -m bench.convergence --cost`)"
STEPPER_BUDGET_US = 10.0  # README / solver bench goal for one Stepper.step()
BUMP = dict(kind="bump", speed=10.0, height=0.05, length=0.5, start=0.5, seconds=3.0)
ISO = dict(kind="iso8608", speed=20.0, road_class="C", length=200.0, seconds=4.0)
ROADS = ("bump", "iso")


@dataclass
class Vehicle:
    name: str
    flat: dict  # solver keys (dotted) without model.*


def _wheel_keys(rng, m_corner: float, k: float, corner: str) -> dict:
    mw = m_corner * rng.uniform(0.06, 0.25)
    return {
        f"wheels.{corner}.mass": mw,
        f"wheels.{corner}.tyre_stiffness": k * rng.uniform(5.0, 12.0),
        f"wheels.{corner}.tyre_damping": rng.uniform(0.0, 150.0),
    }


def random_vehicles(count: int = 30, seed: int = 14) -> list[Vehicle]:
    """``count`` random vehicles (seeded); even indices without, odd ones with wheels."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        L = rng.uniform(2.5, 5.0)
        m = float(np.exp(rng.uniform(np.log(150.0), np.log(2500.0))))
        fb = rng.uniform(0.9, 2.2)
        ksum = m * (2 * np.pi * fb) ** 2
        r = float(np.exp(rng.uniform(np.log(0.6), np.log(1.6))))  # k2 / k1
        k1, k2 = ksum / (1 + r), ksum * r / (1 + r)
        beta = float(np.exp(rng.uniform(np.log(0.05), np.log(150.0))))
        EI = 0.5 * ksum * L**3 / beta
        E = 210e9
        c1 = 2 * rng.uniform(0.1, 0.5) * np.sqrt(k1 * m / 2)
        c2 = 2 * rng.uniform(0.1, 0.5) * np.sqrt(k2 * m / 2)
        flat = {
            "vehicle.mass": m,
            "vehicle.length": L,
            "vehicle.youngs_modulus": E,
            "vehicle.area_moment": EI / E,
            "vehicle.density": 7850.0,
            "suspension.front.stiffness": k1,
            "suspension.front.damping": c1,
            "suspension.rear.stiffness": k2,
            "suspension.rear.damping": c2,
        }
        if i % 2:
            flat.update(_wheel_keys(rng, m / 2, k1, "front"))
            flat.update(_wheel_keys(rng, m / 2, k2, "rear"))
        out.append(Vehicle(f"r{i:02d}", {k: float(v) for k, v in flat.items()}))
    return out


def preset_vehicles() -> list[Vehicle]:
    """Flexible uniform-beam presets (rigid ones have no basis to choose)."""
    files = sorted(
        glob.glob(str(ROOT / "config" / "*.yaml"))
        + glob.glob(str(ROOT / "flexride_ros" / "presets" / "*.yaml"))
    )
    out = []
    for f in files:
        try:
            p = load_params(f, allowed_extra=_node_keys())
        except Exception as exc:  # a node file with keys the solver does not know
            print(f"# skipped {f}: {exc}", file=sys.stderr)
            continue
        if p.model.type != "flexible" or p.general_chassis:
            continue
        flat = {k: v for k, v in _flat(p).items() if not k.startswith(("model.", "output."))}
        out.append(Vehicle(Path(f).stem, flat))
    return out


def _node_keys() -> tuple[str, ...]:
    """Node parameter names (a node params file such as config/sim.yaml carries them)."""
    return tuple(node_params.node_parameter_names())


def _flat(p):
    return params_to_flat(p)


def params_for(v: Vehicle, basis: str, modes: int):
    return params_from_mapping(
        {**v.flat, "model.basis": basis, "model.flexible_modes": int(modes)}, source=v.name
    )


# ---------------------------------------------------------------------------- reference


def fem_reference(params, elements: int) -> tuple[SecondOrderSystem, OutputMap]:
    """Full FEM of the vehicle (beam DOFs, then one DOF per wheel) and its 3 outputs.

    Written here from the physics (model.md §6 plus a wheel: suspension between the wheel and
    the beam end, tyre between the road and the wheel), not with build_model's wheel code.
    The beam DOFs are then replaced by the coordinates of ALL the FEM's own free modes
    (:func:`fem_modes`, ``q_beam = Phi xi``): an exact change of coordinates (nothing is
    dropped) that keeps ``M^-1 K`` well scaled. In nodal coordinates ``M^-1 K`` spans
    ``w_max^2 / w_1^2 ~ 1e11`` at 192 elements and the discretized FEM drifted ~1e-3 from the
    converged answer; in modal coordinates 48 -> 96 -> 192 elements converge monotonically.
    """
    s0 = fem_system(params.vehicle, params.suspension, elements)
    o0 = fem_output_map(params.vehicle, elements)
    corners = [c for c in ("front", "rear") if getattr(params.wheels, c).mass > 0]
    nb = s0.n_dof
    N = nb + len(corners)
    M, C, K = (np.pad(a, (0, N - nb)) for a in (s0.M, s0.C, s0.K))
    K_in, C_in = np.pad(s0.K_in, ((0, N - nb), (0, 0))), np.pad(s0.C_in, ((0, N - nb), (0, 0)))
    for i, c in enumerate(corners):
        j = ("front", "rear").index(c)
        a = 0 if c == "front" else nb - 2  # beam end displacement DOF
        w = nb + i
        wh, sp = getattr(params.wheels, c), getattr(params.suspension, c)
        for mat, kk, kt in (
            (K, sp.stiffness, wh.tyre_stiffness),
            (C, sp.damping, wh.tyre_damping),
        ):
            mat[a, w] -= kk
            mat[w, a] -= kk
            mat[w, w] += kk + kt
        M[w, w] = wh.mass
        K_in[:, j] = 0.0
        C_in[:, j] = 0.0
        K_in[w, j] = wh.tyre_stiffness
        C_in[w, j] = wh.tyre_damping
    _, Phi = fem_modes(params.vehicle, params.suspension, elements, nb)
    T = np.eye(N)
    T[:nb, :nb] = Phi / np.sqrt(params.vehicle.mass)  # Phi^T M Phi = m I -> I

    def tr(A):
        return T.T @ A @ T

    names = tuple(f"xi_{i}" for i in range(nb)) + tuple(f"z_wheel_{c}" for c in corners)
    sysm = SecondOrderSystem(tr(M), tr(C), tr(K), T.T @ K_in, T.T @ C_in, names)

    def pad(A):
        return np.pad(A, ((0, 0), (0, N - nb))) @ T

    outs = OutputMap(o0.names, pad(o0.Cq), pad(o0.Cv), pad(o0.Ca), o0.Du, o0.Ddu, units=o0.units)
    return sysm, outs


def road(kind: str, wheelbase: float, seed: int, dt: float = DT) -> np.ndarray:
    """(N, 2) road samples (m) at dt."""
    spec = dict(BUMP if kind == "bump" else ISO)
    seconds = spec.pop("seconds")
    kind_ = spec.pop("kind")
    if kind_ == "iso8608":
        spec["seed"] = seed
    src = make_road_source(kind_, wheelbase=wheelbase, **spec)
    t = np.arange(int(round(seconds / dt)) + 1) * dt
    f, r = src.sample(t)
    return np.column_stack([f, r])


def simulate(system, outputs, u, dt: float = DT) -> np.ndarray:
    dm = discretize(system, outputs, dt)
    res = simulate_batch(dm, u, names=OUTPUTS, method="blocked")
    return res.outputs


def rel_l2(y: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per column ``||y - ref||_2 / ||ref||_2``."""
    return np.linalg.norm(y - ref, axis=0) / np.linalg.norm(ref, axis=0)


# ---------------------------------------------------------------------------- study


@dataclass
class Result:
    vehicle: str
    beta: float
    wheels: bool
    fem_conv: dict  # road -> (3,) rel. difference FEM N vs 2N
    err: dict  # (basis, modes, road) -> (3,)
    n_state: dict  # (basis, modes) -> state size
    warned: dict = dataclasses.field(
        default_factory=dict
    )  # (basis, modes) -> build_model's warning fired
    chosen: dict = dataclasses.field(
        default_factory=dict
    )  # (basis, modes) -> bending modes built (AUTO resolved)
    estimate: dict = dataclasses.field(
        default_factory=dict
    )  # (basis, modes) -> (3,) build_model's estimate


def beta_of(p) -> float:
    v, s = p.vehicle, p.suspension
    return (
        0.5
        * (s.front.stiffness + s.rear.stiffness)
        * v.length**3
        / (v.youngs_modulus * v.area_moment)
    )


def study_vehicle(
    v: Vehicle, seed: int, bases=BASES, modes=None, elements=FEM_ELEMENTS, fem_fine: bool = False
) -> Result:
    """Errors of every (basis, modes) against the FEM of ``elements`` on both roads.

    FEM convergence: ``fem_conv[road]`` = difference between ``elements // 2`` and
    ``elements`` (an upper bound of the reference's own error when the FEM converges at
    least linearly in h); with ``fem_fine`` also ``elements`` against ``2 elements``
    (``fem_conv[road + "_2x"]``).
    """
    p0 = params_for(v, "analytical", 2)
    wb = float(p0.vehicle.length)
    roads = {r: road(r, wb, seed) for r in ROADS}
    ref, conv = {}, {}
    sysf, outf = fem_reference(p0, elements)
    sysh, outh = fem_reference(p0, elements // 2)
    for r, u in roads.items():
        ref[r] = simulate(sysf, outf, u)
        conv[r] = rel_l2(simulate(sysh, outh, u), ref[r])
    if fem_fine:
        sys2, out2 = fem_reference(p0, 2 * elements)
        for r, u in roads.items():
            conv[r + "_2x"] = rel_l2(ref[r], simulate(sys2, out2, u))
    err, nst, warned, chosen, estimate = {}, {}, {}, {}, {}
    for b in bases:
        for n in modes if modes is not None else BASIS_MODES[b]:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = build_model(params_for(v, b, n))
            nst[(b, n)] = 2 * m.system.n_dof
            chosen[(b, n)] = m.params.model.flexible_modes
            if b in ESTIMATED:
                e = truncation_error_estimate(m)
                warned[(b, n)] = e is not None and any(SAFETY * e[k] > TOL[k] for k in OUTPUTS)
                if e is not None:
                    estimate[(b, n)] = np.array([e[k] for k in OUTPUTS])
            for r, u in roads.items():
                err[(b, n, r)] = rel_l2(simulate(m.system, m.outputs, u), ref[r])
    return Result(
        v.name, beta_of(p0), bool(p0.wheels.any), conv, err, nst, warned, chosen, estimate
    )


def run_study(vehicles, **kw) -> list[Result]:
    out = []
    for i, v in enumerate(vehicles):
        t = time.perf_counter()
        out.append(study_vehicle(v, seed=i, **kw))
        print(
            f"# {v.name}: beta {out[-1].beta:.3g}, wheels {out[-1].wheels}, "
            f"{time.perf_counter() - t:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    return out


# ---------------------------------------------------------------------------- cost


def stepper_cost_us(
    params, steps: int = 10000, repeats: int = 15
) -> tuple[int, int, float, float]:
    """(state size, outputs, us per Stepper.step at 1 kHz, ms of the first build_model).

    The step cost is the minimum over ``repeats`` blocks of ``steps`` steps: on a machine shared
    with other jobs the minimum is the stable estimate of the code's own cost.

    The build time is for a vehicle no cache has seen (mass nudged by 1e-9): mode roots,
    basis integrals and the truncation-error estimate included.
    """
    fresh = dataclasses.replace(
        params,
        vehicle=dataclasses.replace(
            params.vehicle, mass=params.vehicle.mass * (1 + 1e-9 * (1 + len(_SEEN)))
        ),
    )
    _SEEN.append(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter()
        m = build_model(fresh)
        build_ms = (time.perf_counter() - t) * 1e3
    dm = discretize(m.system, m.outputs, DT)
    st = Stepper(dm)
    rng = np.random.default_rng(0)
    f = (rng.normal(size=steps) * 1e-3).tolist()
    r = (rng.normal(size=steps) * 1e-3).tolist()
    step = st.step
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        for a, b in zip(f, r):
            step(a, b)
        samples.append((time.perf_counter() - t) / steps * 1e6)
    return dm.n_state, dm.n_outputs, min(samples), build_ms


_SEEN: list = []


def cost_table(configs, base_flat: dict) -> list[tuple]:
    rows = []
    for b, n in configs:
        p = params_from_mapping({**base_flat, "model.basis": b, "model.flexible_modes": n})
        label = str(n) if n != AUTO else f"auto ({build_model(p).params.model.flexible_modes})"
        rows.append((b, label, *stepper_cost_us(p)))
    return rows


# ---------------------------------------------------------------------------- tables


def _fmt(x: float) -> str:
    return f"{x:.1e}"


def summary_table(results: list[Result], bases=BASES) -> str:
    """Worst case over all vehicles per (basis, modes, road, output); 'ok' = all within TOL."""
    lines = [
        "| basis | modes | state | bump bounce | bump pitch | bump defl_mid "
        "| ISO bounce | ISO pitch | ISO defl_mid | vehicles within tol | warning right |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b in bases:
        for n in BASIS_MODES[b]:
            cells = []
            for r in ROADS:
                e = np.array([res.err[(b, n, r)] for res in results])
                cells += [_fmt(x) for x in e.max(axis=0)]
            ok = sum(
                all(
                    np.all(res.err[(b, n, r)] <= np.array([TOL[o] for o in OUTPUTS]))
                    for r in ROADS
                )
                for res in results
            )
            ns = max(res.n_state[(b, n)] for res in results)
            agree = "-"
            if all((b, n) in res.warned for res in results):
                right = [res.warned[(b, n)] == _outside(res, b, n) for res in results]
                wrong = [res.vehicle for res, r in zip(results, right) if not r]
                agree = f"{sum(right)}/{len(results)}" + (
                    f" ({', '.join(wrong)})" if wrong else ""
                )
            lines.append(
                f"| {b} | {_modes_cell(results, b, n)} | {ns} | "
                + " | ".join(cells)
                + f" | {ok}/{len(results)} | {agree} |"
            )
    return "\n".join(lines)


def _modes_cell(results: list[Result], b: str, n: int) -> str:
    if n != AUTO:
        return str(n)
    picked = [res.chosen[(b, n)] for res in results]
    return f"auto ({min(picked)}-{max(picked)})"


def _outside(res: Result, b: str, n: int) -> bool:
    return any(np.any(res.err[(b, n, r)] > np.array([TOL[o] for o in OUTPUTS])) for r in ROADS)


def estimator_table(results: list[Result], bases=ESTIMATED) -> str:
    """How the estimate compares with the measured error (worst road) where it matters: on every
    (vehicle, basis, modes, output) with a measured error above a tenth of its tolerance, the
    smallest and the median of estimate / measured (below 1: the estimate is low)."""
    lines = [
        "| basis | modes | cases | smallest estimate / error | median | case of the smallest |",
        "|---|---|---|---|---|---|",
    ]
    for b in bases:
        for n in BASIS_MODES[b]:
            ratios = []
            for res in results:
                if (b, n) not in res.estimate:
                    continue
                meas = np.max([res.err[(b, n, r)] for r in ROADS], axis=0)
                for k, o in enumerate(OUTPUTS):
                    if meas[k] > 0.1 * TOL[o]:
                        ratios.append((res.estimate[(b, n)][k] / meas[k], f"{res.vehicle} {o}"))
            if not ratios:
                continue
            lo = min(ratios)
            med = statistics.median(r for r, _ in ratios)
            lines.append(
                f"| {b} | {_modes_cell(results, b, n)} | {len(ratios)} | "
                f"{lo[0]:.2f} | {med:.2f} | {lo[1]} |"
            )
    return "\n".join(lines)


def _worst_ratio(res: Result, b: str, n: int) -> float:
    """Largest error / tolerance over both roads and the three outputs."""
    tol = np.array([TOL[o] for o in OUTPUTS])
    return float(max(np.max(res.err[(b, n, r)] / tol) for r in ROADS))


def vehicle_table(results: list[Result], basis: str, modes: int) -> str:
    lines = [
        "| vehicle | beta = k L^3/EI | wheels | modes | FEM 2x diff (worst) "
        "| bump bounce | bump pitch | bump defl | ISO bounce | ISO pitch | ISO defl "
        "| worst / tolerance |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for res in results:
        fc = max(float(np.max(res.fem_conv[r])) for r in ROADS)
        cells = [_fmt(x) for r in ROADS for x in res.err[(basis, modes, r)]]
        lines.append(
            f"| {res.vehicle} | {res.beta:.3g} | {'yes' if res.wheels else 'no'} | "
            f"{res.chosen[(basis, modes)]} | {_fmt(fc)} | "
            + " | ".join(cells)
            + f" | {_worst_ratio(res, basis, modes):.2f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m bench.convergence", description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=30, help="random vehicles (default 30)")
    ap.add_argument("--seed", type=int, default=14)
    ap.add_argument("--quick", action="store_true", help="4 random vehicles, no file written")
    ap.add_argument(
        "--cost", action="store_true", help="only the Stepper cost per step (old vs new default)"
    )
    ap.add_argument("--no-write", action="store_true", help="do not write docs/convergence.md")
    ap.add_argument(
        "--write-cost",
        action="store_true",
        help="with --cost: replace the cost section of docs/convergence.md",
    )
    a = ap.parse_args(argv)
    cost_cfgs = [("analytical", 2)] + [
        ("augmented", n) for n in MODES + (MAX_FLEXIBLE_MODES, AUTO)
    ]
    paper = _flat(load_params(ROOT / "config" / "paper.yaml"))
    paper = {k: v for k, v in paper.items() if not k.startswith("model.")}
    if a.cost:
        cost = _cost_md(cost_table(cost_cfgs, paper))
        print(cost)
        if a.write_cost and DOC.exists():  # replace the cost section of the study's page
            head = DOC.read_text().split(COST_HEADING)[0]
            DOC.write_text(head + COST_HEADING + "\n\n" + cost + "\n")
            print(f"updated the cost section of {DOC.relative_to(ROOT)}")
        return 0
    vehicles = random_vehicles(4 if a.quick else a.count, a.seed) + preset_vehicles()
    t0 = time.perf_counter()
    results = run_study(vehicles)
    elapsed = time.perf_counter() - t0
    summ = summary_table(results)
    print(summ)
    print(estimator_table(results))
    if a.quick or a.no_write:
        return 0
    cost = _cost_md(cost_table(cost_cfgs, paper))
    print(cost)
    DOC.write_text(_doc(results, summ, cost, elapsed, a))
    print(f"wrote {DOC.relative_to(ROOT)}")
    return 0


def _cost_md(rows) -> str:
    base = rows[0][4]
    lines = [
        "| basis | modes | state size | outputs | Stepper.step (us) | vs analytical 2 "
        f"| budget {STEPPER_BUDGET_US:g} us | first build_model (ms) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for b, n, ns, ny, us, build_ms in rows:
        lines.append(
            f"| {b} | {n} | {ns} | {ny} | {us:.2f} | {us / base:.2f}x | "
            f"{'ok' if us <= STEPPER_BUDGET_US else 'OVER'} | {build_ms:.0f} |"
        )
    return "\n".join(lines)


def _doc(results, summ, cost, elapsed, a) -> str:
    n_all = len(results)
    auto_ok = sum(not _outside(res, *DEFAULT) for res in results)
    picked = {res.vehicle: res.chosen[DEFAULT] for res in results}
    worst = max(results, key=lambda r: _worst_ratio(r, *DEFAULT))
    fixed_all = [
        n
        for n in BASIS_MODES["augmented"]
        if n != AUTO and all(not _outside(r, "augmented", n) for r in results)
    ]
    wheeled = [r for r in results if r.wheels]
    low = min(picked.values())
    at_low = sum(1 for v in picked.values() if v == low)
    top = max(picked, key=picked.get)
    return "\n".join(
        [
            "# Convergence of the modal model against a full FEM",
            "",
            "Generated by `python -m bench.convergence` (`make convergence`); "
            "do not edit by hand.",
            f"{n_all} vehicles ({a.count} random, seed {a.seed}, plus the flexible presets), "
            f"reference FEM {FEM_ELEMENTS} elements, dt = {DT * 1e3:g} ms, run time "
            f"{elapsed:.0f} s.",
            "",
            "## Worst relative L2 error over all vehicles",
            "",
            f"Tolerances: bounce, pitch {TOL['bounce']:.0e}; deflection_mid "
            f"{TOL['deflection_mid']:.0e}. `state` is the largest state size (2 x DOF, with "
            "wheels). `auto (a-b)`: `model.flexible_modes: 0`, the count build_model picks per "
            "vehicle (from a to b here). `warning right`: vehicles on which build_model's "
            "truncation-error warning fired exactly when the measured error is outside a "
            "tolerance (the vehicles where it did not are named).",
            "",
            summ,
            "",
            f"## Every vehicle with the default ({DEFAULT[0]} basis, `model.flexible_modes: 0`: "
            "automatic)",
            "",
            "`modes`: the count picked. `FEM 2x diff`: relative L2 difference of the reference "
            f"FEM at half its elements ({FEM_ELEMENTS // 2} vs {FEM_ELEMENTS}), worst output and "
            "road. `worst / tolerance`: the largest measured error over both roads and the three "
            "outputs, over its tolerance.",
            "",
            vehicle_table(results, *DEFAULT),
            "",
            "## The estimate against the measured error",
            "",
            "build_model's estimate (`flexride_ros/solver/accuracy.py`: the omitted free-free "
            "modes driven by the model's own suspension forces on the same two roads) over the "
            "measured error, on every vehicle and output whose measured error exceeds a tenth of "
            f"its tolerance. The warning fires when {SAFETY:g} x the estimate exceeds a "
            f"tolerance; the automatic count is the fewest from {AUTO_MIN_MODES} with {SAFETY:g} "
            f"x the estimate within {AUTO_MARGIN:g} of every tolerance.",
            "",
            estimator_table(results),
            "",
            "## Decision: default `model.basis: augmented`, `model.flexible_modes: 0` (automatic)",
            "",
            f"* The automatic count meets the tolerances on {auto_ok} of the {n_all} vehicles; "
            f"the closest is {worst.vehicle} (beta {worst.beta:.3g}, {picked[worst.vehicle]} "
            f"modes) at {_worst_ratio(worst, *DEFAULT):.2f} of a tolerance. It picks {low} modes "
            f"on {at_low} vehicles and at most {picked[top]} ({top}, beta "
            f"{results[[r.vehicle for r in results].index(top)].beta:.3g}).",
            "* A fixed count would have to serve the worst vehicle: among the counts studied, "
            "augmented "
            + (", ".join(str(n) for n in fixed_all) if fixed_all else "none")
            + f" meet{'s' if len(fixed_all) == 1 else ''} all {n_all}, on every vehicle at the "
            "cost of the worst one; the automatic count spends modes only where the estimate says "
            "they are needed.",
            f"* Vehicles WITH wheels ({len(wheeled)} here) converge fast: the tyre and the "
            "unsprung mass filter the road. Vehicles WITHOUT wheels (the paper's model and the "
            "presets: the road acts on the spring and the damper directly) converge slowly, "
            "about as n^-3: every FOH step changes the damper force `c u'` stepwise and so "
            "excites every bending mode. The count needed grows with beta = k L^3 / EI and is "
            "not set by a frequency cut-off.",
            "* The plain `analytical` basis (and `fem`, the same shapes) also misses the bending "
            "content of the rigid-like modes; on the undamped rig that shows as a frequency "
            "error that accumulates as phase, which the estimate does not cover (its "
            "estimate/error ratio there is ~0): use `augmented`.",
            "* With actuator inputs the automatic count is the passive vehicle's; where the "
            "estimate does not apply (general chassis: offset springs, segments, lumped masses) "
            f"it is {AUTO_FALLBACK_MODES}.",
            f"* Cost: the table below. The automatic search builds a {AUTO_PROBE_MODES}-mode "
            "probe, whose suspension forces drive the estimate of every count, then the model "
            "and its own estimate (the `first build_model` column: `auto` against the fixed "
            "count it picks). It runs when a model is built: at the node's start, not on "
            "parameter changes, where the running node keeps its count (the state size cannot "
            "change while running).",
            "",
            COST_HEADING,
            "",
            cost,
            "",
        ]
    )


if __name__ == "__main__":
    raise SystemExit(main())
