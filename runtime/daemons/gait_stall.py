"""The gait daemon after a stalled control loop: wait for the joints to rest, then hold them.

A control loop that stalled mid-walk (the robot's clock ran on for
``command_gap_s`` between two ticks: no command for that long) finds the
robot's driver in its safe posture (``robot_sim.command_loss``): the walk is
failed, and the gait commands nothing until the joints are still, then holds
them where they are: the foot that stood stays where the walk had it, the
other is placed from it by the legs' kinematics, and the base estimate
restarts on them (one update over the stall's seconds would throw it off).
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable

import numpy as np

from protocol import ExecutionState, RobotState
from runtime.angles import wrap_angle
from runtime.daemons.counters import SharedCounters
from runtime.daemons.gait_config import GaitDaemonConfig
from runtime.estimation import BaseEstimator
from runtime.gait.controller import WalkingController
from runtime.kinematics.ik import WholeBodyIk

STILL_RAD = 0.01  # [rad] after a stall, joints that move less than this (7 encoder steps)...
STILL_S = 0.3  # [s] ...for this long (robot time) are at rest: the driver's posture is taken


class StallRecovery:
    """The gait daemon's handling of a stalled control loop (mixed into ``GaitDaemon``)."""

    # the daemon's state this part reads and sets (runtime.daemons.gait.GaitDaemon)
    config: GaitDaemonConfig
    log: logging.Logger
    dt: float  # [s] control period
    stance_midpoint: np.ndarray
    stats: SharedCounters
    controller: WalkingController | None
    estimator: BaseEstimator | None
    hold: np.ndarray | None
    left: np.ndarray | None
    right: np.ndarray | None
    detail: str
    _feet_lock: threading.Lock
    _estimated_tick: int
    _finish: Callable[[ExecutionState, str], None]
    # after a stall: the robot tick the joints came to rest, and where they were then
    _still_since: tuple[int, np.ndarray] | None
    # after a stall: the feet as the walk had them, and the support then (0, 1 left, 2)
    _stall_feet: tuple[np.ndarray, np.ndarray, int] | None
    _settling: bool  # after a stall: no command until the joints are still

    def _on_stalled(self, gap_s: float) -> None:
        """The loop stalled mid-walk: the robot's driver took over, the walk cannot go on."""
        self.stats.add("control_stalls")
        if self.controller is not None:
            last = self.controller.last
            support = int(last.reference.support) if last and last.reference else 0
            self._stall_feet = (*self.controller.foot_estimates(), support)
        self._finish(ExecutionState.FAILED, f"control loop stalled: no command for {gap_s:.2f} "
                     "s of the robot's clock, the robot took its safe posture")
        self.log.warning("%s; commanding nothing until the joints are still", self.detail)
        self._settling, self._still_since = True, None

    def _settled(self, state: RobotState) -> bool:
        """After a stall: whether the joints have been still for STILL_S (then held there)."""
        q = np.asarray(state.joint_positions, dtype=np.float64)
        since = self._still_since
        if since is None or float(np.max(np.abs(q - since[1]))) > STILL_RAD:
            self._still_since = (state.tick, q.copy())  # (re)starts the rest period
            return False
        if (state.tick - since[0]) * self.dt < STILL_S:
            return False
        self._settling = False
        self.hold = q.copy()
        if self._stall_feet is not None:
            left, right = self._feet_after_stall(q)
            with self._feet_lock:
                self.left, self.right = left, right
            if self.estimator is not None:
                self.estimator.start(q, state.imu_orientation, left, right, state.left_fsr,
                                     state.right_fsr)
                self._estimated_tick = state.tick
            self.log.info("joints at rest after the stall: holding them, feet at left %s "
                          "right %s", np.round(left, 3), np.round(right, 3))
        return True

    def _feet_after_stall(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The feet once the driver put the lifted one down: placed from the one that stood."""
        assert self._stall_feet is not None
        left, right, support = self._stall_feet
        if support not in (1, 2):  # double support: neither foot moved
            return left, right
        stance, other = ("left", "right") if support == 1 else ("right", "left")
        known = left if stance == "left" else right
        soles = WholeBodyIk(self.config.controller.kinematics, q, self.stance_midpoint,
                            self.dt).relative_sole_poses(q)  # in the torso frame
        (p_s, r_s), (p_o, r_o) = soles[stance], soles[other]
        offset = r_s.T @ (p_o - p_s)  # the other sole in the standing sole's frame
        yaw = float(known[3])
        c, s = math.cos(yaw), math.sin(yaw)
        rel = r_s.T @ r_o
        placed = np.array([known[0] + c * offset[0] - s * offset[1],
                           known[1] + s * offset[0] + c * offset[1], known[2] + offset[2],
                           wrap_angle(yaw + math.atan2(rel[1, 0], rel[0, 0]))])
        return (known.copy(), placed) if stance == "left" else (placed, known.copy())


__all__ = ["STILL_RAD", "STILL_S", "StallRecovery"]
