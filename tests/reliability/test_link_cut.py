"""The cable between the PC and the robot pulled mid-walk: the robot stops safely.

Two network namespaces (``tests/reliability/link_cut.py``): the planner on
the PC's side, the simulator, gait daemon and the operator's client on the
robot's, TCP over a veth pair with the shipped two-host configs' 3 s lease.
The link goes down at a random moment of a walk; when the lease expires the
gait daemon loses the planner's liveliness token, finishes the step in
progress and stops in double support. The link back up, a new goal completes.

Deselected by default (``-m robustness`` runs it: minutes, two network
namespaces, root). It used to fail in 4 of 5 runs: the robot's side dialled
the PC too, and once the PC's lease expired the gait stopped hearing the
simulator's RobotState on its own loopback link (plain Zenoh 1.10.2 does the
same: docs/reliability.md, "The link cut"). Only the PC dials now.
"""

import numpy as np
import pytest

from tests.environment import missing

from .link_cut import TwoHosts, TwoHostStack, link_cut_trial, namespaces_available


@pytest.mark.robustness
def test_link_cut_mid_walk_robot_stops_then_a_new_goal_completes(tmp_path):
    why = namespaces_available()
    if why:
        missing(f"root and iproute2, to make network namespaces ({why})")
    with TwoHosts() as hosts:
        stack = TwoHostStack(hosts, tmp_path)
        try:
            stack.start()
            trial = link_cut_trial(stack, goal=(0.9, 0.0), next_goal=(0.3, 0.0),
                                   rng=np.random.default_rng(3))
            print(trial)
        finally:
            findings = stack.close()
    assert trial.ok, trial.problems
    assert trial.new_goal_done
    assert findings and not findings.get("fell", True), findings
