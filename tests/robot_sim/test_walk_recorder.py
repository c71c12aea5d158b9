"""What `stairs sim run` records of a walk from the bus: the plans and the gait's progress."""

from __future__ import annotations

import numpy as np

from protocol import GaitState
from robot_sim.walked_plans import WalkRecorder


def _state(tick: int, plan_id: str, step: int) -> GaitState:
    return GaitState(tick=tick, plan_id=plan_id, step_index=step, support="double",
                     com=np.zeros(3), zmp=np.zeros(3), left_foot=np.zeros(4),
                     right_foot=np.zeros(4))


def test_the_progress_keeps_each_step_once_in_the_order_the_gait_reported_it():
    recorder = WalkRecorder()
    reports = [("", -1), ("a", -1), ("a", 0), ("a", 0), ("a", 1), ("b", 0), ("b", 0), ("b", 1)]
    for tick, (plan_id, step) in enumerate(reports):
        recorder.on_gait(None, _state(tick, plan_id, step))
    # 100 Hz GaitStates repeat a step many times; a state with no plan is no progress
    assert recorder.progress == [("a", -1), ("a", 0), ("a", 1), ("b", 0), ("b", 1)]

