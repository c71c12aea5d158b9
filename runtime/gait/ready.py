"""The walk-ready posture: a standing robot bends to the walking height before any plan comes.

A plan starts with the CoM at rest g / omega^2 above the stance (the MPC's
initial state). The simulated NAO spawns with its CoM 1.2 cm higher (NAO's
upright Stand is about 3 cm higher), and the walking controller's prepare
phase took 0.45 s (up to its 1 s cap) to get there after the first plan: the
robot stood through it while the operator waited for the first step. NAO's
own walking engines crouch into a walk-ready stance when walking is enabled,
for the same reason. Here the gait daemon does it while it waits: the CoM goes
down at the prepare phase's speed over the stance midpoint with both soles
held where they stand, so a plan finds the CoM where the MPC starts and its
prepare phase is a few periods.

Pure: joint angles in, joint targets out, one call per control period (no
clock, no I/O).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from runtime.gait.plan import rest_com
from runtime.kinematics.ik import WholeBodyIk
from runtime.swing import smoothstep5

if TYPE_CHECKING:  # the controller's parameters are declared beside the controller
    from runtime.gait.controller import ControllerParams


class ReadyPosture:
    """Moves the CoM of a standing robot to the MPC's start, soles fixed.

    Args:
        params: The walking controller's parameters (its kinematics, the MPC's
            CoM height and the prepare phase's speed).
        joint_positions: The joints now [rad] (URDF order).
        stance_midpoint: (x, y, z, yaw) of the soles' midpoint [m, rad], where the
            kinematic model is anchored.
        left: Left sole (x, y, z, yaw) as the caller holds it.
        right: Right sole (x, y, z, yaw).
    """

    def __init__(self, params: ControllerParams, joint_positions: np.ndarray,
                 stance_midpoint: np.ndarray, left: np.ndarray, right: np.ndarray) -> None:
        dt = params.gait.timing.control_period
        self.ik = WholeBodyIk(params.kinematics, joint_positions, stance_midpoint, dt)
        self.left = np.asarray(left, dtype=np.float64).copy()
        self.right = np.asarray(right, dtype=np.float64).copy()
        self.com_start = self.ik.com()
        self.com_goal = rest_com(self.left, self.right, params.gait.mpc.com_height)
        distance = float(np.linalg.norm(self.com_goal - self.com_start))  # [m]
        self.ticks_total = max(1, int(np.ceil(distance / params.prepare_speed / dt)))
        self.ticks = 0
        self.targets = self.ik.joint_positions()

    @property
    def done(self) -> bool:
        """The CoM has reached the MPC's start; the targets stay where they are."""
        return self.ticks >= self.ticks_total

    def tick(self) -> np.ndarray:
        """Joint targets [rad] for the next period (the last ones once done)."""
        if not self.done:
            self.ticks += 1
            u = smoothstep5(self.ticks / self.ticks_total)
            com = self.com_start + u * (self.com_goal - self.com_start)
            self.targets = self.ik.solve(com, self.left, self.right)
        return self.targets.copy()
