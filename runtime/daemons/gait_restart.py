"""The gait daemon when the robot's clock goes back: its drivers restarted (a new robot)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from protocol import ExecutionState, RobotState
from runtime.daemons.counters import SharedCounters
from runtime.gait.balance import HeadingDrift
from runtime.gait.controller import WalkingController

ROBOT_RESTART_TICKS = 10  # a robot state this many ticks older than the last: a new robot


class RobotRestart:
    """The gait daemon's handling of a restarted robot (mixed into ``GaitDaemon``)."""

    # the daemon's state this part reads and sets (runtime.daemons.gait.GaitDaemon)
    log: logging.Logger
    stats: SharedCounters
    exec_state: ExecutionState
    controller: WalkingController | None
    estimator: Any
    hold: np.ndarray | None
    left: np.ndarray | None
    right: np.ndarray | None
    heading_drift: HeadingDrift
    _feet_lock: threading.Lock
    _segments: list[Any]
    _estimated_tick: int
    _last_gait_state: float
    _last_status: float
    _commanded_tick: int | None
    _last_state_tick: int | None
    _settling: bool
    _still_since: tuple[int, np.ndarray] | None
    _stall_feet: tuple[np.ndarray, np.ndarray, int] | None
    _finish: Callable[[ExecutionState, str], None]

    def _on_robot_restart(self, state: RobotState) -> None:
        """The robot's clock went back: its drivers restarted, a new robot stands there.

        Whatever the daemon knew of the old one (where its feet were, the walk, the
        base estimate, the ticks it answered) is dropped; the next tick starts from
        this state as at start-up. Without this the gait waited, silent, until the
        new clock passed the old one (the planner then refused every goal: "no
        recent GaitState"), and a walk under way would have gone on commanding the
        old robot's joint targets.
        """
        count = self.stats.add("robot_restarts")
        self.log.warning("the robot's clock went back from tick %s to %d: its drivers "
                         "restarted (%d so far); starting again from its state",
                         self._last_state_tick, state.tick, count)
        if self.exec_state == ExecutionState.EXECUTING:
            self._finish(ExecutionState.FAILED, "the robot restarted (its clock went back)")
        with self._feet_lock:
            if self.exec_state == ExecutionState.FALLEN:
                self.exec_state = ExecutionState.IDLE  # the new robot stands
            self.left = self.right = None
        self.controller = None
        self._segments = []
        self.hold = None  # the next tick initialises from this state
        self.estimator = None
        self._estimated_tick = -1
        self._last_gait_state = -1e9
        self._commanded_tick = None
        self._settling, self._still_since, self._stall_feet = False, None, None
        self.heading_drift.clear()
        self._last_status = 0.0


__all__ = ["ROBOT_RESTART_TICKS", "RobotRestart"]
