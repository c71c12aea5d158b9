"""The planner daemon's replanning decisions, without a bus: stage, landing check, map check."""

import numpy as np
import pytest

from protocol import PlanAck
from protocol.mapfile import GridMap
from runtime.config import load_config
from runtime.daemons.planner import PlannerDaemon, PlannerDaemonConfig, Walk
from runtime.mapping.safe_zone import apply_safe_zone
from runtime.planning.model import FootPose, Stance
from runtime.planning.model import Goal as PlanGoal
from runtime.planning.planner import Planner

RES = 0.01


@pytest.fixture(scope="module")
def daemon():
    config = load_config(PlannerDaemonConfig, "config/planner.toml",
                         ['bus.listen=["tcp/127.0.0.1:1"]', 'bus.zenoh_config=""',
                          "planner.anytime.expansions=2000", "replan.on_landing=true"])
    return PlannerDaemon(config)


def _platform_map(known_up_to_x=1.25, platform=0.12):
    """The robot at the origin; a platform 1.0 .. 1.4 m ahead, |y| < 0.5; nothing seen past."""
    n = 300
    origin = np.array([-0.7, -1.5])
    x, y = np.meshgrid(origin[0] + (np.arange(n) + 0.5) * RES,
                       origin[1] + (np.arange(n) + 0.5) * RES)
    elevation = np.zeros((n, n), np.float32)
    elevation[(x > 1.0) & (x < 1.4) & (np.abs(y) < 0.5)] = platform
    elevation[(x > known_up_to_x) | (x < -0.5)] = np.nan
    return GridMap(elevation=elevation, resolution=RES, origin=origin,
                   variance=np.where(np.isfinite(elevation), 1e-5, np.nan).astype(np.float32))


def _start():
    return Stance(left=FootPose(0.0, 0.055, 0.0, 0.0), right=FootPose(0.0, -0.055, 0.0, 0.0),
                  support="left")


def test_a_goal_behind_a_platform_too_tall_is_staged_beside_it(daemon):
    grid = apply_safe_zone(_platform_map(), [0.0, 0.055, 0.0, 0.0], [0.0, -0.055, 0.0, 0.0],
                           daemon.config.mapping.safe_zone)
    planner = Planner(grid, daemon.config.planner, daemon.capability)
    result, staged = daemon._plan_towards(planner, grid, _start(), PlanGoal(2.2, 0.0, 0.1),
                                          None)
    assert staged and result.ok
    end = result.stance_after(len(result.footsteps)).midpoint
    assert abs(end[1]) > 0.45  # beside the platform, not in front of it
    # a goal the map shows, reachable: a plain plan, not a stage
    result, staged = daemon._plan_towards(planner, grid, _start(), PlanGoal(0.6, 0.0, 0.1),
                                          None)
    assert result.ok and not staged


def _walk(daemon, grid):
    planner = Planner(grid, daemon.config.planner, daemon.capability)
    result = planner.plan(_start(), PlanGoal(0.7, 0.0, 0.1), seed=0)
    assert result.ok and len(result.footsteps) >= 5
    return Walk(goal_id="g", goal=PlanGoal(0.7, 0.0, 0.1), result=result, plan_id="p",
                staged=False)


def _estimate(daemon, left, right):
    """The robot's estimate puts its soles at left / right (x, y) (FK tested elsewhere)."""
    feet = (np.array([*left, 0.0, 0.0]), np.array([*right, 0.0, 0.0]))
    daemon.estimated_feet = lambda: feet  # type: ignore[method-assign]


