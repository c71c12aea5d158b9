"""The simulator restarted while the planner and gait run: nothing crashes, the operator is told why.

The simulated NAO (live clock, referee on) stands under its gait daemon and a
planner; the simulator is stopped (SIGTERM) for 3 s, as a robot's drivers
restarting, then started again on the same port, its clock from tick 0. While
it is down `stairs status` names it and a goal is refused with the reason;
afterwards the gait must follow the new robot and a goal walk to its end.
``bench/faults.py --phases restart`` runs the same trial. (Whole-stack, 1-4 min
with the planner's warm-up: deselected by default, ``-m robustness`` runs it.)
"""

import pytest

from .sim_restart import SimRestartTrial, sim_restart_trial
from .walking_stack import WalkingStack


@pytest.fixture(scope="module")
def restart(tmp_path_factory) -> tuple[SimRestartTrial, dict]:
    stack = WalkingStack(tmp_path_factory.mktemp("sim-restart"))
    try:
        stack.start()
        trial = sim_restart_trial(stack, goal=(0.3, 0.0))
        print(trial)
    finally:
        findings = stack.close()
    return trial, findings


@pytest.mark.robustness
def test_while_the_simulator_is_down_nothing_crashes_and_the_operator_is_told_why(restart):
    trial, findings = restart
    assert not trial.crashed
    assert trial.status_exit == 0 and trial.status_names_sim
    assert not trial.goal_accepted_while_down
    assert "GaitState" in trial.goal_reason_while_down  # "no recent GaitState: where ..."
    assert not findings.get("fell", True), findings


@pytest.mark.robustness
def test_after_the_restart_the_gait_follows_the_new_robot_and_a_goal_walks(restart):
    trial, _findings = restart
    assert trial.gait_state_after_s is not None, trial.problems
    assert trial.new_goal_state == "done", trial.problems
