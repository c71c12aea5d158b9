"""The runtime's footsteps and their wire records (``protocol.plan_messages``), both ways.

The one place where a runtime pose, stance, footstep or plan
(``runtime.footsteps``) becomes a protocol record and back: the planner sends
its results through it (``runtime.planning.plan_message``), the gait reads
received plans through it (``runtime.gait.plan``, ``runtime.gait.acceptance``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from protocol import FootPose as WirePose
from protocol import Footstep as WireFootstep
from protocol import FootstepPlan as WirePlan
from protocol import Side
from protocol import Stance as WireStance
from runtime.footsteps import Footstep, FootstepPlan


def pose_to_wire(pose: Sequence[float] | np.ndarray) -> WirePose:
    """The wire pose of (x, y, z, yaw) [m, m, m, rad] (a FootPose or an array [4])."""
    x, y, z, yaw = (float(v) for v in pose)
    return WirePose(x=x, y=y, z=z, yaw=yaw)


def pose_from_wire(pose: WirePose | WireFootstep) -> np.ndarray:
    """(x, y, z, yaw) float64 [4] of a wire pose, or of a wire footstep's touch-down."""
    return np.array([pose.x, pose.y, pose.z, pose.yaw])


def stance_to_wire(left: Sequence[float] | np.ndarray,
                   right: Sequence[float] | np.ndarray) -> WireStance:
    """The wire stance of two sole poses."""
    return WireStance(left=pose_to_wire(left), right=pose_to_wire(right))


def stance_from_wire(stance: WireStance) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) sole poses [4] of a wire stance."""
    return pose_from_wire(stance.left), pose_from_wire(stance.right)


def footstep_to_wire(step: Footstep) -> WireFootstep:
    """The wire record of a footstep (its swing samples included)."""
    x, y, z, yaw = (float(v) for v in step.pose)
    return WireFootstep(side=Side(step.side), x=x, y=y, z=z, yaw=yaw,
                        swing_height=float(step.swing_height),
                        swing=np.ascontiguousarray(step.swing, dtype=np.float64))


def footstep_from_wire(step: WireFootstep) -> Footstep:
    """The runtime footstep of a wire record (its swing samples included)."""
    return Footstep(side=str(step.side), pose=pose_from_wire(step),
                    swing_height=float(step.swing_height),
                    swing=np.asarray(step.swing, dtype=np.float64))


def plan_from_wire(plan: WirePlan) -> FootstepPlan:
    """The runtime plan (start stance, footsteps) of a FootstepPlan message.

    The message's timing and sole box are not part of it: the gait runs its own
    timing and checks the message's against it (``runtime.gait.acceptance``).
    """
    left, right = stance_from_wire(plan.start)
    return FootstepPlan(start_left=left, start_right=right,
                        footsteps=tuple(footstep_from_wire(step) for step in plan.footsteps))


__all__ = ["footstep_from_wire", "footstep_to_wire", "plan_from_wire", "pose_from_wire",
           "pose_to_wire", "stance_from_wire", "stance_to_wire"]
