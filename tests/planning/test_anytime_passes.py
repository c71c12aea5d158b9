"""The shipped anytime planner around an obstacle: within 10 % of A*'s cost, on its counted budget.

The weighted A* passes after the first plan go on from each other (ARA*,
``anytime.reuse = "ara"``): restarted, the w = 3 pass of an earlier schedule
spent 12500 of the 30000 expansions on a plan 1.2 times A*'s, and the lower
weights then ran out of budget re-expanding what it had seen.
"""

from __future__ import annotations

import copy

import pytest
from planning_helpers import load

from runtime.planning import Goal, Planner
from runtime.planning.config import load_planning

SHIPPED = "config/planner.toml"
EXACT_MAP = ["feasibility.flatness_tolerance=0.0", "feasibility.footprint_margin=0.0"]


@pytest.fixture(scope="module")
def around_the_platform():
    """The shipped planner on obstacle-avoidance (one Planner: its heuristic tables built once)."""
    sc = load("obstacle-avoidance")
    # the counted budgets decide the plan; the wall-clock cap (a safety net) must not cut it
    setup = load_planning(SHIPPED, [*EXACT_MAP, "anytime.time_cap=600"])
    planner = Planner(sc.rasterise(), setup.config, setup.capability)
    return planner, planner.start_stance(*sc.start), Goal(*sc.goal_position, sc.goal_radius)


def _cost(result):
    assert result.ok, result.reason
    assert not result.stats.capped
    return float(result.tree.cost[result.vertices[-1]])


def test_the_shipped_plan_around_the_platform_is_within_10_percent_of_astar(around_the_platform):
    planner, start, goal = around_the_platform
    anytime = planner.plan(start, goal, seed=0, algorithm="anytime")
    astar = planner.plan(start, goal, algorithm="astar")
    assert anytime.stats.iterations <= planner.config.rrt.i_max + planner.config.anytime.expansions
    assert _cost(anytime) <= 1.10 * _cost(astar)
    assert planner.check_footsteps(start, anytime.footsteps) == -1  # walkable: R1-R3, capability


def test_passes_that_go_on_from_each_other_beat_restarted_ones_on_the_same_budget(
        around_the_platform):
    planner, start, goal = around_the_platform
    shipped = planner.config
    assert shipped.anytime.reuse == "ara"
    going_on = planner.plan(start, goal, seed=0, algorithm="anytime")
    planner.config = copy.deepcopy(shipped)
    planner.config.anytime.reuse = "restart"
    try:
        restarted = planner.plan(start, goal, seed=0, algorithm="anytime")
    finally:
        planner.config = shipped
    assert going_on.stats.iterations <= restarted.stats.iterations
    assert _cost(going_on) < _cost(restarted)
    # each improvement is cheaper than the one before, the last one is the plan
    costs = [c for *_, c in going_on.stats.history]
    assert costs == sorted(costs, reverse=True) and costs[-1] == _cost(going_on)
