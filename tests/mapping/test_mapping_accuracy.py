"""Issue 4 "Accuracy": stair-climbing-unknown seen from NAO's head camera with noise on.

Two depth sources, each run through the same tests:

- ``sim``: the simulator's Xtion (``robot_sim.camera``: pybullet rendering,
  lateral jitter, axial noise, disparity quantisation), camera pose from the
  robot's kinematics (``robot_sim.estimator``), as ``stairs map`` does;
- ``analytic``: an independent ray caster (mapping_render.py) with the
  mapper's own noise model, camera pose by pinocchio forward kinematics.

"Cells in view" are the cells whose true surface a noise-free ray of the camera
hits (the observed cells); the height error is measured on those within 2 m.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from mapping_render import nao_head_camera_pose, render_depth
from scipy import ndimage

from protocol.mapfile import GridMap
from protocol.scenario import Scenario, load_scenario
from runtime.mapping import CameraIntrinsics, CameraPose, ElevationMapper, MappingConfig

SCENARIO = Path(__file__).resolve().parents[2] / "config" / "scenarios" / \
    "stair-climbing-unknown.toml"
FRAMES = 10
FPS = 30.0


@dataclass
class Built:
    scenario: Scenario
    grid: GridMap
    in_view: np.ndarray
    truth: np.ndarray
    distance: np.ndarray


def sim_frames(scenario: Scenario) -> tuple[list[np.ndarray], np.ndarray, CameraIntrinsics,
                                            CameraPose]:
    """Ten noisy frames and one ideal frame from the simulator's camera."""
    from robot_sim.camera import ScenarioCamera, XtionCamera
    from robot_sim.estimator import head_camera_pose

    sim_pose = head_camera_pose(scenario)
    pose = CameraPose(sim_pose.rotation, sim_pose.position)
    with ScenarioCamera(scenario, XtionCamera(seed=42)) as world:
        frames = [world.capture(sim_pose, i / FPS).depth_mm for i in range(FRAMES)]
        k = world.camera.intrinsics
        world.camera = XtionCamera(noise=False)
        ideal = world.capture(sim_pose).depth_mm
    return frames, ideal, CameraIntrinsics(k.fx, k.fy, k.cx, k.cy, k.width, k.height), pose


def analytic_frames(scenario: Scenario) -> tuple[list[np.ndarray], np.ndarray,
                                                 CameraIntrinsics, CameraPose]:
    """Ten noisy frames and one ideal frame from the independent ray caster."""
    x, y, yaw = scenario.start
    pose = nao_head_camera_pose(x, y, yaw)
    intr = CameraIntrinsics.xtion_vga()
    rng = np.random.default_rng(42)
    frames = [render_depth(scenario, intr, pose, rng) for _ in range(FRAMES)]
    return frames, render_depth(scenario, intr, pose), intr, pose


@pytest.fixture(scope="module", params=["sim", "analytic"])
def built(request: pytest.FixtureRequest) -> Built:
    scenario = load_scenario(SCENARIO)
    make = sim_frames if request.param == "sim" else analytic_frames
    frames, ideal_depth, intr, pose = make(scenario)
    x, y, _ = scenario.start
    mapper = ElevationMapper(MappingConfig(position_x=x, position_y=y))
    for i, depth in enumerate(frames):
        assert mapper.add_depth_frame(depth, intr, pose, i / FPS).accepted
    grid = mapper.grid_map()
    ideal = mapper.project(ideal_depth, intr, pose)
    iy, ix = grid.cell_of(ideal.xyz[:, 0], ideal.xyz[:, 1])
    ny, nx = grid.shape
    on = (iy >= 0) & (iy < ny) & (ix >= 0) & (ix < nx)
    in_view = np.zeros(grid.shape, dtype=bool)
    in_view[iy[on], ix[on]] = True
    xs, ys = grid.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    distance = np.hypot(gx - pose.translation[0], gy - pose.translation[1])
    return Built(scenario, grid, in_view, scenario.ground_height(gx, gy), distance)


def test_cells_in_view_are_known_after_ten_frames(built: Built) -> None:
    assert built.in_view.sum() > 5000  # the stairs fill the view
    known = np.isfinite(built.grid.elevation)
    assert (known & built.in_view).sum() / built.in_view.sum() >= 0.95


def test_height_rmse_over_observed_cells_within_2m(built: Built) -> None:
    cells = built.in_view & np.isfinite(built.grid.elevation) & (built.distance <= 2.0)
    error = built.grid.elevation[cells] - built.truth[cells]
    assert np.sqrt(np.mean(error ** 2)) <= 0.005
    # the 95% bounds hold the truth for most cells
    inside = ((built.grid.min[cells] <= built.truth[cells] + 1e-6)
              & (built.truth[cells] <= built.grid.max[cells] + 1e-6))
    assert inside.mean() >= 0.9


def test_every_wrong_level_lies_within_one_cell_of_a_step_edge(built: Built) -> None:
    truth = built.truth
    edge = np.zeros(truth.shape, dtype=bool)
    dx = truth[:, 1:] != truth[:, :-1]
    dy = truth[1:, :] != truth[:-1, :]
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:, :] |= dy
    edge[:-1, :] |= dy
    band = ndimage.binary_dilation(edge, np.ones((3, 3), dtype=bool))
    known = np.isfinite(built.grid.elevation)
    wrong_level = known & (np.abs(built.grid.elevation - truth) > 0.01)  # half a 2 cm step
    assert wrong_level.sum() > 0  # risers are seen (mixed cells exist) ...
    assert not (wrong_level & ~band).any()  # ... but only at the edges


def riser_positions(grid: GridMap, row: int, x_from: float, x_to: float,
                    level: float) -> float:
    """World x where the map's height along a row first crosses ``level``."""
    xs, _ = grid.cell_centers()
    band = (xs > x_from) & (xs < x_to)
    heights = grid.elevation[row, band]
    known = np.flatnonzero(np.isfinite(heights))
    assert known.size > 0 and np.isfinite(heights[known[0]:]).all()  # no hole once seen
    above = np.flatnonzero(heights > level)
    assert above.size > 0 and above[0] >= known[0] + 2  # the lower level is seen first
    return float(xs[band][above[0]] - grid.resolution / 2)


@pytest.mark.parametrize("lane_y, riser_x, low, high", [
    (0.125, 0.2, 0.0, 0.02), (0.125, 0.4, 0.02, 0.04),
    (-0.125, 0.3, 0.0, 0.02), (-0.125, 0.5, 0.02, 0.04),
])
def test_risers_are_located_within_one_cell(built: Built, lane_y: float, riser_x: float,
                                            low: float, high: float) -> None:
    _, ys = built.grid.cell_centers()
    rows = np.flatnonzero(np.abs(ys - lane_y) < 0.09)  # the lane, away from its sides
    found = [riser_positions(built.grid, r, riser_x - 0.05, riser_x + 0.05, (low + high) / 2)
             for r in rows]
    assert len(found) > 15
    assert np.max(np.abs(np.array(found) - riser_x)) <= built.grid.resolution + 1e-9
