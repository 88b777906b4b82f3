"""Figures of sweep results: comfort vs suspension travel with the Pareto front, or a heat map.

``pareto`` (default when the metrics include ``a_w`` and ``susp_travel_rms``): one point
per design point and road condition (class, speed; time-method seeds averaged), the
non-dominated points (lower a_w and lower travel) joined per road condition.
``heatmap``: a metric over two swept keys (mean over the other dimensions); on a Latin
hypercube the points are drawn as coloured markers instead of cells.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from flexride_ros.recording.paths import NewOutput
from flexride_ros.solver.params import PRESETS, SOLVER_KEYS
from flexride_ros.studies.support import wheels_text

from .metrics import metric_unit
from .store import read_results


def pareto_mask(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """True for the points not dominated in (minimize x, minimize y); NaNs are never on it."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    mask = np.zeros(x.size, bool)
    idx = np.flatnonzero(ok)
    order = idx[np.lexsort((y[idx], x[idx]))]
    best = np.inf
    for i in order:
        if y[i] < best:
            mask[i] = True
            best = y[i]
    return mask


def _label(name: str) -> str:
    unit = metric_unit(name)
    return f"{name} ({unit})" if unit else name


def _frame(table, spec):
    """Rows without errors, seeds averaged: dict column -> array, plus the group keys."""
    cols = table.to_pydict()
    ok = [e is None for e in cols["error"]]
    keys = [k for k in spec.keys if k in cols]
    groups: dict[tuple, list[int]] = {}
    for i, good in enumerate(ok):
        if good:
            g = tuple(cols[k][i] for k in keys) + (cols["road_class"][i], cols["speed_mps"][i])
            groups.setdefault(g, []).append(i)
    frame = {k: [] for k in keys + ["road_class", "speed_mps"]}
    metrics = [m for m in spec.metrics if m in cols]
    for m in metrics:
        frame[m] = []
    for g, rows in groups.items():
        for k, v in zip(keys + ["road_class", "speed_mps"], g):
            frame[k].append(v)
        for m in metrics:
            frame[m].append(float(np.mean([cols[m][i] for i in rows])))
    return {k: np.asarray(v) for k, v in frame.items()}, keys


def vehicle_text(spec) -> str:
    """The swept vehicle in words: its base (preset or params file) and its wheels (from the
    cases' parameters; "swept" when the spec varies them), e.g. ``"base paper, 40 kg wheels on
    200 kN/m tyres"``."""
    try:
        base = (yaml.safe_load(spec.text) or {}).get("base", "paper")
    except yaml.YAMLError:
        base = "?"
    if any(k.startswith("wheels.") for k in spec.keys):
        wheels = "wheels swept"
    elif spec.cases:
        f = spec.cases[0].flat
        wheels = wheels_text(
            float(f.get("wheels.front.mass", 0.0)),
            float(f.get("wheels.front.tyre_stiffness", 0.0)),
            float(f.get("wheels.rear.mass", 0.0)),
            float(f.get("wheels.rear.tyre_stiffness", 0.0)),
        )
    else:
        wheels = ""
    kind = "preset" if base in PRESETS else "params file"
    return f"{kind} {base}" + (f", {wheels}" if wheels else "")


def plot_kind(spec) -> str:
    """The plot a spec makes (``pareto`` or ``heatmap``); ValueError if it can make none."""
    kind = spec.plot.get("kind") if spec.plot else None
    pareto_ok = {"a_w", "susp_travel_rms"} <= set(spec.metrics)
    if kind is None:
        kind = "pareto" if pareto_ok else "heatmap"
    if kind == "pareto" and not pareto_ok:
        raise ValueError("a Pareto plot needs the metrics a_w and susp_travel_rms")
    if kind == "heatmap" and not spec.plot and len(spec.keys) < 2:
        raise ValueError(
            "a heat map needs two swept keys "
            "(or the metrics a_w and susp_travel_rms for a Pareto plot)"
        )
    return kind


