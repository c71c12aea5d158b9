"""NAO for the viewer, from its URDF: the joint transforms of a robot state.

The model (links, geometry, fixed joints) is logged once by Rerun's own URDF
loader (``rerun.urdf.UrdfTree``); each robot state then only moves the
movable joints. Their transforms are computed here, vectorised over all
joints (Rerun's ``UrdfJoint.compute_transform`` does the same one joint at a
time, about 35 us each: 0.9 ms a state for NAO's 24). The robot drawn is
what the robot reports: its estimated torso pose and its encoder angles.

Quaternions are (x, y, z, w) throughout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun.urdf as rr_urdf

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a * b`` of quaternion arrays [..., 4] (x, y, z, w)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def rpy_quaternions(rpy: np.ndarray) -> np.ndarray:
    """Quaternions [..., 4] of URDF roll-pitch-yaw angles [..., 3] [rad] (Rz(y) Ry(p) Rx(r))."""
    half = 0.5 * np.asarray(rpy, dtype=np.float64)
    cr, cp, cy = np.cos(half[..., 0]), np.cos(half[..., 1]), np.cos(half[..., 2])
    sr, sp, sy = np.sin(half[..., 0]), np.sin(half[..., 1]), np.sin(half[..., 2])
    return np.stack([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=-1)


def axis_angle_quaternions(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Quaternions [..., n, 4]: rotations by ``angles`` [..., n] [rad] about ``axes`` [n, 3]."""
    half = 0.5 * np.asarray(angles, dtype=np.float64)
    sines = np.asarray(axes, dtype=np.float64) * np.sin(half)[..., None]
    return np.concatenate([sines, np.cos(half)[..., None]], axis=-1)


@dataclass(frozen=True)
class MovableJoints:
    """The movable joints of a URDF, as arrays (one row per joint).

    Attributes:
        names: Joint names [n].
        parent_frames: Parent link of each joint [n].
        child_frames: Child link of each joint [n].
        origin_xyz: Joint origin in the parent link [n, 3] [m].
        origin_quaternion: Joint origin rotation in the parent link [n, 4].
        axis: Unit joint axis in the joint frame [n, 3].
        prismatic: Whether the joint slides rather than turns [n].
        mimic_of: Index of the joint this one mimics, -1 if none [n].
        mimic_multiplier: Value = multiplier * leader + offset for mimic joints [n].
        mimic_offset: See ``mimic_multiplier`` [n] [rad or m].
    """

    names: tuple[str, ...]
    parent_frames: tuple[str, ...]
    child_frames: tuple[str, ...]
    origin_xyz: np.ndarray
    origin_quaternion: np.ndarray
    axis: np.ndarray
    prismatic: np.ndarray
    mimic_of: np.ndarray
    mimic_multiplier: np.ndarray
    mimic_offset: np.ndarray

    @classmethod
    def from_tree(cls, tree: rr_urdf.UrdfTree) -> MovableJoints:
        """The movable joints of a parsed URDF."""
        joints = [j for j in tree.joints() if j.joint_type in MOVABLE_TYPES]
        names = tuple(j.name for j in joints)
        index = {name: i for i, name in enumerate(names)}
        axis = np.array([j.axis for j in joints], dtype=np.float64).reshape(-1, 3)
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
        mimic_of = np.full(len(joints), -1, dtype=np.int64)
        multiplier = np.ones(len(joints))
        offset = np.zeros(len(joints))
        for i, joint in enumerate(joints):
            mimic = joint.mimic
            if mimic is not None and mimic.joint in index:
                mimic_of[i] = index[mimic.joint]
                multiplier[i], offset[i] = float(mimic.multiplier), float(mimic.offset)
        return cls(
            names=names, parent_frames=tuple(j.parent_link for j in joints),
            child_frames=tuple(j.child_link for j in joints),
            origin_xyz=np.array([j.origin_xyz for j in joints], dtype=np.float64).reshape(-1, 3),
            origin_quaternion=rpy_quaternions(
                np.array([j.origin_rpy for j in joints], dtype=np.float64).reshape(-1, 3)),
            axis=axis, prismatic=np.array([j.joint_type == "prismatic" for j in joints]),
            mimic_of=mimic_of, mimic_multiplier=multiplier, mimic_offset=offset)

    def values(self, names: list[str], positions: np.ndarray) -> np.ndarray:
        """Joint values [n] in this model's order from a named state.

        A joint the state does not name takes its mimic leader's value (NAO's
        two HipYawPitch share one motor), otherwise 0.
        """
        index = {name: i for i, name in enumerate(self.names)}
        values = np.zeros(len(self.names))
        given = np.zeros(len(self.names), dtype=bool)
        for name, value in zip(names, np.asarray(positions, dtype=np.float64), strict=True):
            i = index.get(name)
            if i is not None:
                values[i], given[i] = value, True
        follow = ~given & (self.mimic_of >= 0)
        values[follow] = (self.mimic_multiplier[follow] * values[self.mimic_of[follow]]
                          + self.mimic_offset[follow])
        return values

    def transforms(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Child link poses in their parent links at joint ``values`` [..., n].

        Any leading dimensions are states (the viewer computes a batch at once).

        Returns:
            translation [..., n, 3] [m] and quaternion [..., n, 4] of each child frame.
        """
        values = np.asarray(values, dtype=np.float64)
        turn = np.where(self.prismatic, 0.0, values)
        quaternion = quaternion_multiply(self.origin_quaternion,
                                         axis_angle_quaternions(self.axis, turn))
        if not self.prismatic.any():  # NAO: the origins do not move
            return np.broadcast_to(self.origin_xyz, (*values.shape, 3)).copy(), quaternion
        slide = np.where(self.prismatic, values, 0.0)
        translation = self.origin_xyz + _rotate(self.origin_quaternion,
                                                self.axis * slide[..., None])
        return translation, quaternion


def _rotate(quaternion: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Vectors [..., 3] rotated by quaternions [..., 4] (broadcast)."""
    q = np.asarray(quaternion, dtype=np.float64)
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, vectors)
    return vectors + w * t + np.cross(u, t)


class RobotModel:
    """A URDF for the viewer: Rerun's parsed tree and its movable joints."""

    def __init__(self, urdf_path: str | Path, entity_prefix: str = "world") -> None:
        # Rerun's loader takes one path segment as prefix: the model lands at <prefix>/<robot name>
        self.tree = rr_urdf.UrdfTree.from_file_path(str(urdf_path), entity_prefix)
        self.joints = MovableJoints.from_tree(self.tree)
        self.root_frame = self.tree.root_link().name
        self.entity_path = f"/{entity_prefix}/{self.tree.name}"
