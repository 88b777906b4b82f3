"""RoadFeed and the one road-source selection (flexride_ros.runtime.road_feed); no ROS."""

from __future__ import annotations

import numpy as np
import pytest

from flexride_ros.config import node_params as NP
from flexride_ros.config.node_params import ConfigError
from flexride_ros.runtime.road_feed import RoadFeed, road_source
from flexride_ros.solver.road import make_road_source


def test_road_feed_fast_periodic_profile_and_speed_change():
    src = make_road_source(
        "iso8608", road_class="C", seed=3, length=500.0, speed=20.0, wheelbase=4.25
    )
    feed = RoadFeed(src, dt=1e-3, wheelbase=4.25, speed=20.0, rear_from_front=False)
    x = np.linspace(-10.0, 1200.0, 5000)
    p = src.profile  # periodic linear interpolation on its grid, as np.interp with a period
    grid = np.arange(p.grid_z.size) * p.grid_dx
    ref = np.interp(x, grid, p.grid_z, period=p.period)
    assert np.max(np.abs(np.asarray(p(x)) - ref)) < 1e-12
    f0, r0 = feed.initial()
    sf, sr = src.sample(np.array([0.0]))
    assert (f0, r0) == pytest.approx((float(sf[0]), float(sr[0])), abs=1e-12)
    u = [feed.sample(k) for k in range(1, 151)]
    ref_f, ref_r = src.sample(np.arange(1, 151) * 1e-3)
    assert np.max(np.abs(np.array(u) - np.c_[ref_f, ref_r])) < 1e-12
    # speed change: the front wheel keeps its position and continues at the new speed
    feed.set_speed(10.0)
    u2 = [feed.sample(k) for k in range(151, 301)]
    xs = 150 * 1e-3 * 20.0 + np.arange(1, 151) * 1e-3 * 10.0
    assert np.max(np.abs(np.array(u2)[:, 0] - src.profile(xs))) < 1e-12
    assert np.max(np.abs(np.array(u2)[:, 1] - src.profile(xs - 4.25))) < 1e-12


def test_road_feed_topic_rear_from_front_delay():
    feed = RoadFeed(
        None, dt=0.01, wheelbase=1.0, speed=10.0, rear_from_front=True
    )  # delay 10 steps
    feed.initial()
    out = []
    for k in range(1, 40):
        feed.topic_front = 0.001 * k
        out.append(feed.sample(k))
    out = np.array(out)
    assert out[20, 0] == pytest.approx(0.021) and out[20, 1] == pytest.approx(0.011)
    assert out[3, 1] == 0.0  # before the delay has elapsed: the first front value (0) is held


def _values(**kw):
    v = NP.defaults()
    v.update(kw)
    return v


def test_road_source_topic_is_none_and_builtins_equal_make_road_source():
    assert road_source(_values(**{"road.source": "topic"}), 4.25) is None
    for kind, kw in [
        ("bump", dict(height=0.05, length=0.5, start=2.0)),
        ("sine", dict(amplitude=0.01, wavelength=7.0)),
        ("iso8608", dict(road_class="B", seed=11, length=300.0)),
    ]:
        keys = {"road_class": "road.iso8608.class"}
        v = _values(
            **{"road.source": kind, "road.speed": 15.0},
            **{keys.get(k, f"road.{kind}.{k}"): x for k, x in kw.items()},
        )
        got = road_source(v, 3.0)
        ref = make_road_source(kind, speed=15.0, wheelbase=3.0, **kw)
        t = np.linspace(0.0, 2.0, 801)
        np.testing.assert_array_equal(np.asarray(got.sample(t)), np.asarray(ref.sample(t)))