def plot_results(results_path, out_png, spec, replace: bool = False) -> Path:
    """Draw the spec's plot (``spec.plot``, default pareto or else a heat map) into ``out_png``,
    a new file (an existing one is refused unless ``replace``:
    :class:`~flexride_ros.recording.paths.NewOutput`)."""
    table = read_results(results_path)
    if table is None or table.num_rows == 0:
        raise ValueError(f"{results_path}: no results to plot")
    fig = results_figure(table, spec)
    out = Path(out_png)
    with NewOutput(out, "--plot", replace=replace) as fh:
        fig.savefig(fh, dpi=130, format=out.suffix.lstrip(".").lower())
    _pyplot().close(fig)
    return out


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def results_figure(table, spec):
    """The Figure of a results table (:func:`plot_kind` of ``spec``), titled with the spec,
    its case count and method, and the vehicle (:func:`vehicle_text`)."""
    plt = _pyplot()
    frame, keys = _frame(table, spec)
    if frame["speed_mps"].size == 0:
        raise ValueError("every case failed: nothing to plot")
    kind = plot_kind(spec)
    fig, ax = plt.subplots(figsize=(9.0, 5.5), layout="constrained")
    if kind == "pareto":
        _pareto(ax, frame, plt)
    else:
        x = spec.plot.get("x", keys[0] if keys else None)
        y = spec.plot.get("y", keys[1] if len(keys) > 1 else None)
        metric = spec.plot.get("metric", spec.metrics[0])
        _heatmap(ax, fig, frame, x, y, metric, spec.design)
    n_fail = sum(e is not None for e in table.column("error").to_pylist())
    title = f"{Path(spec.path).name}: {table.num_rows} cases, method {spec.method}"
    title += f" ({n_fail} failed, not shown)" if n_fail else ""
    ax.set_title(f"{title}\n{vehicle_text(spec)}", fontsize=10)
    return fig


def _pareto(ax, frame, plt) -> None:
    x_mm = frame["susp_travel_rms"] * 1e3
    y = frame["a_w"]
    conds = sorted(set(zip(frame["road_class"].tolist(), frame["speed_mps"].tolist())))
    colors = plt.get_cmap("tab10")
    for j, (cls, v) in enumerate(conds):
        sel = (frame["road_class"] == cls) & (frame["speed_mps"] == v)
        xs, ys = x_mm[sel], y[sel]
        c = colors(j % 10)
        ax.scatter(xs, ys, s=18, color=c, alpha=0.55, label=f"class {cls}, {v:g} m/s")
        front = pareto_mask(xs, ys)
        o = np.argsort(xs[front])
        ax.plot(
            xs[front][o],
            ys[front][o],
            "-o",
            color=c,
            ms=6,
            mec="black",
            mew=0.8,
            lw=1.5,
            label=f"Pareto front, class {cls}, {v:g} m/s",
        )
    ax.set_xlabel("RMS suspension travel, larger of front and rear (mm)")
    ax.set_ylabel("a_w: Wk-weighted RMS acceleration at the CG (m/s²)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)


def _heatmap(ax, fig, frame, x: str, y: str, metric: str, design: str) -> None:
    xs, ys, zs = frame[x].astype(float), frame[y].astype(float), frame[metric]
    label = _label(metric)
    if design == "grid":
        ux, uy = np.unique(xs), np.unique(ys)
        grid = np.full((uy.size, ux.size), np.nan)
        for i, vy in enumerate(uy):
            for j, vx in enumerate(ux):
                sel = (xs == vx) & (ys == vy)
                if sel.any():
                    grid[i, j] = np.mean(zs[sel])
        im = ax.pcolormesh(_edges(ux), _edges(uy), grid, shading="flat", cmap="viridis")
        mid = np.nanmean([np.nanmin(grid), np.nanmax(grid)])
        for i, vy in enumerate(uy):
            for j, vx in enumerate(ux):
                if np.isfinite(grid[i, j]):  # dark text on the light (high) end of viridis
                    ax.text(
                        vx,
                        vy,
                        f"{grid[i, j]:.3g}",
                        ha="center",
                        va="center",
                        fontsize=8,
                        color="black" if grid[i, j] > mid else "white",
                    )
        if ux.size <= 12:
            ax.set_xticks(ux)
        if uy.size <= 12:
            ax.set_yticks(uy)
    else:
        im = ax.scatter(xs, ys, c=zs, s=40, cmap="viridis")
    fig.colorbar(im, ax=ax, label=label + " (mean over the other dimensions)")
    ax.set_xlabel(_key_label(x))
    ax.set_ylabel(_key_label(y))


def _key_label(key: str) -> str:
    unit = {k.name: k.unit for k in SOLVER_KEYS}.get(key, "")
    return f"{key} ({unit})" if unit else key


def _edges(v: np.ndarray) -> np.ndarray:
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])
