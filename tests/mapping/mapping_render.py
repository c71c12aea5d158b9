"""An analytic depth camera for the mapping tests: ray-box intersection of a scenario.

Independent of the simulator: the floor (z = 0) and each scenario patch as a
box from z = 0 to its height, intersected exactly; optional structured-light
noise with the same model as the mapper (axial Gaussian on the depth, lateral
as a pixel jitter of the ray), then quantised to uint16 millimetres.
"""

from __future__ import annotations

import math

import numpy as np

from protocol.scenario import Patch, Scenario
from runtime.mapping.config import SensorConfig
from runtime.mapping.projection import CameraIntrinsics, CameraPose

CAMERA_HEIGHT = 0.57  # [m] Xtion optical centre above the soles, NAO standing (knees bent)
CAMERA_AHEAD = 0.02  # [m] optical centre ahead of the feet midpoint
XTION_PITCH_DEG = 40.0  # [deg] optical axis below horizontal with the head level


def head_camera_pose(x: float, y: float, yaw: float, pitch_deg: float = XTION_PITCH_DEG,
                     ground: float = 0.0) -> CameraPose:
    """Optical-frame pose of an Xtion on NAO's head, robot feet midpoint at (x, y, yaw)."""
    pitch = math.radians(pitch_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    pos = np.array([x + CAMERA_AHEAD * c, y + CAMERA_AHEAD * s, ground + CAMERA_HEIGHT])
    fwd = np.array([math.cos(pitch) * c, math.cos(pitch) * s, -math.sin(pitch)])
    return CameraPose.looking_at(pos, pos + fwd)


def _box_hits(origin: np.ndarray, dirs: np.ndarray, patch: Patch) -> np.ndarray:
    """Ray parameter t of the first hit with the patch's box (inf when missed)."""
    c, s = math.cos(patch.yaw), math.sin(patch.yaw)
    rel = origin - np.array([patch.center[0], patch.center[1], 0.0])
    o = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]])
    d = np.stack([c * dirs[:, 0] + s * dirs[:, 1], -s * dirs[:, 0] + c * dirs[:, 1],
                  dirs[:, 2]], axis=1)
    lo = np.array([-patch.size[0] / 2, -patch.size[1] / 2, 0.0])
    hi = np.array([patch.size[0] / 2, patch.size[1] / 2, patch.height])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= tmin) & (tmax > 0) & (tmin > 0)
    return np.where(hit, tmin, np.inf)


def render_depth(scenario: Scenario, intrinsics: CameraIntrinsics, pose: CameraPose,
                 rng: np.random.Generator | None = None,
                 sensor: SensorConfig | None = None) -> np.ndarray:
    """uint16 depth image [mm] of the scenario; noisy when ``rng`` is given."""
    sensor = sensor or SensorConfig()
    v, u = np.mgrid[0:intrinsics.height, 0:intrinsics.width].astype(np.float64)
    u, v = u.ravel(), v.ravel()
    if rng is not None:  # lateral noise: the ray leaves through a jittered pixel
        jitter = sensor.lateral_factor * intrinsics.fx  # [px] sigma_l / (z / fx)
        u = u + rng.normal(0.0, jitter, u.shape)
        v = v + rng.normal(0.0, jitter, v.shape)
    rays = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                     np.ones_like(u)], axis=1)
    dirs = rays @ pose.rotation.T  # t along dirs is the optical depth z
    origin = pose.translation
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(dirs[:, 2] < 0, -origin[2] / dirs[:, 2], np.inf)
    depth = t_floor
    for patch in scenario.patches:
        depth = np.minimum(depth, _box_hits(origin, dirs, patch))
    if rng is not None:
        finite = np.isfinite(depth)
        z = depth[finite]
        sigma = (sensor.normal_factor_a + sensor.normal_factor_b * (z - sensor.normal_factor_c) ** 2
                 + sensor.normal_factor_d * z ** sensor.normal_factor_e)
        depth[finite] = z + rng.normal(0.0, 1.0, z.shape) * sigma
    mm = np.where(np.isfinite(depth) & (depth > 0), np.round(depth * 1000.0), 0.0)
    mm = np.clip(mm, 0, 65535).astype(np.uint16)
    return mm.reshape(intrinsics.height, intrinsics.width)


def nao_head_camera_pose(x: float, y: float, yaw: float, ground: float = 0.0) -> CameraPose:
    """Xtion optical-frame pose of the NAO model standing (STAND_POSTURE), feet midpoint (x, y).

    Forward kinematics of ``config/robots/nao_v5.urdf`` with pinocchio: the camera
    the simulator mounts on the head, without running the simulator.
    """
    import pinocchio as pin

    from robot_sim import model

    robot = pin.buildModelFromUrdf(str(model.URDF_PATH))
    data = robot.createData()
    q = pin.neutral(robot)
    for i, name in enumerate(model.JOINT_NAMES):
        q[robot.joints[robot.getJointId(name)].idx_q] = model.STAND_POSTURE[i]
    pin.framesForwardKinematics(robot, data, q)
    cam = data.oMf[robot.getFrameId(model.CAMERA_LINK)]
    left = data.oMf[robot.getFrameId(model.SOLE_LINKS["left"])].translation
    right = data.oMf[robot.getFrameId(model.SOLE_LINKS["right"])].translation
    mid = (left + right) / 2.0
    c, s = math.cos(yaw), math.sin(yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rel = cam.translation - mid
    position = turn @ rel + np.array([x, y, ground])
    return CameraPose(turn @ cam.rotation, position)