def test_road_source_errors_name_the_parameter(tmp_path):
    with pytest.raises(ConfigError, match=r"road.source = csv: road.file = .* no such file"):
        road_source(
            _values(**{"road.source": "csv", "road.file": str(tmp_path / "none.csv")}), 4.25
        )
    with pytest.raises(
        ConfigError, match=r"road.source = mcap: road.file = .* is not a bag directory"
    ):
        road_source(_values(**{"road.source": "mcap", "road.file": str(tmp_path)}), 4.25)
    with pytest.raises(ConfigError, match=r"road.source = iso8608: .*road_class"):
        road_source(_values(**{"road.source": "iso8608", "road.iso8608.class": "Z"}), 4.25)
    with pytest.raises(ConfigError, match="not a road source"):
        road_source(_values(**{"road.source": "gravel"}), 4.25)


def _bag(path, front, rear, rate_hz=200):
    """A rosbag2 bag directory holding road/front and road/rear, written as the node writes."""
    from flexride_ros.recording.mcap_recorder import McapRecorder
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping

    model = build_model(params_from_mapping({"model.flexible_modes": 2}))
    dm = model.discretize(1.0 / rate_hz)
    y = np.zeros(dm.n_outputs)
    with McapRecorder(
        path,
        output_names=dm.output_names,
        dof_names=list(model.system.dof_names),
        station_positions=[],
        bag=True,
        topics=["road/front", "road/rear"],
        rate_hz=rate_hz,
    ) as rec:
        for k, (f, r) in enumerate(zip(front, rear)):
            rec.record_step(1_700_000_000_000_000_000 + k * (10**9 // rate_hz), f, r, y)


def test_a_bag_directory_road_file_gives_the_recorded_samples_and_its_bound(tmp_path):
    """road.file = a bag directory (what the road node and simulate take) in the sim node's
    road source: the recorded samples at their recorded times; road.max_abs holds for it."""
    rng = np.random.default_rng(3)
    front, rear = np.cumsum(rng.normal(scale=1e-3, size=(2, 300)), axis=1)
    _bag(tmp_path / "bag", front, rear)
    v = _values(**{"road.source": "mcap", "road.file": str(tmp_path / "bag")})
    src = road_source(v, 3.0)
    t = np.arange(300) / 200.0
    got_f, got_r = src.sample(t)
    np.testing.assert_allclose(got_f, front, rtol=0, atol=1e-15)
    np.testing.assert_allclose(got_r, rear, rtol=0, atol=1e-15)
    ref = road_source(
        _values(**{"road.source": "mcap", "road.file": str(tmp_path / "bag" / "bag_0.mcap")}), 3.0
    )
    np.testing.assert_array_equal(np.asarray(ref.sample(t)), np.asarray(src.sample(t)))
    low = float(np.max(np.abs(np.r_[front, rear]))) / 2
    with pytest.raises(
        ConfigError,
        match=rf"road.source = mcap: road.file = .*: sample \d+, column (front|rear): "
        rf".* exceeds road.max_abs = {low:g} m",
    ):
        road_source(
            _values(
                **{"road.source": "mcap", "road.file": str(tmp_path / "bag"), "road.max_abs": low}
            ),
            3.0,
        )


def test_road_feed_time_source_rear_from_front_is_the_front_delayed():
    """A time source (csv): with rear_from_front the rear is the front wheelbase / speed
    earlier."""
    src = make_road_source("sine", amplitude=0.01, wavelength=5.0, speed=10.0, wheelbase=2.0)

    class TimeOnly:  # the time interface of a file road, from the sine
        def sample(self, t):
            return src.sample(np.asarray(t, float))

    feed = RoadFeed(TimeOnly(), dt=1e-3, wheelbase=2.0, speed=10.0, rear_from_front=True, block=7)
    feed.initial()
    u = np.array([feed.sample(k) for k in range(1, 400)])
    t = np.arange(1, 400) * 1e-3
    f_ref = src.sample(t)[0]
    np.testing.assert_allclose(u[:, 0], f_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(u[:, 1], src.sample(t - 0.2)[0], rtol=0, atol=1e-15)
