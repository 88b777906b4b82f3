"""runtime.actuator_input and the JointState CDR helpers, without ROS.

The serialized messages are checked against an independent encoder (mcap_ros2's dynamic
serializer from the message definition), not against the module's own encoder alone.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from flexride_ros.recording.cdr import JointStateFields, JointStateReader, read_joint_state
from flexride_ros.recording.mcap_recorder import ros2msg_definition
from flexride_ros.runtime.actuator_input import (
    MAX_DELAY_STEPS,
    ActuatorInput,
    DelayStats,
    LoopDelay,
)
from flexride_ros.runtime.health import InputHealth

serialize_dynamic = pytest.importorskip("mcap_ros2._dynamic").serialize_dynamic
JS = "sensor_msgs/msg/JointState"
ENC = serialize_dynamic(JS, ros2msg_definition(JS))[JS]


def js_bytes(sec=0, nanosec=0, frame_id="", name=(), position=(), velocity=(), effort=()) -> bytes:
    return ENC(
        {
            "header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame_id},
            "name": list(name),
            "position": list(position),
            "velocity": list(velocity),
            "effort": list(effort),
        }
    )


@pytest.mark.parametrize(
    "fields",
    [("velocity",), ("effort",), ("position", "effort"), ("position", "velocity", "effort"), ()],
)
def test_joint_state_fields_equal_the_reference_encoder(fields):
    enc = JointStateFields(("front", "rear"), fields, frame_id="body")
    vals = {f: (0.25 * (i + 1), -1.5e3 * (i + 1)) for i, f in enumerate(fields)}
    got = enc.encode(1_700_000_123, 456_789, *[vals[f] for f in fields])
    assert got == js_bytes(1_700_000_123, 456_789, "body", ("front", "rear"), **vals)


def test_read_joint_state_reads_any_shape():
    raw = js_bytes(7, 8, "odd frame", ("a", "bcdef", "gh"), (1.0, 2.0, 3.0), (), (4.0,))
    js = read_joint_state(raw)
    assert (js.sec, js.nanosec, js.stamp_ns, js.frame_id) == (7, 8, 7_000_000_008, "odd frame")
    assert js.names == ("a", "bcdef", "gh")
    assert (js.position, js.velocity, js.effort) == ((1.0, 2.0, 3.0), (), (4.0,))
    assert struct.unpack_from("<d", raw, js.offsets[2])[0] == 4.0


@pytest.mark.parametrize(
    "raw, what",
    [
        (b"", "CDR"),
        (b"\x01\x01\x00\x00" + bytes(20), "CDR"),  # big endian
        (js_bytes(effort=(1.0, 2.0))[:-4], "truncated"),
        (b"\x00\x01\x00\x00" + struct.pack("<iII", 0, 0, 10**9), "string"),  # a 1 GB frame_id
        (b"\x00\x01\x00\x00" + struct.pack("<iIIBxxxI", 0, 0, 1, 0, 10**6), "names"),
    ],
)
def test_read_joint_state_refuses_malformed_messages(raw, what):
    with pytest.raises(ValueError, match=what):
        read_joint_state(raw)


def test_reader_fast_path_equals_the_full_parse_and_follows_shape_changes():
    r = JointStateReader("effort")
    rng = np.random.default_rng(1)
    shapes = [
        dict(name=("front", "rear")),
        dict(name=("rear", "front"), frame_id="x"),
        dict(name=(), position=(0.5,)),
        dict(name=("front", "rear")),
    ]
    for shape in shapes:
        for _ in range(5):
            e = tuple(rng.normal(size=2) * 1e3)
            raw = js_bytes(
                int(rng.integers(1, 2**31)), int(rng.integers(0, 10**9)), effort=e, **shape
            )
            sec, ns, names, effort = r.read(raw)
            full = read_joint_state(raw)
            assert (sec, ns, names, effort) == (
                full.sec,
                full.nanosec,
                full.names,
                full.effort,
            ) and effort == e


class _Health(InputHealth):
    def __init__(self, warned):
        super().__init__(
            road_topics=False,
            actuated=True,
            road_max_m=1.0,
            road_timeout_s=1.0,
            force_max_n=5000.0,
            force_timeout_s=0.1,
            warn=warned.append,
            info=lambda s: None,
        )


def _input(rate_hz=1000, origin_ns=1_700_000_000_000_000_000):
    warned: list[str] = []
    health = _Health(warned)
    stamp_of = lambda k: origin_ns + k * (10**9 // rate_hz)  # noqa: E731
    return (
        ActuatorInput(health, stamp_of, rate_hz, lambda kind, text: warned.append(text)),
        health,
        stamp_of,
        warned,
    )


def test_each_step_under_a_stamped_command_has_its_delay():
    """Commands answering steps 10, 11, 12 arrive for steps 11, 12, 15, none for 13-14 and
    16-17 (the last one held), one answering 20 at step 21, a timeout at 22: the delays are
    those of the force in force at each step, as a recording's forces show them."""
    act, health, stamp_of, warned = _input()
    arrivals = {11: 10, 12: 11, 15: 12, 21: 20}
    for k in range(11, 23):
        if k in arrivals:
            sec, ns = divmod(stamp_of(arrivals[k]), 10**9)
            assert act.command(
                js_bytes(sec, ns, name=("front", "rear"), effort=(100.0 + k, -50.0)), k
            )
        act.applied(k, in_force=k != 22)
    assert health.act[0][0] == 121.0 and health.act[1][0] == -50.0
    got = act.delay.hist[:12].tolist()
    # k = 11, 12: 1; 13, 14: 2, 3 (held); 15: 3; 16..20: 4..8 (held); 21: 1; 22: timed out
    want = [0] * 12
    for d in (1, 1, 2, 3, 3, 4, 5, 6, 7, 8, 1):
        want[d] += 1
    assert got == want
    s = act.delay.run()
    assert (s.count, s.p50, s.max) == (11, 3, 8)
    assert act.commands == 4 and not warned


