"""The planner killed (SIGKILL) mid-walk: the robot stops safely; a restarted planner walks on.

The simulated NAO (live clock, referee on) walks a plan on a flat floor; the
planner process is killed at a random moment of the walk. The gait daemon
sees the planner's liveliness token go, finishes the step in progress and
stops in double support; nothing falls. A new planner then starts, learns
where the robot stands from the gait's state, and a new goal completes.
``bench/faults.py`` runs 20 such trials.
"""

import numpy as np

from .walking_stack import WalkingStack, planner_kill_trial


def test_planner_killed_mid_walk_robot_stops_then_a_new_goal_completes(tmp_path):
    stack = WalkingStack(tmp_path)
    findings = {}
    try:
        stack.start()
        trial = planner_kill_trial(stack, goal=(0.9, 0.0), next_goal=(0.3, 0.0),
                                   rng=np.random.default_rng(5))
        print(trial)
        assert trial.ok, trial.problems
        assert trial.final_state in ("stopped", "done")
        assert trial.new_goal_done
    finally:
        findings = stack.close()
    assert findings, "the referee wrote its findings"
    assert not findings.get("fell", True), findings
