"""A replanned walk is judged step by step against the plan executing when the foot landed."""

import numpy as np

from protocol.messages import FootPose, Footstep, FootstepPlan, Side, Stance
from robot_sim.landing_match import footstep_errors
from robot_sim.walked_plans import executed_plan


def _plan(plan_id, xs, first="right", y=0.05):
    steps = []
    side = first
    for x in xs:
        steps.append(Footstep(side=Side(side), x=x, y=y if side == "left" else -y, z=0.0,
                              yaw=0.0, swing_height=0.03, swing=np.zeros((0, 3))))
        side = "left" if side == "right" else "right"
    return FootstepPlan(plan_id=plan_id, goal_id="g",
                        start=Stance(left=FootPose(x=0.0, y=y, z=0.0, yaw=0.0),
                                     right=FootPose(x=0.0, y=-y, z=0.0, yaw=0.0)),
                        footsteps=steps)


def test_steps_before_the_switch_come_from_the_old_plan_and_after_it_from_the_new():
    old = _plan("a", [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    new = _plan("b", [0.41, 0.52, 0.63], first="right")  # replanned from the stance after 3
    progress = [("a", -1), ("a", 0), ("a", 1), ("a", 3), ("b", 0), ("b", 2)]  # reports skip 2, 1
    walked, used = executed_plan({"a": old, "b": new}, progress)
    assert used == 2
    assert [s.x for s in walked.footsteps] == [0.1, 0.2, 0.3, 0.4, 0.41, 0.52, 0.63]
    # landings where the new plan said, not where the old one did: no error
    landings = [{"side": str(s.side), "x": s.x, "y": s.y, "z": 0.0, "yaw": 0.0}
                for s in walked.footsteps]
    count, worst, _ = footstep_errors(walked, landings)
    assert count == 7 and worst < 1e-9
    # judged against the first plan alone, the same landings are 1-3 cm off
    _, against_old, _ = footstep_errors(old, landings)
    assert against_old > 0.009


def test_a_plan_never_walked_is_not_counted():
    old = _plan("a", [0.1, 0.2])
    refused = _plan("c", [0.3])
    walked, used = executed_plan({"a": old, "c": refused}, [("a", 0), ("a", 1)])
    assert used == 1 and len(walked.footsteps) == 2
    assert executed_plan({}, []) == (None, 0)
