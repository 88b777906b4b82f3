"""Shared pieces of the ride studies (toolkit, compare, report): the result type, the models
compared, figure and CSV output, batch simulation. ROS-free."""

from __future__ import annotations

import dataclasses
import os
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from flexride_ros.recording.paths import NewOutput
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
