"""Robot states stop arriving mid-walk: once they are back, the walk stops after its step.

The gait daemon runs in-process on loopback Zenoh; the test plays the robot at
100 Hz, its encoders reading the joints the gait commanded (a robot that tracks
exactly), its soles loaded. Mid-walk the states pause for longer than
``state_timeout_s`` (a starved simulator, a stalled link). Before, the walk was
failed at once: the robot was left holding whatever pose it had, and the next
plan was taken from the stance before the walk.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from protocol import (
    ExecutionState,
    ExecutionStatus,
    FootstepPlan,
    GaitState,
    JointCommand,
    Keys,
    RobotState,
)
from robot_sim import model
from runtime.bus import Bus

from .bad_plans import plan_from
from .harness import gait_in_process, standing_robot_state, wait_until

PAUSE_S = 1.0  # [s] no robot state (state_timeout_s is 0.5 s)


class EchoRobot:
    """Sends a RobotState every 10 ms whose joints are the last ones commanded."""

    def __init__(self, bus: Bus, keys: Keys) -> None:
        self.states = bus.publisher(keys.robot_state, RobotState)
        self.joints = model.STAND_POSTURE.copy()
        self.paused = threading.Event()
        self.stop = threading.Event()
        self.tick = 0
        bus.subscribe(keys.joint_command, JointCommand, self._on_command)
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _on_command(self, _envelope: Any, command: JointCommand) -> None:
        self.joints = np.asarray(command.positions, dtype=np.float64).copy()

    def _run(self) -> None:
        while not self.stop.wait(0.01):
            if self.paused.is_set():
                continue
            self.tick += 1
            state = standing_robot_state(self.tick)
            state.joint_positions = self.joints.copy()
            self.states.put(state)


def test_a_pause_in_robot_states_mid_walk_stops_the_walk_after_the_step_in_progress():
    statuses: list[ExecutionStatus] = []
    feet: list[GaitState] = []
    robot = None
    with gait_in_process() as (daemon, session):
        try:
            keys = Keys("nao")
            bus = Bus(session, keys, "test")
            bus.subscribe(keys.execution_status, ExecutionStatus,
                          lambda _e, s: statuses.append(s))
            bus.subscribe(keys.gait_state, GaitState, lambda _e, g: feet.append(g))
            robot = EchoRobot(bus, keys)
            robot.thread.start()
            wait_until(lambda: feet, 20, "the gait's state")
            plans = bus.publisher(keys.plan, FootstepPlan)
            time.sleep(0.3)  # the plan subscription reaches the daemon
            plan = plan_from(np.asarray(feet[-1].left_foot), np.asarray(feet[-1].right_foot),
                             target=(0.6, 0.0), plan_id="walk")
            plans.put(plan)
            # the pause comes in the second swing, with steps left after the next one
            wait_until(lambda: daemon.exec_state == ExecutionState.EXECUTING
                       and daemon.step_index() >= 1, 30, "the second lift-off")
            robot.paused.set()
            time.sleep(PAUSE_S)
            assert daemon.exec_state == ExecutionState.EXECUTING  # not failed: paused
            assert daemon.detail.startswith("robot state stopped arriving: stopping after step")
            robot.paused.clear()
            wait_until(lambda: daemon.exec_state != ExecutionState.EXECUTING, 20, "the stop")
            time.sleep(0.3)  # the final status and gait state arrive
        finally:
            if robot is not None:
                robot.stop.set()
                robot.thread.join(2.0)
    end = statuses[-1]
    assert end.state == ExecutionState.STOPPED, end
    kept = int(end.detail.rsplit(" ", 1)[-1])
    assert 1 <= kept <= 2 < len(plan.footsteps) - 1, end.detail  # the step under way (+1)
    assert feet[-1].support.value == "double"
    assert daemon.stats["state_timeouts"] == 1
