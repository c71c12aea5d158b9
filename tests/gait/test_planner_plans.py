"""Closed loop on the planner's own plans: the RRT (thesis catalogue, eq. 3.2) plans the
stair-climbing-unknown stairway on its ground-truth map and the simulated NAO walks the
plan, turning and backward steps included, within the gait criteria."""

import math
from pathlib import Path

import pytest

from protocol.scenario import load_scenario
from robot_sim.closed_loop import flat_scenario, primitive_plan_builder, run_closed_loop
from runtime.angles import wrap_angle
from runtime.gait.plan import plan_from_dict
from runtime.planning.config import CatalogueParams, PlannerConfig
from runtime.planning.model import Goal
from runtime.planning.plan_message import result_document
from runtime.planning.planner import Planner

SCENARIO = Path(__file__).resolve().parents[2] / "config" / "scenarios" / \
    "stair-climbing-unknown.toml"
# Three planner seeds, the first even ones: chosen for no property of their plans. What
# the walks below need from them (turning and backward steps, not only straight ones)
# is asserted by test_the_seeds_plan_turning_and_backward_steps, so a planner change that
# made these plans straight would fail there instead of passing here unnoticed.
SEEDS = (0, 2, 4)

POSITION_TOLERANCE = 0.01  # [m]
YAW_TOLERANCE = 3.0  # [deg]
TILT_LIMIT = 10.0  # [deg]


@pytest.fixture(scope="module")
def planned():
    scenario = load_scenario(SCENARIO)
    config = PlannerConfig(catalogue=CatalogueParams(preset="thesis"))
    planner = Planner(scenario.rasterise(), config)
    goal = Goal(scenario.goal_position[0], scenario.goal_position[1], scenario.goal_radius)
    stance = planner.start_stance(*scenario.start)
    return scenario, {seed: (planner.plan(stance, goal, seed=seed), config) for seed in SEEDS}


def _relative_to_support(plan) -> list[tuple[float, float]]:
    """Each step's (forward [m], turn [rad]) relative to the foot it steps beside."""
    feet = {"left": plan.start_left, "right": plan.start_right}
    out = []
    for step in plan.footsteps:
        support = feet["right" if step.side == "left" else "left"]
        c, s = math.cos(support[3]), math.sin(support[3])
        forward = c * (step.pose[0] - support[0]) + s * (step.pose[1] - support[1])
        out.append((forward, abs(wrap_angle(float(step.pose[3] - support[3])))))
        feet[step.side] = step.pose
    return out


def test_the_seeds_plan_turning_and_backward_steps(planned):
    _, results = planned
    steps = []
    for result, config in results.values():
        assert result.ok, result.reason
        steps += _relative_to_support(plan_from_dict(result_document(result, config.foot),
                                                     default_apex=0.02))
    assert sum(turn > 0.05 for _, turn in steps) >= 3  # [rad] feet turned against each other
    assert sum(forward < -0.01 for forward, _ in steps) >= 3  # [m] landed behind the support


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_nao_walks_an_rrt_plan_up_the_stairs(planned, seed):
    scenario, results = planned
    result, config = results[seed]
    assert result.ok, result.reason
    plan = plan_from_dict(result_document(result, config.foot), default_apex=0.02)
    top = float(scenario.ground_height(*scenario.goal_position))
    assert max(step.pose[2] for step in plan.footsteps) == pytest.approx(top)
    run = run_closed_loop(scenario, plan)
    assert not run.fell, run.fall_reason
    assert run.finished
    assert run.max_torso_tilt_deg < TILT_LIMIT
    assert len(run.landings) == len(plan.footsteps)
    for landing in run.landings:
        assert landing.position_error < POSITION_TOLERANCE, landing
        assert landing.yaw_error_deg < YAW_TOLERANCE, landing
    # the robot really climbed: both feet end on the top, where the plan put them
    for side in ("left", "right"):
        last = [lnd for lnd in run.landings if lnd.side == side][-1]
        assert last.measured[2] == pytest.approx(top, abs=0.005)


@pytest.mark.slow
@pytest.mark.parametrize("lateral", [0.11, 0.12])
def test_nao_walks_the_longest_turning_primitive(lateral):
    """Eq. 3.2's (0.10 m, lateral, 15 deg) repeated by both feet (the planner chains it):
    each swing covers 20 cm while the feet turn 15 deg against each other."""
    primitive = (0.10, lateral, math.pi / 12)
    run = run_closed_loop(flat_scenario(), primitive_plan_builder(primitive, pattern="walk"))
    assert not run.fell, run.fall_reason
    assert run.finished
    assert run.max_torso_tilt_deg < TILT_LIMIT
    assert len(run.landings) == run.steps_planned == 6
    for landing in run.landings:
        assert landing.position_error < POSITION_TOLERANCE, landing
        assert landing.yaw_error_deg < YAW_TOLERANCE, landing
    # it turned: the feet alternate between the two headings
    yaws = sorted({round(math.degrees(lnd.measured[3])) for lnd in run.landings})
    assert yaws[-1] - yaws[0] >= 14
