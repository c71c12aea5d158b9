"""Depth image -> points in the map frame, each with a height variance.

The camera follows the optical convention (x right, y down, z forward along
the optical axis; ROS ``*_optical_frame``). A pixel (u, v) with depth z [m]
back-projects to ``((u - cx) z / fx, (v - cy) z / fy, z)``.

Height variance, as elevation_mapping's ``StructuredLightSensorProcessor``:
the sensor covariance ``diag(sl^2, sl^2, sn^2)`` with
``sn = a + b (z - c)^2 + d z^e`` (axial) and ``sl = lateral_factor z``
(lateral) is projected onto the map's z axis with the sensor Jacobian
``J_s = e_z^T R_MS``; an optional orientation covariance of the camera (map
frame) adds ``J_q Sigma_q J_q^T`` with ``J_q = e_z^T [R_MS r_SP]_x``.

Pass-through keeps depths in ``[cutoff_min_depth, cutoff_max_depth]``; zero
depth (no return) and depths outside that window are dropped.

Two implementations with the same arithmetic in the same order, so they agree
to the last bit: :func:`depth_to_points_numpy` (vectorised, readable) and
:func:`depth_to_points` (numba kernel, one pass, no temporaries).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.errors import InputError
from runtime.angles import quaternion_matrix
from runtime.jit import njit
from runtime.mapping.config import SensorConfig

FloatArray = npt.NDArray[np.float64]

DEPTH_SCALE = 0.001  # [m per depth unit] uint16 millimetres (OpenNI)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the depth image (no distortion, as the Xtion driver).

    Attributes:
        fx: Focal length along u [px].
        fy: Focal length along v [px].
        cx: Principal point u [px].
        cy: Principal point v [px].
        width: Image width [px].
        height: Image height [px].
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise InputError(f"must be a finite number, got {value!r}",
                                 field=f"intrinsics.{name}")
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0.0:
                raise InputError(f"must be positive, got {getattr(self, name)}",
                                 field=f"intrinsics.{name}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
                raise InputError(f"must be a positive integer, got {value!r}",
                                 field=f"intrinsics.{name}")

    @classmethod
    def xtion_vga(cls) -> CameraIntrinsics:
        """Default uncalibrated Xtion depth intrinsics at 640x480 (OpenNI2 driver)."""
        return cls(fx=570.3422, fy=570.3422, cx=314.5, cy=235.5, width=640, height=480)

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same camera at another resolution (e.g. QVGA)."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                                (self.cy + 0.5) * sy - 0.5, width, height)


@dataclass(frozen=True)
class CameraPose:
    """Pose of the camera's optical frame in the map (world) frame.

    Attributes:
        rotation: R_MS, shape (3, 3): columns are the optical axes in the map frame.
        translation: Optical centre in the map frame [m], shape (3,).
    """

    rotation: FloatArray
    translation: FloatArray

    def __post_init__(self) -> None:
        rot = np.asarray(self.rotation, dtype=np.float64)
        pos = np.asarray(self.translation, dtype=np.float64)
        if rot.shape != (3, 3) or pos.shape != (3,):
            raise InputError(f"needs a 3x3 rotation and a 3-vector, got {rot.shape} and "
                             f"{pos.shape}", field="pose")
        if not (np.isfinite(rot).all() and np.isfinite(pos).all()):
            raise InputError("contains NaN or infinity", field="pose")
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) <= 0.0:
            raise InputError("rotation is not a proper rotation matrix", field="pose")
        object.__setattr__(self, "rotation", np.ascontiguousarray(rot))
        object.__setattr__(self, "translation", np.ascontiguousarray(pos))

    @classmethod
    def from_matrix(cls, transform: npt.ArrayLike) -> CameraPose:
        """From a 4x4 homogeneous transform T_MS (optical frame -> map)."""
        mat = np.asarray(transform, dtype=np.float64)
        if mat.shape != (4, 4):
            raise InputError(f"must be a 4x4 matrix, got shape {mat.shape}", field="pose")
        if not np.isfinite(mat).all():
            raise InputError("contains NaN or infinity", field="pose")
        if not np.allclose(mat[3], [0.0, 0.0, 0.0, 1.0]):
            raise InputError(f"last row must be [0 0 0 1], got {mat[3]}", field="pose")
        return cls(mat[:3, :3].copy(), mat[:3, 3].copy())

    @classmethod
    def from_position_quaternion(cls, position: npt.ArrayLike,
                                 quaternion_xyzw: npt.ArrayLike) -> CameraPose:
        """From a position [m] and a unit quaternion (x, y, z, w), as pybullet and ROS."""
        pos = np.asarray(position, dtype=np.float64)
        quat = np.asarray(quaternion_xyzw, dtype=np.float64)
        if pos.shape != (3,) or quat.shape != (4,):
            raise InputError(f"needs position (3,) and quaternion (4,), got {pos.shape} and "
                             f"{quat.shape}", field="pose")
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()):
            raise InputError("contains NaN or infinity", field="pose")
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > 1e-3:
            raise InputError(f"quaternion must have unit norm, got {norm:.6f}", field="pose")
        return cls(quaternion_matrix(quat), pos)

    @classmethod
    def looking_at(cls, position: npt.ArrayLike, target: npt.ArrayLike) -> CameraPose:
        """A camera at ``position`` whose optical axis points at ``target`` with no roll."""
        pos = np.asarray(position, dtype=np.float64)
        fwd = np.asarray(target, dtype=np.float64) - pos
        fwd = fwd / np.linalg.norm(fwd)
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        if np.linalg.norm(right) < 1e-9:
            raise InputError("optical axis is vertical: roll is undefined", field="pose")
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        return cls(np.column_stack([right, down, fwd]), pos)

    def matrix(self) -> FloatArray:
        """The 4x4 homogeneous transform T_MS."""
        out = np.eye(4)
        out[:3, :3] = self.rotation
        out[:3, 3] = self.translation
        return out


@dataclass(frozen=True)
class MeasuredPoints:
    """Points in the map frame with their height variance.

    Attributes:
        xyz: Points [m], shape (N, 3), in pixel row-major order.
        variance: Height variance [m^2], shape (N,).
    """

    xyz: FloatArray
    variance: FloatArray

    def __len__(self) -> int:
        return int(self.variance.shape[0])


def check_depth_image(depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Return ``depth`` as a C-contiguous uint16 image or raise InputError naming the problem."""
    if not isinstance(depth, np.ndarray):
        raise InputError(f"must be a numpy array, got {type(depth).__name__}", field="depth")
    if depth.dtype != np.uint16:
        raise InputError(f"must be uint16 millimetres, got {depth.dtype}", field="depth")
    expected = (intrinsics.height, intrinsics.width)
    if depth.shape != expected:
        raise InputError(f"shape {depth.shape} does not match the intrinsics {expected}",
                         field="depth")
    return np.ascontiguousarray(depth)


