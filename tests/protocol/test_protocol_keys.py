"""Key expressions: one builder, the major version in every key."""

from __future__ import annotations

import pytest

import protocol as p
from protocol.keys import TOPICS


def test_keys_carry_robot_and_major_version():
    keys = p.Keys(robot="nao")
    assert keys.depth == "stairs/nao/v1/depth"
    assert keys.goal == "stairs/nao/v1/goal"
    assert keys.heartbeat("planner") == "stairs/nao/v1/heartbeat/planner"
    assert keys.liveliness("gait") == "stairs/nao/v1/alive/gait"
    assert keys.all == "stairs/nao/v1/**"
    assert p.Keys(robot="nao2").plan == "stairs/nao2/v1/plan"


def test_every_topic_has_a_key_and_a_message_type():
    keys = p.Keys()
    for topic, type_name in TOPICS.items():
        key = keys.heartbeat("x") if topic == "heartbeat" else getattr(keys, topic)
        assert keys.topic_of(key) == topic
        assert type_name in p.MESSAGE_TYPES
    assert len({getattr(p.Keys(), t) for t in TOPICS if t != "heartbeat"}) == len(TOPICS) - 1


@pytest.mark.parametrize("robot", ["", "a/b", "nao*", "x y", "$x"])
def test_robot_names_that_break_key_expressions_are_refused(robot):
    with pytest.raises(p.ProtocolError, match="robot"):
        p.Keys(robot=robot)


def test_bad_sender_and_foreign_keys_are_refused():
    with pytest.raises(p.ProtocolError, match="sender"):
        p.Keys().heartbeat("a/**")
    with pytest.raises(p.ProtocolError):
        p.Keys().topic_of("stairs/nao/v2/depth")
    with pytest.raises(p.ProtocolError):
        p.Keys().topic_of("stairs/nao/v1/depth/extra")
