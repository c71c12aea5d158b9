"""Message types of the stairs bus, protocol version 1 (see SPEC.md), gathered in one place.

The messages live by concept in ``protocol.plan_messages`` (goals, footstep plans,
acknowledgements, the planner's tree), ``protocol.robot_messages`` (robot state,
joint commands, base pose, gait and execution status, heartbeats) and
``protocol.sensing_messages`` (depth frames, elevation maps), on the shared base of
``protocol.message_base``. Every public name stays importable from here and from
``protocol``.

Each message is a keyword-only dataclass whose fields declare their wire kind
(``protocol.fields``). Units: metres, radians, seconds, newtons, unless a field
says otherwise; poses and positions are in the world frame (x forward, y left,
z up, floor z = 0); quaternions are (x, y, z, w), unit norm.

Arrays received from the wire are read-only views on the received bytes: copy
one (``arr.copy()``) before writing into it.

Equality (``==``) compares every field, arrays by value (NaN equal to NaN).
"""

from __future__ import annotations

from protocol.message_base import (
    F32,
    F64,
    FSR4,
    ID,
    JOINT_NAMES,
    JOINT_VECTOR,
    MAP_LAYER,
    MAX_COUNTERS,
    MAX_FOOTSTEPS,
    MAX_ID_LEN,
    MAX_IMAGE_SIDE,
    MAX_JOINTS,
    MAX_MAP_CELLS,
    MAX_SWING_SAMPLES,
    MAX_TEXT_LEN,
    MAX_TREE_VERTICES,
    MESSAGE_TYPES,
    POSE4,
    QUAT,
    QUATERNION_NORM_TOLERANCE,
    STAMP_NS,
    TEXT,
    TICK,
    VEC3,
    ExecutionState,
    Message,
    Record,
    Side,
    Support,
)
from protocol.plan_messages import (
    Cancel,
    FootPose,
    Footstep,
    FootstepPlan,
    Goal,
    GoalReply,
    PlanAck,
    PlannerTree,
    Stance,
)
from protocol.robot_messages import (
    BasePose,
    ExecutionStatus,
    GaitState,
    Heartbeat,
    JointCommand,
    RobotState,
)
from protocol.scene_messages import MoveBox
from protocol.sensing_messages import DepthFrame, ElevationMap

# the order SPEC.md lists the messages in (their order of definition before the split)
SPEC_ORDER = ("Goal", "GoalReply", "FootstepPlan", "PlanAck", "ExecutionStatus", "GaitState",
              "DepthFrame", "RobotState", "BasePose", "JointCommand", "ElevationMap", "PlannerTree",
              "Cancel", "Heartbeat", "MoveBox")
_registered = dict(MESSAGE_TYPES)
MESSAGE_TYPES.clear()
MESSAGE_TYPES.update({name: _registered[name] for name in SPEC_ORDER})
MESSAGE_TYPES.update(_registered)  # any registered elsewhere, after

__all__ = ["F32", "F64", "FSR4", "ID", "JOINT_NAMES", "JOINT_VECTOR", "MAP_LAYER", "MAX_COUNTERS",
           "MAX_FOOTSTEPS", "MAX_ID_LEN", "MAX_IMAGE_SIDE", "MAX_JOINTS", "MAX_MAP_CELLS",
           "MAX_SWING_SAMPLES", "MAX_TEXT_LEN", "MAX_TREE_VERTICES", "MESSAGE_TYPES", "POSE4",
           "QUAT", "QUATERNION_NORM_TOLERANCE", "SPEC_ORDER", "STAMP_NS", "TEXT", "TICK", "VEC3",
           "BasePose", "Cancel", "DepthFrame", "ElevationMap", "ExecutionState", "ExecutionStatus",
           "FootPose", "Footstep", "FootstepPlan", "GaitState", "Goal", "GoalReply", "Heartbeat",
           "JointCommand", "Message", "MoveBox", "PlanAck", "PlannerTree", "Record", "RobotState",
           "Side", "Stance", "Support"]
