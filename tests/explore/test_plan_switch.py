"""The gait's plan switch at a step boundary: where a replan joins, what it changes."""

import numpy as np
import pytest

from runtime.daemons.gait import continuation_index, plan_stances
from runtime.gait.controller import WalkingController, simulated_nao_params
from runtime.gait.plan import plan_from_steps
from runtime.kinematics.ik import DEFAULT_URDF, urdf_joint_order
from tests.gait.test_kinematics import stand_posture

LEFT0 = (0.0, 0.05, 0.0, 0.0)
RIGHT0 = (0.0, -0.05, 0.0, 0.0)


def straight(n, start=0.0, first="right", stride=0.08):
    sides = ("right", "left") if first == "right" else ("left", "right")
    steps = []
    for i in range(n):
        side = sides[i % 2]
        steps.append((side, (start + stride * (i + 1), 0.05 if side == "left" else -0.05,
                             0.0, 0.0)))
    return steps


def test_a_replan_joins_at_the_first_matching_stance_still_ahead():
    plan = plan_from_steps(LEFT0, RIGHT0, straight(6), apex=0.03)
    stances, sides = plan_stances(plan)
    assert stances.shape == (7, 8) and sides[:2] == ["right", "left"]
    start = stances[3].copy()
    # the stance after 3 steps, next foot left (as the running plan's 4th step)
    assert continuation_index(stances, sides, start, "left", 1, 0.03, 0.1) == 3
    # within the tolerance (an estimated landing 1.5 cm off) it still joins there
    shifted = start + np.array([0.015, 0, 0, 0, 0.015, 0, 0, 0])
    assert continuation_index(stances, sides, shifted, "left", 1, 0.03, 0.1) == 3
    # too late (step 3 under way), the wrong foot first, or far off: no switch
    assert continuation_index(stances, sides, start, "left", 3, 0.03, 0.1) == -1
    assert continuation_index(stances, sides, start, "right", 1, 0.03, 0.1) == -1
    assert continuation_index(stances, sides, start + 0.05, "left", 1, 0.03, 0.1) == -1


def test_splice_keeps_the_phases_under_way_and_walks_on_into_the_new_steps():
    names, _ = urdf_joint_order(DEFAULT_URDF)
    plan = plan_from_steps(LEFT0, RIGHT0, straight(6), apex=0.03)
    ctrl = WalkingController(plan, simulated_nao_params(), stand_posture(names))
    while ctrl.current_step() < 0:  # prepare, first double support
        ctrl.tick()
    under_way = ctrl.current_step()
    assert 0 <= under_way < 3
    before = ctrl.generator.schedule
    # a new plan from the stance after 3 steps: turn off to the left instead
    stance = plan_stances(plan)[0][3]
    new_steps = [("left", (0.28, 0.12, 0.0, 0.2)), ("right", (0.30, 0.02, 0.0, 0.2)),
                 ("left", (0.34, 0.14, 0.0, 0.2))]
    new = plan_from_steps(stance[:4], stance[4:], new_steps, apex=0.03)
    ctrl.splice(3, new.footsteps)
    after = ctrl.generator.schedule
    assert len(ctrl.plan.footsteps) == 6
    for old, now in zip(before.swings[:3], after.swings[:3], strict=True):
        assert now.t_lift == pytest.approx(old.t_lift) and now.t_land == pytest.approx(old.t_land)
        assert np.allclose(now.end, old.end)
    # step 3 lifts when the old one would have, and lands where the new plan says
    assert after.swings[3].t_lift == pytest.approx(before.swings[3].t_lift)
    assert np.allclose(after.swings[3].end, [0.28, 0.12, 0.0, 0.2])
    while not ctrl.finished:
        out = ctrl.tick()
        assert np.all(np.isfinite(out.joint_targets))
    assert np.allclose(ctrl.foot_estimates()[0], [0.34, 0.14, 0.0, 0.2], atol=1e-6)
