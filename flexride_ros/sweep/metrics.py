"""Sweep metrics and the evaluation of one case (runs on the Dask workers).

Method ``time``: the case's model (:func:`~flexride_ros.solver.build_model`, exact FOH
discretization at ``rate_hz``) driven over one pass of a seeded ISO 8608 road of
``length_m`` (:func:`~flexride_ros.solver.make_road_source` ``iso8608``, periodic, the rear
input delayed by wheelbase / speed) by :func:`~flexride_ros.solver.simulate_batch`; the
first ``discard_s`` (start-up transient) are left out of every metric. Comfort values come
from :func:`~flexride_ros.solver.comfort_metrics` (ISO 2631-1 Wk on ``accel_cg``), as
``flexride comfort`` computes them.

Method ``spectral``: :func:`flexride_ros.solver.spectral.spectral_response` for the road
class at the speed (stationary random response from H(jw) and the road PSD); it gives RMS
values only, so peak, VDV and MTVV metrics are ``time``-only.

RMS values are about zero (the road and the responses about static equilibrium have zero
mean). Where a metric takes front and rear, it is the larger of the two.
"""

from __future__ import annotations

import difflib
import itertools
import json
import math
import os
import socket
import time as _time
import warnings
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from flexride_ros.solver import disk_memo
from flexride_ros.solver.comfort import comfort_metrics
from flexride_ros.solver.params import ParamsError, params_from_mapping
from flexride_ros.solver.road import make_road_source


@dataclass(frozen=True)
class Metric:
    name: str
    unit: str
    doc: str
    methods: tuple[str, ...]
    outputs: tuple[str, ...] = ()  # model outputs it reads
    kind: str = "rms"  # rms | peak | comfort
    needs_wheels: bool = False


_BOTH = ("spectral", "time")
_TIME = ("time",)
_SUSP = ("susp_defl_front", "susp_defl_rear")
_TYRE = ("tyre_load_front", "tyre_load_rear")

METRICS: dict[str, Metric] = {
    m.name: m
    for m in (
        Metric(
            "a_w",
            "m/s^2",
            "ISO 2631-1 Wk-weighted RMS vertical acceleration at the CG (accel_cg)",
            _BOTH,
            ("accel_cg",),
            "comfort",
        ),
        Metric(
            "vdv",
            "m/s^1.75",
            "vibration dose value of the Wk-weighted accel_cg over the evaluated run",
            _TIME,
            ("accel_cg",),
            "comfort",
        ),
        Metric(
            "mtvv",
            "m/s^2",
            "maximum transient vibration value (max 1 s running RMS, Wk, accel_cg)",
            _TIME,
            ("accel_cg",),
            "comfort",
        ),
        Metric("accel_cg_rms", "m/s^2", "unweighted RMS of accel_cg", _BOTH, ("accel_cg",)),
        Metric(
            "susp_travel_rms",
            "m",
            "RMS suspension deflection, the larger of front and rear",
            _BOTH,
            _SUSP,
        ),
        Metric(
            "susp_travel_peak",
            "m",
            "peak |suspension deflection|, the larger of front and rear",
            _TIME,
            _SUSP,
            "peak",
        ),
        Metric(
            "tyre_load_rms",
            "N",
            "RMS dynamic tyre load, the larger of the corners with a wheel",
            _BOTH,
            _TYRE,
            needs_wheels=True,
        ),
        Metric(
            "tyre_load_peak",
            "N",
            "peak |dynamic tyre load|, the larger of the corners with a wheel",
            _TIME,
            _TYRE,
            "peak",
            needs_wheels=True,
        ),
        Metric(
            "deflection_mid_rms",
            "m",
            "RMS mid-span bending deflection v(L/2)",
            _BOTH,
            ("deflection_mid",),
        ),
        Metric(
            "deflection_mid_peak",
            "m",
            "peak |mid-span bending deflection v(L/2)|",
            _TIME,
            ("deflection_mid",),
            "peak",
        ),
    )
}
#: Generic metrics of any model output: ``rms:NAME`` (both methods), ``peak:NAME`` (time).
GENERIC = {"rms": _BOTH, "peak": _TIME}


def metric_unit(name: str) -> str:
    if name in METRICS:
        return METRICS[name].unit
    return ""


def _metric(name: str) -> Metric:
    if name in METRICS:
        return METRICS[name]
    kind, _, output = name.partition(":")
    return Metric(name, "", f"{kind} of {output}", GENERIC[kind], (output,), kind)


