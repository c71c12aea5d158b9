"""Where each sole is seen from the inertial unit: forward kinematics of the encoders.

The estimator's measurement of a foot in contact is the sole's pose in the IMU
frame, computed from the joint encoders on the same pinocchio model of the NAO
URDF as the whole-body IK (:class:`runtime.kinematics.ik.WholeBodyIk` owns it:
pass its ``model`` and ``joint_q_index``), with the free-flyer base at the
identity so that placements are in the torso frame. Its uncertainty comes from
the encoders' quantisation, carried through the leg's Jacobian.

Pure: numpy in, numpy out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from runtime.kinematics.ik import SOLE_FRAMES

IMU_FRAME = "imu"  # the URDF's inertial unit link (fixed to the torso)
SIDES = ("left", "right")


@dataclass(frozen=True)
class SoleInImu:
    """One sole as the encoders place it in the IMU frame.

    Attributes:
        position: Sole centre [3] [m], IMU frame.
        rotation: Sole orientation [3, 3], IMU frame.
        jacobian: d(position, rotation vector) / d(joint angles) [6, N]: linear
            rows in IMU axes, angular rows as a rotation of the sole expressed in
            IMU axes (``rotation = Exp(J_w dq) rotation`` for a small dq).
    """

    position: np.ndarray
    rotation: np.ndarray
    jacobian: np.ndarray


class LegKinematics:
    """Sole poses and their Jacobians in the IMU frame, from joint encoder angles.

    Args:
        model: Pinocchio model with a free-flyer root at the torso (the IK's).
        joint_q_index: Configuration index of each measured joint (URDF joint order).
    """

    def __init__(self, model: pin.Model, joint_q_index: np.ndarray) -> None:
        self.model = model
        self.data = model.createData()
        self._iq = np.asarray(joint_q_index, dtype=np.int64)
        velocity_of = {int(j.idx_q): int(j.idx_v) for j in model.joints if j.nq == 1}
        self._iv = np.array([velocity_of[int(i)] for i in self._iq], dtype=np.int64)
        self._sole = {side: model.getFrameId(SOLE_FRAMES[side]) for side in SIDES}
        imu = model.getFrameId(IMU_FRAME)
        if imu >= len(model.frames):
            raise ValueError(f"the URDF has no {IMU_FRAME!r} frame")
        self._q = pin.neutral(model)
        pin.framesForwardKinematics(model, self.data, self._q)
        placement = self.data.oMf[imu]
        self.imu_in_torso_rotation = np.array(placement.rotation)  # [3, 3]
        self.imu_in_torso_position = np.array(placement.translation)  # [m]

    @property
    def joint_count(self) -> int:
        """Number of measured joints."""
        return int(self._iq.size)

    def soles(self, joints: np.ndarray) -> dict[str, SoleInImu]:
        """Both soles in the IMU frame at encoder angles ``joints`` [rad] (URDF order)."""
        joints = np.asarray(joints, dtype=np.float64)
        if joints.shape != (self.joint_count,):
            raise ValueError(f"joints: {joints.shape} values for {self.joint_count} joints")
        q = self._q
        q[self._iq] = joints
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        rot_ti = self.imu_in_torso_rotation
        out = {}
        for side in SIDES:
            fid = self._sole[side]
            placement = d.oMf[fid]
            # torso-frame velocities of the sole origin and its angular velocity
            jac = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[:, self._iv]
            jac = np.vstack([rot_ti.T @ jac[:3], rot_ti.T @ jac[3:]])
            out[side] = SoleInImu(
                position=rot_ti.T @ (np.array(placement.translation)
                                     - self.imu_in_torso_position),
                rotation=rot_ti.T @ np.array(placement.rotation), jacobian=jac)
        return out
