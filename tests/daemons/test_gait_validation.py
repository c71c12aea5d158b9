"""The robot's own check of a received plan (a robot never executes an unvalidated plan)."""

import dataclasses

import numpy as np
import pytest

from protocol import FootstepPlan
from protocol.plan_json import plan_from_document
from protocol.scenario import parse_scenario
from runtime.gait.acceptance import PlanLimits, PlanRefused, validate_plan
from runtime.gait.params import TimingParams
from runtime.planning.config import load_planning
from runtime.planning.model import Goal
from runtime.planning.plan_message import result_document
from runtime.planning.planner import Planner

FLAT = parse_scenario({"name": "flat", "robot": {"start": [0, 0, 0]},
                       "goal": {"position": [0.6, 0.0]}, "map": {"source": "ground-truth"},
                       "patch": [{"center": [1.5, 0.0], "size": [0.3, 0.3], "height": 0.02}]})


@pytest.fixture(scope="module")
def planned() -> FootstepPlan:
    """A plan of the shipped planner configuration (which plans within the capability)."""
    setup = load_planning("config/planner.toml", ["feasibility.flatness_tolerance=0.0"])
    config = setup.config
    planner = Planner(FLAT.rasterise(), config, setup.capability)
    result = planner.plan(planner.start_stance(0.0, 0.0, 0.0), Goal(0.6, 0.0, 0.1), seed=3)
    assert result.ok
    return plan_from_document(result_document(result, config.foot), plan_id="p1")


def feet(plan: FootstepPlan) -> tuple[np.ndarray, np.ndarray]:
    s = plan.start
    return (np.array([s.left.x, s.left.y, s.left.z, s.left.yaw]),
            np.array([s.right.x, s.right.y, s.right.z, s.right.yaw]))


def test_a_planner_plan_is_accepted(planned):
    left, right = feet(planned)
    gait_plan = validate_plan(planned, left, right, PlanLimits(), TimingParams())
    assert len(gait_plan.footsteps) == len(planned.footsteps)
    for ours, theirs in zip(gait_plan.footsteps, planned.footsteps, strict=True):
        assert ours.side == theirs.side and ours.swing_height == theirs.swing_height
        np.testing.assert_allclose(ours.pose, [theirs.x, theirs.y, theirs.z, theirs.yaw])


def replace_step(plan: FootstepPlan, index: int, **changes) -> FootstepPlan:
    steps = list(plan.footsteps)
    steps[index] = dataclasses.replace(steps[index], **changes)
    return dataclasses.replace(plan, footsteps=steps)


def test_robot_refuses_what_it_cannot_or_must_not_do(planned):
    left, right = feet(planned)
    limits, timing = PlanLimits(), TimingParams()
    with pytest.raises(PlanRefused, match=r"start\.left"):
        validate_plan(planned, left + np.array([0.05, 0, 0, 0]), right, limits, timing)
    first = planned.footsteps[0]
    far = replace_step(planned, 0, x=first.x + 0.4, swing=np.zeros((0, 3)))
    with pytest.raises(PlanRefused, match=r"footsteps\[0\].*out of reach"):
        validate_plan(far, left, right, limits, timing)
    crossing = replace_step(planned, 0, y=-first.y if first.side == "left" else 0.3,
                            swing=np.zeros((0, 3)))
    with pytest.raises(PlanRefused, match=r"footsteps\[0\]"):
        validate_plan(crossing, left, right, limits, timing)
    bent = first.swing.copy()
    bent[len(bent) // 2, 2] += 0.01  # a swing the gait would not execute
    with pytest.raises(PlanRefused, match="swing samples"):
        validate_plan(replace_step(planned, 0, swing=bent), left, right, limits, timing)
    slow = dataclasses.replace(planned, t_ss=0.4, t_s=0.58)
    with pytest.raises(PlanRefused, match="t_ss"):
        validate_plan(slow, left, right, limits, timing)
    high = replace_step(planned, 0, z=0.08, swing=np.zeros((0, 3)))
    with pytest.raises(PlanRefused, match="height step"):
        validate_plan(high, left, right, limits, timing)

