"""record.topics selection (runtime.outputs.selected_record_topics), without ROS: keys or
resolved names, the default each resolved name once, two names given for one topic refused."""

import pytest

from flexride_ros.config.node_params import get
from flexride_ros.runtime.outputs import selected_record_topics

DEFAULT = list(get("record.topics").default)


def _topics(remap=None, ns=""):
    """{key: (resolved name, None)} for the node's default per-step and message topics."""
    t = {
        k: ((k if k.startswith("/") else f"{ns}/{k}"), None)
        for k in DEFAULT
        if k not in ("/clock", "actuator/front", "actuator/rear", "body_velocity")
    }
    for k, name in (remap or {}).items():
        t[k] = (name, None)
    return t


def test_default_in_any_order_is_every_topic_of_the_node():
    topics = _topics(ns="/car")
    assert selected_record_topics({"record.topics": DEFAULT}, topics) == [
        k for k in DEFAULT if k in topics
    ]
    assert selected_record_topics({"record.topics": DEFAULT[::-1]}, topics) == [
        k for k in DEFAULT if k in topics
    ]
    assert selected_record_topics({}, topics) == [k for k in DEFAULT if k in topics]


def test_default_records_a_topic_two_inputs_resolve_to_once():
    topics = _topics({"road/rear": "/road/front"})
    got = selected_record_topics({"record.topics": DEFAULT}, topics)
    assert "road/front" in got and "road/rear" not in got
    assert len({topics[k][0] for k in got}) == len(got)


def test_names_given_by_key_or_resolved_name():
    topics = _topics({"bounce": "/car/body/bounce"})
    assert selected_record_topics({"record.topics": ["/car/body/bounce", "pitch"]}, topics) == [
        "bounce",
        "pitch",
    ]


@pytest.mark.parametrize(
    "wanted,needle",
    [
        (["road/front", "road/rear"], "road/front and road/rear both resolve to /road/front"),
        (["/road/front"], "'/road/front' is where road/front and road/rear both resolve"),
        (["bouncee"], "'bouncee' is not a topic of this node"),
    ],
)
def test_refused_selections_name_record_topics(wanted, needle):
    with pytest.raises(ValueError) as e:
        selected_record_topics({"record.topics": wanted}, _topics({"road/rear": "/road/front"}))
    assert str(e.value).startswith("record.topics: ") and needle in str(e.value), e.value
