"""Rotation helpers of the estimator: SO(3) exponential, logarithm, left Jacobian, skew.

Thin wrappers over pinocchio's (``exp3``, ``log3``, ``Jexp3``) with the
conventions the filter uses: a rotation error is a left (world-frame)
perturbation, ``R = Exp(phi) R_hat``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x: the matrix of the cross product v x ."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]], dtype=np.float64)


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` [rad]."""
    return np.array(pin.exp3(np.asarray(phi, dtype=np.float64)))


def log_so3(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of a rotation matrix (|phi| <= pi)."""
    return np.array(pin.log3(np.asarray(rotation, dtype=np.float64)))


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """J_l(phi): Exp(phi + d) = Exp(J_l d) Exp(phi) to first order (J_l(phi) = J_r(-phi))."""
    return np.array(pin.Jexp3(-np.asarray(phi, dtype=np.float64)))


def quaternion_of(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix."""
    quat = np.array(pin.Quaternion(np.asarray(rotation, dtype=np.float64)).coeffs())
    quat /= np.linalg.norm(quat)
    return quat if quat[3] >= 0.0 else -quat
