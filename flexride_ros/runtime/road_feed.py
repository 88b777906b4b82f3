"""Road input of the nodes, one sample pair ``(front, rear)`` (m) per step (ROS-free).

:func:`road_source` is the one mapping from the nodes' ``road.*`` parameters to a solver
road source (:func:`flexride_ros.solver.road.make_road_source`), used by the sim node and the
road node; :class:`RoadFeed` samples it (or the last road-topic values) step by step.
"""

from __future__ import annotations

import math
import os
from typing import Any, Mapping

import numpy as np

from ..config.node_params import ConfigError
from ..recording.bag_reader import is_bag, read_bag
from ..recording.paths import input_path
from ..solver.checks import ValidationError, check_road_values
from ..solver.road import (
    RoadConfigError,
    SpatialSource,
    TableSource,
    make_road_source,
)
from ..solver.roadio import RoadFileError, not_a_file_to_read


def road_source(values: Mapping[str, Any], wheelbase: float) -> Any:
    """The road source the ``road.*`` parameter ``values`` select; ``None`` for ``topic``.

    ``wheelbase`` (m) is the distance from the front to the rear wheel. Raises
    :class:`~flexride_ros.config.node_params.ConfigError` naming ``road.source`` (and ``road.file``
    when that is the problem).
    """
    kind = values["road.source"]
    if kind == "topic":
        return None
    v = values
    common = dict(speed=float(v["road.speed"]), wheelbase=float(wheelbase))
    try:
        if kind == "iso8608":
            return make_road_source(
                "iso8608",
                road_class=v["road.iso8608.class"],
                seed=int(v["road.iso8608.seed"]),
                length=float(v["road.iso8608.length"]),
                **common,
            )
        if kind == "bump":
            return make_road_source(
                "bump",
                height=float(v["road.bump.height"]),
                length=float(v["road.bump.length"]),
                start=float(v["road.bump.start"]),
                **common,
            )
        if kind == "sine":
            return make_road_source(
                "sine",
                amplitude=float(v["road.sine.amplitude"]),
                wavelength=float(v["road.sine.wavelength"]),
                **common,
            )
        # a file road is held to the same road.max_abs as road topics (None where not declared)
        bound = dict(max_abs=float(v["road.max_abs"])) if v.get("road.max_abs") is not None else {}
        if kind == "csv":
            return make_road_source(
                "csv", path=input_path(v["road.file"], "road.file"), **bound, **common
            )
        if kind == "mcap" and _is_bag_storage(v["road.file"]):
            return recorded_road(v, bound.get("max_abs"))[0]
        if kind == "mcap":
            return make_road_source(
                "mcap",
                path=input_path(v["road.file"], "road.file"),
                front_topic=v["road.mcap.front_topic"],
                rear_topic=v["road.mcap.rear_topic"],
                **bound,
                **common,
            )
    except ConfigError:
        raise
    except (RoadConfigError, ValidationError, ValueError, OSError) as e:
        raise ConfigError(f"road.source = {kind}: {e}") from e
    raise ConfigError(f"road.source = {kind!r} is not a road source")


def _is_bag_storage(value: str) -> bool:
    """Whether ``road.file`` names a rosbag2 bag directory or a ``.db3`` file (read through
    :mod:`flexride_ros.recording.bag_reader`; a single ``.mcap`` is read by the solver)."""
    path = os.path.expanduser(str(value))
    return os.path.isdir(path) or path.lower().endswith(".db3")


def recorded_road(
    v: Mapping[str, Any], max_abs_m: float | None = None
) -> tuple[TableSource, float | None]:
    """``(TableSource, recorded rate_hz or None)`` of ``road.file`` (a bag directory, .mcap or
    .db3, topics ``road.mcap.front_topic`` / ``rear_topic``); ConfigError naming road.file,
    ValidationError for a height beyond ``max_abs_m`` (m; None: no bound)."""
    path = os.path.expanduser(str(v["road.file"]))
    if not v["road.file"] or not os.path.exists(path):
        raise ConfigError(f"road.source = mcap: road.file = {v['road.file']!r}: no such file")
    why = not_a_file_to_read(path)
    if why is not None:
        raise ConfigError(f"road.source = mcap: road.file = {v['road.file']!r} {why}")
    if not is_bag(path):
        raise ConfigError(
            f"road.source = mcap: road.file = {v['road.file']!r} is not a bag directory "
            "(metadata.yaml), .mcap or .db3"
        )
    try:
        run = read_bag(
            path, front_topic=v["road.mcap.front_topic"], rear_topic=v["road.mcap.rear_topic"]
        )
    except RoadFileError as e:
        raise ConfigError(f"road.source = mcap: road.file: {e}") from e
    t = run.road
    if max_abs_m is not None:
        check_road_values(
            f"road.file = {v['road.file']!r}",
            {"front": t.front, "rear": t.rear},
            max_abs_m,
            where=lambda i: f"sample {i}",
        )
    rate = run.parameters.get("rate_hz")
    return TableSource(t.time, t.front, t.rear), (float(rate) if rate else None)


