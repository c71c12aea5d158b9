"""The anytime planner's first plan from the weighted A* passes (``anytime.first = "astar"``).

Algorithm 1 spent 300 ms of a 330 ms plan on stair-climbing-unknown before the
passes, which then proved the cheapest plan in 6 ms: the robot stood through
the RRT. With A* first, Algorithm 1 runs only when the passes find no plan in
their budget, so a plan still comes wherever one came before.
"""

from __future__ import annotations

import pytest
from planning_helpers import load

from runtime.planning import Goal, Planner
from runtime.planning.config import load_planning

SHIPPED = "config/planner.toml"
EXACT_MAP = ["feasibility.flatness_tolerance=0.0", "feasibility.footprint_margin=0.0",
             "anytime.time_cap=600"]  # the counted budgets decide, never the safety cap


def _planner(scenario: str, *overrides: str) -> tuple[Planner, object, Goal]:
    sc = load(scenario)
    setup = load_planning(SHIPPED, [*EXACT_MAP, *overrides])
    planner = Planner(sc.rasterise(), setup.config, setup.capability)
    return planner, planner.start_stance(*sc.start), Goal(*sc.goal_position, sc.goal_radius)


def _poses(result) -> list[tuple[str, tuple[float, ...]]]:
    return [(step.side, tuple(round(float(v), 9) for v in step.pose)) for step in result.footsteps]


@pytest.mark.parametrize("scenario", ["stair-climbing-unknown", "full-width-stairs",
                                      "ordinary-stairs"])
def test_astar_first_gives_the_same_optimal_plan_without_algorithm_1(scenario):
    planner, start, goal = _planner(scenario, "anytime.first=rrt")
    rrt_first = planner.plan(start, goal, seed=0, algorithm="anytime")
    planner.config.anytime.first = "astar"  # as shipped
    astar_first = planner.plan(start, goal, seed=0, algorithm="anytime")
    assert rrt_first.ok and astar_first.ok
    assert astar_first.stats.optimal == rrt_first.stats.optimal
    assert _poses(astar_first) == _poses(rrt_first)
    # Algorithm 1 did not run: every iteration counted is an A* expansion of the budget
    assert astar_first.stats.iterations <= planner.config.anytime.expansions
    assert astar_first.stats.iterations < rrt_first.stats.iterations
    assert planner.check_footsteps(start, astar_first.footsteps) == -1  # R1-R3, capability


def test_the_stack_ships_astar_first():
    assert load_planning(SHIPPED, []).config.anytime.first == "astar"


def test_algorithm_1_still_plans_when_the_passes_find_nothing_in_their_budget():
    # ten expansions cannot reach a goal 3 m away around a platform: Algorithm 1 must
    planner, start, goal = _planner("obstacle-avoidance", "anytime.first=astar",
                                    "anytime.expansions=10")
    result = planner.plan(start, goal, seed=0, algorithm="anytime")
    assert result.ok, result.reason
    assert result.stats.iterations > 10  # the RRT's iterations on top of the passes' 10
    assert not result.stats.optimal
    assert planner.check_footsteps(start, result.footsteps) == -1


def test_no_plan_either_way_is_a_failure_with_a_reason():
    planner, start, _ = _planner("obstacle-avoidance", "anytime.first=astar",
                                 "anytime.expansions=50", "rrt.i_max=20")
    far = Goal(start.midpoint[0] + 2.5, start.midpoint[1], 0.05)
    result = planner.plan(start, far, seed=0, algorithm="anytime")
    assert not result.ok
    assert "A* expansions" in result.reason and "i_max" in result.reason