def check_metrics(
    names: Sequence, method: str, flats: Sequence[Mapping[str, Any]]
) -> tuple[str, ...]:
    """Validate metric names for ``method``; raises ``ValueError(message, index)``."""
    out = []
    known = list(METRICS) + ["rms:OUTPUT", "peak:OUTPUT"]
    output_names = None
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise ValueError(f"expected a metric name, got {name!r}", i)
        kind, sep, output = name.partition(":")
        if name not in METRICS and not (sep and kind in GENERIC and output):
            hint = difflib.get_close_matches(name, list(METRICS), n=1, cutoff=0.6)
            more = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ValueError(f"unknown metric {name!r}{more}; known: {', '.join(known)}", i)
        m = _metric(name)
        if method not in m.methods:
            raise ValueError(
                f"metric {name!r} is not available for method {method} (only for "
                f"{', '.join(m.methods)}): {method} gives "
                + ("RMS values only" if method == "spectral" else "no such value"),
                i,
            )
        if m.needs_wheels:
            for flat in flats:
                if not (
                    flat.get("wheels.front.mass", 0) > 0 or flat.get("wheels.rear.mass", 0) > 0
                ):
                    raise ValueError(
                        f"metric {name!r} needs wheels "
                        "(wheels.front.mass or wheels.rear.mass > 0, with a tyre) in every case",
                        i,
                    )
        if sep:
            if output_names is None:
                output_names = _output_names(flats)
            if output_names is not None and output not in output_names:
                hint = difflib.get_close_matches(output, output_names, n=1, cutoff=0.6)
                more = f" (did you mean {hint[0]!r}?)" if hint else ""
                raise ValueError(f"metric {name!r}: the model has no output {output!r}{more}", i)
        if name in out:
            raise ValueError(f"metric {name!r} is listed twice", i)
        out.append(name)
    if not out:
        raise ValueError("expected at least one metric")
    return tuple(out)


def _output_names(flats) -> tuple[str, ...] | None:
    """Output names of the first case that validates (None if none does)."""
    from flexride_ros.solver import build_model

    for flat in flats:
        try:
            return tuple(build_model(params_from_mapping(flat, source="case")).outputs.names)
        except ParamsError:
            continue
    return None


# ------------------------------------------------------------------------------ evaluation


def _worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _one_line(exc: BaseException) -> str:
    return _one_line_text(f"{type(exc).__name__}: {exc}")


def _one_line_text(text: str, limit: int = 500) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _ModelCache:
    """The last built model (consecutive cases of a task usually share their parameters), its
    discretizations and its spectral results.

    ``roads``: the ``(road_class, speed_mps)`` of the spectral cases that share the current
    parameters (set by :func:`evaluate_cases`); the first of them computes all (one
    :func:`~flexride_ros.solver.spectral.spectral_responses` call)."""

    def __init__(self) -> None:
        self.key = None
        self.model = None
        self.discrete: dict[float, Any] = {}
        self.spectral: dict[tuple, Any] = {}
        self.roads: list[tuple] = []
        self.warnings: list[str] = []  # warnings of building the model

    def get(self, flat: Mapping[str, Any]):
        from flexride_ros.solver import build_model

        key = json.dumps(flat, sort_keys=True)
        if key != self.key:
            self.key, self.model, self.discrete, self.warnings = None, None, {}, []
            self.spectral = {}
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                self.model = build_model(params_from_mapping(flat, source="case"))
            self.warnings = [str(w.message) for w in caught]
            self.key = key
        return self.model

    def discretized(self, flat, rate_hz: float):
        from flexride_ros.solver import discretize

        model = self.get(flat)
        if rate_hz not in self.discrete:
            self.discrete[rate_hz] = discretize(
                model, 1.0 / rate_hz
            )  # model.acceleration_output applies
        return model, self.discrete[rate_hz]


def _present(names: Iterable[str], available: Sequence[str], metric: str) -> list[str]:
    got = [n for n in names if n in available]
    if not got:
        raise ValueError(f"metric {metric}: the model has none of the outputs {', '.join(names)}")
    return got


def _time_metrics(task: Mapping, cache: _ModelCache) -> dict[str, float]:
    from flexride_ros.solver import simulate_batch

    rate, speed, length = task["rate_hz"], task["speed_mps"], task["length_m"]
    model, dm = cache.discretized(task["flat"], rate)
    metrics = [_metric(n) for n in task["metrics"]]
    needed: list[str] = []
    per_metric = {}
    for m in metrics:
        got = _present(m.outputs, dm.output_names, m.name)
        per_metric[m.name] = got
        needed += [g for g in got if g not in needed]
    source = make_road_source(
        "iso8608",
        road_class=task["road_class"],
        seed=int(task["seed"]),
        length=length,
        speed=speed,
        wheelbase=model.wheelbase,
    )
    n = int(round(length / speed * rate))
    t = np.arange(n) / rate
    u = np.column_stack(source.sample(t))
    if dm.n_inputs > u.shape[1]:  # actuator force inputs: passive (0 N)
        u = np.hstack([u, np.zeros((n, dm.n_inputs - u.shape[1]))])
    res = simulate_batch(dm, u, names=needed)
    start = int(round(task["discard_s"] * rate))
    comfort = None
    out = {}
    for m in metrics:
        if m.kind == "comfort":
            if comfort is None:
                comfort = comfort_metrics(res["accel_cg"], rate, "Wk", discard_s=task["discard_s"])
            out[m.name] = float(getattr(comfort, m.name))
            continue
        values = []
        for name in per_metric[m.name]:
            y = res[name][start:]
            values.append(
                float(np.sqrt(np.mean(y * y))) if m.kind == "rms" else float(np.max(np.abs(y)))
            )
        out[m.name] = max(values)
    return out


