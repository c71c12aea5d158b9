"""The robot as a stick figure for the viewer: joint positions by forward kinematics.

Built from the same URDF the simulator and the IK load; it draws what the
robot reports (its estimated torso pose and encoder angles), not ground truth.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class Skeleton:
    """Forward kinematics of the URDF's joints, for drawing."""

    def __init__(self, urdf_path: str) -> None:
        self.model = pin.buildModelFromUrdf(urdf_path, pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self._q_index = {name: self.model.joints[self.model.getJointId(name)].idx_q
                         for name in self.model.names[2:]}
        self._sole_frames = [self.model.getFrameId(name) for name in ("l_sole", "r_sole")
                             if self.model.existFrame(name)]

    def segments(self, base_position: np.ndarray, base_quaternion_xyzw: np.ndarray,
                 joint_names: list[str], joint_positions: np.ndarray) -> np.ndarray:
        """Line segments [n, 2, 3] from each joint to its parent joint (world frame) [m]."""
        q = pin.neutral(self.model)
        q[:3] = base_position
        q[3:7] = base_quaternion_xyzw
        for name, value in zip(joint_names, joint_positions, strict=True):
            index = self._q_index.get(name)
            if index is not None:
                q[index] = value
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        points = [self.data.oMi[i].translation.copy() for i in range(self.model.njoints)]
        segments = [np.stack([points[self.model.parents[i]], points[i]])
                    for i in range(2, self.model.njoints)]
        for frame_id in self._sole_frames:  # ankle to sole
            frame = self.model.frames[frame_id]
            segments.append(np.stack([points[frame.parentJoint],
                                      self.data.oMf[frame_id].translation.copy()]))
        return np.asarray(segments)
