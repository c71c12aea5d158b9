"""The dynamic scene (issue 11): a box moves into the way; the map and the planner follow.

No daemons: the simulated camera renders the world (the box where the
simulator's sliding puts it, ``robot_sim.box_motion``) from a standing NAO's
head, frames go into the elevation mapper with its visibility clean-up as the
planner daemon runs them, and the planner checks and replans the walk as the
daemon does at a landing. The whole stack on the shipped scenario is
``stairs sim run --scenario config/scenarios/explore-moving-box.toml
--move-box "0.85m:0:1.0,0.0@0.3"`` (the report's figures).
"""

from __future__ import annotations

import numpy as np
import pytest

from protocol.scenario import Patch, Scenario
from robot_sim.box_motion import BoxMoveOrder, SceneMotion
from robot_sim.camera import CameraPose, ScenarioCamera, XtionCamera
from runtime.capability import load_capability
from runtime.config import load_config
from runtime.daemons.planner_config import PlannerDaemonConfig
from runtime.mapping.mapper import ElevationMapper
from runtime.mapping.projection import CameraIntrinsics
from runtime.mapping.projection import CameraPose as MapCameraPose
from runtime.mapping.safe_zone import apply_safe_zone
from runtime.mapping.visibility import visibility_cleanup
from runtime.planning.model import FootPose, Stance
from runtime.planning.model import Goal as PlanGoal
from runtime.planning.planner import Planner

FRAME_S = 1.0 / 30.0  # [s] the Xtion's frame period
CLEANUP_EVERY = 30  # frames: the daemon's clean-up runs at 1 Hz
FRAMES_TO_LEARN = 15  # the map must follow the move within this many frames (0.5 s)
BOX_HALF = 0.10  # [m] the box is 20 cm x 20 cm
BOX_HEIGHT = 0.10  # [m] over NAO's 4.5 cm step (R1), low enough to leave the goal in view
BEFORE = (0.7, 0.0)  # [m] in the straight way: the first plan goes round it
ASIDE = 0.25  # [m] then it slides this far to the side the plan goes round by
GOAL = PlanGoal(1.1, 0.0, 0.10)
# the feet (x, y, z, yaw) once the robot has walked up, mapping (its head 5 cm ahead)
LEFT, RIGHT = [0.25, 0.055, 0.0, 0.0], [0.25, -0.055, 0.0, 0.0]


def world() -> Scenario:
    return Scenario(name="moving-box-test", description="", start=(0.25, 0.0, 0.0),
                    goal_position=(GOAL.x, GOAL.y), goal_radius=GOAL.radius,
                    map_source="depth", map_resolution=0.01,
                    patches=(Patch(BEFORE, (2 * BOX_HALF, 2 * BOX_HALF), BOX_HEIGHT),),
                    footsteps=())


FOOTPRINT_CELLS = round(2 * BOX_HALF / 0.01 - 2) ** 2  # [-] what high_cells looks at


def high_cells(grid, center: tuple[float, float]) -> int:
    """Cells of the box's footprint (1 cm inside its edges) the map shows over 5 cm."""
    xs = np.arange(center[0] - BOX_HALF + 0.01, center[0] + BOX_HALF - 0.01, 0.01)
    ys = np.arange(center[1] - BOX_HALF + 0.01, center[1] + BOX_HALF - 0.01, 0.01)
    heights = np.array([[grid.height_at(x, y) for x in xs] for y in ys])
    return int(np.count_nonzero(heights > 0.05))


class Head:
    """Frames of a world from NAO's head camera into a mapper, as the planner daemon fuses them."""

    def __init__(self) -> None:
        self.camera = XtionCamera(resolution="qvga", seed=3)
        k = self.camera.intrinsics
        self.intrinsics = CameraIntrinsics(k.fx, k.fy, k.cx, k.cy, k.width, k.height)
        self.pose = self.at(0.2)
        self.mapper = ElevationMapper()
        self.t = 0.0  # [s]
        self.frames = 0
        self.cleared = 0

    @staticmethod
    def at(x: float) -> CameraPose:
        """About where the Xtion is on NAO standing at ``x`` [m]: 48 cm up, 49 deg down.

        It sees the floor from 0.16 to 0.81 m ahead of ``x`` (nearer than 0.5 m of
        depth is cut off).
        """
        return CameraPose.looking([x, 0.0, 0.48], 0.0, 0.85)

    def look(self, scenario: Scenario, frames: int) -> None:
        with ScenarioCamera(scenario, self.camera) as scene:
            for _ in range(frames):
                self.t += FRAME_S
                self.frames += 1
                depth = scene.capture(self.pose, self.t).depth_mm
                report = self.mapper.add_depth_frame(
                    depth, self.intrinsics, MapCameraPose(self.pose.rotation, self.pose.position),
                    self.t)
                assert report.accepted
                if self.frames % CLEANUP_EVERY == 0:
                    result = visibility_cleanup(self.mapper.visibility_snapshot(self.t))
                    self.cleared += self.mapper.apply_visibility_cleanup(result)

    def planning_map(self):
        return apply_safe_zone(self.mapper.grid_map(), LEFT, RIGHT,
                               self.mapper.config.safe_zone)


