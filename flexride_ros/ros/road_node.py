"""``flexride_road``: publishes ``road/front`` and ``road/rear`` (std_msgs/Float64, m).

Sources (``road.source``): the built-in roads of :mod:`flexride_ros.solver.road`
(``iso8608``, ``bump``, ``sine``, ``csv``) or a recording (``mcap``: the road topics of a
recorded drive, e.g. a bag written by ``flexride_sim`` with ``record.path``: a rosbag2 bag
directory, an ``.mcap`` file or a rosbag2 sqlite3 ``.db3``, read through
:func:`~flexride_ros.recording.bag_reader.read_bag`; topics matched as fully qualified
names, namespaced ones included), replayed in real time at ``road.rate_hz`` (linear
interpolation between the recorded samples; run time 0 = the first recorded sample).  A
recording that stores the sim node's ``rate_hz`` is replayed at that rate unless
``road.rate_hz`` is given (differs from its default).  A sim node with
``road.source:=topic`` then drives on it.  Spatial roads are sampled at the distance
travelled at ``road.speed`` (dynamic); the rear is the profile ``wheelbase`` behind the
front (``road.wheelbase``, 0 = ``vehicle.length``).  With ``road.rear_from_front`` a file's
rear track is replaced by the front delayed by wheelbase / speed.

Publishing runs on a dedicated thread with absolute deadlines (the deadline loop of
:mod:`flexride_ros.runtime.loop`, as the sim node's stepping).
File roads end at their last sample (``road.duration`` = 0) unless ``road.loop``;
``road.duration`` > 0 stops after that time.  QoS: sensor data (best effort, depth 5),
matching the sim node's subscriptions.
"""

from __future__ import annotations

import sys
import threading
import time
from fractions import Fraction
from typing import Any, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64

from ..config import node_params
from ..config.node_params import ConfigError
from ..runtime.loop import DeadlineLoop
from ..runtime.road_feed import RoadFeed, recorded_road, road_source
from ..runtime.timing import StepTiming
from ..solver.schema import Param
from . import parameters
from .node_main import run_node

NODE_NAME = "flexride_road"
NS_PER_S = 1_000_000_000


def decls() -> tuple[Param, ...]:
    """The road node's parameters: its node_params plus ``vehicle.length``."""
    return parameters.node_decls("road") + (
        Param(
            "vehicle.length",
            "float",
            4.25,
            "m",
            "wheelbase used when road.wheelbase = 0",
            minimum=0.0,
            read_only=True,
        ),
    )


