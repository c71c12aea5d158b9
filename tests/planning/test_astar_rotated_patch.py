"""A* onto a raised patch behind the start (issue 10): the short way, not the RRT's circles.

The World of Stairs maps that A* could not plan (generated stairs-up-2008 and
-2028: one 2.9 cm patch at an arbitrary yaw, the goal on it, behind the robot)
in miniature. The old heuristic let a foot chain walk backward up the riser in
6 cm steps, which no foot can (its sole at lift-off and at touch-down share
cells, so both footsteps are on one level), and A* spent its whole budget on
the stances of that walk; the per-foot bound knows a foot changes level only
by a swing longer than its sole.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from protocol.mapfile import GridMap
from runtime.planning import astar, rrt
from runtime.planning.config import load_planning
from runtime.planning.model import Goal
from runtime.planning.planner import Planner

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SHIPPED = os.path.join(ROOT, "config", "planner.toml")
RISER = 0.029  # [m] the generated stairs-up risers (2.8-2.9 cm)
START = (0.0, 0.0, 0.0)  # feet midpoint [m], heading [rad]
GOAL = Goal(-0.5, 0.1, 0.10)  # on the patch, behind the start


def rotated_patch_map(center: tuple[float, float] = (-0.6, 0.05), size: float = 0.6,
                      yaw: float = 0.5) -> GridMap:
    """Flat floor, one square patch RISER high turned by ``yaw`` [rad] (1 cm cells)."""
    res = 0.01
    ox, oy = -1.3, -0.8
    xs = ox + (np.arange(180) + 0.5) * res
    ys = oy + (np.arange(160) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    c, s = math.cos(yaw), math.sin(yaw)
    u = c * (gx - center[0]) + s * (gy - center[1])
    v = -s * (gx - center[0]) + c * (gy - center[1])
    on_patch = (np.abs(u) <= 0.5 * size) & (np.abs(v) <= 0.5 * size)
    return GridMap(elevation=np.where(on_patch, RISER, 0.0).astype(np.float32),
                   resolution=res, origin=np.array([ox, oy]), frame="world")


@pytest.fixture(scope="module")
def shipped() -> Planner:
    """The daemon's planner (config/planner.toml, its capability) on the patch map.

    The wall-clock cap only guards slow machines: lifted, so the counted budgets
    alone decide the plans on a loaded test machine too.
    """
    setup = load_planning(SHIPPED, ["anytime.time_cap=600"])
    return Planner(rotated_patch_map(), setup.config, setup.capability)


def _rrt_steps(planner: Planner) -> int:
    result = planner.plan(planner.start_stance(*START), GOAL, seed=0, algorithm="rrt")
    assert result.ok
    return len(result.footsteps)


def test_weighted_astar_finds_the_way_onto_a_rotated_patch_behind_the_start(shipped):
    planner = shipped
    start = planner.start_stance(*START)
    tree = rrt.root_tree(start, planner.grid.extent)
    heuristic = planner.cost_to_go(GOAL, float(tree.support[0, 3]))
    # before the per-foot bound: no plan within 20000 expansions at weight 3
    found = astar.search(planner.checker, tree, GOAL, planner.config.astar,
                         heuristic=heuristic, weight=3.0, max_expansions=20000)
    assert found.goal_vertex >= 0, "no plan onto the patch"
    steps = int(tree.depth[found.goal_vertex])
    assert steps <= _rrt_steps(planner)
    assert tree.support[found.goal_vertex, 2] == pytest.approx(RISER, abs=1e-3)


def test_the_shipped_planner_walks_onto_the_patch_without_circling(shipped):
    planner = shipped
    result = planner.plan(planner.start_stance(*START), GOAL, seed=0)
    assert result.ok
    # A* (weight 1, 270k expansions) finds 20 steps; the RRT's first plan is 43, and
    # without the per-foot bound the anytime passes never improved on it
    assert len(result.footsteps) <= 25
    assert len(result.footsteps) < _rrt_steps(planner)


def test_the_bound_never_overestimates_a_plan_onto_the_patch(shipped):
    planner = shipped
    start = planner.start_stance(*START)
    tree = rrt.root_tree(start, planner.grid.extent)
    heuristic = planner.cost_to_go(GOAL, float(tree.support[0, 3]))
    found = astar.search(planner.checker, tree, GOAL, planner.config.astar,
                         heuristic=heuristic, weight=3.0, max_expansions=20000)
    first = planner.plan(start, GOAL, seed=0, algorithm="rrt")
    assert found.goal_vertex >= 0 and first.ok
    plans = ((tree, tree.path_to(found.goal_vertex)), (first.tree, first.vertices))
    crossing = 0
    for plan_tree, vertices in plans:
        total = float(plan_tree.cost[vertices[-1]])
        for v in vertices[:-1]:  # any plan's cost still to come bounds the cheapest's
            dist = math.hypot(plan_tree.mid_x[v] - GOAL.x, plan_tree.mid_y[v] - GOAL.y)
            if dist <= GOAL.radius:
                continue
            h = heuristic(plan_tree.support[v], bool(plan_tree.support_left[v]), dist,
                          plan_tree.swing[v])
            assert h is not None, "a stance a plan walks on from was judged hopeless"
            assert h <= total - float(plan_tree.cost[v]) + 1e-6
            crossing += int(plan_tree.support[v, 2] > 0.5 * RISER)
    assert crossing > 0  # the plans stand on the patch before their last step


def test_a_foot_does_not_climb_by_stepping_backward(shipped):
    """Backed up to the riser: the bound counts the turn a foot needs to climb."""
    planner = shipped
    goal = Goal(-0.6, 0.05, 0.10)  # the patch centre
    start = planner.start_stance(0.0, -0.02, 0.5)  # facing away, the edge ~0.2 m behind
    tree = rrt.root_tree(start, planner.grid.extent)
    heuristic = planner.cost_to_go(goal, float(tree.support[0, 3]))
    dist = math.hypot(tree.mid_x[0] - goal.x, tree.mid_y[0] - goal.y)
    bound = heuristic(tree.support[0], bool(tree.support_left[0]), dist, tree.swing[0])
    found = astar.search(planner.checker, tree, goal, planner.config.astar,
                         heuristic=heuristic, weight=2.0, max_expansions=20000)
    assert found.goal_vertex >= 0 and bound is not None
    # 0.6 m back in 6 cm steps would be about 10 steps (the old bound: 9.8); a foot
    # climbs only by a swing longer than its sole, forward, so after turning 15 deg a
    # swing: the bound counts those swings (15.6) and stays below a real plan (27)
    assert 14.0 < bound <= float(tree.cost[found.goal_vertex])
