"""The simulator restarted while the planner and gait run: nothing crashes, the operator is told why.

The simulated NAO (live clock, referee on) stands under its gait daemon and a
planner; the simulator is stopped (SIGTERM) for 3 s, as a robot's drivers
restarting, then started again on the same port, its clock from tick 0. While
it is down `stairs status` names it and a goal is refused with the reason;
afterwards the gait follows the new robot and a goal walks to its end.
``bench/faults.py --phases restart`` runs the same trial. (Whole-stack, ~1-2 min
with the planner's warm-up: deselected by default, ``-m robustness`` runs it.)
"""

import pytest

from .sim_restart import sim_restart_trial
from .walking_stack import WalkingStack


@pytest.mark.robustness
def test_the_simulator_restarted_under_a_running_stack(tmp_path):
    stack = WalkingStack(tmp_path)
    trial = None
    try:
        stack.start()
        trial = sim_restart_trial(stack, goal=(0.3, 0.0))
        print(trial)
    finally:
        findings = stack.close()
    assert trial is not None and not trial.crashed
    assert trial.status_names_sim and not trial.goal_accepted_while_down
    assert trial.goal_reason_while_down not in ("", "no answer")
    assert trial.ok, trial.problems
    assert not findings.get("fell", True), findings