class RoadNode(Node):
    """Publishes the road of a built-in source or an MCAP log in real time."""

    def __init__(
        self, *, parameter_overrides: Sequence[Parameter] | None = None, **kwargs: Any
    ) -> None:
        super().__init__(NODE_NAME, parameter_overrides=list(parameter_overrides or []), **kwargs)
        v = parameters.declare(self, decls())
        reasons = node_params.validate(v)
        if reasons:
            raise ConfigError("; ".join(reasons))
        self.values = v
        kind = v["road.source"]
        if kind == "topic":
            raise ConfigError(
                "road.source = topic makes no sense for the road node; pick a built-in "
                "source or mcap"
            )
        self.rate_hz = float(v["road.rate_hz"])
        wheelbase = float(v["road.wheelbase"]) or float(v["vehicle.length"])
        hi = node_params.get("road.wheelbase").maximum
        if not float(v["road.wheelbase"]) and not 0.0 < wheelbase <= hi:
            raise ConfigError(
                f"vehicle.length = {wheelbase:g} m is the wheelbase here (road.wheelbase 0): "
                f"it must be within (0, {hi:g}] m; or set road.wheelbase"
            )
        if kind == "mcap":
            src, recorded_rate = recorded_road(v)
            if recorded_rate and v["road.rate_hz"] == node_params.get("road.rate_hz").default:
                self.rate_hz = float(recorded_rate)
        else:
            src = road_source(v, wheelbase)
        # exact deadlines for a rate that does not divide 1 s (60 Hz: floor(k * 1e9 / 60) ns)
        period_ns = NS_PER_S / Fraction(self.rate_hz).limit_denominator(1_000_000)
        self.period_ns = int(period_ns) if period_ns.denominator == 1 else period_ns
        self.source = src
        self.file_duration = src.duration_s if kind in ("csv", "mcap") else None
        dur = float(v["road.duration"])
        self.duration = dur if dur > 0 else (None if v["road.loop"] else self.file_duration)
        self._feed = RoadFeed(
            src,
            dt=1.0 / self.rate_hz,
            wheelbase=wheelbase,
            speed=float(v["road.speed"]),
            rear_from_front=bool(v["road.rear_from_front"]),
        )
        self._loop_steps = (
            int(round(self.file_duration * self.rate_hz)) + 1
            if v["road.loop"] and self.file_duration
            else 0
        )
        self._p_front = self.create_publisher(Float64, "road/front", qos_profile_sensor_data)
        self._p_rear = self.create_publisher(Float64, "road/rear", qos_profile_sensor_data)
        self._m_front, self._m_rear = Float64(), Float64()
        self.add_on_set_parameters_callback(self._on_set)
        self.finished = threading.Event()
        self._stop = threading.Event()
        self.context.on_shutdown(self._stop.set)
        self.published = 0
        self.timing = StepTiming(round(self.period_ns), window=16)
        self._thread = threading.Thread(target=self._run, name="flexride-road", daemon=True)
        self.get_logger().info(
            f"road {kind} at {self.rate_hz:g} Hz"
            + (f", {self.duration:g} s" if self.duration else ", until shutdown")
        )

    @property
    def late_steps(self) -> int:
        """Samples published more than one period after their deadline."""
        return self.timing.overruns

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        """``road.speed`` is dynamic; everything else is read-only (descriptor)."""
        for p in params:
            if p.name == "road.speed":
                r = node_params.get("road.speed").check(p.value)
                if r:
                    return SetParametersResult(successful=False, reason=r)
        for p in params:
            if p.name == "road.speed":
                self._feed.set_speed(float(p.value))
        return SetParametersResult(successful=True)

    def start(self) -> None:
        self._thread.start()

    def _publish(self, k: int) -> None:
        """Sample ``k`` (0 at the first deadline), looping a file road if ``road.loop``."""
        if k == 0:
            f, r = self._feed.initial()
        else:
            kk = k % self._loop_steps if self._loop_steps else k
            if self._loop_steps and kk == 0:
                self._feed = RoadFeed(
                    self.source,
                    dt=self._feed.dt,
                    wheelbase=self._feed.wheelbase,
                    speed=self._feed.speed,
                    rear_from_front=self._feed.rear_from_front,
                )
                f, r = self._feed.initial()
            else:
                f, r = self._feed.sample(kk)
        self._m_front.data = float(f)
        self._m_rear.data = float(r)
        self._p_front.publish(self._m_front)
        self._p_rear.publish(self._m_rear)
        self.published += 1

    def _failed(self, e: Exception) -> None:
        # the context shut down under a publish is a normal stop; anything else is reported
        if self.context.ok() and not self._stop.is_set():
            self.get_logger().error(f"road publishing stopped: {type(e).__name__}: {e}")

    def _run(self) -> None:
        # loop step j publishes sample k = j - 1: sample 0 is due one period from now
        n_end = int(round(self.duration * self.rate_hz)) + 1 if self.duration else 0
        loop = DeadlineLoop(
            self.period_ns,
            time.monotonic_ns(),
            lambda j: self._publish(j - 1),
            timing=self.timing,
            n_end=n_end,
            stop=self._stop,
            on_error=self._failed,
        )
        loop.run_waker()
        self.finished.set()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)


def _finish(node: RoadNode) -> None:
    node.stop()
    print(
        f"flexride_road: published {node.published} samples per topic ({node.late_steps} late)",
        flush=True,
    )


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``road``
    (``ros2 run flexride_ros road --ros-args -p road.source:=mcap ...``)."""
    code, _ = run_node(
        RoadNode,
        name=NODE_NAME,
        args=sys.argv if args is None else list(args),
        invalid=(ConfigError,),
        on_exit=_finish,
    )
    return code


if __name__ == "__main__":
    sys.exit(main())