def test_an_unstamped_force_ends_the_delay_accounting():
    act, health, stamp_of, _ = _input()
    sec, ns = divmod(stamp_of(4), 10**9)
    act.command(js_bytes(sec, ns, effort=(1.0, 2.0)), 5)
    act.applied(5, True)
    act.plain(0, struct.pack("<4sd", b"\x00\x01\x00\x00", 3.0))
    act.applied(6, True)
    act.command(js_bytes(effort=(1.0, 2.0)), 7)  # stamp 0
    act.applied(7, True)
    assert act.delay.run().count == 1 and act.unstamped == 1


def test_names_in_either_order_or_none_map_to_front_rear():
    act, health, stamp_of, _ = _input()
    act.command(js_bytes(name=("rear", "front"), effort=(-1.0, 2.0)), 5)
    assert (health.act[0][0], health.act[1][0]) == (2.0, -1.0)
    act.command(js_bytes(name=(), effort=(3.0, 4.0)), 6)
    assert (health.act[0][0], health.act[1][0]) == (3.0, 4.0)
    assert act.unstamped == 2 and act.delay.run().count == 0


@pytest.mark.parametrize(
    "kwargs, reason",
    [
        (dict(name=("left", "right"), effort=(1.0, 2.0)), "names"),
        (dict(name=("front", "rear"), effort=(1.0,)), "effort values"),
        (dict(name=("front", "rear", "mid"), effort=(1.0, 2.0, 3.0)), "names"),
    ],
)
def test_bad_commands_are_refused_whole_and_counted(kwargs, reason):
    act, health, _, warned = _input()
    assert not act.command(js_bytes(**kwargs), 5)
    assert act.rejected == 1 and health.act == [None, None]
    assert reason in warned[-1] and "actuator/command" in warned[-1]
    assert not act.command(b"\x00\x01\x00\x00junk", 5) and act.rejected == 2


