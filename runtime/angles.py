"""Angles and rotations, in one place: wrapping, rotations about z, headings, quaternions.

Every angle is in radians; a quaternion is (x, y, z, w) as on the wire and in
pybullet. :func:`wrap_angle` is compiled (the planning kernels inline it) and
callable from Python alike, so the planner's kernels and every Python check
wrap by the same rule.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from runtime.jit import njit


@njit
def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))


def mean_angle(a: float, b: float) -> float:
    """The angle halfway from ``a`` to ``b`` [rad] the short way round (not wrapped)."""
    return float(a) + 0.5 * wrap_angle(float(b) - float(a))


def rz(yaw: float) -> np.ndarray:
    """Rotation matrix [3, 3] about z by ``yaw`` [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of(rotation: npt.ArrayLike) -> float:
    """Heading [rad] of a rotation's x axis about world z."""
    r = np.asarray(rotation)
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


def quaternion_matrix(q: npt.ArrayLike) -> np.ndarray:
    """Rotation matrix [3, 3] of a quaternion (x, y, z, w), normalised here."""
    x, y, z, w = (float(v) for v in np.asarray(q, dtype=np.float64) / np.linalg.norm(q))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


__all__ = ["mean_angle", "quaternion_matrix", "rz", "wrap_angle", "yaw_of"]
