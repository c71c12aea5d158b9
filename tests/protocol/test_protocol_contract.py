"""What SPEC.md says of the session, QoS, seq and lengths is what the code does."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import protocol as p
from protocol.keys import TOPIC_QOS, TOPICS
from runtime.bus import Bus
from runtime.service import BusConfig, open_session

SPEC = (Path(p.__file__).resolve().parent / "SPEC.md").read_text()


def spec_qos_rows() -> dict[str, tuple[str, str, bool]]:
    section = SPEC.split("### 2.2 Quality of service", 1)[1].split("###", 1)[0]
    rows = {}
    for match in re.finditer(r"^\| `([a-z_]+)(?:/<sender>)?` \| (\w+) \| (\w+) \| (yes|no) \|$",
                             section, flags=re.MULTILINE):
        rows[match.group(1)] = (match.group(2), match.group(3), match.group(4) == "yes")
    return rows


def test_spec_qos_table_is_the_code_table():
    rows = spec_qos_rows()
    assert rows == {topic: (q.priority, q.congestion, q.express)
                    for topic, q in TOPIC_QOS.items()}
    assert set(TOPIC_QOS) == set(TOPICS) - {"goal"}  # the goal queryable: Zenoh's defaults


def test_publishers_take_the_qos_of_their_key_and_count_seq_per_key():
    import zenoh

    keys = p.Keys("nao")
    session = open_session(BusConfig())
    try:
        bus = Bus(session, keys, "test")
        command = bus.publisher(keys.joint_command, p.JointCommand)
        cancel = bus.publisher(keys.cancel, p.Cancel)
        assert command.qos == TOPIC_QOS["joint_command"]
        assert cancel.qos.congestion == "block"
        assert command._publisher.priority == zenoh.Priority.REAL_TIME
        assert cancel._publisher.congestion_control == zenoh.CongestionControl.BLOCK
        message = p.JointCommand(tick=0, joint_names=[], positions=[])
        assert [command.put(message) for _ in range(3)] == [0, 1, 2]
        assert cancel.put(p.Cancel()) == 0  # another key: its own count from 0
    finally:
        session.close()


def test_string_limits_count_code_points():
    p.encode(p.Goal(goal_id="\u00e9" * 64, x=0.0, y=0.0))  # 128 bytes, 64 code points
    with pytest.raises(p.ProtocolError, match="64 code points") as info:
        p.encode(p.Goal(goal_id="e\u0301" * 33, x=0.0, y=0.0))  # 33 graphemes, 66 code points
    assert info.value.field == "Goal.goal_id"


def test_a_long_flat_plan_is_not_refused_for_nesting():
    steps = [p.Footstep(side=p.Side.LEFT if i % 2 else p.Side.RIGHT, x=0.0, y=0.0, z=0.0,
                        yaw=0.0, swing_height=0.02) for i in range(p.messages.MAX_FOOTSTEPS)]
    plan = p.FootstepPlan(plan_id="long", start=p.Stance(
        left=p.FootPose(x=0.0, y=0.05, z=0.0, yaw=0.0),
        right=p.FootPose(x=0.0, y=-0.05, z=0.0, yaw=0.0)), footsteps=steps)
    assert len(p.decode(p.encode(plan)).footsteps) == p.messages.MAX_FOOTSTEPS
