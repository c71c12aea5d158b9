"""A goal being walked, as the planner daemon follows it: the plan executed now and its ids."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

from runtime.planning.model import Goal as PlanGoal
from runtime.planning.model import PlanResult


@dataclass
class Walk:
    """A goal being walked: the plan the robot executes now and whether it is a stage.

    Attributes:
        goal_id: The goal's id (every plan of the walk carries it).
        goal: The goal region.
        result: The plan executed now (its steps and tree, for replanning).
        plan_id: That plan's id.
        staged: The plan ends at a staging point, not in the goal region.
        plan_ids: Every plan of the walk the gait took, the first one first (the gait
            reports the one whose step is under way: a cut or a replan shows once its
            first step lifts, a cut with no steps never does).
    """

    goal_id: str
    goal: PlanGoal
    result: PlanResult
    plan_id: str
    staged: bool
    plan_ids: list[str] = dataclasses.field(default_factory=list)
    # [s, monotonic] the gait took the plan walked now (a status older than that is stale)
    switched_at: float = dataclasses.field(default_factory=time.monotonic)
    cut: bool = False  # the plan walked was cut before a blocked step: plan on from its end

    def __post_init__(self) -> None:
        if self.plan_id not in self.plan_ids:
            self.plan_ids.append(self.plan_id)

    def switch(self, result: PlanResult, plan_id: str, staged: bool) -> None:
        """The gait took plan ``plan_id``: it is the one walked from now on."""
        self.result, self.plan_id, self.staged = result, plan_id, staged
        self.plan_ids.append(plan_id)
        self.switched_at = time.monotonic()
