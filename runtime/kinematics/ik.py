"""Damped-least-squares (pseudo-inverse) kinematic controller for NAO (pinocchio).

Tasks, weighted in one least-squares problem (thesis Ch. 1.3: a pseudo-inverse
kinematic controller turns CoM and foot references into joint commands):

- both soles (``l_sole`` / ``r_sole``): full pose, 6 rows each; a sole on a
  *toe pivot* (:meth:`WholeBodyIk.solve`'s ``toe_pivot``) tracks its toe edge's
  centre instead of its centre, with its pitch about the sole's own lateral
  axis partly or wholly free: the heel rises where the leg cannot reach a flat
  foot (the trailing foot of a long stride or of a stair), as a human's does;
- the whole-body CoM: 3 rows;
- the torso orientation (upright, heading = mean foot yaw): 3 rows.

Unknowns are the floating base (6) and the leg joints, where NAO's one
HipYawPitch motor drives both hip-yaw-pitch joints: the two Jacobian columns
are summed into one (a coupling matrix S with v = S r), so both joints always
get the same angle. Arms and head keep the posture they started with.

The controller integrates its own configuration (the commanded one), starting
from the measured encoders with the base placed so that the soles stand flat
on the start stance: the thesis tracks the planned CoM and feet open loop.
Joint limits (with a margin) and NAO's joint velocity limits are respected:
a joint that would cross a limit is clamped and its column frozen for the
rest of the iteration.
"""

from __future__ import annotations

import functools
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from protocol.message_base import CONTROL_PERIOD_S
from runtime.angles import rz, wrap_angle, yaw_of
from runtime.config import param

DEFAULT_URDF = str(Path(__file__).resolve().parents[2] / "config" / "robots" / "nao_v5.urdf")
SOLE_FRAMES = {"left": "l_sole", "right": "r_sole"}
TORSO_FRAME = "torso"
TOE_OFFSET = 0.075  # [m] toe edge ahead of the sole centre: half NAO's 0.15 m sole box
#   (robot_sim/model/urdf_gen.py SOLE_SIZE; the l_sole/r_sole frames are its centre)
LEG_PREFIXES = ("LHip", "LKnee", "LAnkle", "RHip", "RKnee", "RAnkle")


@dataclass(frozen=True)
class KinematicsParams:
    """Weights and limits of the kinematic controller."""

    urdf: str = param(DEFAULT_URDF, doc="URDF shared with the simulator")
    foot_weight: float = param(10.0, gt=0.0, doc="(ours) weight of a swing sole's pose task")
    contact_weight: float = param(
        1000.0, gt=0.0, doc="(ours) weight of a sole on the ground: far above the others, so "
                            "an unreachable CoM or swing target never drags the support foot")
    com_weight: float = param(3.0, gt=0.0, doc="(ours) weight of the CoM task")
    torso_weight: float = param(
        0.05, gt=0.0, doc="(ours) weight of the torso orientation: low, so the torso may give "
                          "way where NAO's ankle and hip roll ranges run out")
    damping: float = param(1e-3, gt=0.0, doc="(ours) DLS damping lambda^2")
    iterations: int = param(2, ge=1, le=20, doc="(ours) Gauss-Newton iterations per tick")
    limit_margin: float = param(0.01, unit="rad", ge=0.0,
                                doc="(ours) stay this far inside the joint limits")
    velocity_scale: float = param(1.0, gt=0.0, le=1.0,
                                  doc="(ours) fraction of NAO's joint velocity limits used")
    torso_pitch: float = param(0.0, unit="rad", doc="(ours) torso pitch reference")
    knee_min: float = param(
        0.0, unit="rad",
        doc="(ours) least knee angle the controller commands (NAO's range starts at "
            "-0.09 rad, slightly past straight). Past straight the leg shortens as the knee "
            "*over*-extends, so the damped least squares drove a stretched knee into its "
            "lower limit and stayed there: the CoM task was then met by tilting the torso "
            "(15 deg turning steps fell). 0.15 rad also avoids that but takes reach that "
            "4 cm stairs need (landings 1 cm short)")


def urdf_joint_order(path: str | os.PathLike[str]) -> tuple[list[str], dict[str, str]]:
    """Actuated joints in URDF order, and mimic joint -> master joint."""
    root = ET.parse(os.fspath(path)).getroot()
    names: list[str] = []
    mimic: dict[str, str] = {}
    for joint in root.iter("joint"):
        if joint.get("type") in ("revolute", "continuous", "prismatic"):
            name = joint.get("name", "")
            names.append(name)
            m = joint.find("mimic")
            if m is not None:
                mimic[name] = m.get("joint", "")
    return names, mimic


