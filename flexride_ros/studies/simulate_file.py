"""``flexride simulate``'s engine: a road source streamed through the model into a table file.

:func:`simulate_to_file` samples the road chunk by chunk (:func:`.solver.streaming.road_chunks`),
steps the model with the state carried across chunks (:func:`.solver.streaming.iter_simulate`),
computes only the requested outputs and appends each chunk to the file
(:mod:`.table_stream`: ``.csv``, ``.npz``, ``.parquet``). Memory: one chunk, whatever the
duration (plus the road's own data, e.g. a road file's table).

Columns: ``time`` (s) first, then the requested names among ``road_front``, ``road_rear`` (m)
and the model's outputs, in the order given (default: all of them, as before streaming).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from flexride_ros.recording.table_stream import open_table_writer
from flexride_ros.solver.discrete import DiscreteModel
from flexride_ros.solver.streaming import iter_simulate, road_chunks

__all__ = ["ROAD_COLUMNS", "available_columns", "select_columns", "simulate_to_file", "RunSummary"]

ROAD_COLUMNS = ("road_front", "road_rear")


def available_columns(dm: DiscreteModel) -> tuple[str, ...]:
    """Every column ``flexride simulate`` can write: time, the road inputs and the outputs."""
    return ("time",) + ROAD_COLUMNS + tuple(dm.output_names)


def select_columns(dm: DiscreteModel, spec: str | Sequence[str] | None) -> tuple[str, ...]:
    """Columns for ``--outputs`` (comma-separated or a list): ``time`` first, no duplicates.

    Raises ValueError naming the unknown name and listing the valid ones.
    """
    valid = available_columns(dm)
    if spec is None:
        return valid
    names = (
        [n.strip() for n in spec.split(",")]
        if isinstance(spec, str)
        else [str(n).strip() for n in spec]
    )
    names = [n for n in names if n]
    if not names:
        raise ValueError(f"--outputs is empty; valid names: {', '.join(valid)}")
    for n in names:
        if n not in valid:
            raise ValueError(f"--outputs: unknown output {n!r}; valid names: {', '.join(valid)}")
    return ("time",) + tuple(dict.fromkeys(n for n in names if n != "time"))


@dataclass
class RunSummary:
    """What a run did: samples, duration (s) and the peak |value| of the tracked outputs."""

    n_steps: int
    duration_s: float
    peaks: dict[str, float] = field(default_factory=dict)


def simulate_to_file(
    dm: DiscreteModel,
    source,
    n_steps: int,
    out,
    columns: Sequence[str],
    *,
    t0: float = 0.0,
    chunk_steps: int = 1 << 17,
    track: Sequence[str] = ("bounce", "pitch"),
    progress: Callable[[int], None] | None = None,
) -> RunSummary:
    """Stream ``n_steps`` samples at ``dm.dt`` of the road ``source`` through ``dm`` into ``out``.

    ``source``: a :class:`.solver.road.RoadSource` sampled at run times ``k dt``; the ``time``
    column is ``t0 + k dt``. ``columns`` from :func:`select_columns`. ``track``: outputs whose
    peak |value| is returned (computed even when not written). ``progress(n)`` is called with
    the samples done per chunk. OSError on writing; the partial file is removed on any error.
    """
    columns = tuple(columns)
    rate = 1.0 / dm.dt
    outs = [c for c in columns if c in dm.output_names]
    tracked = [t for t in track if t in dm.output_names]
    names = outs + [t for t in tracked if t not in outs]
    units = {n: u for n, u in zip(dm.output_names, dm.output_units)} | {
        "time": "s",
        "road_front": "m",
        "road_rear": "m",
    }
    peaks = dict.fromkeys(tracked, 0.0)
    current: dict[str, np.ndarray] = {}

    def inputs():
        for u in road_chunks(source, dm.dt, n_steps, chunk_steps, dm.n_inputs):
            current["u"] = u
            yield u

    k0 = 0
    with open_table_writer(out, columns, [units[c] for c in columns]) as writer:
        for res in iter_simulate(dm, inputs(), chunk_steps, names=names or [dm.output_names[0]]):
            n = len(res.outputs)
            u = current["u"]
            block = np.empty((n, len(columns)))
            for j, c in enumerate(columns):
                if c == "time":
                    block[:, j] = t0 + np.arange(k0, k0 + n) / rate
                elif c == "road_front":
                    block[:, j] = u[:, 0]
                elif c == "road_rear":
                    block[:, j] = u[:, 1]
                else:
                    block[:, j] = res.outputs[:, names.index(c)]
            writer.write(block)
            for t in tracked:
                peaks[t] = max(peaks[t], float(np.max(np.abs(res.outputs[:, names.index(t)]))))
            k0 += n
            if progress is not None:
                progress(n)
    return RunSummary(n_steps=k0, duration_s=(k0 - 1) * dm.dt, peaks=peaks)
