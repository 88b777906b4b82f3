"""Sweep specification: YAML parsing with line numbers, validation, case generation.

A spec is a YAML mapping (see ``config/sweep.yaml``)::

    base: paper                 # preset name, or a params file (relative to the spec)
    fixed: {wheels.front.mass: 40, ...}   # solver keys set in every case
    method: spectral            # spectral | time
    design: lhs                 # grid (default) | lhs
    samples: 32                 # lhs: number of design points
    seed: 7                     # lhs: scipy.stats.qmc.LatinHypercube seed
    parameters:                 # vehicle.*, suspension.*, wheels.*, model.* keys
      suspension.front.damping: [1500, 2500, 3500]          # values (grid) / choices (lhs)
      suspension.front.stiffness: {min: 25000, max: 45000, num: 3}   # grid: linspace; lhs: range
      suspension.rear.damping: {min: 1000, max: 5000, log: true}     # log spacing / sampling
    road: {classes: [B, C], speeds_mps: [10, 20], seeds: [1, 2], length_m: 500}
    time: {rate_hz: 1000, discard_s: 2}                    # method time only
    metrics: [a_w, susp_travel_rms, ...]
    plot: {kind: pareto}        # or {kind: heatmap, x: KEY, y: KEY, metric: NAME}

Cases are the design points crossed with road classes, speeds and (method ``time`` only)
road seeds, in that nesting order. Every value of a swept key is checked by
:func:`~flexride_ros.solver.params_from_mapping` (the ``--params`` file validation) on top
of ``base`` and ``fixed``; a value that is invalid in every case it appears in is a spec
error, while a case whose *combination* of values is invalid (e.g. overlapping spring
attachments) is a failing case, recorded in the results. Spec errors are
:class:`SpecError` with one line ``FILE:LINE: KEY: reason``.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from flexride_ros.config.node_params import node_parameter_names
from flexride_ros.config.params_file import load_params, load_preset, parse_yaml
from flexride_ros.solver import ParamsError, comfort_metrics, params_from_mapping
from flexride_ros.solver.params import MAX_DEPTH, MAX_KEYS, PRESETS, SOLVER_SPECS, params_to_flat

from .metrics import METRICS, check_metrics

METHODS = ("spectral", "time")
DESIGNS = ("grid", "lhs")
SWEEPABLE_PREFIXES = ("vehicle.", "suspension.", "wheels.", "model.")
TOP_KEYS = (
    "base",
    "fixed",
    "method",
    "design",
    "samples",
    "seed",
    "parameters",
    "road",
    "time",
    "metrics",
    "plot",
    "description",
)
ROAD_KEYS = ("classes", "speeds_mps", "seeds", "length_m")
TIME_KEYS = ("rate_hz", "discard_s")
PLOT_KEYS = ("kind", "x", "y", "metric")
ROAD_CLASSES = tuple("ABCDEFGH")
#: Largest number of cases a spec may generate (a guard against a typo in ``num``).
MAX_CASES = 1_000_000


class SpecError(ValueError):
    """A sweep spec is invalid; the one-line message names the file, line and key."""


@dataclass(frozen=True)
class Case:
    """One evaluation: a parameter mapping on one road at one speed.

    ``flat`` holds every solver key of the case (``base`` + ``fixed`` + design point),
    normalized by kind so that equal cases hash equally; ``point`` the swept keys only.
    ``error`` is set when the parameter combination does not validate (the case is then
    recorded as failed without being run).
    """

    case_id: str
    index: int
    method: str
    flat: Mapping[str, Any]
    point: Mapping[str, Any]
    road_class: str
    speed_mps: float
    seed: int | None
    length_m: float
    rate_hz: float
    discard_s: float
    error: str | None = None

    def task(self, metrics: tuple[str, ...]) -> dict:
        """A plain picklable dict for :func:`flexride_ros.sweep.metrics.evaluate_case`."""
        return {
            "case_id": self.case_id,
            "method": self.method,
            "flat": dict(self.flat),
            "road_class": self.road_class,
            "speed_mps": self.speed_mps,
            "seed": self.seed,
            "length_m": self.length_m,
            "rate_hz": self.rate_hz,
            "discard_s": self.discard_s,
            "metrics": list(metrics),
            "error": self.error,
        }


@dataclass(frozen=True)
class SweepSpec:
    path: str
    text: str
    method: str
    design: str
    keys: tuple[str, ...]  # swept solver keys, in spec order
    key_kinds: Mapping[str, str]  # key -> its Param's kind (float, int, str, bool)
    metrics: tuple[str, ...]
    cases: tuple[Case, ...]
    plot: Mapping[str, Any] = field(default_factory=dict)

    @property
    def case_ids(self) -> tuple[str, ...]:
        return tuple(c.case_id for c in self.cases)


# ------------------------------------------------------------------------------ YAML lines


def _lines(
    node: yaml.Node, source: str = "<spec>", path: tuple = (), out: dict | None = None
) -> dict[tuple, int]:
    """1-based line of every mapping key and sequence item of a composed YAML node, by path.

    Refuses, as params files are refused (:mod:`flexride_ros.solver.params`), a key given twice
    in a mapping (PyYAML keeps the last silently), a document whose aliases expand to more than
    ``MAX_KEYS`` keys and items (a "billion laughs" file: counted while walking, before anything
    is expanded) and nesting deeper than ``MAX_DEPTH``.
    """
    out = {} if out is None else out
    if len(path) > MAX_DEPTH:
        raise SpecError(
            f"{source}: nested deeper than {MAX_DEPTH} levels (at {'.'.join(map(str, path))})"
        )
    if isinstance(node, yaml.MappingNode):
        seen: dict[object, int] = {}
        for knode, vnode in node.value:
            line = knode.start_mark.line + 1
            if isinstance(knode, yaml.ScalarNode) and knode.tag != "tag:yaml.org,2002:merge":
                if knode.value in seen:
                    name = ".".join(
                        str(p) for p in path + (knode.value,) if not isinstance(p, int)
                    )
                    raise SpecError(
                        f"{source}:{line}: duplicate key {name} "
                        f"(first at line {seen[knode.value]})"
                    )
                seen[knode.value] = line
            p = path + (knode.value,)
            _count(out, source, MAX_KEYS)
            out.setdefault(p, line)
            _lines(vnode, source, p, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            p = path + (i,)
            _count(out, source, MAX_KEYS)
            out.setdefault(p, item.start_mark.line + 1)
            _lines(item, source, p, out)
    return out


def _count(out: dict, source: str, limit: int) -> None:
    n = out.get("#visited", 0) + 1  # visits, aliased nodes once per use (out's paths are unique)
    if n > limit:
        raise SpecError(
            f"{source}: more than {limit} keys and list items once its YAML aliases are expanded "
            "(an alias bomb?); write the values out"
        )
    out["#visited"] = n


class _Doc:
    """The parsed spec with a way to raise errors at the line of a path."""

    def __init__(self, source: str, text: str) -> None:
        self.source = source

        self.data, root = parse_yaml(text, source, SpecError, spec=True)
        self.lines = _lines(root, source) if root is not None else {}
        self.lines.pop("#visited", None)

    def line(self, path: tuple) -> int | None:
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return None

    def where(self, path: tuple) -> str:
        line = self.line(path)
        return f"{self.source}:{line}" if line else self.source

    def fail(self, path: tuple, reason: str):
        name = ".".join(str(p) for p in path if not isinstance(p, int)) or "spec"
        raise SpecError(f"{self.where(path)}: {name}: {reason}")


def _unknown(doc: _Doc, path: tuple, key: str, known) -> None:
    hint = difflib.get_close_matches(str(key), list(known), n=1, cutoff=0.6)
    more = f" (did you mean {hint[0]!r}?)" if hint else ""
    doc.fail(path + (key,), f"unknown key{more}; expected one of {', '.join(known)}")


def _mapping(doc: _Doc, path: tuple, value, known=None) -> dict:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        doc.fail(path, f"expected a mapping, got {_show(value)}")
    if known is not None:
        for k in value:
            if k not in known:
                _unknown(doc, path, k, known)
    return dict(value)


def _show(v) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _number(doc: _Doc, path: tuple, v, *, positive=False, nonneg=False, integer=False) -> float:
    # the loader reads numbers (4e-06, 1_500 included): a string here is quoted or not a number
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        doc.fail(path, f"expected a number, got {_show(v)}")
    try:
        f = float(v)
    except (ValueError, OverflowError):
        doc.fail(path, f"expected a number, got {_show(v)}")
    if not math.isfinite(f):
        doc.fail(path, f"must be finite, got {_show(v)}")
    if positive and not f > 0:
        doc.fail(path, f"must be > 0, got {f:g}")
    if nonneg and f < 0:
        doc.fail(path, f"must be >= 0, got {f:g}")
    if integer:
        if f != int(f):
            doc.fail(path, f"expected an integer, got {_show(v)}")
        return int(f)
    return f


def _list(doc: _Doc, path: tuple, v, what: str) -> list:
    if v is None:
        doc.fail(path, f"expected a list of {what}, got nothing")
    if not isinstance(v, (list, tuple)):
        v = [v]
    if not v:
        doc.fail(path, f"expected a non-empty list of {what}")
    return list(v)


# ------------------------------------------------------------------------------ base params


def _flatten(doc: _Doc, path: tuple, mapping: Mapping, prefix: str = "", out=None, lines=None):
    out = {} if out is None else out
    lines = {} if lines is None else lines
    for k, v in mapping.items():
        p = path + (k,)
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            _flatten(doc, p, v, name + ".", out, lines)
        else:
            out[name] = v
            lines[name] = doc.line(p)
    return out, lines


def _normalize(key: str, value):
    """A validated value in a canonical type (for hashing, Parquet columns and the solver)."""
    kind = SOLVER_SPECS[key].kind if key in SOLVER_SPECS else None
    if kind == "float":
        return float(value)
    if kind == "int":
        return int(value)
    if kind == "floats":
        return [float(x) for x in value]
    return value


def _base_flat(doc: _Doc, data: Mapping) -> dict:
    base = data.get("base", "paper")
    path = ("base",)
    try:
        if not isinstance(base, str) or not base:
            doc.fail(
                path,
                f"expected a preset name ({', '.join(PRESETS)}) or a params file, "
                f"got {_show(base)}",
            )
        if base in PRESETS:
            params = load_preset(base)
        else:
            file = Path(base)
            if not file.is_absolute():
                file = Path(doc.source).resolve().parent / file
            if not file.is_file():
                doc.fail(
                    path,
                    f"{base!r} is neither a preset ({', '.join(PRESETS)}) nor a params file "
                    f"(looked for {file})",
                )
            params = load_params(file, allowed_extra=node_parameter_names())
    except ParamsError as exc:
        doc.fail(path, str(exc))
    flat = params_to_flat(params)
    if params.output.stations is None:
        del flat["output.stations"]  # default stations follow vehicle.length when it is swept
    return flat


def _check_params(doc: _Doc, flat: Mapping, lines: Mapping[str, int | None]) -> None:
    try:
        params_from_mapping(flat, source=doc.source, lines={k: v for k, v in lines.items() if v})
    except ParamsError as exc:
        raise SpecError(" ".join(str(exc).split())) from None


# ------------------------------------------------------------------------------ parameters


def _axis(doc: _Doc, design: str, key: str, spec) -> dict:
    """One swept key: {'values': [...]} or {'min', 'max', 'num', 'log'} with paths of each
    value."""
    path = ("parameters", key)
    kind = SOLVER_SPECS[key].kind
    if isinstance(spec, Mapping):
        allowed = ("min", "max", "num", "log") if design == "grid" else ("min", "max", "log")
        for k in spec:
            if k not in allowed:
                if design == "lhs" and k == "num":
                    doc.fail(
                        path + (k,),
                        "num applies to design grid; design lhs draws `samples` points",
                    )
                _unknown(doc, path, k, allowed)
        if kind not in ("float", "int"):
            doc.fail(path, f"a {kind} key takes a list of values, not a range")
        for k in ("min", "max"):
            if k not in spec:
                doc.fail(path, f"a range needs min and max (missing {k})")
        lo = _number(doc, path + ("min",), spec["min"])
        hi = _number(doc, path + ("max",), spec["max"])
        if not lo < hi:
            doc.fail(path + ("max",), f"bad range: max ({hi:g}) must be > min ({lo:g})")
        log = spec.get("log", False)
        if not isinstance(log, bool):
            doc.fail(path + ("log",), f"expected true or false, got {_show(log)}")
        if log and not lo > 0:
            doc.fail(path + ("min",), f"bad range: a log range needs min > 0, got {lo:g}")
        axis = {
            "min": lo,
            "max": hi,
            "log": log,
            "paths": {lo: path + ("min",), hi: path + ("max",)},
        }
        if design == "grid":
            if "num" not in spec:
                doc.fail(path, "a grid range needs num (the number of values)")
            num = _number(doc, path + ("num",), spec["num"], integer=True)
            if not num >= 2:
                doc.fail(path + ("num",), f"bad range: num must be >= 2, got {num}")
            if num > MAX_CASES:  # checked before any value is made (24 bytes each)
                doc.fail(path + ("num",), f"num {num} gives more than {MAX_CASES} cases")
            values = (np.geomspace(lo, hi, num) if log else np.linspace(lo, hi, num)).tolist()
            if kind == "int":
                values = sorted({int(round(v)) for v in values})
            axis["values"] = values
            axis["paths"] = {v: path for v in values} | axis["paths"]
        return axis
    values = _list(doc, path, spec, "values")
    paths = {}
    for i, v in enumerate(values):
        try:
            hash(v)
        except TypeError:
            doc.fail(path + (i,), f"expected a scalar value, got {_show(v)}")
        paths.setdefault(v, path + (i,))
    if len(set(map(repr, values))) != len(values):
        doc.fail(path, f"repeated values in {_show(values)}")
    return {"values": values, "paths": paths}


def _design_points(doc: _Doc, design: str, axes: Mapping[str, dict], data: Mapping) -> list[dict]:
    keys = list(axes)
    if not keys:
        return [{}]
    if design == "grid":
        total = math.prod(len(axes[k]["values"]) for k in keys)
        if total > MAX_CASES:
            doc.fail(("parameters",), f"the grid has {total} points (more than {MAX_CASES})")
        return [
            dict(zip(keys, combo))
            for combo in itertools.product(*(axes[k]["values"] for k in keys))
        ]
    from scipy.stats import qmc

    if "samples" not in data:
        doc.fail(("design",), "design lhs needs samples (the number of points)")
    n = _number(doc, ("samples",), data["samples"], integer=True)
    if not 1 <= n <= MAX_CASES:
        doc.fail(("samples",), f"must be between 1 and {MAX_CASES}, got {n}")
    if "seed" not in data:
        doc.fail(("design",), "design lhs needs seed (an integer, so the sample is reproducible)")
    seed = _number(doc, ("seed",), data["seed"], integer=True, nonneg=True)
    u = qmc.LatinHypercube(d=len(keys), seed=np.random.default_rng(seed)).random(n)
    points = []
    for row in u:
        point = {}
        for j, k in enumerate(keys):
            ax = axes[k]
            if "values" in ax and "min" not in ax:  # choices: one stratum each
                choices = ax["values"]
                point[k] = choices[min(int(row[j] * len(choices)), len(choices) - 1)]
            else:
                lo, hi = ax["min"], ax["max"]
                v = (
                    math.exp(math.log(lo) + row[j] * (math.log(hi) - math.log(lo)))
                    if ax["log"]
                    else lo + row[j] * (hi - lo)
                )
                point[k] = int(round(v)) if SOLVER_SPECS[k].kind == "int" else float(v)
        points.append(point)
    return points


def _digest(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------ entry points


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a spec file (raises :class:`SpecError`)."""
    source = os.fspath(path)
    try:
        with open(source, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise SpecError(f"{source}: cannot read the sweep spec: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise SpecError(
            f"{source}: cannot read the sweep spec: not UTF-8 text ({exc.reason})"
        ) from None
    return parse_spec(text, source)


def parse_spec(text: str, source: str = "<spec>") -> SweepSpec:
    """Validate the YAML ``text`` and generate its cases (raises :class:`SpecError`)."""
    doc = _Doc(source, text)
    data = doc.data
    if not isinstance(data, Mapping):
        raise SpecError(f"{source}: a sweep spec is a YAML mapping (keys {', '.join(TOP_KEYS)})")
    for k in data:
        if k not in TOP_KEYS:
            _unknown(doc, (), k, TOP_KEYS)
    method, design = _method_design(doc, data)
    context, fixed, fixed_lines = _context(doc, data, source)
    params_raw = _mapping(doc, ("parameters",), data.get("parameters"))
    axes = {
        key: _swept_axis(doc, design, key, spec, fixed, fixed_lines)
        for key, spec in params_raw.items()
    }
    points = _checked_points(doc, data, design, context, axes, source)
    classes, speeds, seeds, length, rate, discard = _road_and_time(doc, data, method)
    points = [{k: _normalize(k, v) for k, v in p.items()} for p in points]
    flats = [{**context, **p} for p in points]
    metrics = _metrics(doc, data, method, flats, rate)
    plot = _plot(doc, data, axes, metrics)
    total = len(points) * len(classes) * len(speeds) * len(seeds)
    if total > MAX_CASES:
        doc.fail(("parameters",), f"the spec generates {total} cases (more than {MAX_CASES})")
    cases = []
    for point, flat in zip(points, flats):
        error = _validation_error(flat)
        for cls, speed, seed in itertools.product(classes, speeds, seeds):
            ident = {"flat": flat, "method": method, "road_class": cls, "speed_mps": speed}
            if method == "time":
                ident |= {"seed": seed, "length_m": length, "rate_hz": rate, "discard_s": discard}
            cases.append(
                Case(
                    _digest(ident),
                    len(cases),
                    method,
                    flat,
                    point,
                    cls,
                    speed,
                    seed,
                    length,
                    rate,
                    discard,
                    error,
                )
            )
    ids = [c.case_id for c in cases]
    if len(set(ids)) != len(ids):
        doc.fail(("parameters",), "the spec generates the same case more than once")
    return SweepSpec(
        path=source,
        text=text,
        method=method,
        design=design,
        keys=tuple(axes),
        key_kinds={k: SOLVER_SPECS[k].kind for k in axes},
        metrics=tuple(metrics),
        cases=tuple(cases),
        plot=plot,
    )


def _method_design(doc: _Doc, data: Mapping) -> tuple[str, str]:
    """``method`` and ``design``, checked (and no lhs keys with a grid)."""
    method = data.get("method", "spectral")
    if method not in METHODS:
        doc.fail(("method",), f"expected one of {', '.join(METHODS)}, got {_show(method)}")
    design = data.get("design", "grid")
    if design not in DESIGNS:
        doc.fail(("design",), f"expected one of {', '.join(DESIGNS)}, got {_show(design)}")
    if design == "grid":
        for k in ("samples", "seed"):
            if k in data:
                doc.fail((k,), "applies to design lhs only (design is grid)")
    return method, design


def _context(doc: _Doc, data: Mapping, source: str) -> tuple[dict, dict, dict]:
    """``(context, fixed, fixed_lines)``: base + fixed as normalized flat parameters (checked),
    the fixed keys and their lines."""
    base = _base_flat(doc, data)
    fixed_raw = _mapping(doc, ("fixed",), data.get("fixed"))
    fixed, fixed_lines = _flatten(doc, ("fixed",), fixed_raw)
    for k in fixed:
        if k not in SOLVER_SPECS:
            hint = difflib.get_close_matches(k, list(SOLVER_SPECS), n=1, cutoff=0.6)
            more = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise SpecError(
                f"{source}:{fixed_lines[k]}: fixed.{k}: unknown solver parameter{more}"
            )
    context = {**base, **fixed}
    _check_params(doc, context, fixed_lines)
    context = {k: _normalize(k, v) for k, v in context.items()}
    return context, fixed, fixed_lines


def _swept_axis(
    doc: _Doc, design: str, key: Any, spec: Any, fixed: Mapping, fixed_lines: Mapping
) -> dict:
    """The axis of swept parameter ``key`` (a sweepable scalar key not in ``fixed``)."""
    path = ("parameters", key)
    if not isinstance(key, str) or key not in SOLVER_SPECS:
        hint = difflib.get_close_matches(str(key), list(SOLVER_SPECS), n=1, cutoff=0.6)
        more = f" (did you mean {hint[0]!r}?)" if hint else ""
        doc.fail(path, f"unknown solver parameter{more}")
    if not key.startswith(SWEEPABLE_PREFIXES):
        doc.fail(
            path,
            f"cannot be swept: only {', '.join(p + '*' for p in SWEEPABLE_PREFIXES)} keys can",
        )
    if SOLVER_SPECS[key].kind == "floats":
        doc.fail(path, "list-valued keys cannot be swept")
    if key in fixed:
        doc.fail(path, f"is also set in fixed (line {fixed_lines[key]})")
    return _axis(doc, design, key, spec)


def _checked_points(
    doc: _Doc, data: Mapping, design: str, context: Mapping, axes: Mapping, source: str
) -> list[dict]:
    """The design's points, every value (or range end) checked through the params validation
    on top of base + fixed: a value bad on its own is refused unless some combination
    makes it valid (a bad range end always is)."""
    bad: dict[tuple[str, Any], str] = {}
    for key, ax in axes.items():
        for v, vpath in ax["paths"].items():
            try:
                params_from_mapping(
                    {**context, key: v}, source=source, lines={key: doc.line(vpath)}
                )
            except ParamsError as exc:
                bad[(key, v)] = (" ".join(str(exc).split()), vpath)
    for (key, _v), (msg, _vpath) in bad.items():
        if "min" in axes[key]:
            raise SpecError(msg)  # a range: the range itself is bad

    points = _design_points(doc, design, axes, data)
    for (key, v), (msg, _vpath) in bad.items():
        # a value that fails on its own is a spec error unless some combination makes it valid
        with_v = [p for p in points if p.get(key) == v]
        if not any(_valid({**context, **p}) for p in with_v):
            raise SpecError(msg)
    return points


def _road_and_time(
    doc: _Doc, data: Mapping, method: str
) -> tuple[list, list, list, float, float, float]:
    """``(classes, speeds, seeds, length, rate, discard)`` of ``road`` and ``time`` (the
    spectral method takes no seeds, length or time: ``[None]`` and NaN)."""
    road = _mapping(doc, ("road",), data.get("road"), ROAD_KEYS)
    classes = [
        str(c).upper()
        for c in _list(doc, ("road", "classes"), road.get("classes", ["C"]), "road classes")
    ]
    for i, c in enumerate(classes):
        if c not in ROAD_CLASSES:
            doc.fail(("road", "classes", i), f"ISO 8608 road classes are A-H, got {c!r}")
    speeds = [
        _number(doc, ("road", "speeds_mps", i), v, positive=True)
        for i, v in enumerate(
            _list(doc, ("road", "speeds_mps"), road.get("speeds_mps", [20.0]), "speeds")
        )
    ]
    seeds_given = "seeds" in road
    seeds = [
        _number(doc, ("road", "seeds", i), v, integer=True, nonneg=True)
        for i, v in enumerate(_list(doc, ("road", "seeds"), road.get("seeds", [1]), "seeds"))
    ]
    length = _number(doc, ("road", "length_m"), road.get("length_m", 500.0), positive=True)
    time_cfg = _mapping(doc, ("time",), data.get("time"), TIME_KEYS)
    rate = _number(doc, ("time", "rate_hz"), time_cfg.get("rate_hz", 1000.0), positive=True)
    discard = _number(doc, ("time", "discard_s"), time_cfg.get("discard_s", 2.0), nonneg=True)
    if method == "spectral":
        for k, given in (("seeds", seeds_given), ("length_m", "length_m" in road)):
            if given:
                doc.fail(
                    ("road", k),
                    "applies to method time only (the spectral method needs no road sample)",
                )
        if time_cfg:
            doc.fail(("time",), "applies to method time only")
        return classes, speeds, [None], math.nan, math.nan, math.nan
    if length < 100.0:
        doc.fail(
            ("road", "length_m"),
            "must be >= 100 m (one period of the road's lowest spatial "
            f"frequency, 0.01 cycles/m), got {length:g}",
        )
    if rate > 1e6:
        doc.fail(("time", "rate_hz"), f"must be <= 1e6 Hz, got {rate:g}")
    for i, v in enumerate(speeds):
        duration = length / v
        if duration * rate > 2**25:
            doc.fail(
                ("road", "speeds_mps", i),
                f"{v:g} m/s over {length:g} m at {rate:g} Hz "
                f"gives {duration * rate:.3g} samples (more than "
                "2^25)",
            )
        if not discard < 0.5 * duration:
            doc.fail(
                ("time", "discard_s"),
                f"must be < half the run ({duration:g} s at {v:g} m/s "
                f"over {length:g} m), got {discard:g}",
            )
    return classes, speeds, seeds, length, rate, discard


def _metrics(
    doc: _Doc, data: Mapping, method: str, flats: Sequence[Mapping], rate: float
) -> list[str]:
    """The metric names, checked for the method and the cases (and the comfort filter's rate)."""
    metrics_raw = data.get("metrics", ["a_w", "susp_travel_rms"])
    metrics = _list(doc, ("metrics",), metrics_raw, "metric names")
    try:
        metrics = check_metrics(metrics, method, flats)
    except ValueError as exc:
        i = exc.args[1] if len(exc.args) > 1 else None
        doc.fail(("metrics",) + ((i,) if i is not None else ()), exc.args[0])

    if method == "time" and any(METRICS[m].kind == "comfort" for m in metrics if m in METRICS):
        try:  # the comfort module refuses rates at which its Wk filter is not accurate
            comfort_metrics(np.zeros(64), rate, "Wk")
        except ValueError as exc:
            doc.fail(("time", "rate_hz"), f"too low for the comfort metrics: {exc}")
    return metrics


def _plot(doc: _Doc, data: Mapping, axes: Mapping, metrics: Sequence[str]) -> dict:
    """The ``plot`` mapping, checked (a heat map needs two swept keys and a known metric)."""
    plot = _mapping(doc, ("plot",), data.get("plot"), PLOT_KEYS)
    if plot:
        kind = plot.get("kind", "pareto")
        if kind not in ("pareto", "heatmap"):
            doc.fail(("plot", "kind"), f"expected pareto or heatmap, got {_show(kind)}")
        if kind == "heatmap":
            for k in ("x", "y"):
                if plot.get(k) not in axes:
                    doc.fail(
                        ("plot", k),
                        "a heat map needs two swept keys "
                        f"({', '.join(axes) or 'none swept'}), "
                        f"got {_show(plot.get(k))}",
                    )
            if plot["x"] == plot["y"]:
                doc.fail(("plot", "y"), "must differ from plot.x")
            if plot.get("metric", metrics[0]) not in metrics:
                doc.fail(("plot", "metric"), f"expected one of the metrics ({', '.join(metrics)})")
        elif "x" in plot or "y" in plot:
            doc.fail(("plot",), "x and y apply to kind heatmap")
    return plot


def _valid(flat: Mapping) -> bool:
    return _validation_error(flat) is None


def _validation_error(flat: Mapping) -> str | None:
    try:
        params_from_mapping(flat, source="case")
    except ParamsError as exc:
        return "ParamsError: " + " ".join(str(exc).split())
    return None
