"""The NAO v5 model: URDF path, joint order, limits, postures.

The URDF ``config/robots/nao_v5.urdf`` is written by ``robot_sim.model.urdf_gen``
and loads in pybullet and pinocchio alike. ``JOINT_NAMES`` is the order of the
actuated (revolute) joints in the URDF, which is also the order in which
pybullet and pinocchio number them: every joint vector in the project uses it.

``RHipYawPitch`` mimics ``LHipYawPitch`` (NAO has one motor for both): give
both the same value. With ``pinocchio.buildModelFromUrdf(URDF_PATH, mimic=True)``
the two share one configuration variable.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robot_sim.model import urdf_gen

URDF_PATH: Path = urdf_gen.DEFAULT_OUT
"""Absolute path of the generated URDF (``config/robots/nao_v5.urdf``)."""

_ACTUATED = [j for j in urdf_gen.joints() if not j.fixed]

JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in _ACTUATED)
"""Actuated joints, in URDF order (24 revolute joints; 23 DoF with the mimic)."""

JOINT_LOWER = np.array([j.lower for j in _ACTUATED])  # [rad]
JOINT_UPPER = np.array([j.upper for j in _ACTUATED])  # [rad]
JOINT_VELOCITY_LIMIT = np.array([j.velocity for j in _ACTUATED])  # [rad/s]
JOINT_EFFORT_LIMIT = np.array([j.effort for j in _ACTUATED])  # [N m]

MIMIC_JOINTS: dict[str, tuple[str, float, float]] = {
    j.name: (j.mimic, 1.0, 0.0) for j in _ACTUATED if j.mimic
}
"""Mimic joint -> (master joint, multiplier, offset)."""

SOLE_LINKS = {"left": "l_sole", "right": "r_sole"}
"""Fixed sole frames: centre of the sole box, on its bottom face."""
FOOT_LENGTH: float = urdf_gen.SOLE_SIZE[0]  # [m]
FOOT_WIDTH: float = urdf_gen.SOLE_SIZE[1]  # [m]
FOOT_HEIGHT: float = urdf_gen.FOOT_HEIGHT  # [m] ankle roll axis above the sole plane
IMU_LINK = "imu"
CAMERA_LINK = "xtion_optical"
"""Depth camera optical frame: z along the view, x right, y down."""
TORSO_LINK = "torso"
TOTAL_MASS: float = urdf_gen.TORSO.mass + sum(
    j.inertial.mass for j in urdf_gen.joints() if j.inertial is not None)  # [kg]

_STAND = {
    "HeadYaw": 0.0, "HeadPitch": 0.0,
    "LShoulderPitch": 1.40, "LShoulderRoll": 0.30, "LElbowYaw": -1.39,
    "LElbowRoll": -1.01, "LWristYaw": 0.0,
    "RShoulderPitch": 1.40, "RShoulderRoll": -0.30, "RElbowYaw": 1.39,
    "RElbowRoll": 1.01, "RWristYaw": 0.0,
}
for _side in "LR":
    _STAND.update({f"{_side}HipYawPitch": 0.0, f"{_side}HipRoll": 0.0,
                   f"{_side}HipPitch": -0.35, f"{_side}KneePitch": 0.70,
                   f"{_side}AnklePitch": -0.35, f"{_side}AnkleRoll": 0.0})

STAND_POSTURE = np.array([_STAND[name] for name in JOINT_NAMES])  # [rad]
"""Knees bent, torso upright, soles flat (hip + knee + ankle pitch = 0), arms down.

Arm values as qibullet's StandInit; leg pitch chosen so the soles are parallel
to the torso (qibullet's -0.45/0.70/-0.35 leans the torso 5.7 degrees).
"""


def joint_index(name: str) -> int:
    """Index of a joint in ``JOINT_NAMES``."""
    return JOINT_NAMES.index(name)


def apply_mimic(q: np.ndarray) -> np.ndarray:
    """Copy of a joint vector with each mimic joint set from its master."""
    out = np.array(q, dtype=np.float64, copy=True)
    for name, (master, mult, offset) in MIMIC_JOINTS.items():
        out[..., joint_index(name)] = mult * out[..., joint_index(master)] + offset
    return out


__all__ = [
    "CAMERA_LINK", "FOOT_HEIGHT", "FOOT_LENGTH", "FOOT_WIDTH", "IMU_LINK", "JOINT_EFFORT_LIMIT",
    "JOINT_LOWER", "JOINT_NAMES", "JOINT_UPPER", "JOINT_VELOCITY_LIMIT", "MIMIC_JOINTS",
    "SOLE_LINKS", "STAND_POSTURE", "TORSO_LINK", "TOTAL_MASS", "URDF_PATH", "apply_mimic",
    "joint_index",
]