@pytest.fixture(scope="module")
def planner_config():
    config = load_config(PlannerDaemonConfig, "config/planner.toml", [
        'bus.listen=["tcp/127.0.0.1:1"]', 'bus.zenoh_config=""'])
    return config.planner, load_capability()


def soles_on_box(result, center: tuple[float, float]) -> int:
    """Footsteps of a plan whose sole (15 cm x 7.5 cm) stands partly on the box."""
    u, v = np.meshgrid(np.linspace(-0.075, 0.075, 16), np.linspace(-0.0375, 0.0375, 8))
    hits = 0
    for step in result.footsteps:
        x, y, _, yaw = (float(value) for value in step.pose)
        px = x + np.cos(yaw) * u - np.sin(yaw) * v
        py = y + np.sin(yaw) * u + np.cos(yaw) * v
        on = (np.abs(px - center[0]) < BOX_HALF) & (np.abs(py - center[1]) < BOX_HALF)
        hits += bool(on.any())
    return hits


def test_the_map_forgets_where_the_box_was_and_the_walk_is_replanned_around_it(
        planner_config):
    config, capability = planner_config
    start_world = world()
    head = Head()
    for x in (0.0, 0.1, 0.2):  # the robot walks up, mapping
        head.pose = head.at(x)
        head.look(start_world, 6)
    first = head.planning_map()
    assert high_cells(first, BEFORE) > 0.5 * FOOTPRINT_CELLS  # the box, seen where it stands
    start = Stance(left=FootPose(*LEFT), right=FootPose(*RIGHT), support="left")
    walk = Planner(first, config, capability).plan(start, GOAL, seed=0)
    assert walk.ok, walk.reason
    assert soles_on_box(walk, BEFORE) == 0
    beside = [float(step.pose[1]) for step in walk.footsteps
              if abs(float(step.pose[0]) - BEFORE[0]) < BOX_HALF]
    side = 1.0 if np.mean(beside) > 0 else -1.0  # the plan goes round the box on this side
    after = (BEFORE[0], side * ASIDE)
    assert high_cells(first, after) == 0
    assert soles_on_box(walk, after) > 0  # the way round, over where the box will be

    # the simulator slides the box into the way round (0.25 m at 0.3 m/s: 25 frames' time)
    scene = SceneMotion(start_world)
    scene.order(BoxMoveOrder(patch=0, x=after[0], y=after[1], speed_mps=0.3))
    while scene.moving:
        scene.step(0.01)
    moved = scene.scenario()
    for _ in range(FRAMES_TO_LEARN):  # (a): within FRAMES_TO_LEARN frames of its arrival
        head.look(moved, 1)
        grid = head.planning_map()
        if high_cells(grid, BEFORE) == 0 and high_cells(grid, after) > 0.5 * FOOTPRINT_CELLS:
            break
    else:
        pytest.fail(f"after {FRAMES_TO_LEARN} frames the map shows {high_cells(grid, BEFORE)} "
                    f"cells of the box where it was, {high_cells(grid, after)} where it is")

    assert head.cleared > 0  # the visibility clean-up (1 Hz) took its part

    # (b): the walk planned before breaks R1-R3 on this map, and the replan goes around
    planner = Planner(grid, config, capability)
    assert planner.check_footsteps(start, walk.footsteps) >= 0
    replanned = planner.replan(walk, 0, GOAL, seed=0)
    assert replanned.ok, replanned.reason
    assert soles_on_box(replanned, after) == 0
    assert planner.check_footsteps(start, replanned.footsteps) == -1
    end = replanned.stance_after(len(replanned.footsteps)).midpoint
    assert GOAL.contains(end[0], end[1])


def _with_new_obstacles(mapper: ElevationMapper, config) -> None:
    """The planner daemon's mapping settings for objects that move in (config/planner.toml)."""
    for key in ("new_obstacle_jump", "new_obstacle_shadow", "new_obstacle_hidden_height"):
        setattr(mapper.config, key, getattr(config.mapping, key))


