"""The whole pipeline: bad input never corrupts the map, motion, outputs, backends agree."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mapping_render import head_camera_pose, render_depth

from protocol.errors import ConfigError, InputError
from protocol.mapfile import load_map, save_map
from protocol.messages import DepthFrame, ElevationMap
from protocol.scenario import Patch, Scenario
from runtime.config import load_config
from runtime.mapping import CameraIntrinsics, CameraPose, ElevationMapper, MappingConfig

INTR = CameraIntrinsics.xtion_vga().scaled(160, 120)
WORLD = Scenario(name="box", description="", start=(0.0, 0.0, 0.0), goal_position=(1.0, 0.0),
                 goal_radius=0.1, map_source="depth", map_resolution=0.01,
                 patches=(Patch(center=(0.8, 0.1), size=(0.3, 0.4), height=0.05),),
                 footsteps=())


def small_config(**kwargs) -> MappingConfig:
    return MappingConfig(length_x=2.0, length_y=2.0, **kwargs)


def mapped(backend: str = "jit", frames: int = 2, **kwargs) -> ElevationMapper:
    mapper = ElevationMapper(small_config(**kwargs), backend=backend)
    pose = head_camera_pose(0.0, 0.0, 0.0)
    rng = np.random.default_rng(5)
    for i in range(frames):
        mapper.add_depth_frame(render_depth(WORLD, INTR, pose, rng), INTR, pose, i / 30)
    return mapper


def test_jit_and_numpy_backends_build_the_same_map() -> None:
    a, b = mapped("jit", 3), mapped("numpy", 3)
    assert np.isfinite(a.raw.data[0]).sum() > 1000
    assert np.array_equal(a.raw.data, b.raw.data, equal_nan=True)


def test_the_box_appears_at_its_height() -> None:
    grid = mapped().grid_map()
    assert abs(grid.height_at(0.8, 0.1) - 0.05) < 0.005
    assert abs(grid.height_at(0.5, -0.3)) < 0.005


BAD_FRAMES = [
    (lambda d, i, p: (d[:-1], i, p, 1.0), "depth"),
    (lambda d, i, p: (d.astype(np.float32), i, p, 1.0), "depth"),
    (lambda d, i, p: (d, i, p, float("nan")), "stamp"),
    (lambda d, i, p: (d, i, p, "soon"), "stamp"),
    (lambda d, i, p: (d, None, p, 1.0), "intrinsics"),
    (lambda d, i, p: (d, i, p.matrix(), 1.0), "pose"),
]


@pytest.mark.parametrize("make, field", BAD_FRAMES)
def test_bad_frames_raise_naming_the_field_and_leave_the_map_untouched(make, field) -> None:
    mapper = mapped()
    before = mapper.raw.data.copy()
    depth = render_depth(WORLD, INTR, head_camera_pose(0, 0, 0))
    args = make(depth, INTR, head_camera_pose(0.0, 0.0, 0.0))
    with pytest.raises(InputError) as err:
        mapper.add_depth_frame(*args)
    assert err.value.field == field
    assert np.array_equal(mapper.raw.data, before, equal_nan=True)


def test_nan_pose_and_zero_intrinsics_are_refused_before_reaching_the_map() -> None:
    with pytest.raises(InputError, match="pose"):
        CameraPose.from_position_quaternion([0.0, math.nan, 0.5], [0, 0, 0, 1])
    with pytest.raises(InputError, match=r"intrinsics\.fx"):
        CameraIntrinsics(0.0, 500.0, 80.0, 60.0, 160, 120)


def test_stale_frame_is_dropped_and_counted() -> None:
    mapper = mapped(frames=2)  # stamps 0 and 1/30
    before = mapper.raw.data.copy()
    pose = head_camera_pose(0.0, 0.0, 0.0)
    depth = render_depth(WORLD, INTR, pose)
    report = mapper.add_depth_frame(depth, INTR, pose, 0.0)
    assert not report.accepted and "stale" in report.reason
    assert mapper.counters.frames_dropped_stale == 1
    assert mapper.counters.frames_fused == 2
    assert np.array_equal(mapper.raw.data, before, equal_nan=True)
    tolerant = mapped(frames=2, time_tolerance=0.1)
    assert tolerant.add_depth_frame(depth, INTR, pose, 0.0).accepted


def test_depth_message_is_fused_like_the_arrays() -> None:
    pose = head_camera_pose(0.0, 0.0, 0.0)
    depth = render_depth(WORLD, INTR, pose)
    quat = quaternion_xyzw(pose.rotation)
    frame = DepthFrame(width=INTR.width, height=INTR.height, fx=INTR.fx, fy=INTR.fy,
                       cx=INTR.cx, cy=INTR.cy, depth=depth,
                       camera_position=pose.translation, camera_orientation=quat,
                       capture_stamp_ns=1_000_000_000)
    a, b = ElevationMapper(small_config()), ElevationMapper(small_config())
    assert a.add_depth_message(frame).accepted
    b.add_depth_frame(depth, INTR, CameraPose.from_position_quaternion(pose.translation, quat),
                      1.0)
    assert np.array_equal(a.raw.data, b.raw.data, equal_nan=True)


def quaternion_xyzw(rot: np.ndarray) -> np.ndarray:
    w = math.sqrt(max(0.0, 1.0 + rot[0, 0] + rot[1, 1] + rot[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + rot[0, 0] - rot[1, 1] - rot[2, 2])) / 2,
                      rot[2, 1] - rot[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - rot[0, 0] + rot[1, 1] - rot[2, 2])) / 2,
                      rot[0, 2] - rot[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - rot[0, 0] - rot[1, 1] + rot[2, 2])) / 2,
                      rot[1, 0] - rot[0, 1])
    return np.array([x, y, z, w])


def test_robot_centric_map_follows_the_robot_and_keeps_what_it_saw() -> None:
    mapper = mapped()
    before = mapper.grid_map()
    assert mapper.follow(0.3, -0.2) == (30, -20)
    after = mapper.grid_map()
    np.testing.assert_allclose(after.origin, before.origin + np.array([0.3, -0.2]), atol=1e-9)
    for x, y in [(0.805, 0.105), (0.605, -0.195), (0.905, 0.255)]:  # cell centres
        assert after.height_at(x, y) == pytest.approx(before.height_at(x, y), abs=1e-6)
    assert np.isnan(after.height_at(1.255, 0.005))  # newly entered cells are unknown


def test_world_fixed_map_does_not_move() -> None:
    mapper = mapped(motion="world-fixed")
    origin = mapper.raw.origin.copy()
    assert mapper.follow(0.5, 0.5) == (0, 0)
    assert np.array_equal(mapper.raw.origin, origin)


def test_motion_uncertainty_grows_variances_until_cells_are_forgotten() -> None:
    mapper = mapped()
    known = np.isfinite(mapper.grid_map().elevation).sum()
    mapper.add_motion_uncertainty(variance=1e-4, horizontal_x=1e-4, horizontal_y=1e-4)
    grid = mapper.grid_map()
    assert np.isfinite(grid.elevation).sum() == known
    mapper.add_motion_uncertainty(variance=1e-3)
    assert np.isfinite(mapper.grid_map().elevation).sum() == 0
    with pytest.raises(InputError):
        mapper.add_motion_uncertainty(variance=math.nan)


def test_outputs_follow_the_map_file_contract(tmp_path: Path) -> None:
    mapper = mapped()
    grid = mapper.grid_map()
    path = tmp_path / "map.npz"
    save_map(path, grid)
    loaded = load_map(path)
    assert loaded.shape == (200, 200) and loaded.resolution == 0.01
    np.testing.assert_array_equal(loaded.elevation, grid.elevation)
    known = np.isfinite(loaded.elevation)
    assert (loaded.min[known] <= loaded.elevation[known]).all()
    assert (loaded.max[known] >= loaded.elevation[known]).all()
    message = mapper.message()
    assert isinstance(message, ElevationMap)
    np.testing.assert_array_equal(message.elevation, grid.elevation)
    assert mapper.memory_bytes == 10 * 200 * 200 * 8


def test_config_loads_with_defaults_units_and_bounds(tmp_path: Path) -> None:
    cfg = load_config(MappingConfig)
    assert (cfg.resolution, cfg.length_x, cfg.length_y) == (0.01, 4.0, 4.0)
    assert cfg.shape == (400, 400)
    assert cfg.min_horizontal_variance_value == pytest.approx(2.5e-5)
    path = tmp_path / "m.toml"
    path.write_text('motion = "world-fixed"\n[sensor]\ncutoff_max_depth = 3.0\n')
    cfg = load_config(MappingConfig, path, ["resolution=0.02"])
    assert (cfg.motion, cfg.sensor.cutoff_max_depth, cfg.shape) == ("world-fixed", 3.0,
                                                                    (200, 200))
    with pytest.raises(ConfigError, match="motion"):
        load_config(MappingConfig, None, ["motion=sideways"])
    with pytest.raises(ConfigError, match="max_variance"):
        load_config(MappingConfig, None, ["max_variance=1e-6"])


def test_points_api_and_snapshot_fusion_match_the_frame_api() -> None:
    from runtime.mapping import grid_map_of

    pose = head_camera_pose(0.0, 0.0, 0.0)
    depth = render_depth(WORLD, INTR, pose)
    a, b = ElevationMapper(small_config()), ElevationMapper(small_config())
    a.add_depth_frame(depth, INTR, pose, 0.0)
    b.add_points(b.project(depth, INTR, pose), pose.translation, 0.0)
    assert np.array_equal(a.raw.data, b.raw.data, equal_nan=True)
    snap = a.snapshot()
    a.add_depth_frame(depth, INTR, pose, 1.0)  # the live map moves on; the snapshot does not
    np.testing.assert_array_equal(grid_map_of(snap).elevation, b.grid_map().elevation)
    bad = b.project(depth, INTR, pose)
    bad.xyz[3, 2] = math.nan
    before = b.raw.data.copy()
    with pytest.raises(InputError, match="points"):
        b.add_points(bad, pose.translation, 2.0)
    assert np.array_equal(b.raw.data, before, equal_nan=True)
