"""A stop mid-walk (cancel, planner lost) that the MPC can make: no QP fails after it.

The planner-kill trials fell after stops that came late in a swing or in the
double support before the next swing: the walk was cut after the step in
progress, the CoM's capture point was already past the final stance's ZMP box,
the MPC's QP was infeasible from the next tick for about a second, and the
CoM drifted off. Without the simulator: the controller alone, tracking
itself exactly (the encoders read the commanded joints).
"""

import numpy as np
import pytest

from runtime.gait.controller import STOP_FAILURES_TOLERATED, WalkingController, simulated_nao_params
from runtime.gait.plan import plan_from_steps
from runtime.kinematics.ik import DEFAULT_URDF, urdf_joint_order
from tests.gait.test_kinematics import stand_posture

IMU_LEVEL = np.array([0.0, 0.0, 0.0, 1.0])
STEP = 0.12  # [m] forward, as the planner walks the flat floor of the kill trials
HALF_WIDTH = 0.055  # [m]


def walk() -> WalkingController:
    steps = [("left" if i % 2 == 0 else "right",
              (STEP * (i + 1), HALF_WIDTH if i % 2 == 0 else -HALF_WIDTH, 0.0, 0.0))
             for i in range(6)]
    plan = plan_from_steps((0.0, HALF_WIDTH, 0.0, 0.0), (0.0, -HALF_WIDTH, 0.0, 0.0), steps,
                           apex=0.02)
    names, _ = urdf_joint_order(DEFAULT_URDF)
    return WalkingController(plan, simulated_nao_params(), stand_posture(names),
                             heading_rate=0.0)


def walk_until(ctrl: WalkingController, t: float) -> np.ndarray:
    measured = ctrl.ik.joint_positions()
    while ctrl.walk_time < t - 1e-9:
        measured = ctrl.tick(measured, IMU_LEVEL).joint_targets
    return measured


# (moment of the stop, what the robot is doing then)
MOMENTS = {
    "early in the 2nd swing": lambda s: s[1].t_lift + 0.05,
    "late in the 2nd swing": lambda s: s[1].t_land - 0.05,
    "double support after the 2nd step": lambda s: s[1].t_land + 0.08,
}


@pytest.mark.parametrize("moment", list(MOMENTS))
def test_a_stop_lands_the_step_in_progress_and_no_qp_fails_after_it(moment):
    ctrl = walk()
    swings = ctrl.generator.schedule.swings
    measured = walk_until(ctrl, MOMENTS[moment](swings))
    in_progress = ctrl.current_step()
    assert in_progress == 1
    failures = ctrl.generator.mpc.stats.failures
    kept = ctrl.stop_after(in_progress)
    # the step in progress lands, and at most one more when it cannot be stopped on
    assert kept in (in_progress + 1, in_progress + 2)
    assert len(ctrl.plan.footsteps) == kept
    while not ctrl.finished:
        measured = ctrl.tick(measured, IMU_LEVEL).joint_targets
    assert ctrl.generator.mpc.stats.failures - failures <= STOP_FAILURES_TOLERATED
    # standing in double support over the final stance, where the kept steps put the feet
    left, right = ctrl.foot_estimates()
    assert np.allclose(left[:2], ctrl.plan.final_poses()[0][:2], atol=2e-3)
    assert np.allclose(right[:2], ctrl.plan.final_poses()[1][:2], atol=2e-3)
    mid = 0.5 * (left[:2] + right[:2])
    state = ctrl.generator.mpc.state
    assert np.allclose(state.com[:2], mid, atol=5e-3)
    assert np.linalg.norm(state.com_velocity[:2]) < 0.03  # [m/s] settling (a whole plan: the same)
    assert ctrl.generator.schedule.support(ctrl.generator.time) == 0  # double support


def test_late_in_a_swing_the_step_in_progress_alone_cannot_be_stopped_on():
    """Why a late stop takes one more step: cut after the swing in the air, the QP fails
    from the first tick on (what made the robot fall); with one more step it solves."""
    ctrl = walk()
    walk_until(ctrl, MOMENTS["late in the 2nd swing"](ctrl.generator.schedule.swings))
    assert ctrl._stop_probe(2).mpc.stats.failures > STOP_FAILURES_TOLERATED
    assert ctrl._stop_probe(3).mpc.stats.failures == 0
    assert ctrl.stop_after(1) == 3


def test_a_stop_early_in_a_swing_keeps_only_that_step():
    ctrl = walk()
    walk_until(ctrl, MOMENTS["early in the 2nd swing"](ctrl.generator.schedule.swings))
    assert ctrl.stop_after(ctrl.current_step()) == 2


def test_a_stop_at_the_plans_last_step_keeps_the_plan():
    ctrl = walk()
    swings = ctrl.generator.schedule.swings
    walk_until(ctrl, swings[-1].t_lift + 0.05)
    assert ctrl.stop_after(ctrl.current_step()) == len(swings)
    assert len(ctrl.plan.footsteps) == len(swings)
