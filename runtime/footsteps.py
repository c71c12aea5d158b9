"""The runtime's footstep vocabulary: a sole pose, a stance, a footstep and a footstep plan.

One definition for the planner (``runtime.planning``) and the gait
(``runtime.gait``); the wire records are ``protocol.plan_messages``' and the
conversion between the two is ``runtime.footsteps_wire``. A pose is the sole
centre (the centre of the sole box's bottom face): x, y, z [m] and yaw [rad]
(roll and pitch are zero in a World of Stairs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

SIDES = ("left", "right")


def _no_swing() -> np.ndarray:
    return np.zeros((0, 3))


class FootPose(NamedTuple):
    """Sole-centre pose: x, y, z [m] (bottom face centre), yaw [rad]."""

    x: float
    y: float
    z: float
    yaw: float

    def as_array(self) -> np.ndarray:
        """(x, y, z, yaw) as a float64 array [4]."""
        return np.array(self, dtype=np.float64)


@dataclass(frozen=True)
class Stance:
    """A double-support configuration.

    Attributes:
        left: Left sole pose.
        right: Right sole pose.
        support: The foot that stays down for the next step ("left" or "right");
            the other one swings next.
    """

    left: FootPose
    right: FootPose
    support: str = "left"

    def __post_init__(self) -> None:
        if self.support not in SIDES:
            raise ValueError(f"support: must be 'left' or 'right', got {self.support!r}")

    @property
    def midpoint(self) -> tuple[float, float]:
        """Planar midpoint (x, y) [m] of the feet."""
        return 0.5 * (self.left.x + self.right.x), 0.5 * (self.left.y + self.right.y)


@dataclass(frozen=True)
class Footstep:
    """One footstep: move foot ``side`` from its last pose to ``pose``.

    Attributes:
        side: "left" or "right": the foot that moves.
        pose: Touch-down sole-centre pose (x, y, z, yaw) [m, m, m, rad], float64 [4].
        swing_height: Apex h [m] of the swing above the higher foothold
            (``runtime.swing.swing_path``'s ``apex``).
        swing: Sole-centre positions [K, 3] [m] from lift-off to touch-down as
            the planner checked them (K = 0: not sampled; the gait executes
            ``runtime.swing.swing_path`` itself).
    """

    side: str
    pose: np.ndarray
    swing_height: float
    swing: np.ndarray = field(default_factory=_no_swing)

    @property
    def x(self) -> float:
        """Touch-down x [m]."""
        return float(self.pose[0])

    @property
    def y(self) -> float:
        """Touch-down y [m]."""
        return float(self.pose[1])

    @property
    def z(self) -> float:
        """Touch-down z [m]."""
        return float(self.pose[2])

    @property
    def yaw(self) -> float:
        """Touch-down heading [rad]."""
        return float(self.pose[3])

    def foot_pose(self) -> FootPose:
        """The touch-down pose as a :class:`FootPose`."""
        return FootPose(self.x, self.y, self.z, self.yaw)


@dataclass(frozen=True)
class FootstepPlan:
    """A start stance and footsteps in execution order (each moves its foot from its last pose)."""

    start_left: np.ndarray  # (4,) sole-centre pose of the left foot at the start
    start_right: np.ndarray  # (4,) sole-centre pose of the right foot at the start
    footsteps: tuple[Footstep, ...]

    def start_pose(self, side: str) -> np.ndarray:
        """Start pose of foot ``side``."""
        return self.start_left if side == "left" else self.start_right

    def final_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) poses after the last footstep."""
        feet = {"left": self.start_left, "right": self.start_right}
        for step in self.footsteps:
            feet[step.side] = step.pose
        return feet["left"], feet["right"]


__all__ = ["SIDES", "FootPose", "Footstep", "FootstepPlan", "Stance"]
