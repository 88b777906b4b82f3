"""RoadFeed and the one road-source selection (flexride_ros.runtime.road_feed); no ROS."""
from __future__ import annotations

import numpy as np
import pytest

from flexride_ros import node_params as NP
from flexride_ros.node_params import ConfigError
from flexride_ros.runtime.road_feed import RoadFeed, road_source
from flexride_ros.solver.road import make_road_source


def test_road_feed_fast_periodic_profile_and_speed_change():
    src = make_road_source("iso8608", road_class="C", seed=3, length=500.0, speed=20.0, wheelbase=4.25)
    feed = RoadFeed(src, dt=1e-3, wheelbase=4.25, speed=20.0, rear_from_front=False)
    x = np.linspace(-10.0, 1200.0, 5000)
    assert np.max(np.abs(feed._fast_eval(x) - src.profile(x))) < 1e-12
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
    feed = RoadFeed(None, dt=0.01, wheelbase=1.0, speed=10.0, rear_from_front=True)   # delay 10 steps
    feed.initial()
    out = []
    for k in range(1, 40):
        feed.topic_front = 0.001 * k
        out.append(feed.sample(k))
    out = np.array(out)
    assert out[20, 0] == pytest.approx(0.021) and out[20, 1] == pytest.approx(0.011)
    assert out[3, 1] == 0.0          # before the delay has elapsed: the first front value (0) is held


def _values(**kw):
    v = NP.defaults()
    v.update(kw)
    return v


def test_road_source_topic_is_none_and_builtins_equal_make_road_source():
    assert road_source(_values(**{"road.source": "topic"}), 4.25) is None
    for kind, kw in [("bump", dict(height=0.05, length=0.5, start=2.0)),
                     ("sine", dict(amplitude=0.01, wavelength=7.0)),
                     ("iso8608", dict(road_class="B", seed=11, length=300.0))]:
        keys = {"road_class": "road.iso8608.class"}
        v = _values(**{"road.source": kind, "road.speed": 15.0},
                    **{keys.get(k, f"road.{kind}.{k}"): x for k, x in kw.items()})
        got = road_source(v, 3.0)
        ref = make_road_source(kind, speed=15.0, wheelbase=3.0, **kw)
        t = np.linspace(0.0, 2.0, 801)
        np.testing.assert_array_equal(np.asarray(got.sample(t)), np.asarray(ref.sample(t)))


def test_road_source_errors_name_the_parameter(tmp_path):
    with pytest.raises(ConfigError, match=r"road.source = csv: road.file = .* no such file"):
        road_source(_values(**{"road.source": "csv", "road.file": str(tmp_path / "none.csv")}), 4.25)
    with pytest.raises(ConfigError, match=r"road.source = mcap: road.file = .* is a directory"):
        road_source(_values(**{"road.source": "mcap", "road.file": str(tmp_path)}), 4.25)
    with pytest.raises(ConfigError, match=r"road.source = iso8608: .*road_class"):
        road_source(_values(**{"road.source": "iso8608", "road.iso8608.class": "Z"}), 4.25)
    with pytest.raises(ConfigError, match="not a road source"):
        road_source(_values(**{"road.source": "gravel"}), 4.25)


def test_road_feed_time_source_rear_from_front_is_the_front_delayed():
    """A time source (csv): with rear_from_front the rear is the front wheelbase / speed earlier."""
    src = make_road_source("sine", amplitude=0.01, wavelength=5.0, speed=10.0, wheelbase=2.0)

    class TimeOnly:                       # the time interface of a file road, from the sine
        def sample(self, t):
            return src.sample(np.asarray(t, float))

    feed = RoadFeed(TimeOnly(), dt=1e-3, wheelbase=2.0, speed=10.0, rear_from_front=True, block=7)
    feed.initial()
    u = np.array([feed.sample(k) for k in range(1, 400)])
    t = np.arange(1, 400) * 1e-3
    f_ref = src.sample(t)[0]
    np.testing.assert_allclose(u[:, 0], f_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(u[:, 1], src.sample(t - 0.2)[0], rtol=0, atol=1e-15)
