"""Zenoh key expressions of the stairs bus, built in this one place (SPEC.md, "Keys").

Every key is ``stairs/<robot>/v<major>/<topic>``; the major version in the key
keeps two incompatible protocol versions from ever meeting on one key.

>>> keys = Keys(robot="nao")
>>> keys.depth
'stairs/nao/v1/depth'
>>> keys.heartbeat("planner")
'stairs/nao/v1/heartbeat/planner'
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.codec import PROTOCOL_MAJOR
from protocol.errors import ProtocolError
from protocol.fields import is_key_chunk

ROOT = "stairs"

# topic -> message type carried on it (the goal key is a queryable: Goal in, GoalReply out).
TOPICS: dict[str, str] = {
    "depth": "DepthFrame",
    "robot_state": "RobotState",
    "joint_command": "JointCommand",
    "plan": "FootstepPlan",
    "plan_ack": "PlanAck",
    "execution_status": "ExecutionStatus",
    "gait_state": "GaitState",
    "base_pose": "BasePose",
    "map": "ElevationMap",
    "planner_tree": "PlannerTree",
    "goal": "Goal",
    "cancel": "Cancel",
    "heartbeat": "Heartbeat",
    "move_box": "MoveBox",
}



@dataclass(frozen=True)
class TopicQos:
    """How a topic's publisher sends (SPEC 2.2): Zenoh priority, congestion control, express.

    Attributes:
        priority: Zenoh priority name (``real_time`` .. ``background``, ``data`` the default).
        congestion: ``drop`` (a full queue drops the message: never blocks a control
            loop) or ``block`` (the publisher waits: for rare messages that must arrive).
        express: Sent at once, not batched with others.
    """

    priority: str
    congestion: str
    express: bool


# Every publication is reliable (Zenoh's reliable channel, over TCP links). Control traffic
# first; what is rare and must arrive blocks on a full queue, at a priority of its own (a
# blocking message stalls only its own priority's queue); bulk data last.
TOPIC_QOS: dict[str, TopicQos] = {
    "joint_command": TopicQos("real_time", "drop", True),
    "robot_state": TopicQos("real_time", "drop", True),
    "plan": TopicQos("interactive_high", "block", False),
    "cancel": TopicQos("interactive_high", "block", False),
    "move_box": TopicQos("interactive_high", "block", False),
    "plan_ack": TopicQos("interactive_low", "drop", False),
    "execution_status": TopicQos("interactive_low", "drop", False),
    "heartbeat": TopicQos("data_high", "drop", False),
    "gait_state": TopicQos("data", "drop", False),
    "base_pose": TopicQos("data", "drop", False),
    "depth": TopicQos("data_low", "drop", True),
    "map": TopicQos("data_low", "drop", False),
    "planner_tree": TopicQos("data_low", "drop", False),
}
DEFAULT_QOS = TopicQos("data", "drop", False)  # a key outside TOPIC_QOS (tests, tools)


def _chunk(value: str, what: str) -> str:
    if not isinstance(value, str) or not is_key_chunk(value):
        raise ProtocolError(f"must be a non-empty [A-Za-z0-9_.-] word, got {value!r}",
                            field=what)
    return value


@dataclass(frozen=True)
class Keys:
    """Key expressions for one robot.

    Attributes:
        robot: Robot name (one key chunk, e.g. ``"nao"``).
        major: Protocol major version (the codec's).
    """

    robot: str = "nao"
    major: int = PROTOCOL_MAJOR

    def __post_init__(self) -> None:
        _chunk(self.robot, "robot")

    @property
    def prefix(self) -> str:
        """``stairs/<robot>/v<major>``."""
        return f"{ROOT}/{self.robot}/v{self.major}"

    def _topic(self, name: str) -> str:
        return f"{self.prefix}/{name}"

    @property
    def all(self) -> str:
        """Every key of this robot and version (``.../**``), e.g. for the viz bridge."""
        return self._topic("**")

    @property
    def depth(self) -> str:
        """DepthFrame, camera driver / simulator -> mapping, 30 Hz."""
        return self._topic("depth")

    @property
    def robot_state(self) -> str:
        """RobotState, robot / simulator -> gait, 100 Hz."""
        return self._topic("robot_state")

    @property
    def joint_command(self) -> str:
        """JointCommand, gait -> robot / simulator, 100 Hz."""
        return self._topic("joint_command")

    @property
    def plan(self) -> str:
        """FootstepPlan, planner -> gait, once per goal."""
        return self._topic("plan")

    @property
    def plan_ack(self) -> str:
        """PlanAck, gait -> planner and client, once per plan."""
        return self._topic("plan_ack")

    @property
    def execution_status(self) -> str:
        """ExecutionStatus, gait -> anyone, on change and at >= 2 Hz."""
        return self._topic("execution_status")

    @property
    def gait_state(self) -> str:
        """GaitState, gait -> viz, up to 100 Hz."""
        return self._topic("gait_state")

    @property
    def base_pose(self) -> str:
        """BasePose, gait (on-board state estimator) -> planner (mapping), viz, 100 Hz."""
        return self._topic("base_pose")

    @property
    def map(self) -> str:
        """ElevationMap, planner (mapping) -> viz, about 1 Hz."""
        return self._topic("map")

    @property
    def planner_tree(self) -> str:
        """PlannerTree, planner -> viz, once per planning run."""
        return self._topic("planner_tree")

    @property
    def goal(self) -> str:
        """Queryable of the planner: Goal as query payload, GoalReply as reply."""
        return self._topic("goal")

    @property
    def cancel(self) -> str:
        """Cancel, client -> gait (and planner)."""
        return self._topic("cancel")

    @property
    def move_box(self) -> str:
        """MoveBox, client -> simulator only (the world changes, not the robot), on demand."""
        return self._topic("move_box")

    def heartbeat(self, sender: str) -> str:
        """Heartbeat of one daemon, 1 Hz."""
        return self._topic(f"heartbeat/{_chunk(sender, 'sender')}")

    @property
    def heartbeats(self) -> str:
        """Every daemon's heartbeat (wildcard)."""
        return self._topic("heartbeat/*")

    def liveliness(self, sender: str) -> str:
        """Liveliness token a daemon declares while it runs."""
        return self._topic(f"alive/{_chunk(sender, 'sender')}")

    @property
    def liveliness_all(self) -> str:
        """Every daemon's liveliness token (wildcard, for a liveliness subscriber)."""
        return self._topic("alive/*")

    def topic_of(self, key: str) -> str:
        """The topic name (a key of TOPICS) of a concrete key of this robot.

        Raises:
            ProtocolError: ``key`` is not one of this robot's keys.
        """
        head = self.prefix + "/"
        if isinstance(key, str) and key.startswith(head):
            rest = key[len(head):]
            name = rest.split("/", 1)[0]
            if name in TOPICS and (name == "heartbeat" or "/" not in rest):
                return name
        raise ProtocolError(f"not a key of {self.prefix}: {key!r}", field="key")