def _spectral_outputs(metrics: Sequence[str], available: Sequence[str]) -> list[str]:
    """The model outputs the spectral metrics read (those the model has)."""
    need: list[str] = []
    for name in metrics:
        m = _metric(name)
        need += [o for o in m.outputs if o in available and o not in need]
    return need


def _spectral_metrics(task: Mapping, cache: _ModelCache) -> dict[str, float]:
    from flexride_ros.solver.spectral import spectral_responses

    model = cache.get(task["flat"])
    road = (task["road_class"], float(task["speed_mps"]))
    res = cache.spectral.get(road)
    if res is None:  # this case's road and the other roads of the same parameters, at once
        roads = [road] + [r for r in dict.fromkeys(cache.roads) if r != road]
        roads = [r for r in roads if r not in cache.spectral]
        outputs = _spectral_outputs(task["metrics"], model.outputs.names)
        try:
            results = spectral_responses(model, roads, outputs=outputs, weightings=("Wk",))
        except Exception:  # noqa: BLE001 - then this case's road alone: its own error, if any
            roads = [road]
            results = spectral_responses(model, roads, outputs=outputs, weightings=("Wk",))
        cache.spectral.update(zip(roads, results))
        res = cache.spectral[road]
    out = {}
    for name in task["metrics"]:
        m = _metric(name)
        if m.kind == "comfort":
            out[name] = float(res.a_w)
            continue
        got = _present(m.outputs, tuple(res.rms), name)
        out[name] = max(float(res.rms[g]) for g in got)
    return out


def evaluate_case(task: Mapping, cache: _ModelCache | None = None) -> dict[str, Any]:
    """Metrics of one case (a :meth:`Case.task` dict) as a result row; never raises.

    The row holds ``case_id``, one float per metric (NaN on failure), ``error`` (None, or
    one line ``ExceptionType: message``), ``warning`` (None, or the warnings the solver raised
    for the case, e.g. a truncation estimate of the model, joined into one line: recorded
    instead of printed once per case), ``elapsed_s`` (wall time of the case) and ``worker``
    (``host:pid`` of the process that evaluated it).
    """
    cache = cache or _ModelCache()
    t0 = _time.perf_counter()
    row: dict[str, Any] = {"case_id": task["case_id"], "warning": None}
    try:
        if task.get("error"):  # the parameter combination did not validate (spec.Case.error)
            row.update({name: math.nan for name in task["metrics"]})
            row["error"] = task["error"]
            row["elapsed_s"] = 0.0
            row["worker"] = _worker()
            return row
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            values = (_time_metrics if task["method"] == "time" else _spectral_metrics)(
                task, cache
            )
        messages = list(dict.fromkeys(cache.warnings + [str(w.message) for w in caught]))
        row["warning"] = _one_line_text("; ".join(messages)) if messages else None
        for name in task["metrics"]:
            if not math.isfinite(values[name]):
                raise FloatingPointError(f"metric {name} is not finite ({values[name]})")
        row.update(values)
        row["error"] = None
    except Exception as exc:  # noqa: BLE001 - a failing case is recorded, not raised
        row.update({name: math.nan for name in task["metrics"]})
        row["error"] = _one_line(exc)
    row["elapsed_s"] = _time.perf_counter() - t0
    row["worker"] = _worker()
    return row


def evaluate_cases(tasks: Sequence[Mapping]) -> list[dict[str, Any]]:
    """:func:`evaluate_case` over a batch of tasks (one Dask task), sharing the model cache.

    Consecutive tasks with the same parameters share one model; their spectral roads are
    computed together. Results the solver would keep on disk between processes
    (:mod:`flexride_ros.solver.disk_memo`) are not kept for the cases of a sweep.
    """
    cache = _ModelCache()
    rows = []
    with disk_memo.skipped():
        for i, task in enumerate(tasks):
            if i == 0 or task["flat"] != tasks[i - 1]["flat"]:
                flat = task["flat"]
                cache.roads = [
                    (t["road_class"], float(t["speed_mps"]))
                    for t in itertools.takewhile(lambda t, f=flat: t["flat"] == f, tasks[i:])
                    if t["method"] == "spectral" and not t.get("error")
                ]
            rows.append(evaluate_case(task, cache))
    return rows
