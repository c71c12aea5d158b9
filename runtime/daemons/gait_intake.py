"""What the gait daemon takes in before acting on it: a plan's id, a robot state's fit.

A plan that does not decode is still answered by its ``plan_id`` when one can
be read; a robot state that is not this robot's (other joints) is refused and
counted, never a fatal error.
"""

from __future__ import annotations

import msgpack
import numpy as np

from protocol import RobotState
from protocol.message_base import MAX_ID_LEN


def plan_id_of(payload: bytes) -> str:
    """The ``body.plan_id`` of an undecodable plan, if it can still be read ('' if not)."""
    try:
        envelope = msgpack.unpackb(payload, raw=False, strict_map_key=False,
                                   max_bin_len=len(payload), max_str_len=1 << 16)
        plan_id = envelope["body"]["plan_id"]
    except Exception:  # anything at all: then no ack can name the plan
        return ""
    if isinstance(plan_id, str) and 0 < len(plan_id) <= MAX_ID_LEN and plan_id.isprintable():
        return plan_id
    return ""


def check_robot_state(state: RobotState, joint_names: list[str]) -> str:
    """Why ``state`` cannot drive this robot's control tick ('' when it can)."""
    if list(state.joint_names) != joint_names:
        return "joint names differ from this robot's"
    n = len(state.joint_names)
    for name in ("joint_positions", "joint_velocities"):
        values = np.asarray(getattr(state, name))
        if values.shape != (n,):
            return f"{name}: {values.shape[0] if values.ndim else 0} values for {n} joints"
    return ""


__all__ = ["check_robot_state", "plan_id_of"]
