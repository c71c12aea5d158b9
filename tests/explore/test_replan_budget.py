"""A replan while walking: a counted budget, tables only as far as it looks, the map it was decided on."""

import copy
import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from protocol import PlanAck
from protocol.mapfile import GridMap
from runtime.config import load_config
from runtime.daemons.planner import PlannerDaemon, PlannerDaemonConfig, Walk, replan_planner_config
from runtime.daemons.replan_timing import ReplanTiming
from runtime.planning.model import FootPose, Stance
from runtime.planning.model import Goal as PlanGoal
from runtime.planning.planner import Planner

RES = 0.01
GOAL = PlanGoal(1.0, 0.0, 0.1)


@pytest.fixture(scope="module")
def daemon():
    config = load_config(PlannerDaemonConfig, "config/planner.toml",
                         ['bus.listen=["tcp/127.0.0.1:1"]', 'bus.zenoh_config=""',
                          "replan.budget=6000"])
    return PlannerDaemon(config)


def _floor(n=300):
    """Open floor around the robot at the origin, known up to x = 1.9 m."""
    origin = np.array([-0.7, -1.5])
    x = origin[0] + (np.arange(n) + 0.5) * RES
    elevation = np.zeros((n, n), np.float32)
    elevation[:, (x > 1.9) | (x < -0.5)] = np.nan
    return GridMap(elevation=elevation, resolution=RES, origin=origin,
                   variance=np.where(np.isfinite(elevation), 1e-5, np.nan).astype(np.float32))


def _start():
    return Stance(left=FootPose(0.0, 0.055, 0.0, 0.0), right=FootPose(0.0, -0.055, 0.0, 0.0),
                  support="left")


def _blocked(grid, x, y):
    """``grid`` with a 7 cm box around (x, y) [m]."""
    out = GridMap(elevation=grid.elevation.copy(), resolution=RES, origin=grid.origin,
                  variance=grid.variance)
    iy, ix = (int(v) for v in out.cell_of(x, y))
    out.elevation[iy - 4:iy + 5, ix - 4:ix + 5] = 0.07
    return out


def _bus_free(daemon, grid, sent):
    """The daemon's bus parts as the planning thread uses them: the robot standing at the
    start, every plan accepted (``sent`` collects them)."""
    left, right = _start().left.as_array(), _start().right.as_array()
    daemon.file_map = None
    daemon.gait_state = SimpleNamespace(get=lambda: SimpleNamespace(left_foot=left,
                                                                    right_foot=right))
    daemon.tree_pub = SimpleNamespace(put=lambda message: None)

    def send(plan):
        sent.append(plan)
        return PlanAck(plan_id=plan.plan_id, accepted=True)
    daemon._send = send
    daemon.current_map = lambda: grid


def test_replans_count_their_work_and_build_the_heuristic_only_as_far_as_they_look(daemon):
    config = daemon.config
    replan = daemon._replan_config
    assert replan.rrt.i_max == replan.anytime.expansions == 6000
    assert replan.astar.lattice_horizon == config.replan.lattice_horizon > 0.0
    assert daemon._staging_config.astar.lattice_horizon == config.replan.lattice_horizon
    # the planner's own plans keep the whole tables and budget; budget 0 and horizon 0:
    # replans as before
    assert config.planner.astar.lattice_horizon == 0.0
    assert config.planner.anytime.expansions == 30000
    before = replan_planner_config(
        config.planner, dataclasses.replace(config.replan, lattice_horizon=0.0), 0)
    assert before == config.planner
    grid = _floor()
    result = Planner(grid, replan, daemon.capability).plan(_start(), GOAL, seed=0)
    assert result.ok
    blocked = _blocked(grid, result.footsteps[-2].x, result.footsteps[-2].y)
    replanner = Planner(blocked, replan, daemon.capability)
    again = replanner.replan(result, 2, seed=0)
    assert again.ok and replanner.check_footsteps(again.start, again.footsteps) == -1
    assert GOAL.contains(*again.stance_after(len(again.footsteps)).midpoint)
    assert again.stats.iterations <= 2 * 6000
    # the horizon's tables: lower bounds of the whole map's, equal near the start
    start = result.stance_after(2)
    whole = Planner(blocked, config.planner, daemon.capability).cost_to_go(GOAL, 0.0, True)
    near = replanner.cost_to_go(GOAL, 0.0, True, start)
    for cut, full in ((near.level, whole.level), (near.feet, whole.feet)):
        assert cut is not None and full is not None and cut.shape == full.shape
        known = full >= 0
        assert (cut[known] <= full[known]).all()
        assert (cut[known] < full[known]).any()  # it stopped short of the whole map
    support = start.left.as_array()
    assert near(support, True, 0.9, start.right.as_array()) == pytest.approx(
        whole(support, True, 0.9, start.right.as_array()))


def test_a_broken_plan_is_replanned_on_the_map_the_trigger_saw_deterministically(daemon):
    grid = _floor()
    walk_plan = Planner(grid, daemon._replan_config, daemon.capability).plan(_start(), GOAL)
    assert walk_plan.ok and len(walk_plan.footsteps) >= 8
    later = walk_plan.footsteps[-2]
    blocked = _blocked(grid, later.x, later.y)
    plans = []
    for _ in range(2):
        sent: list = []
        _bus_free(daemon, blocked, sent)
        walk = Walk(goal_id="g", goal=GOAL, result=copy.deepcopy(walk_plan), plan_id="p",
                    staged=False)
        reason, shift = daemon._replan_reason(walk, 1)
        assert "breaks R1-R3" in reason
        daemon.current_map = lambda: None  # the map now: gone (the decided one is used)
        timing = ReplanTiming()
        assert daemon._replan(walk, 1, reason, shift, timing)
        assert len(sent) == 1 and walk.plan_id == sent[0].plan_id
        keep = 1 + daemon.config.replan.lead_steps
        assert walk.result.start == walk_plan.stance_after(keep)
        checker = Planner(blocked, daemon.config.planner, daemon.capability)
        assert checker.check_footsteps(walk.result.start, walk.result.footsteps) == -1
        assert GOAL.contains(*walk.result.stance_after(len(walk.result.footsteps)).midpoint)
        # every phase of the replan is reported, and they make up its latency
        assert {"map", "zone", "checker", "search", "message", "ack"} <= set(timing.phases)
        assert timing.total_ms == pytest.approx(sum(timing.phases.values()))
        assert all(ms >= 0.0 for ms in timing.phases.values())
        plans.append([(s.side, *np.round(s.pose, 9)) for s in walk.result.footsteps])
    assert plans[0] == plans[1]