def _orientation_covariance(cov: npt.ArrayLike | None) -> FloatArray:
    if cov is None:
        return np.zeros((3, 3))
    out = np.asarray(cov, dtype=np.float64)
    if out.shape != (3, 3) or not np.isfinite(out).all():
        raise InputError(f"must be a finite 3x3 matrix, got shape {out.shape}",
                         field="orientation_covariance")
    return np.ascontiguousarray(out)


def _sensor_array(sensor: SensorConfig) -> FloatArray:
    below = -np.inf if sensor.ignore_points_below is None else sensor.ignore_points_below
    above = np.inf if sensor.ignore_points_above is None else sensor.ignore_points_above
    return np.array([sensor.normal_factor_a, sensor.normal_factor_b, sensor.normal_factor_c,
                     sensor.normal_factor_d, sensor.normal_factor_e, sensor.lateral_factor,
                     sensor.cutoff_min_depth, sensor.cutoff_max_depth, below, above])


def depth_to_points_numpy(depth: np.ndarray, intrinsics: CameraIntrinsics, pose: CameraPose,
                          sensor: SensorConfig,
                          orientation_covariance: npt.ArrayLike | None = None) -> MeasuredPoints:
    """Readable vectorised projection (same arithmetic as the numba kernel)."""
    depth = check_depth_image(depth, intrinsics)
    cov = _orientation_covariance(orientation_covariance)
    s = _sensor_array(sensor)
    rows, cols = np.nonzero(depth)  # row-major order, zero = no return
    z = depth[rows, cols].astype(np.float64) * DEPTH_SCALE
    keep = (z >= s[6]) & (z <= s[7])
    rows, cols, z = rows[keep], cols[keep], z[keep]
    x = (cols.astype(np.float64) - intrinsics.cx) * z * (1.0 / intrinsics.fx)
    y = (rows.astype(np.float64) - intrinsics.cy) * z * (1.0 / intrinsics.fy)
    r, t = pose.rotation, pose.translation
    vx = r[0, 0] * x + r[0, 1] * y + r[0, 2] * z
    vy = r[1, 0] * x + r[1, 1] * y + r[1, 2] * z
    vz = r[2, 0] * x + r[2, 1] * y + r[2, 2] * z
    px, py, pz = vx + t[0], vy + t[1], vz + t[2]
    keep = (pz >= s[8]) & (pz <= s[9])
    sigma_n = s[0] + s[1] * (z - s[2]) * (z - s[2]) + s[3] * z ** s[4]
    sigma_l = s[5] * z
    var = ((r[2, 0] * r[2, 0] + r[2, 1] * r[2, 1]) * (sigma_l * sigma_l)
           + r[2, 2] * r[2, 2] * (sigma_n * sigma_n))
    # J_q = e_z^T [v]_x = (v_y, -v_x, 0)
    var = var + (vy * vy * cov[0, 0] - 2.0 * vx * vy * cov[0, 1] + vx * vx * cov[1, 1])
    xyz = np.column_stack([px[keep], py[keep], pz[keep]])
    return MeasuredPoints(np.ascontiguousarray(xyz), np.ascontiguousarray(var[keep]))