class DelayLine:
    """Front-input history at step resolution, read back with a fractional delay (linear)."""

    def __init__(self, max_delay_steps: int) -> None:
        self._n = max(4, int(max_delay_steps) + 3)
        self._buf = np.zeros(self._n)
        self._k = -1
        self._filled = 0

    def push(self, value: float) -> None:
        self._k += 1
        self._buf[self._k % self._n] = value
        self._filled = min(self._filled + 1, self._n)

    def read(self, delay_steps: float) -> float:
        """Value ``delay_steps`` (>= 0) steps ago; before the first sample the oldest is held."""
        d = min(max(delay_steps, 0.0), self._filled - 1.0)
        i = int(d)
        f = d - i
        a = self._buf[(self._k - i) % self._n]
        if f == 0.0:
            return float(a)
        b = self._buf[(self._k - i - 1) % self._n]
        return float(a + f * (b - a))


class RoadFeed:
    """Road input ``(front, rear)`` (m) for each step ``k`` (sim time ``k dt``).

    * ``source=None`` (``road.source = topic``): the last received samples
      (:attr:`topic_front`, :attr:`topic_rear`, set by the subscriptions) are used.
    * spatial sources (iso8608, bump, sine, csv x/z profile): the front wheel sits at
      ``x0 + distance travelled``; the distance advances by ``speed dt`` per step, so a
      speed change (:meth:`set_speed`) bends the trajectory without a jump. The rear is the
      profile ``wheelbase`` behind the front.
    * time sources (csv/mcap road files): sampled at ``k dt``; with ``rear_from_front`` the
      rear is the front delayed by ``wheelbase / speed``.

    Samples of built-in sources are computed in blocks of ``block`` steps (one vectorized
    call); a speed change recomputes the rest of the block.  Thread model: :meth:`sample`
    runs on the stepping thread, :meth:`set_speed` and the topic setters on another.
    """

    def __init__(
        self,
        source: Any,
        *,
        dt: float,
        wheelbase: float,
        speed: float,
        rear_from_front: bool,
        block: int = 100,
    ) -> None:
        self.source = source
        self.dt = float(dt)
        self.wheelbase = float(wheelbase)
        self.rear_from_front = bool(rear_from_front)
        self.block = int(block)
        self.topic_front = 0.0
        self.topic_rear = 0.0
        self._speed = float(speed)
        self._new_speed: float | None = None
        self.spatial = isinstance(source, SpatialSource)
        self._delay: DelayLine | None = None
        if source is None and self.rear_from_front:
            self._delay = DelayLine(
                int(math.ceil(self.wheelbase / 0.1 / self.dt))
            )  # slowest speed 0.1 m/s
        self._x = source.x0 if self.spatial else 0.0  # front position at the last sampled step
        self._blk_k0 = 0
        self._blk_front = np.zeros(0)
        self._blk_rear = np.zeros(0)
        self._blk_x = np.zeros(0)

    @property
    def speed(self) -> float:
        return self._speed if self._new_speed is None else self._new_speed

    def set_speed(self, speed: float) -> None:
        """New forward speed (m/s, > 0); applies from the next step."""
        self._new_speed = float(speed)

    def initial(self) -> tuple[float, float]:
        """Input at step 0."""
        if self.source is None:
            if self._delay is not None:
                self._delay.push(self.topic_front)
                return self.topic_front, self.topic_front
            return self.topic_front, self.topic_rear
        if self.spatial:
            f, r = self._profile(np.array([self._x]))
            return float(f[0]), float(r[0])
        f, r = self._time_block(np.array([0.0]))
        return float(f[0]), float(r[0])

    def sample(self, k: int) -> tuple[float, float]:
        """Input at step ``k`` (called once per step, k increasing by one)."""
        src = self.source
        if self._new_speed is not None:
            self._speed = self._new_speed
            self._new_speed = None
            if src is not None:
                self._cut(k)  # recompute the rest of the block with the new speed
        if src is None:
            if self._delay is not None:
                front = self.topic_front
                self._delay.push(front)
                return front, self._delay.read(self.wheelbase / self._speed / self.dt)
            return self.topic_front, self.topic_rear
        i = k - self._blk_k0
        if i < 0 or i >= self._blk_front.shape[0]:
            self._cut(k)
            self._fill(k)
            i = 0
        return float(self._blk_front[i]), float(self._blk_rear[i])

    def _cut(self, k: int) -> None:
        """Drop the samples of steps >= k; ``_x`` becomes the front position of step k-1."""
        i = k - 1 - self._blk_k0
        if self.spatial and 0 <= i < self._blk_x.shape[0]:
            self._x = float(self._blk_x[i])
        self._blk_front = self._blk_front[:0]
        self._blk_rear = self._blk_rear[:0]
        self._blk_x = self._blk_x[:0]

    def _fill(self, k: int) -> None:
        n = self.block
        if self.spatial:
            # self._x is the position of step k-1; positions of steps k .. k+n-1:
            x = self._x + self._speed * self.dt * np.arange(1, n + 1)
            f, r = self._profile(x)
            self._blk_x = x
        else:
            f, r = self._time_block(self.dt * np.arange(k, k + n))
        self._blk_k0 = k
        self._blk_front, self._blk_rear = f, r

    def _profile(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.source.profile
        return np.asarray(p(x), float), np.asarray(p(x - self.source.wheelbase), float)

    def _time_block(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, r = self.source.sample(t)
        if self.rear_from_front:
            r = self.source.sample(t - self.wheelbase / self._speed)[0]
        return np.asarray(f, float), np.asarray(r, float)
