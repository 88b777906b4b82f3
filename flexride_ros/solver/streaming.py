"""Chunked (streaming) simulation: long runs in bounded memory, state carried exactly.

:func:`iter_simulate` yields one :class:`.batch.BatchResult` per chunk of road samples. Each
chunk after the first is simulated by :func:`.batch.simulate_batch` starting from the previous
chunk's ``final_state`` with the previous chunk's last road sample prepended (and its repeated
output row dropped), so the concatenated rows are those of one :func:`simulate_batch` call over
the whole road (the same exact FOH steps; equal to rounding, tested to 1e-12); step-mean
accelerations (``dm.acceleration_output == "mean"``) across a chunk boundary use the carried
state, and triangle ones (``"triangle"``, the default) the carried displacement history
(``BatchResult.final_history``, relative to the last sample, so that the restart's rounding of
the slow displacement is a common offset the kernel ignores), so they too equal the one-shot
rows. Memory is
``O(chunk_steps * (n_outputs + n_state))`` whatever the duration when the road comes from a
:class:`.road.RoadSource` (sampled chunk by chunk) or from an iterator of chunks.

Road argument (``road``):

* an array ``(N, m)`` (row k at ``t0 + k dt``), cut into chunks of ``chunk_steps`` rows;
* a :class:`.road.RoadSource`: sampled at run times ``k dt`` for ``k = 0 .. n_steps - 1``
  (``n_steps`` default: ``floor(duration_s / dt) + 1`` for a bounded source); models with
  actuator force inputs get 0 N on them (passive);
* any other iterable of ``(n_i, m)`` arrays: consecutive chunks as given.
"""

from __future__ import annotations

import math
from typing import Iterable, Iterator, Sequence

import numpy as np

from .batch import BatchResult, simulate_batch
from .discrete import DiscreteModel
from .road import RoadSource

__all__ = ["iter_simulate", "simulate_chunked", "road_chunks", "road_steps", "DEFAULT_CHUNK_STEPS"]

#: Default chunk: 2^16 samples (~15 MB of outputs for 30 columns; larger chunks gain < 5 %).
DEFAULT_CHUNK_STEPS = 1 << 16


def road_steps(source: RoadSource, dt: float, duration_s: float | None = None) -> int:
    """Samples ``floor(T / dt) + 1`` covering ``[0, T]`` with ``T = duration_s`` or
    ``source.duration_s``.

    Raises ValueError when neither is set (an unbounded source needs a duration) or T is not > 0.
    """
    T = source.duration_s if duration_s is None else duration_s
    if T is None:
        raise ValueError("duration: the road source is unbounded; give a duration in s")
    T = float(T)
    if not (math.isfinite(T) and T > 0.0):
        raise ValueError(f"duration must be a finite number of seconds > 0, got {T!r}")
    n = T / dt
    if not n < 2.0**53:
        raise ValueError(f"duration {T:g} s at dt {dt:g} s is too many samples")
    return int(math.floor(n * (1 + 1e-12) + 1e-9)) + 1


def road_chunks(
    source: RoadSource,
    dt: float,
    n_steps: int,
    chunk_steps: int = DEFAULT_CHUNK_STEPS,
    n_inputs: int = 2,
) -> Iterator[np.ndarray]:
    """``(n, n_inputs)`` input chunks of ``source`` at run times ``k dt``, k = 0 .. n_steps - 1.

    Columns ``[front, rear, 0 ...]``: inputs beyond the road (actuator forces) are 0, or with
    ``n_inputs`` 4 the forces of a source that has them (``sample_forces``, e.g. a
    recorded run's :class:`~flexride_ros.solver.road.TableSource`).
    """
    sample_forces = getattr(source, "sample_forces", None) if n_inputs >= 4 else None
    for k0 in range(0, n_steps, chunk_steps):
        k1 = min(n_steps, k0 + chunk_steps)
        t = np.arange(k0, k1) * dt
        front, rear = source.sample(t)
        u = np.zeros((k1 - k0, n_inputs))
        u[:, 0], u[:, 1] = front, rear
        forces = sample_forces(t) if sample_forces is not None else None
        if forces is not None:
            u[:, 2], u[:, 3] = forces
        yield u


