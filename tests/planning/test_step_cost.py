"""The step cost: plans a person would walk (straight where they can, no zig-zag, few reversals)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from planning_helpers import load

from runtime.config import load_config
from runtime.planning import Goal, Planner, PlannerConfig
from runtime.planning.step_cost import cost_vector, step_cost

WEIGHTS = cost_vector(PlannerConfig().cost, 0.11)
RIGHT = np.array([0.0, -0.055, 0.0, 0.0])  # support (right foot)
LEFT = np.array([0.0, 0.055, 0.0, 0.0])  # the swing foot's lift-off pose


def _cost(support, swing, x, y, z=0.0, yaw=0.0, support_left=False):
    return step_cost(np.asarray(support, float), np.asarray(swing, float), support_left, x, y, z,
                     yaw, WEIGHTS)


def test_a_straight_step_at_the_nominal_spacing_costs_one():
    assert _cost(RIGHT, LEFT, 0.10, 0.055) == pytest.approx(1.0)


def test_turning_backward_sideways_and_height_cost_more():
    straight = _cost(RIGHT, LEFT, 0.10, 0.055)
    turned = _cost(RIGHT, LEFT, 0.10, 0.055, yaw=math.radians(15))
    assert turned == pytest.approx(straight + math.radians(15))  # 1 per radian
    assert _cost(RIGHT, LEFT, -0.06, 0.055) == pytest.approx(1.0 + 5.0 * 0.06)
    assert _cost(RIGHT, LEFT, 0.10, 0.065) == pytest.approx(1.0 + 5.0 * 0.01)
    assert _cost(RIGHT, LEFT, 0.10, 0.055, z=0.04) == pytest.approx(1.0 + 2.0 * 0.04)


def test_reversals_cost_a_step_each():
    ahead = np.array([0.10, -0.055, 0.0, 0.0])  # the support foot went forward last step
    assert _cost(ahead, LEFT, 0.10, 0.055) == pytest.approx(1.0)  # catching up: no reversal
    assert _cost(ahead, LEFT, 0.14, 0.055) == pytest.approx(1.0)  # forward again: fine
    # landing behind the foot that just went forward: backward, and a reversal
    assert _cost(ahead, LEFT, 0.04, 0.055) == pytest.approx(1.0 + 5.0 * 0.06 + 1.0)
    # the support turned left (+15 deg) last step; the left foot now turning right reverses
    turned = np.array([0.0, -0.055, 0.0, math.radians(15)])
    c, s = math.cos(turned[3]), math.sin(turned[3])
    x, y = turned[0] - s * 0.11, turned[1] + c * 0.11
    same_way = _cost(turned, LEFT, x, y, yaw=math.radians(30))
    other_way = _cost(turned, LEFT, x, y, yaw=0.0)
    assert same_way == pytest.approx(1.0 + math.radians(30))
    assert other_way == pytest.approx(1.0 + 1.0)  # no rotation of the foot, but a reversal


def _plan(name, algorithm, seed=0, overrides=()):
    sc = load(name)
    # the counted budgets decide the plan; the wall-clock cap (a safety net) must not cut it
    # on a loaded host (it did at load 12: a plan of the RRT's raw first answer)
    config = load_config(PlannerConfig, None, ["catalogue.preset=thesis", "anytime.time_cap=600",
                                               *overrides])
    planner = Planner(sc.rasterise(), config)
    start = planner.start_stance(*sc.start)
    return planner.plan(start, Goal(*sc.goal_position, sc.goal_radius), seed=seed,
                        algorithm=algorithm)


def _turning(result):
    feet = {"left": result.start.left.yaw, "right": result.start.right.yaw}
    total = 0.0
    for step in result.footsteps:
        total += abs(math.remainder(step.yaw - feet[step.side], 2 * math.pi))
        feet[step.side] = step.yaw
    return total


def test_on_open_ground_the_plan_goes_straight():
    result = _plan("flat-10-steps", "anytime")
    assert result.ok
    assert _turning(result) == pytest.approx(0.0)
    assert all(abs(s.yaw) < 1e-9 for s in result.footsteps)


def test_around_an_obstacle_the_anytime_plan_beats_rrt_and_matches_astar():
    rrt = _plan("obstacle-avoidance", "rrt")
    anytime = _plan("obstacle-avoidance", "anytime")
    astar = _plan("obstacle-avoidance", "astar")
    assert rrt.ok and anytime.ok and astar.ok
    cost = {r.stats.algorithm: float(r.tree.cost[r.vertices[-1]]) for r in (rrt, anytime, astar)}
    assert cost["anytime"] <= cost["rrt"] + 1e-9
    # within 10 % of A*'s (A* is the cheapest up to its 2 cm / 0.1 rad state quantum, so
    # the anytime plan may even be a little cheaper)
    assert 0.97 * cost["astar"] <= cost["anytime"] <= 1.10 * cost["astar"]
    assert _turning(anytime) < 0.8 * _turning(rrt)
    assert len(anytime.footsteps) < len(rrt.footsteps)


def test_a_zero_turn_weight_plans_the_fewest_steps_again():
    """With the extra weights at zero the cost is the step count (the thesis' optimum)."""
    plain = ("cost.turn=0", "cost.turn_reversal=0", "cost.reversal=0", "cost.backward=0",
             "cost.lateral=0", "cost.height=0")
    fewest = _plan("obstacle-avoidance", "astar", overrides=plain)
    walked = _plan("obstacle-avoidance", "astar")
    assert fewest.ok and walked.ok
    assert len(fewest.footsteps) <= len(walked.footsteps)
    assert _turning(walked) <= _turning(fewest) + 1e-9
    assert float(fewest.tree.cost[fewest.vertices[-1]]) == len(fewest.footsteps)


def test_the_lattice_bound_never_overestimates_the_cheapest_plan():
    sc = load("obstacle-avoidance")
    config = load_config(PlannerConfig, None, ["catalogue.preset=thesis"])
    planner = Planner(sc.rasterise(), config)
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    best = planner.plan(start, goal, algorithm="astar")
    assert best.ok
    bound = planner.cost_to_go(goal, start.left.yaw)
    tree = best.tree
    for v in best.vertices[:-1]:  # along the cheapest plan: h <= the cost still to come
        dist = math.hypot(tree.mid_x[v] - goal.x, tree.mid_y[v] - goal.y)
        h = bound(tree.support[v], bool(tree.support_left[v]), dist)
        assert h is not None
        assert h <= float(tree.cost[best.vertices[-1]] - tree.cost[v]) + 1e-6