@njit
def project_kernel(depth: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                   rot: np.ndarray, trans: np.ndarray, cov: np.ndarray, s: np.ndarray,
                   out_xyz: np.ndarray, out_var: np.ndarray) -> int:
    """Back-project every valid pixel into ``out_xyz``/``out_var``; return the count."""
    height, width = depth.shape
    n = 0
    inv_fx = 1.0 / fx
    inv_fy = 1.0 / fy
    c00, c01, c11 = cov[0, 0], cov[0, 1], cov[1, 1]
    lat_z = rot[2, 0] * rot[2, 0] + rot[2, 1] * rot[2, 1]
    ax_z = rot[2, 2] * rot[2, 2]
    for row in range(height):
        for col in range(width):
            raw = depth[row, col]
            if raw == 0:
                continue
            z = np.float64(raw) * DEPTH_SCALE
            if not (z >= s[6] and z <= s[7]):
                continue
            x = (np.float64(col) - cx) * z * inv_fx
            y = (np.float64(row) - cy) * z * inv_fy
            vx = rot[0, 0] * x + rot[0, 1] * y + rot[0, 2] * z
            vy = rot[1, 0] * x + rot[1, 1] * y + rot[1, 2] * z
            vz = rot[2, 0] * x + rot[2, 1] * y + rot[2, 2] * z
            pz = vz + trans[2]
            if not (pz >= s[8] and pz <= s[9]):
                continue
            sigma_n = s[0] + s[1] * (z - s[2]) * (z - s[2])
            if s[3] != 0.0:  # the power term costs a pow() per pixel; 0 adds exactly 0
                sigma_n = sigma_n + s[3] * z ** s[4]
            sigma_l = s[5] * z
            var = lat_z * (sigma_l * sigma_l) + ax_z * (sigma_n * sigma_n)
            var = var + (vy * vy * c00 - 2.0 * vx * vy * c01 + vx * vx * c11)
            out_xyz[n, 0] = vx + trans[0]
            out_xyz[n, 1] = vy + trans[1]
            out_xyz[n, 2] = pz
            out_var[n] = var
            n += 1
    return n


def depth_to_points(depth: np.ndarray, intrinsics: CameraIntrinsics, pose: CameraPose,
                    sensor: SensorConfig,
                    orientation_covariance: npt.ArrayLike | None = None,
                    buffers: tuple[np.ndarray, np.ndarray] | None = None) -> MeasuredPoints:
    """Project a uint16 depth image [mm] into map-frame points with height variances.

    ``buffers`` (xyz (M, 3), variance (M,), M >= pixels) are reused when given:
    a daemon then allocates nothing per frame. The result views into them.
    """
    depth = check_depth_image(depth, intrinsics)
    cov = _orientation_covariance(orientation_covariance)
    if buffers is not None and buffers[1].shape[0] >= depth.size:
        out_xyz, out_var = buffers
    else:
        out_xyz = np.empty((depth.size, 3))
        out_var = np.empty(depth.size)
    n = project_kernel(depth, float(intrinsics.fx), float(intrinsics.fy),
                       float(intrinsics.cx), float(intrinsics.cy), pose.rotation,
                       pose.translation, cov, _sensor_array(sensor), out_xyz, out_var)
    return MeasuredPoints(out_xyz[:n], out_var[:n])
