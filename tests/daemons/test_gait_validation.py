"""The robot's own check of a received plan (a robot never executes an unvalidated plan)."""

import dataclasses

import numpy as np
import pytest

from protocol import FootstepPlan
from protocol.plan_json import plan_from_document
from protocol.scenario import parse_scenario
from runtime.gait.acceptance import PlanLimits, PlanRefused, check_start, validate_plan
from runtime.gait.controller import simulated_nao_params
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



def test_a_plan_reaches_the_gait_as_it_left_the_planner(planned):
    """The one runtime<->wire conversion: poses, sides, apexes and swing samples survive it."""
    from runtime.footsteps_wire import footstep_to_wire, plan_from_wire

    gait_plan = plan_from_wire(planned)
    left, right = feet(planned)
    np.testing.assert_array_equal(gait_plan.start_left, left)
    np.testing.assert_array_equal(gait_plan.start_right, right)
    for ours, theirs in zip(gait_plan.footsteps, planned.footsteps, strict=True):
        back = footstep_to_wire(ours)
        assert back.side == theirs.side and back.swing_height == theirs.swing_height
        assert (back.x, back.y, back.z, back.yaw) == (theirs.x, theirs.y, theirs.z, theirs.yaw)
        np.testing.assert_array_equal(back.swing, theirs.swing)
        assert len(theirs.swing) >= 2  # the planner's samples, carried to the gait


@pytest.mark.parametrize("key, value", [("single_support", 0.32), ("double_support", 0.2),
                                        ("control_period", 0.005)])
def test_a_gait_timing_other_than_the_capability_is_refused_at_start(key, value):
    """Else the gait starts and refuses every plan the planner stamps with the capability's."""
    from protocol.errors import ConfigError
    from runtime.config import load_config
    from runtime.daemons.gait import GaitDaemonConfig

    shipped = load_config(GaitDaemonConfig, "config/gait.toml")
    assert shipped.controller.gait.timing.single_support == 0.30
    with pytest.raises(ConfigError) as info:
        load_config(GaitDaemonConfig, "config/gait.toml", [f"controller.gait.timing.{key}={value}"])
    assert info.value.field == f"controller.gait.timing.{key}"
    assert "capability's [timing]" in str(info.value) and "\n" not in str(info.value)


def test_the_robot_refuses_a_plan_its_mpc_cannot_start(planned):
    """A start whose QPs are infeasible is never recovered (every later tick fails too, and
    the robot falls): the robot checks the start with its own gait before it accepts."""
    left, right = feet(planned)
    gait_plan = validate_plan(planned, left, right, PlanLimits(), TimingParams())
    shipped = simulated_nao_params().gait
    check_start(gait_plan, shipped)  # the gait as shipped starts it (0.24 s, stance box)
    # a first double support too short for the box sliding to the support foot
    too_short = dataclasses.replace(shipped, timing=dataclasses.replace(
        shipped.timing, first_double_support_box="sliding", first_double_support=0.3))
    with pytest.raises(PlanRefused, match=r"^start: the gait's MPC cannot start this plan "
                                          r"\(\d+ infeasible QPs from t = 0\.00 s"):
        check_start(gait_plan, too_short)
