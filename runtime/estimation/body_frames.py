"""Where the head camera and the soles are on the robot: forward kinematics of the encoders.

The state estimate gives the torso in the world; the camera hangs off it through
the head joints and the soles through the legs. :class:`BodyFrames` places them
in the torso frame from the joint angles (pinocchio, the NAO URDF the IK and the
simulator share, fixed base at the torso), and :func:`in_world` chains a torso
pose onto them, the two links of the tf tree ``world -> torso -> camera``.

Pure: numpy in, numpy out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from runtime.angles import quaternion_matrix, yaw_of
from runtime.kinematics.ik import DEFAULT_URDF, SOLE_FRAMES, urdf_joint_order

__all__ = ["CAMERA_FRAME", "BodyFrames", "Placement", "in_world", "quaternion_matrix"]

CAMERA_FRAME = "xtion_optical"  # the URDF's depth camera optical frame (x right, y down, z ahead)


@dataclass(frozen=True)
class Placement:
    """A rigid placement: ``world_point = rotation @ local_point + position``.

    Attributes:
        position: Origin [3] [m].
        rotation: Orientation [3, 3].
    """

    position: np.ndarray
    rotation: np.ndarray

    def xyz_yaw(self) -> np.ndarray:
        """(x, y, z, yaw of the x axis) [m, rad]."""
        return np.array([*self.position, yaw_of(self.rotation)])


def in_world(torso: Placement, local: Placement) -> Placement:
    """``local`` (in the torso frame) placed in the world by the torso's pose."""
    return Placement(torso.position + torso.rotation @ local.position,
                     torso.rotation @ local.rotation)


class BodyFrames:
    """Camera and soles in the torso frame at given joint angles.

    Args:
        urdf: The robot's URDF; joint angles are given in its actuated joint order
            (the order of ``RobotState.joint_names``).
    """

    def __init__(self, urdf: str = DEFAULT_URDF) -> None:
        self.model = pin.buildModelFromUrdf(urdf)
        self.data = self.model.createData()
        self.joint_names = urdf_joint_order(urdf)[0]
        index = {self.model.names[j]: int(self.model.joints[j].idx_q)
                 for j in range(1, self.model.njoints) if self.model.joints[j].nq == 1}
        self._iq = np.array([index[name] for name in self.joint_names], dtype=np.int64)
        self._frames = {"camera": self.model.getFrameId(CAMERA_FRAME),
                        **{side: self.model.getFrameId(name) for side, name in SOLE_FRAMES.items()}}
        for name, fid in self._frames.items():
            if fid >= len(self.model.frames):
                raise ValueError(f"the URDF has no {name} frame")
        self._q = pin.neutral(self.model)

    def torso_frames(self, joints: np.ndarray) -> dict[str, Placement]:
        """``camera``, ``left`` and ``right`` (soles) in the torso frame at ``joints`` [rad]."""
        joints = np.asarray(joints, dtype=np.float64)
        if joints.shape != (len(self.joint_names),):
            raise ValueError(f"joints: {joints.shape} values for {len(self.joint_names)} joints")
        self._q[self._iq] = joints
        pin.framesForwardKinematics(self.model, self.data, self._q)
        return {name: Placement(np.array(self.data.oMf[fid].translation),
                                np.array(self.data.oMf[fid].rotation))
                for name, fid in self._frames.items()}


__all__ = ["CAMERA_FRAME", "BodyFrames", "Placement", "in_world", "quaternion_matrix"]