@functools.lru_cache(maxsize=4)
def _floating_model(urdf: str) -> pin.Model:
    return pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())


def preload(urdf: str) -> None:
    """Parse the URDF now (daemon start-up), not in the first control period of a plan."""
    _floating_model(urdf)
    _joint_order(urdf)


@functools.lru_cache(maxsize=4)
def _joint_order(urdf: str) -> tuple[tuple[str, ...], tuple[tuple[str, str], ...]]:
    names, mimic = urdf_joint_order(urdf)
    return tuple(names), tuple(mimic.items())


def _ry(pitch: float) -> np.ndarray:
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pose_to_se3(pose: np.ndarray) -> pin.SE3:
    """(x, y, z, yaw) -> SE3 with zero roll and pitch."""
    return pin.SE3(rz(float(pose[3])), np.asarray(pose[:3], dtype=np.float64))


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _toe_pivot_task(jacobian: np.ndarray, target: pin.SE3, current: pin.SE3,
                    rotation_error: np.ndarray, pitch_share: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sole's 6 task rows pivoting on its toe edge.

    ``jacobian`` is the sole frame's (LOCAL_WORLD_ALIGNED: linear velocity of
    its origin, angular velocity, world axes). The toe point ``o + R t`` moves
    with ``v + w x (R t)``; the pitch about the sole's lateral axis ``a`` (its
    y axis) is kept by ``pitch_share`` of its error and rows.
    """
    toe = np.array([TOE_OFFSET, 0.0, 0.0])
    lever = current.rotation @ toe  # [m] sole centre -> toe, world axes
    out = jacobian.copy()
    out[:3] = jacobian[:3] - _skew(lever) @ jacobian[3:]
    axis = current.rotation[:, 1]
    drop = 1.0 - min(max(pitch_share, 0.0), 1.0)
    out[3:] = jacobian[3:] - drop * np.outer(axis, axis @ jacobian[3:])
    position_error = (target.translation + target.rotation @ toe) - (current.translation + lever)
    rotation_error = rotation_error - drop * float(axis @ rotation_error) * axis
    return out, position_error, rotation_error


class WholeBodyIk:
    """The kinematic controller; one :meth:`solve` per control period.

    Args:
        params: Weights, limits and the URDF path.
        joint_positions: Measured encoder angles [rad] in URDF joint order.
        stance_midpoint: (x, y, z, yaw) where the midpoint of the soles stands
            at the start (world frame of the plan).
        control_period: [s], for the joint velocity limits.
    """

    def __init__(self, params: KinematicsParams, joint_positions: np.ndarray,
                 stance_midpoint: np.ndarray,
                 control_period: float = CONTROL_PERIOD_S) -> None:
        self.params = params
        self.dt = control_period
        # parsed once per URDF (a new plan builds a new controller inside the 100 Hz loop);
        # the model is only read, each controller has its own data
        self.model = _floating_model(params.urdf)
        self.data = self.model.createData()
        self._scratch = self.model.createData()
        names, mimic = _joint_order(params.urdf)
        self.joint_names, self.mimic = list(names), dict(mimic)
        m = self.model
        self._iq = np.array([m.joints[m.getJointId(n)].idx_q for n in self.joint_names])
        self._iv = np.array([m.joints[m.getJointId(n)].idx_v for n in self.joint_names])
        self.lower = np.array(m.lowerPositionLimit[self._iq])
        self.upper = np.array(m.upperPositionLimit[self._iq])
        # the limits the controller keeps (joint limits with the margin, knees kept bent)
        self._command_lower = self.lower + params.limit_margin
        self._command_upper = self.upper - params.limit_margin
        for j, name in enumerate(self.joint_names):
            if "KneePitch" in name:
                self._command_lower[j] = max(self._command_lower[j], params.knee_min)
        self.velocity_limit = np.array(m.velocityLimit[self._iv])
        self.frame = {side: m.getFrameId(name) for side, name in SOLE_FRAMES.items()}
        self.torso_frame = m.getFrameId(TORSO_FRAME)
        # reduced variables: base (6) + leg joints, mimic joints folded into their master
        columns: list[list[int]] = [[i] for i in range(6)]
        self._reduced_joint: list[int] = []  # joint index (URDF order) of each reduced column
        self._followers: dict[int, list[int]] = {}
        for j, name in enumerate(self.joint_names):
            if not name.startswith(LEG_PREFIXES) or name in self.mimic:
                continue
            cols = [int(self._iv[j])]
            followers = [self.joint_names.index(s) for s, mst in self.mimic.items()
                         if mst == name]
            cols += [int(self._iv[f]) for f in followers]
            self._followers[j] = followers
            columns.append(cols)
            self._reduced_joint.append(j)
        self._coupling = np.zeros((m.nv, len(columns)))
        for r, cols in enumerate(columns):
            self._coupling[cols, r] = 1.0
        self.q = pin.neutral(m)
        self.q[self._iq] = np.clip(self._with_mimic(np.asarray(joint_positions, float)),
                                   self.lower, self.upper)
        self._place_base(np.asarray(stance_midpoint, dtype=np.float64))
        self.failures = 0

    def _with_mimic(self, joints: np.ndarray) -> np.ndarray:
        out = joints.copy()
        for slave, master in self.mimic.items():
            out[self.joint_names.index(slave)] = out[self.joint_names.index(master)]
        return out

    def _place_base(self, midpoint: np.ndarray) -> None:
        """Put the base so that the left sole is flat and the sole midpoint is on ``midpoint``."""
        self.q[:7] = np.array([0, 0, 0, 0, 0, 0, 1.0])
        pin.framesForwardKinematics(self.model, self.data, self.q)
        left = self.data.oMf[self.frame["left"]]
        right = self.data.oMf[self.frame["right"]]
        mid_yaw = 0.5 * (yaw_of(left.rotation) + yaw_of(right.rotation))
        # base rotation: makes the left sole flat with the stance yaw (offset by its own yaw)
        rot = rz(float(midpoint[3]) - mid_yaw + yaw_of(left.rotation)) @ left.rotation.T
        mid_in_base = 0.5 * (left.translation + right.translation)
        position = midpoint[:3] - rot @ mid_in_base
        self.q[:7] = pin.SE3ToXYZQUAT(pin.SE3(rot, position))
        pin.framesForwardKinematics(self.model, self.data, self.q)

    # -- queries ------------------------------------------------------------------------

    @property
    def joint_q_index(self) -> np.ndarray:
        """Configuration index of each joint of :attr:`joint_names` (URDF order)."""
        return self._iq.copy()

    def sole_pose(self, side: str) -> np.ndarray:
        """(x, y, z, yaw) of a sole in the controller's own (commanded) configuration."""
        placement = self.data.oMf[self.frame[side]]
        return np.array([*placement.translation, yaw_of(placement.rotation)])

    def torso_yaw(self) -> float:
        """Heading of the torso [rad] in the commanded configuration."""
        return yaw_of(self.data.oMf[self.torso_frame].rotation)

    def relative_sole_poses(self, joint_positions: np.ndarray
                            ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """(position, rotation) of each sole in the torso frame for joint angles (URDF order)."""
        q = pin.neutral(self.model)
        q[self._iq] = joint_positions
        data = self._scratch
        pin.framesForwardKinematics(self.model, data, q)
        return {side: (np.array(data.oMf[fid].translation), np.array(data.oMf[fid].rotation))
                for side, fid in self.frame.items()}

    def com(self) -> np.ndarray:
        """Whole-body CoM [m] of the commanded configuration."""
        return np.array(pin.centerOfMass(self.model, self.data, self.q))

    def joint_positions(self) -> np.ndarray:
        """Commanded joint angles [rad] in URDF order (mimic joints equal to their master)."""
        return np.array(self.q[self._iq])

    # -- control ------------------------------------------------------------------------

    def solve(self, com: np.ndarray, left_foot: np.ndarray, right_foot: np.ndarray,
              torso_yaw: float | None = None,
              contacts: tuple[str, ...] = ("left", "right"),
              toe_pivot: dict[str, float] | None = None) -> np.ndarray:
        """Track the references; returns the joint position targets [rad] (URDF order).

        Args:
            com: CoM reference [m] (3,).
            left_foot: Left sole (x, y, z, yaw) [m, rad].
            right_foot: Right sole (x, y, z, yaw).
            torso_yaw: Torso heading [rad]; default the mean of the feet yaws.
            contacts: Feet on the ground ("left", "right"): weighted
                ``contact_weight`` instead of ``foot_weight``.
            toe_pivot: Soles on a toe pivot, side -> share in [0, 1] of their pitch
                task kept (0: the pitch about the sole's lateral axis is free; 1: the
                full pose). Their position task is on the toe edge's centre (the
                target's toe, :data:`TOE_OFFSET` ahead of its centre), so with a flat
                target and a flat sole the two tasks are the same.
        """
        p = self.params
        m, d = self.model, self.data
        targets = {"left": pose_to_se3(left_foot), "right": pose_to_se3(right_foot)}
        if torso_yaw is None:
            dyaw = wrap_angle(float(right_foot[3]) - float(left_foot[3]))
            torso_yaw = float(left_foot[3]) + 0.5 * dyaw
        torso_target = rz(torso_yaw) @ _ry(p.torso_pitch)
        foot = {side: p.contact_weight if side in contacts else p.foot_weight
                for side in ("left", "right")}
        weights = np.concatenate([np.full(6, foot["left"]), np.full(6, foot["right"]),
                                  np.full(3, p.com_weight), np.full(3, p.torso_weight)])
        step_limit = p.velocity_scale * self.velocity_limit * self.dt
        start = self.joint_positions()
        for _ in range(p.iterations):
            pin.computeJointJacobians(m, d, self.q)
            pin.updateFramePlacements(m, d)
            rows = []
            errors = []
            for side in ("left", "right"):
                current = d.oMf[self.frame[side]]
                jac_side = pin.getFrameJacobian(m, d, self.frame[side], pin.LOCAL_WORLD_ALIGNED)
                rotation_error = pin.log3(targets[side].rotation @ current.rotation.T)
                if toe_pivot is not None and side in toe_pivot:
                    jac_side, position_error, rotation_error = _toe_pivot_task(
                        jac_side, targets[side], current, rotation_error,
                        float(toe_pivot[side]))
                    errors.append(position_error)
                else:
                    errors.append(targets[side].translation - current.translation)
                errors.append(rotation_error)
                rows.append(jac_side)
            jcom = pin.jacobianCenterOfMass(m, d, self.q, False)
            errors.append(np.asarray(com, dtype=np.float64) - d.com[0])
            rows.append(jcom)
            torso = d.oMf[self.torso_frame]
            errors.append(pin.log3(torso_target @ torso.rotation.T))
            rows.append(pin.getFrameJacobian(m, d, self.torso_frame,
                                             pin.LOCAL_WORLD_ALIGNED)[3:])
            jac = np.vstack(rows) @ self._coupling
            err = np.concatenate(errors)
            free = np.ones(jac.shape[1], dtype=bool)
            joints = self.joint_positions()
            sel = self._reduced_joint
            lo = self._command_lower[sel]
            hi = self._command_upper[sel]
            for _attempt in range(4):
                jf = jac[:, free]
                h = jf.T @ (weights[:, None] * jf) + p.damping * np.eye(jf.shape[1])
                delta = np.zeros(jac.shape[1])
                delta[free] = np.linalg.solve(h, jf.T @ (weights * err))
                new = joints[sel] + delta[6:]
                # a joint that would leave its range is frozen and the rest re-solved
                hit = ((new < lo) & (delta[6:] < 0)) | ((new > hi) & (delta[6:] > 0))
                if not hit.any():
                    break
                free[6:][hit] = False
            delta[6:][~free[6:]] = 0.0
            # velocity limits: scale the whole step (keeps the tasks consistent, e.g. the
            # support foot still), and what is left is caught up in the next periods
            moved = np.abs(joints[sel] + delta[6:] - start[sel])
            allowed = step_limit[sel]
            ratio = float(np.max(moved / allowed))
            if ratio > 1.0:
                budget = np.maximum(allowed - np.abs(joints[sel] - start[sel]), 0.0)
                scale = float(np.min(np.where(np.abs(delta[6:]) > 1e-12,
                                              budget / np.maximum(np.abs(delta[6:]), 1e-12),
                                              np.inf)))
                delta *= min(scale, 1.0)
            v = self._coupling @ delta
            if not np.all(np.isfinite(v)):
                self.failures += 1
                break
            q = pin.integrate(m, self.q, v)
            q[self._iq] = self._with_mimic(np.asarray(q[self._iq]))
            self.q = q
        pin.framesForwardKinematics(m, d, self.q)
        return self.joint_positions()
