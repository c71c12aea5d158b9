"""Visibility clean-up: a box moved away disappears; the clean-up runs beside the updates."""

from __future__ import annotations

import threading

import numpy as np
from mapping_render import head_camera_pose, render_depth

from protocol.scenario import Patch, Scenario
from runtime.mapping import (
    CameraIntrinsics,
    ElevationMapper,
    MappingConfig,
    visibility_cleanup,
)
from runtime.mapping.grid import ELEVATION, RawMap
from runtime.mapping.visibility import VisibilitySnapshot, max_height_kernel

INTR = CameraIntrinsics.xtion_vga().scaled(320, 240)
BOX = Patch(center=(1.0, 0.0), size=(0.2, 0.2), height=0.10)


def world(*patches: Patch) -> Scenario:
    return Scenario(name="box", description="", start=(0.0, 0.0, 0.0),
                    goal_position=(1.5, 0.0), goal_radius=0.1, map_source="depth",
                    map_resolution=0.01, patches=patches, footsteps=())


def box_cells_high(mapper: ElevationMapper) -> int:
    grid = mapper.grid_map()
    xs, ys = grid.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    return int(np.sum(grid.elevation[BOX.contains(gx, gy)] > 0.05))


def run(cleanup: bool, rounds: int = 3) -> tuple[int, int]:
    """Box seen for 5 frames, then taken away; ``rounds`` x (5 frames [+ clean-up])."""
    mapper = ElevationMapper(MappingConfig(length_x=3.0, length_y=3.0))
    pose = head_camera_pose(0.0, 0.0, 0.0)
    rng = np.random.default_rng(0)
    stamp = 0.0
    for _ in range(5):
        mapper.add_depth_frame(render_depth(world(BOX), INTR, pose, rng), INTR, pose, stamp)
        stamp += 1 / 30
    before = box_cells_high(mapper)
    for _ in range(rounds):
        for _ in range(5):
            mapper.add_depth_frame(render_depth(world(), INTR, pose, rng), INTR, pose, stamp)
            stamp += 1 / 30
        if cleanup:
            mapper.apply_visibility_cleanup(visibility_cleanup(mapper.visibility_snapshot(stamp)))
    return before, box_cells_high(mapper)


def test_box_moved_away_disappears_after_the_visibility_cleanup() -> None:
    total = int(BOX.size[0] * BOX.size[1] / 0.01 ** 2)
    before, after = run(cleanup=True)
    assert before >= 0.95 * total
    assert after <= 0.05 * total
    _, kept = run(cleanup=False)
    assert kept >= 0.9 * total  # without it the old box would stay in the map


def test_ray_heights_follow_the_ray_from_the_sensor() -> None:
    """One stored point 1 m from the sensor: the ray height falls linearly towards it."""
    raw = RawMap((5, 120), 0.01, (0.0, 0.0))
    layers = np.full((7, 5, 120), np.nan)
    layers[0, 2, 105], layers[1, 2, 105] = 0.0, 1e-5  # a known cell with a lowest point
    layers[3, 2, 105] = 0.01  # lowest point + 3 sigma [m]
    layers[4:, 2, 105] = [0.055, 0.025, 0.51]  # sensor above cell (2, 5)
    out = np.empty((5, 120))
    max_height_kernel(layers, float(raw.origin[0]), float(raw.origin[1]), 0.01, out)
    assert np.isfinite(out[2, 5:106]).all() and np.isnan(out[2, 106:]).all()
    assert np.isnan(out[[0, 1, 3, 4]]).all()
    np.testing.assert_allclose(out[2, 105], 0.01)
    np.testing.assert_allclose(out[2, 55], 0.01 + 0.5 * 0.5, atol=1e-9)  # half way


def test_cleanup_in_a_thread_while_frames_arrive_and_the_map_moves() -> None:
    mapper = ElevationMapper(MappingConfig(length_x=3.0, length_y=3.0))
    pose = head_camera_pose(0.0, 0.0, 0.0)
    rng = np.random.default_rng(1)
    for i in range(5):
        mapper.add_depth_frame(render_depth(world(BOX), INTR, pose, rng), INTR, pose, i / 30)
    frames = [render_depth(world(), INTR, pose, rng) for _ in range(6)]
    lock = threading.Lock()
    stamp = 5 / 30
    for depth in frames[:3]:
        mapper.add_depth_frame(depth, INTR, pose, stamp)
        stamp += 1 / 30
    with lock:
        snapshot = mapper.visibility_snapshot(stamp)
    results = []
    worker = threading.Thread(target=lambda: results.append(visibility_cleanup(snapshot)))
    worker.start()
    for depth in frames[3:]:  # updates go on meanwhile
        with lock:
            mapper.add_depth_frame(depth, INTR, pose, stamp)
        stamp += 1 / 30
    mapper.follow(0.07, -0.03)  # and the map moves before the result is applied
    worker.join()
    elevation_before = mapper.grid_map()
    with lock:
        cleared = mapper.apply_visibility_cleanup(results[0])
    assert cleared > 50
    after = mapper.grid_map()
    removed = np.isfinite(elevation_before.elevation) & ~np.isfinite(after.elevation)
    xs, ys = after.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    assert removed.sum() >= cleared * 0.5
    assert BOX.contains(gx[removed], gy[removed]).mean() > 0.9  # what went is the old box


def test_snapshot_is_independent_of_later_updates() -> None:
    mapper = ElevationMapper(MappingConfig(length_x=3.0, length_y=3.0))
    pose = head_camera_pose(0.0, 0.0, 0.0)
    mapper.add_depth_frame(render_depth(world(BOX), INTR, pose), INTR, pose, 0.0)
    snapshot: VisibilitySnapshot = mapper.visibility_snapshot(0.0)
    copy = snapshot.layers.copy()
    mapper.add_depth_frame(render_depth(world(), INTR, pose), INTR, pose, 1.0)
    mapper.raw.data[ELEVATION] += 1.0
    assert np.array_equal(snapshot.layers, copy, equal_nan=True)
