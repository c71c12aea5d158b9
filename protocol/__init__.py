"""The stairs wire protocol, version 1, and the project's file contracts.

The top level exposes ``encode(message) -> bytes``, ``decode(data) -> message``
and ``ProtocolError`` (see SPEC.md), the message classes, the envelope and the
key expressions.
"""

from protocol.codec import (
    PROTOCOL_MAJOR,
    PROTOCOL_MINOR,
    PROTOCOL_VERSION,
    Envelope,
    decode,
    decode_envelope,
    encode,
    validate,
)
from protocol.errors import InputError, ProtocolError, VersionError
from protocol.keys import Keys
from protocol.message_base import CONTROL_PERIOD_S
from protocol.messages import (
    MESSAGE_TYPES,
    Cancel,
    DepthFrame,
    ElevationMap,
    ExecutionState,
    ExecutionStatus,
    FootPose,
    Footstep,
    FootstepPlan,
    GaitState,
    Goal,
    GoalReply,
    Heartbeat,
    JointCommand,
    Message,
    MoveBox,
    PlanAck,
    PlannerTree,
    RobotState,
    Side,
    Stance,
    Support,
)

__all__ = [
    "CONTROL_PERIOD_S",
    "MESSAGE_TYPES",
    "PROTOCOL_MAJOR",
    "PROTOCOL_MINOR",
    "PROTOCOL_VERSION",
    "Cancel",
    "DepthFrame",
    "ElevationMap",
    "Envelope",
    "ExecutionState",
    "ExecutionStatus",
    "FootPose",
    "Footstep",
    "FootstepPlan",
    "GaitState",
    "Goal",
    "GoalReply",
    "Heartbeat",
    "InputError",
    "JointCommand",
    "Keys",
    "Message",
    "MoveBox",
    "PlanAck",
    "PlannerTree",
    "ProtocolError",
    "RobotState",
    "Side",
    "Stance",
    "Support",
    "VersionError",
    "decode",
    "decode_envelope",
    "encode",
    "validate",
]
