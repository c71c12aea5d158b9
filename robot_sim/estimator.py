"""Camera pose from the robot's own sensors: kinematics, IMU and leg odometry.

What a real NAO's state estimate would give for the head camera, computed
only from what :class:`robot_sim.sensor_reading.SensorReading` carries:

* joint encoder angles (NAO's magnetic rotary encoders) -> forward kinematics
  of the URDF (pinocchio) from the torso to the soles and to the Xtion;
* the IMU orientation (NAO's inertial unit angles) -> the torso's roll and pitch;
* leg odometry: the support foot (the one whose FSRs carry more weight) is
  taken to stand still, flat, at its known pose. At the start that pose is the
  scenario's start stance (where the robot was placed); when the support
  changes, the new support foot's pose is taken from the current estimate.
  The anchor also gives the heading (the IMU's yaw drifts on a real robot).

None of this reads simulator ground truth.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from protocol.scenario import Scenario
from robot_sim import model
from robot_sim.camera import CameraPose
from runtime.angles import quaternion_matrix, rz, yaw_of

SUPPORT_SWITCH_RATIO = 1.5  # the other foot must carry 1.5x the support's force to take over


class Kinematics:
    """Forward kinematics of the NAO URDF in the torso frame (pinocchio, fixed base)."""

    def __init__(self) -> None:
        """Load the URDF (plain joints: one configuration entry per JOINT_NAMES entry)."""
        self.model = pin.buildModelFromUrdf(str(model.URDF_PATH))
        self.data = self.model.createData()
        self._frames = {name: self.model.getFrameId(name)
                        for name in (*model.SOLE_LINKS.values(), model.CAMERA_LINK,
                                     model.IMU_LINK)}

    def frames(self, q: np.ndarray) -> dict[str, pin.SE3]:
        """Torso-frame placements of the soles, the camera and the IMU at joint angles q."""
        pin.framesForwardKinematics(self.model, self.data, model.apply_mimic(q))
        return {name: self.data.oMf[fid].copy() for name, fid in self._frames.items()}


class LegOdometry:
    """Torso and camera pose from joint angles, IMU orientation and a support-foot anchor."""

    def __init__(self, left_sole: np.ndarray, right_sole: np.ndarray,
                 kinematics: Kinematics | None = None) -> None:
        """Start with both soles' known world poses (x, y, z, yaw)."""
        self.kin = kinematics or Kinematics()
        self.anchors = {"left": np.asarray(left_sole, dtype=np.float64),
                        "right": np.asarray(right_sole, dtype=np.float64)}
        self.support = "left"
        self.torso = CameraPose(np.zeros(3), np.eye(3))
        self.camera = CameraPose(np.zeros(3), np.eye(3))

    @classmethod
    def at_start(cls, scenario: Scenario, q: np.ndarray | None = None,
                 kinematics: Kinematics | None = None) -> LegOdometry:
        """Anchors from the scenario's start stance (feet midpoint at start, on the ground)."""
        kin = kinematics or Kinematics()
        q = model.STAND_POSTURE if q is None else q
        frames = kin.frames(q)
        x, y, yaw = scenario.start
        ground = float(scenario.ground_height(x, y))
        soles = {side: frames[name].translation for side, name in model.SOLE_LINKS.items()}
        mid = (soles["left"] + soles["right"]) / 2.0
        rot = rz(yaw)
        anchors = {}
        for side, p in soles.items():
            offset = rot @ (p - mid)
            anchors[side] = np.array([x + offset[0], y + offset[1], ground, yaw])
        return cls(anchors["left"], anchors["right"], kin)

    def update(self, q: np.ndarray, imu_quaternion: np.ndarray,
               foot_force: dict[str, float]) -> CameraPose:
        """Advance the estimate with one sensor reading; return the camera pose."""
        frames = self.kin.frames(q)
        other = "right" if self.support == "left" else "left"
        if foot_force[other] > SUPPORT_SWITCH_RATIO * max(foot_force[self.support], 1e-6):
            # the other foot has landed and carries the robot: anchor it where it is now
            sole = self._sole_world(frames, other, imu_quaternion)
            self.anchors[other] = sole
            self.support = other
        anchor = self.anchors[self.support]
        sole_in_torso = frames[model.SOLE_LINKS[self.support]]
        # roll and pitch from the IMU; heading from the anchored (flat) support foot
        r_imu = quaternion_matrix(imu_quaternion)
        heading_error = anchor[3] - yaw_of(r_imu @ sole_in_torso.rotation)
        r_torso = rz(heading_error) @ r_imu
        p_torso = anchor[:3] - r_torso @ sole_in_torso.translation
        self.torso = CameraPose(p_torso, r_torso)
        cam = frames[model.CAMERA_LINK]
        self.camera = CameraPose(p_torso + r_torso @ cam.translation, r_torso @ cam.rotation)
        return self.camera

    def _sole_world(self, frames: dict[str, pin.SE3], side: str,
                    imu_quaternion: np.ndarray) -> np.ndarray:
        """Current estimate of a sole's (x, y, z, yaw) from the present anchor."""
        anchor = self.anchors[self.support]
        sup = frames[model.SOLE_LINKS[self.support]]
        r_imu = quaternion_matrix(imu_quaternion)
        r_torso = rz(anchor[3] - yaw_of(r_imu @ sup.rotation)) @ r_imu
        p_torso = anchor[:3] - r_torso @ sup.translation
        target = frames[model.SOLE_LINKS[side]]
        p = p_torso + r_torso @ target.translation
        return np.array([p[0], p[1], p[2], yaw_of(r_torso @ target.rotation)])


def head_camera_pose(scenario: Scenario, q: np.ndarray | None = None) -> CameraPose:
    """The Xtion pose of a NAO standing level at the scenario's start (kinematics only).

    ``q`` defaults to ``model.STAND_POSTURE``; set HeadPitch/HeadYaw in it to aim.
    The torso is taken as level (what the IMU reads when standing).
    """
    q = model.STAND_POSTURE if q is None else np.asarray(q, dtype=np.float64)
    odometry = LegOdometry.at_start(scenario, q)
    level = np.array([0.0, 0.0, math.sin(scenario.start[2] / 2), math.cos(scenario.start[2] / 2)])
    return odometry.update(q, level, {"left": 1.0, "right": 1.0})


def matrix_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    quat = pin.Quaternion(np.asarray(rotation, dtype=np.float64)).coeffs()  # x, y, z, w
    out = np.array(quat, dtype=np.float64)
    out /= np.linalg.norm(out)
    return out if out[3] >= 0.0 else -out
