"""What the gait daemon reports each tick: execution status, gait state and the base pose.

ExecutionStatus goes out on a change of state or step and otherwise at
``status_rate_hz``; GaitState at ``gait_state_rate_hz`` of robot time; the
base pose estimate once per robot state (the same ``tick``), after the command.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from protocol import ExecutionState, ExecutionStatus, FootstepPlan, GaitState, RobotState, Support
from protocol.messages import BasePose
from runtime.daemons.counters import SharedCounters
from runtime.daemons.gait_config import GaitDaemonConfig
from runtime.estimation import BaseEstimator, EstimatorInputError
from runtime.estimation.lie import quaternion_of
from runtime.gait.controller import WalkingController
from runtime.gait.plan import rest_com

SUPPORT_NAMES = {0: Support.DOUBLE, 1: Support.LEFT, 2: Support.RIGHT}
LOG_EVERY = 100  # log the 1st, then every 100th refusal of the same kind


class GaitReports:
    """The gait daemon's published reports (mixed into ``GaitDaemon``)."""

    # the daemon's state this part reads and sets (runtime.daemons.gait.GaitDaemon)
    config: GaitDaemonConfig
    log: logging.Logger
    dt: float  # [s] control period
    stats: SharedCounters
    controller: WalkingController | None
    estimator: BaseEstimator | None
    plan: FootstepPlan | None
    exec_state: ExecutionState
    detail: str
    left: np.ndarray | None
    right: np.ndarray | None
    status_pub: Any
    gait_pub: Any
    base_pose_pub: Any
    _segments: list[tuple[FootstepPlan, int]]
    _estimated_tick: int
    _last_status: float  # [s] monotonic time of the last ExecutionStatus
    _last_reported: tuple[ExecutionState, int]
    _last_gait_state: float  # [s] robot time of the last GaitState

    def step_index(self) -> int:
        """Index in the reported plan of the footstep being executed (-1 before a lift-off)."""
        if self.controller is None:
            return -1
        current = self.controller.current_step()
        offset = next((o for p, o in self._segments if p is self.plan), 0)
        return current - offset if current >= 0 else -1

    def _publish_status(self) -> None:
        plan = self.plan
        index = self.step_index() if self.exec_state == ExecutionState.EXECUTING else (
            len(plan.footsteps) - 1 if plan is not None and self.exec_state ==
            ExecutionState.DONE else -1)
        now = time.monotonic()
        changed = (self.exec_state, index) != self._last_reported
        if not changed and now - self._last_status < 1.0 / self.config.status_rate_hz:
            return
        self._last_status = now
        self._last_reported = (self.exec_state, index)
        self.status_pub.put(ExecutionStatus(
            plan_id=plan.plan_id if plan is not None else "", state=self.exec_state,
            step_index=index, steps_total=len(plan.footsteps) if plan is not None else 0,
            detail=self.detail))

    def _estimate_base(self, state: RobotState) -> None:
        """Advance the base pose estimate by this robot state and publish it (after the command)."""
        estimator = self.estimator
        if estimator is None:
            return
        if state.tick != self._estimated_tick:
            if state.tick < self._estimated_tick:
                return  # an older state: the estimate is already past it
            dt = (state.tick - self._estimated_tick) * self.dt  # [s] skipped states included
            try:
                updated = estimator.update(
                    state.joint_positions, state.imu_orientation, state.imu_angular_velocity,
                    state.imu_linear_acceleration, state.left_fsr, state.right_fsr, dt)
            except (EstimatorInputError, np.linalg.LinAlgError) as exc:
                count = self.stats.add("estimates_refused")
                if count == 1 or count % LOG_EVERY == 0:
                    self.log.warning("base pose estimate: state %d refused (%d so far): %s",
                                     state.tick, count, exc)
                return
            self._estimated_tick = state.tick
            if updated.reseated:  # a gap (the loop stalled): the pose now stands on a foot
                count = self.stats.add("estimates_reseated")
                if count == 1 or count % LOG_EVERY == 0:
                    self.log.warning("base pose estimate: state %d re-seated (%d so far): %s",
                                     state.tick, count, updated.reseated)
        estimate = estimator.estimate()
        self.base_pose_pub.put(BasePose(
            tick=state.tick, position=estimate.position,
            orientation=quaternion_of(estimate.rotation), linear_velocity=estimate.velocity,
            covariance=estimate.covariance, left_contact="left" in estimate.contacts,
            right_contact="right" in estimate.contacts))

    def _publish_gait_state(self, state: RobotState, reference: Any) -> None:
        sim_time = state.tick * self.dt
        if sim_time - self._last_gait_state < 1.0 / self.config.gait_state_rate_hz:
            return
        self._last_gait_state = sim_time
        assert self.left is not None and self.right is not None
        if reference is not None:
            com, com_v, zmp = reference.com, reference.com_velocity, reference.zmp
            left, right, support = reference.left_foot, reference.right_foot, reference.support
            phase = 0.0
        else:
            left, right, support = self.left, self.right, 0
            com = rest_com(left, right, self.config.controller.gait.mpc.com_height)
            zmp = 0.5 * (left[:3] + right[:3])
            com_v, phase = np.zeros(3), 0.0
        self.gait_pub.put(GaitState(
            tick=state.tick, plan_id=self.plan.plan_id if self.plan is not None else "",
            step_index=self.step_index(), support=SUPPORT_NAMES[int(support)], phase=phase,
            com=np.asarray(com, dtype=np.float64), com_velocity=np.asarray(com_v, float),
            zmp=np.asarray(zmp, dtype=np.float64), left_foot=np.asarray(left, float),
            right_foot=np.asarray(right, float)))


__all__ = ["LOG_EVERY", "SUPPORT_NAMES", "GaitReports"]