def _array_chunks(u: np.ndarray, chunk: int) -> Iterator[np.ndarray]:
    for k0 in range(0, len(u), chunk):
        yield u[k0 : k0 + chunk]


def iter_simulate(
    dm: DiscreteModel,
    road,
    chunk_steps: int = DEFAULT_CHUNK_STEPS,
    *,
    n_steps: int | None = None,
    z0=None,
    t0: float = 0.0,
    names: Sequence[str] | None = None,
    method: str = "auto",
) -> Iterator[BatchResult]:
    """Simulate ``dm`` over ``road`` chunk by chunk (module docstring); yields BatchResults.

    Each yielded result holds the rows of its chunk only: ``time`` the global sample times
    ``t0 + k dt``, ``final_state`` / ``final_input`` at its last row. ``z0``, ``names`` and
    ``method`` as in :func:`simulate_batch` (``z0`` default: static equilibrium for the first
    road sample). ``n_steps`` (RoadSource only) bounds the run.
    """
    if not isinstance(dm, DiscreteModel):
        raise TypeError(f"dm must be a DiscreteModel, got {type(dm).__name__}")
    if (
        isinstance(chunk_steps, bool)
        or not isinstance(chunk_steps, (int, np.integer))
        or chunk_steps < 1
    ):
        raise ValueError(f"chunk_steps must be an integer >= 1, got {chunk_steps!r}")
    chunk = int(chunk_steps)
    if isinstance(road, np.ndarray):
        chunks: Iterable[np.ndarray] = _array_chunks(road, chunk)
    elif isinstance(road, RoadSource):
        n = road_steps(road, dm.dt) if n_steps is None else int(n_steps)
        if n < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps!r}")
        chunks = road_chunks(road, dm.dt, n, chunk, dm.n_inputs)
    else:
        chunks = road
    z, u_last, hist, k0 = z0, None, None, 0
    for u in chunks:
        u = np.asarray(u, dtype=float)
        if u.ndim == 1 and dm.n_inputs == 1:
            u = u[:, None]
        if len(u) == 0:
            continue
        if u_last is None:
            res = simulate_batch(dm, u, z0=z, t0=t0, names=names, method=method)
            rows = res.outputs
        else:
            res = simulate_batch(
                dm,
                np.concatenate([u_last[None], u]),
                z0=z,
                names=names,
                method=method,
                history=hist,
            )
            rows = res.outputs[1:]
        n = len(rows)
        yield BatchResult(
            outputs=rows,
            names=res.names,
            units=res.units,
            dt=dm.dt,
            time=t0 + dm.dt * np.arange(k0, k0 + n),
            final_state=res.final_state,
            final_input=res.final_input,
            method=res.method,
            final_history=res.final_history,
        )
        z, u_last, hist, k0 = res.final_state, res.final_input, res.final_history, k0 + n


def simulate_chunked(
    dm: DiscreteModel, road, chunk_steps: int = DEFAULT_CHUNK_STEPS, **kwargs
) -> BatchResult:
    """All chunks of :func:`iter_simulate` concatenated into one BatchResult (for tests and short
    runs)."""
    parts = list(iter_simulate(dm, road, chunk_steps, **kwargs))
    if not parts:
        raise ValueError("road: no samples")
    last = parts[-1]
    return BatchResult(
        outputs=np.concatenate([p.outputs for p in parts]),
        names=last.names,
        units=last.units,
        dt=last.dt,
        time=np.concatenate([p.time for p in parts]),
        final_state=last.final_state,
        final_input=last.final_input,
        method=last.method,
        final_history=last.final_history,
    )
