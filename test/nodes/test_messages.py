"""Every gnc_msgs type travels through real rclpy over Fast DDS unchanged."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from gnc_replay.testing import PROBE_QOS, RosHarness, message_types, sample_message

TYPES = message_types()


def test_every_interface_is_built() -> None:
    names = {t.__name__ for t in TYPES}
    assert {
        "IruPacket",
        "SruFix",
        "OnboardAttitude",
        "ThrusterPulses",
        "AccelCounts",
        "AacsMode",
        "AttitudeEstimate",
        "ReacquisitionEvent",
        "ReacquisitionFit",
        "CorrectedAttitude",
        "DeltaVEvent",
        "PlaybackState",
    } <= names
    from gnc_msgs import srv

    for name in ("Seek", "SetRate", "GetRate", "IsPaused", "PlayNext", "Burst"):
        assert hasattr(srv, name)


@pytest.mark.parametrize("msg_type", TYPES, ids=lambda t: t.__name__)
def test_sample_message_is_not_default(msg_type: type) -> None:
    assert sample_message(msg_type, 3) != msg_type()
    assert sample_message(msg_type, 3) == sample_message(msg_type, 3)
    assert deserialize_message(serialize_message(sample_message(msg_type)), msg_type) == (
        sample_message(msg_type)
    )


def test_every_type_received_field_for_field_equal(ros: RosHarness) -> None:
    sent = {t: [sample_message(t, seed) for seed in range(3)] for t in TYPES}
    received: dict[type, list] = {t: [] for t in TYPES}
    pubs = {}
    for t in TYPES:
        topic = f"/test/{t.__name__.lower()}"
        ros.probe.create_subscription(t, topic, received[t].append, PROBE_QOS)
        pubs[t] = ros.probe.create_publisher(t, topic, PROBE_QOS)
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    for t, pub in pubs.items():
        for msg in sent[t]:
            pub.publish(msg)
    ros.spin_until(lambda: all(len(received[t]) == 3 for t in TYPES), 20.0, "all types")
    for t in TYPES:
        assert received[t] == sent[t], t.__name__