def test_non_finite_and_oversized_forces_follow_the_force_policy():
    act, health, _, _ = _input()
    act.command(js_bytes(effort=(math.nan, 6000.0)), 3)  # both refused by InputHealth
    assert health.act == [None, None] and health.act_rejected == [1, 1]


def test_a_stamp_of_no_earlier_step_is_counted_not_timed():
    act, health, stamp_of, warned = _input()
    for stamp in (
        stamp_of(50),
        stamp_of(3) + 1,
        stamp_of(0) - 10**6,
    ):  # future, between steps, before 0
        sec, ns = divmod(stamp, 10**9)
        assert act.command(js_bytes(sec, ns, effort=(1.0, 1.0)), 10)
        act.applied(10, True)
    assert act.unmatched == 3 and act.delay.run().count == 0 and health.act[0][0] == 1.0
    assert "no earlier step" in warned[-1]


def test_step_of_stamp_inverts_fractional_periods():
    """60 Hz: the period is 16 666 666.67 ns, stamps floor(k * 1e9 / 60)."""
    origin = 1_700_000_000_000_000_000
    stamp_of = lambda k: origin + k * 10**9 // 60  # noqa: E731
    act = ActuatorInput(_Health([]), stamp_of, 60, lambda *a: None)
    for k in range(0, 5000, 7):
        assert act.step_of_stamp(stamp_of(k), k + 1) == k
        assert act.step_of_stamp(stamp_of(k) + 1, k + 1) is None


def test_plain_float64_forces():
    act, health, _, warned = _input()
    act.plain(1, struct.pack("<4sd", b"\x00\x01\x00\x00", -123.5))
    assert health.act[1][0] == -123.5 and health.act[0] is None
    act.plain(0, b"\x00\x01")
    assert act.rejected == 1 and "actuator/front" in warned[-1]


def test_loop_delay_percentiles_equal_numpy_and_windows_partition_the_run():
    rng = np.random.default_rng(3)
    d = np.concatenate([rng.geometric(0.7, 5000), rng.integers(1, 40, 50)])
    ld = LoopDelay()
    for x in d[:3000]:
        ld.add(int(x))
    w1 = ld.window()
    for x in d[3000:]:
        ld.add(int(x))
    w2, run = ld.window(), ld.run()
    assert (w1.count, w2.count, run.count) == (3000, d.size - 3000, d.size)
    for stats, x in ((w1, d[:3000]), (w2, d[3000:]), (run, d)):
        assert stats.p50 == int(np.percentile(x, 50, method="inverted_cdf"))
        assert stats.p99 == int(np.percentile(x, 99, method="inverted_cdf"))
        assert stats.max == x.max()
    assert ld.window().count == 0 and "no stamped command" in ld.window().text()


def test_overflowing_delays_say_so():
    ld = LoopDelay()
    ld.add(5)
    ld.add(10**7)
    s = ld.run()
    assert (
        s.max == MAX_DELAY_STEPS and s.max_is_lower_bound and f">= {MAX_DELAY_STEPS}" in s.text()
    )
    assert DelayStats(np.zeros(3, dtype=np.int64)).p50 is None


def test_report_adds_the_diagnostics_keys():
    act, _, stamp_of, _ = _input()
    sec, ns = divmod(stamp_of(4), 10**9)
    act.command(js_bytes(sec, ns, effort=(1.0, 2.0)), 6)
    act.applied(6, True)
    act.applied(7, True)
    vals: dict = {}
    act.report(vals)
    assert vals["loop_delay_steps_p50"] == 2 and vals["loop_delay_steps_max"] == 3
    assert vals["loop_delay_samples"] == 2
    assert vals["actuator_command_messages"] == 1 and vals["actuator_command_rejected"] == 0
    vals = {}
    act.report(vals)
    assert vals["loop_delay_samples"] == 0 and math.isnan(vals["loop_delay_steps_p50"])
