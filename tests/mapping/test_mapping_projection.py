"""Depth image -> map points with height variances (StructuredLightSensorProcessor)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.errors import InputError
from runtime.mapping.config import SensorConfig
from runtime.mapping.projection import (
    CameraIntrinsics,
    CameraPose,
    depth_to_points,
    depth_to_points_numpy,
)

INTR = CameraIntrinsics(fx=500.0, fy=400.0, cx=3.5, cy=2.5, width=8, height=6)


def down_pose(height: float = 1.0) -> CameraPose:
    """Camera looking straight down; image x (right) = world -y, image y (down) = world -x."""
    rot = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    return CameraPose(rot, np.array([0.0, 0.0, height]))


def axial_sigma(z: float, s: SensorConfig) -> float:
    return s.normal_factor_a + s.normal_factor_b * (z - s.normal_factor_c) ** 2


def test_pixel_back_projects_through_intrinsics_and_pose() -> None:
    depth = np.zeros((6, 8), np.uint16)
    depth[4, 7] = 1000  # 1 m
    pts = depth_to_points(depth, INTR, down_pose(1.5), SensorConfig())
    assert len(pts) == 1
    x_opt, y_opt = (7 - 3.5) * 1.0 / 500.0, (4 - 2.5) * 1.0 / 400.0
    np.testing.assert_allclose(pts.xyz[0], [-y_opt, -x_opt, 0.5], atol=1e-12)


def test_looking_down_the_height_variance_is_the_axial_variance() -> None:
    s = SensorConfig()
    depth = np.full((6, 8), 800, np.uint16)
    pts = depth_to_points(depth, INTR, down_pose(), s)
    np.testing.assert_allclose(pts.variance, axial_sigma(0.8, s) ** 2, rtol=1e-12)


def test_looking_level_the_height_variance_is_the_lateral_variance() -> None:
    s = SensorConfig()
    pose = CameraPose.looking_at([0.0, 0.0, 1.0], [1.0, 0.0, 1.0])
    depth = np.full((6, 8), 2000, np.uint16)
    pts = depth_to_points(depth, INTR, pose, s)
    np.testing.assert_allclose(pts.variance, (s.lateral_factor * 2.0) ** 2, rtol=1e-9)


def test_tilted_camera_mixes_axial_and_lateral_terms() -> None:
    s = SensorConfig()
    pitch = math.radians(30.0)
    pose = CameraPose.looking_at([0, 0, 1.0], [math.cos(pitch), 0, 1.0 - math.sin(pitch)])
    depth = np.full((6, 8), 1500, np.uint16)
    pts = depth_to_points(depth, INTR, pose, s)
    # map z row of R_MS: optical y (down) has z = -cos(pitch), optical z has z = -sin(pitch)
    expected = (math.cos(pitch) ** 2 * (s.lateral_factor * 1.5) ** 2
                + math.sin(pitch) ** 2 * axial_sigma(1.5, s) ** 2)
    np.testing.assert_allclose(pts.variance, expected, rtol=1e-9)


def test_orientation_covariance_adds_height_uncertainty_growing_with_range() -> None:
    s = SensorConfig()
    pose = CameraPose.looking_at([0, 0, 1.0], [1.0, 0.0, 0.0])
    depth = np.full((6, 8), 1000, np.uint16)
    depth[:, 4:] = 2000
    base = depth_to_points(depth, INTR, pose, s)
    cov = np.diag([1e-4, 1e-4, 0.0])
    tilted = depth_to_points(depth, INTR, pose, s, cov)
    extra = tilted.variance - base.variance
    assert (extra > 0).all()
    near, far = extra[depth.ravel() == 1000], extra[depth.ravel() == 2000]
    assert far.min() > 3.9 * near.max() * 0.9  # grows with the horizontal range squared


def test_pass_through_drops_no_return_and_out_of_range_depths() -> None:
    s = SensorConfig(cutoff_min_depth=0.5, cutoff_max_depth=3.5)
    depth = np.array([[0, 499, 500, 3500, 3501, 1200, 65535, 800]] * 6, np.uint16)
    pts = depth_to_points(depth, INTR, down_pose(4.0), s)
    assert len(pts) == 6 * 4
    depths = 4.0 - pts.xyz[:, 2]
    assert depths.min() >= 0.5 and depths.max() <= 3.5


def test_points_above_or_below_limits_are_ignored() -> None:
    s = SensorConfig(ignore_points_above=0.25, ignore_points_below=-0.1)
    depth = np.array([[700, 800, 1000, 1200] * 2] * 6, np.uint16)
    pts = depth_to_points(depth, INTR, down_pose(1.0), s)  # heights 0.3, 0.2, 0.0, -0.2
    np.testing.assert_allclose(np.unique(np.round(pts.xyz[:, 2], 6)), [0.0, 0.2])


def test_numba_and_numpy_paths_agree_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    intr = CameraIntrinsics.xtion_vga().scaled(160, 120)
    depth = rng.integers(0, 4200, (120, 160)).astype(np.uint16)
    pose = CameraPose.from_position_quaternion([0.1, -0.2, 0.6],
                                               [0.1, 0.55, -0.2, 0.8] / np.linalg.norm(
                                                   [0.1, 0.55, -0.2, 0.8]))
    cov = np.array([[2e-4, 1e-5, 0.0], [1e-5, 1e-4, 0.0], [0.0, 0.0, 3e-4]])
    a = depth_to_points(depth, intr, pose, SensorConfig(), cov)
    b = depth_to_points_numpy(depth, intr, pose, SensorConfig(), cov)
    assert len(a) == len(b) > 1000
    assert np.array_equal(a.xyz, b.xyz)
    assert np.array_equal(a.variance, b.variance)
    # with the power term the two pow() implementations may differ in the last ulp
    s = SensorConfig(normal_factor_d=0.001, normal_factor_e=1.5)
    a = depth_to_points(depth, intr, pose, s, cov)
    b = depth_to_points_numpy(depth, intr, pose, s, cov)
    assert np.array_equal(a.xyz, b.xyz)
    np.testing.assert_allclose(a.variance, b.variance, rtol=1e-13)


def test_pose_constructors_agree() -> None:
    angle = 0.7
    quat = [0.0, math.sin(angle / 2), 0.0, math.cos(angle / 2)]  # pitch about y
    a = CameraPose.from_position_quaternion([1, 2, 3], quat)
    b = CameraPose.from_matrix(a.matrix())
    np.testing.assert_allclose(a.rotation, b.rotation)
    np.testing.assert_allclose(a.rotation[:, 0], [math.cos(angle), 0, -math.sin(angle)],
                               atol=1e-12)


@pytest.mark.parametrize("kwargs, field", [
    ({"fx": 0.0}, "intrinsics.fx"),
    ({"fy": -1.0}, "intrinsics.fy"),
    ({"cx": float("nan")}, "intrinsics.cx"),
    ({"width": 0}, "intrinsics.width"),
])
def test_bad_intrinsics_are_refused_naming_the_field(kwargs: dict, field: str) -> None:
    values = {"fx": 500.0, "fy": 500.0, "cx": 3.5, "cy": 2.5, "width": 8, "height": 6}
    values.update(kwargs)
    with pytest.raises(InputError) as err:
        CameraIntrinsics(**values)
    assert err.value.field == field


def test_bad_poses_are_refused() -> None:
    with pytest.raises(InputError, match="NaN"):
        CameraPose.from_position_quaternion([0, float("nan"), 1], [0, 0, 0, 1])
    with pytest.raises(InputError, match="unit norm"):
        CameraPose.from_position_quaternion([0, 0, 1], [0, 0, 0, 2])
    with pytest.raises(InputError, match="rotation"):
        CameraPose(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(InputError, match="4x4"):
        CameraPose.from_matrix(np.eye(3))


def test_bad_depth_images_are_refused() -> None:
    pose = down_pose()
    with pytest.raises(InputError, match="does not match"):
        depth_to_points(np.zeros((8, 6), np.uint16), INTR, pose, SensorConfig())
    with pytest.raises(InputError, match="uint16"):
        depth_to_points(np.zeros((6, 8), np.float32), INTR, pose, SensorConfig())


def test_the_benchmarks_uncompiled_baseline_computes_what_the_kernel_does() -> None:
    """bench/mapping.py times this very source uncompiled (py_func) as its Python baseline.

    This proves only that the baseline does the kernel's work, so the speed-up it
    prints compares like with like; that the work is right is
    test_the_kernel_matches_an_independent_matrix_form's to prove.
    """
    from runtime.mapping.projection import _orientation_covariance, _sensor_array, project_kernel

    rng = np.random.default_rng(4)
    depth = rng.integers(0, 3000, (6, 8)).astype(np.uint16)
    pose = CameraPose.looking_at([0.0, 0.0, 0.5], [1.0, 0.3, 0.0])
    outs = []
    for kernel in (project_kernel, project_kernel.py_func):
        xyz, var = np.empty((48, 3)), np.empty(48)
        n = kernel(depth, INTR.fx, INTR.fy, INTR.cx, INTR.cy, pose.rotation, pose.translation,
                   _orientation_covariance(None), _sensor_array(SensorConfig()), xyz, var)
        outs.append((xyz[:n], var[:n]))
    assert outs[0][0].shape[0] > 20
    np.testing.assert_allclose(outs[0][0], outs[1][0], rtol=1e-15)
    np.testing.assert_allclose(outs[0][1], outs[1][1], rtol=1e-15)


def test_the_kernel_matches_an_independent_matrix_form() -> None:
    """Pinhole back-projection, R p + t, and the height variance e_z^T R S R^T e_z + J Q J^T.

    Written with matrices (the inverse intrinsic matrix, the full 3x3 sensor
    covariance rotated into the map, the rotation Jacobian), not the kernel's
    scalar expansion, so a slip in either shows. The pass-through (depth
    cut-offs) and the height limits drop points as the camera model says.
    """
    s = SensorConfig(normal_factor_d=0.001, normal_factor_e=1.5, ignore_points_above=1.2,
                     ignore_points_below=-0.3)
    rng = np.random.default_rng(5)
    intr = CameraIntrinsics.xtion_vga().scaled(40, 30)
    depth = rng.integers(0, 4200, (30, 40)).astype(np.uint16)
    quat = np.array([0.1, 0.55, -0.2, 0.8]) / np.linalg.norm([0.1, 0.55, -0.2, 0.8])
    pose = CameraPose.from_position_quaternion([0.1, -0.2, 0.6], quat)
    q_cov = np.array([[2e-4, 1e-5, 0.0], [1e-5, 1e-4, 0.0], [0.0, 0.0, 3e-4]])
    got = depth_to_points(depth, intr, pose, s, q_cov)

    k_inv = np.linalg.inv(np.array([[intr.fx, 0.0, intr.cx], [0.0, intr.fy, intr.cy],
                                    [0.0, 0.0, 1.0]]))
    rows, cols = np.nonzero(depth)
    z = depth[rows, cols] / 1000.0
    inside = (z >= s.cutoff_min_depth) & (z <= s.cutoff_max_depth)
    pixels = np.stack([cols, rows, np.ones_like(cols)])[:, inside].astype(float)
    z = z[inside]
    optical = (k_inv @ pixels) * z  # [3, n] in the camera's optical frame
    rotated = pose.rotation @ optical  # the ray in map axes
    world = rotated + pose.translation[:, None]
    axial = s.normal_factor_a + s.normal_factor_b * (z - s.normal_factor_c) ** 2 \
        + s.normal_factor_d * z ** s.normal_factor_e
    lateral = s.lateral_factor * z
    sensor_cov = np.zeros((len(z), 3, 3))
    sensor_cov[:, 0, 0] = sensor_cov[:, 1, 1] = lateral ** 2
    sensor_cov[:, 2, 2] = axial ** 2
    map_cov = pose.rotation @ sensor_cov @ pose.rotation.T
    # d(z of R v)/d(small world rotation w) = e_z . (w x v) = w . (v x e_z)
    jacobian = np.cross(rotated.T, [0.0, 0.0, 1.0])
    variance = map_cov[:, 2, 2] + np.einsum("ni,ij,nj->n", jacobian, q_cov, jacobian)

    kept = (world[2] >= s.ignore_points_below) & (world[2] <= s.ignore_points_above)
    assert 100 < kept.sum() < len(kept) - 100  # the height limits drop some, not all
    assert len(got) == kept.sum()
    np.testing.assert_allclose(got.xyz, world.T[kept], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.variance, variance[kept], rtol=1e-10)