def test_a_tall_box_slid_onto_mapped_floor_is_an_obstacle_at_once_and_what_it_hides_too():
    """The face of a 25 cm box is seen to 13-21 cm (the view's upper edge), its top never.

    elevation_mapping forgets the floor it knew where the box now stands by a little
    variance per point: the box read 3 cm after 30 frames and the floor behind its
    face stayed, so plans walked round the face into the box and beside it within
    arm's reach.
    """
    daemon = load_config(PlannerDaemonConfig, "config/planner.toml", [
        'bus.listen=["tcp/127.0.0.1:1"]', 'bus.zenoh_config=""'])
    body = daemon.planner.feasibility
    tall = Scenario(name="tall-box", description="", start=(0.0, 0.0, 0.0),
                    goal_position=(2.0, 0.0), goal_radius=0.1, map_source="depth",
                    map_resolution=0.01, patches=(Patch((1.0, 0.45), (0.3, 0.3), 0.25),),
                    footsteps=())
    moved = Scenario(**{**tall.__dict__, "patches": (Patch((1.0, 0.0), (0.3, 0.3), 0.25),)})
    heads = {"elevation_mapping": Head(), "shipped": Head()}
    _with_new_obstacles(heads["shipped"].mapper, daemon)
    for head in heads.values():
        for x in (0.0, 0.1, 0.2):  # the floor where the box will stand, mapped
            head.pose = head.at(x)
            head.look(tall, 6)
        head.look(moved, 10)  # it slid in front of the robot, 0.65 m ahead of the head

    def box_cells(grid, low: float) -> float:
        """Fraction of the box's front half (1 cm inside) the map shows higher than ``low``."""
        xs, ys = np.arange(0.86, 1.0, 0.01), np.arange(-0.14, 0.14, 0.01)
        heights = np.array([[grid.height_at(x, y) for x in xs] for y in ys])
        return float(np.mean(heights > low))

    old = heads["elevation_mapping"].mapper.grid_map()
    new = heads["shipped"].mapper.grid_map()
    assert box_cells(old, 0.05) < 0.2  # still floor, mostly: a plan would walk in
    # the whole front half is as tall as the body clearance takes: the arms keep off it
    assert box_cells(new, body.body_height) > 0.9
    assert heads["shipped"].mapper.counters.cells_shadowed > 0
    # the way beside it stays floor (on the side it came from, where it stood is the
    # visibility clean-up's): the shadow is the box's, not the way's
    assert abs(new.height_at(0.95, -0.25)) < 0.02 and abs(new.height_at(0.95, 0.22)) < 0.02


def test_fusing_a_box_moved_in_gives_the_same_map_in_every_backend():
    """The moved-in rule in the numba kernel, its Python original and the numpy rounds."""
    from runtime.mapping.config import MappingConfig
    from runtime.mapping.fusion import fuse_points, fuse_points_numpy, fuse_points_python
    from runtime.mapping.grid import RawMap

    config = MappingConfig(new_obstacle_jump=0.10)
    rng = np.random.default_rng(4)
    floor = np.column_stack([rng.uniform(0.0, 0.5, 4000), rng.uniform(0.0, 0.5, 4000),
                             rng.normal(0.0, 0.002, 4000)])
    box = floor.copy()
    on_box = (box[:, 0] > 0.2) & (box[:, 1] > 0.2)
    box[on_box, 2] += 0.25
    maps = []
    for fuse in (fuse_points, fuse_points_python, fuse_points_numpy):
        raw = RawMap((60, 60), 0.01, (0.0, 0.0))
        fuse(raw, floor, np.full(len(floor), 1e-5), 0.0, [0.0, 0.0, 0.5], config)
        fuse(raw, box, np.full(len(box), 1e-5), 1.0, [0.0, 0.0, 0.5], config)
        maps.append(raw.data.copy())
    for other in maps[1:]:
        np.testing.assert_array_equal(np.isnan(maps[0]), np.isnan(other))
        np.testing.assert_allclose(np.nan_to_num(maps[0]), np.nan_to_num(other), atol=1e-12)
    elevation = maps[0][0]
    assert np.nanmin(elevation[22:50, 22:50]) > 0.2  # the box's cells took it at once


def test_the_block_watch_sees_the_planning_map_around_the_steps_left():
    """The watch fuses only a window around the steps left (its whole-map fusion, at a
    landing of a loaded host, came two steps late): inside, it is the planning map."""
    from runtime.daemons.planner import PlannerDaemon

    daemon = PlannerDaemon(load_config(PlannerDaemonConfig, "config/planner.toml", [
        'bus.listen=["tcp/127.0.0.1:1"]', 'bus.zenoh_config=""']))
    head = Head()
    daemon.mapper = head.mapper
    boxed = Scenario(name="box", description="", start=(0.0, 0.0, 0.0), goal_position=(2.0, 0.0),
                     goal_radius=0.1, map_source="depth", map_resolution=0.01,
                     patches=(Patch((1.0, 0.0), (0.3, 0.3), 0.25),), footsteps=())
    for x in (0.0, 0.1, 0.2):
        head.pose = head.at(x)
        head.look(boxed, 5)
    daemon.stats.add("frames_fused", head.frames)
    full, window = daemon.planning_map(), daemon.window_map(0.3, 1.4, -0.5, 0.5)
    assert window.elevation.size < 0.1 * full.elevation.size
    xs, ys = np.arange(0.45, 1.25, 0.01), np.arange(-0.35, 0.35, 0.01)
    a = np.array([[full.height_at(x, y) for x in xs] for y in ys])
    b = np.array([[window.height_at(x, y) for x in xs] for y in ys])
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    assert np.nanmax(np.abs(a - b)) < 0.005  # [m] the fusion's neighbours at the edge
    assert np.nanmax(b) > 0.1  # the box's face (as far up as the camera sees it) is in it