def test_a_landing_off_its_plan_or_a_broken_step_calls_for_a_replan(daemon):
    grid = _platform_map(known_up_to_x=1.9, platform=0.0)  # open floor
    walk = _walk(daemon, grid)
    daemon.file_map = None
    daemon.current_map = lambda: grid  # type: ignore[method-assign]
    steps = walk.result.footsteps
    landed = 1
    feet = {s.side: np.array([s.x, s.y]) for s in steps[:landed + 1]}
    left = feet.get("left", np.array([0.0, 0.055]))
    right = feet.get("right", np.array([0.0, -0.055]))
    _estimate(daemon, left, right)
    reason, shift = daemon._replan_reason(walk, landed)
    assert reason == "" and shift is None  # landed on its plan, the map unchanged
    assert daemon.blocked_step(walk, landed, grid) == -1
    off = {"left": left, "right": right}
    off[steps[landed].side] = off[steps[landed].side] + np.array([0.0, 0.02])
    _estimate(daemon, off["left"], off["right"])
    reason, shift = daemon._replan_reason(walk, landed)
    assert "landed 20 mm" in reason and shift == pytest.approx([0.0, 0.02], abs=1e-6)
    _estimate(daemon, left, right)
    blocked = GridMap(elevation=grid.elevation.copy(), resolution=RES, origin=grid.origin,
                      variance=grid.variance)
    later = steps[-1]
    iy, ix = blocked.cell_of(later.x, later.y)
    bumped = GridMap(elevation=grid.elevation.copy(), resolution=RES, origin=grid.origin,
                     variance=grid.variance)
    iy, ix = blocked.cell_of(later.x, later.y)
    # map noise: a bump of 1.5 cm under the last sole breaks R2, no more: a replan, no cut
    bumped.elevation[int(iy) - 3:int(iy) + 4, int(ix) - 3:int(ix) + 4] = 0.015
    daemon.current_map = lambda: bumped  # type: ignore[method-assign]
    reason, _ = daemon._replan_reason(walk, landed)
    assert "breaks R1-R3" in reason and daemon.blocked_step(walk, landed, bumped) == -1
    blocked.elevation[int(iy) - 3:int(iy) + 4, int(ix) - 3:int(ix) + 4] = 0.08  # a box appears
    daemon.current_map = lambda: blocked  # type: ignore[method-assign]
    reason, _ = daemon._replan_reason(walk, landed)
    assert "breaks R1-R3" in reason
    assert daemon.blocked_step(walk, landed, blocked) == len(steps) - 1


def test_a_step_the_map_shows_blocked_is_cut_off_the_walk_before_the_robot_gets_there(daemon):
    """A box moved into the way: the plan ends before the blocked step, replans or not."""
    grid = _platform_map(known_up_to_x=1.9, platform=0.0)  # open floor
    walk = _walk(daemon, grid)
    steps = walk.result.footsteps
    box = GridMap(elevation=grid.elevation.copy(), resolution=RES, origin=grid.origin,
                  variance=grid.variance)
    iy, ix = box.cell_of(steps[5].x, steps[5].y)
    box.elevation[int(iy) - 20:int(iy) + 20, int(ix) - 3:int(ix) + 20] = 0.25  # 25 cm tall
    daemon.file_map = None
    daemon.current_map = lambda: box  # type: ignore[method-assign]
    feet = {"left": [0.0, 0.055], "right": [0.0, -0.055], steps[0].side: [steps[0].x, steps[0].y]}
    _estimate(daemon, feet["left"], feet["right"])  # step 0 landed on its plan
    sent = []

    def gait_takes(plan):
        sent.append(plan)
        return PlanAck(plan_id=plan.plan_id, accepted=True)

    daemon._send = gait_takes  # type: ignore[method-assign]
    blocked = daemon.blocked_step(walk, 0, box)
    assert 0 < blocked <= 5
    assert daemon._cut(walk, 0, blocked)
    (cut,) = sent
    # joined two steps after the landing, the steps up to the blocked one kept as planned
    assert len(cut.footsteps) == blocked - 2
    kept = [np.array([float(s.x), float(s.y)]) for s in cut.footsteps]
    assert all(np.allclose(k, [s.x, s.y]) for k, s in zip(kept, steps[2:blocked], strict=True))
    # the walk goes on in stages from the cut plan's end, which is clear of the box
    assert walk.staged and walk.plan_id == cut.plan_id and walk.plan_ids[0] == "p"
    assert Planner(box, daemon.config.planner, daemon.capability).check_footsteps(
        walk.result.start, walk.result.footsteps) == -1
    # nothing of the cut plan is blocked any more: no second cut
    assert daemon.blocked_step(walk, 0, box) == -1
    # a replan made for the walk before the cut (on the map without the box) is dropped
    before_cut = Planner(grid, daemon.config.planner, daemon.capability).replan(
        _walk(daemon, grid).result, 3)
    assert daemon._offer(walk, "p", before_cut, False) == (None, None)
    assert len(sent) == 1 and walk.plan_id == cut.plan_id
