"""The gait daemon's plan switches: a replan joined into the plan being walked.

While a plan executes, a plan for the same goal (``goal_id``)
whose start stance is one the running plan still has ahead (within the start
tolerance, the same foot moving next, that step not yet lifted) is a replan: it
is validated from that stance and joined there (``WalkingController.splice``), so the
robot walks on into it without stopping; the phases under way are unchanged.
GaitState and ExecutionStatus report a switch once the new plan's first step
lifts (its ``plan_id``, its step index). Any other plan while walking is
refused as busy.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from protocol import ExecutionState, FootstepPlan, PlanAck
from runtime.daemons.counters import SharedCounters
from runtime.daemons.gait_config import GaitDaemonConfig
from runtime.footsteps import FootstepPlan as GaitPlan
from runtime.footsteps_wire import stance_from_wire
from runtime.gait.continuation import continuation_index, plan_stances
from runtime.gait.controller import WalkingController


class PlanSwitching:
    """Joining replans into the executing plan (mixed into ``GaitDaemon``)."""

    # the daemon's state this part reads and sets (runtime.daemons.gait.GaitDaemon)
    config: GaitDaemonConfig
    log: logging.Logger
    stats: SharedCounters
    controller: WalkingController | None
    plan: FootstepPlan | None
    exec_state: ExecutionState
    ack_pub: Any
    _feet_lock: threading.Lock
    # the plans joined into the one executing: (plan, index of its first step there)
    _segments: list[tuple[FootstepPlan, int]]
    # for the validation thread: the executing plan's version, goal, stances, sides
    _running: tuple[int, str, np.ndarray, list[str]] | None
    _progress: int
    _splices: int
    _cancelled: bool
    _last_status: float
    _refuse: Callable[[str, str, str], None]  # answer a plan with a refusal (plan_id, reason, kind)

    def _joins(self, plan: FootstepPlan, running: tuple[int, str, np.ndarray, list[str]] | None,
               progress: int) -> int:
        """The step from which ``plan`` continues the executing plan, or -1 (it does not)."""
        if running is None or not plan.goal_id or plan.goal_id != running[1]:
            return -1
        start = np.concatenate(stance_from_wire(plan.start))
        first = str(plan.footsteps[0].side) if plan.footsteps else None
        limits = self.config.limits
        return continuation_index(running[2], running[3], start, first, progress,
                                  limits.start_tolerance, limits.start_yaw_tolerance)

    def _publish_running(self) -> None:
        """Hand the executing plan's stances to the validation thread (control loop)."""
        assert self.controller is not None and self.plan is not None
        stances, sides = plan_stances(self.controller.plan)
        goal_id = self._segments[0][0].goal_id if self._segments else ""
        with self._feet_lock:
            version = self._running[0] + 1 if self._running is not None else 0
            self._running = (version, goal_id, stances, sides)

    def _switch(self, plan: FootstepPlan, gait_plan: GaitPlan, keep: int, version: int) -> None:
        """Continue the executing plan with ``plan`` from its step ``keep``, without stopping.

        Refused (busy) when the plan it was checked against has changed since, when
        step ``keep`` is already under way, or when a cancel is pending.
        """
        running = self._running
        if (self.exec_state != ExecutionState.EXECUTING or self.controller is None
                or running is None or running[0] != version or self._cancelled):
            self._refuse(plan.plan_id, "busy: the executing plan changed while the plan "
                         "was validated", "busy")
            return
        current = self.controller.current_step()
        extends = keep == len(self.controller.plan.footsteps)
        if current >= keep or (extends and current >= keep - 1):
            self._refuse(plan.plan_id, f"busy: too late, step {min(keep, current)} is "
                         "already under way", "busy")
            return
        self.controller.splice(keep, gait_plan.footsteps)
        self._segments.append((plan, keep))
        self._publish_running()
        self._splices += 1
        self.stats.add("plan_switches")
        self.stats.add("plans_accepted")
        self.ack_pub.put(PlanAck(plan_id=plan.plan_id, accepted=True))
        self.log.info("plan %s accepted: continues from step %d with %d steps", plan.plan_id,
                      keep, len(plan.footsteps))

    def _follow_segments(self) -> None:
        """Report the plan whose step is under way (a switch shows once its first step lifts)."""
        assert self.controller is not None
        current = self.controller.current_step()
        self._progress = current
        for plan, offset in reversed(self._segments):
            if offset <= max(current, 0):
                if plan is not self.plan:
                    self.plan = plan
                    self._last_status = 0.0
                return


__all__ = ["PlanSwitching"]
